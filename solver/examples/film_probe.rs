//! Diagnostic: the inclined Bingham film of `validate bingham-poiseuille` at
//! spacing `l0` (argument, default 5 mm), printed per row of the middle third:
//! the spread of the particles' shear rates against the analytic rate, and the
//! plug depth from the mean profile. `NOSMOOTH=1` turns off the Shepard
//! smoothing of the strain rate.
use concrete_mps::validate::poiseuille as pz;
use concrete_mps::Simulation;
fn main() {
    let l0: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.005);
    let g = pz::body_force();
    let tau = pz::PLUG_FRACTION * g * pz::HALF_WIDTH;
    let mut sc = pz::scene(l0, tau, 0.02).unwrap();
    if std::env::var_os("NOSMOOTH").is_some() {
        sc.solver.smooth_strain_rate = false;
    }
    let mut sim = Simulation::from_scene(&sc).unwrap();
    while sim.time() < pz::END_TIME {
        sim.step().unwrap();
    }
    let prof: Vec<f64> = {
        let bins = (pz::HALF_WIDTH / l0).round() as usize;
        let (mut su, mut c) = (vec![0.0; bins], vec![0.0; bins]);
        for p in sim.fluid_particles() {
            if p.position[0] < 1.0 / 3.0 || p.position[0] > 2.0 / 3.0 {
                continue;
            }
            let k = (p.position[1] / l0).floor();
            if k >= 0.0 && (k as usize) < bins {
                su[k as usize] += p.velocity[0];
                c[k as usize] += 1.0;
            }
        }
        su.iter().zip(&c).map(|(a, b)| a / b).collect()
    };
    println!(
        "plug from profile {:.4} m (theory {:.4})",
        pz::plug_from_profile(&prof, l0, 0.02 * tau / pz::VISCOSITY),
        tau / g
    );
    let pi_c = 0.02 * tau / pz::VISCOSITY;
    let bins = (pz::HALF_WIDTH / l0).round() as usize;
    let mut rows: Vec<Vec<f64>> = vec![Vec::new(); bins];
    for p in sim.fluid_particles() {
        if p.position[0] < 1.0 / 3.0 || p.position[0] > 2.0 / 3.0 {
            continue;
        }
        let k = (p.position[1] / l0).floor();
        if k >= 0.0 && (k as usize) < bins {
            rows[k as usize].push(p.shear_rate);
        }
    }
    for (k, r) in rows.iter_mut().enumerate().rev() {
        r.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let s = pz::HALF_WIDTH - (k as f64 + 0.5) * l0;
        let exact = if s < tau / g {
            g * s / (pz::VISCOSITY * 51.0)
        } else {
            g * (s - tau / g) / pz::VISCOSITY
        };
        println!(
            "s={:.4} n={} gdot median {:.3} p10 {:.3} p90 {:.3} exact {:.3} pi_c {:.3}",
            s,
            r.len(),
            r[r.len() / 2],
            r[r.len() / 10],
            r[9 * r.len() / 10],
            exact,
            pi_c
        );
    }
}
