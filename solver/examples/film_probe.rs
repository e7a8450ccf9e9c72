//! Diagnostic: the inclined Bingham film of `validate bingham-poiseuille` at
//! spacing `l0` (argument, default 5 mm), printed per row of the middle third:
//! the spread of the particles' shear rates against the analytic rate, and the
//! plug depth from the mean profile. `NOSMOOTH=1` turns off the Shepard
//! smoothing of the strain rate, `PBETA=0.2` sets beta (default the seed's
//! 0.02), `PSHIFT=0` the particle shifting coefficient.
use concrete_mps::validate::poiseuille as pz;
use concrete_mps::Simulation;
fn main() {
    let l0: f64 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(0.005);
    let g = pz::body_force();
    let tau = pz::PLUG_FRACTION * g * pz::HALF_WIDTH;
    let env = |k: &str| std::env::var(k).ok().and_then(|s| s.parse::<f64>().ok());
    let mut sc = pz::scene(l0, tau, env("PBETA").unwrap_or(0.02)).unwrap();
    if std::env::var_os("NOSMOOTH").is_some() {
        sc.solver.smooth_strain_rate = false;
    }
    if let Some(c) = env("PSHIFT") {
        sc.solver.particle_shifting = c;
    }
    let mut sim = Simulation::from_scene(&sc).unwrap();
    while sim.time() < pz::END_TIME {
        sim.step().unwrap();
    }
    let beta = sc.material.beta;
    let pi_c = beta * tau / pz::VISCOSITY;
    let eta_0 = pz::VISCOSITY * (1.0 + 1.0 / beta);
    let particles = pz::middle_rows(&sim, l0);
    println!(
        "plug from profile {:.4} m (theory {:.4})",
        pz::plug_from_profile(&pz::row_speeds(&particles), l0, pi_c),
        tau / g
    );
    let mut rows: Vec<Vec<f64>> = particles
        .iter()
        .map(|r| r.iter().map(|p| p.shear_rate).collect())
        .collect();
    for (k, r) in rows.iter_mut().enumerate().rev() {
        r.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let s = pz::HALF_WIDTH - (k as f64 + 0.5) * l0;
        let exact = if s < tau / g {
            g * s / eta_0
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
