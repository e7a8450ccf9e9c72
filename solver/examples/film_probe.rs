//! Diagnostic: the inclined Bingham film of `validate bingham-poiseuille` at
//! spacing `l0` (argument, default 5 mm), printed per row of the middle third:
//! the spread of the particles' shear rates against the analytic rate, and the
//! plug depth from the mean profile. `NOSMOOTH=1` turns off the Shepard
//! smoothing of the strain rate, `PBETA=0.2` sets beta (default the seed's
//! 0.02), `PSHIFT=0` the particle shifting coefficient. `PWINDOW=1` follows
//! every particle of the middle third through the last 0.1 s instead and
//! prints, per row, the spread of the particles' time-mean shear rates and the
//! median of their standard deviations in time (how much of the shear rate is
//! noise from step to step).
use std::collections::HashMap;

use concrete_mps::validate::poiseuille as pz;
use concrete_mps::Simulation;

/// Sum, sum of squares and count of one particle's shear rate, and the row
/// of [`pz::middle_rows`] it was last in.
#[derive(Default)]
struct Track {
    sum: f64,
    sum_sq: f64,
    n: usize,
    row: usize,
}

/// "n=.. median .. p10 .. p90 .." of a row's values (not empty).
fn spread(mut v: Vec<f64>) -> String {
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    format!(
        "n={n} median {:.3} p10 {:.3} p90 {:.3}",
        v[n / 2],
        v[n / 10],
        v[9 * n / 10]
    )
}

/// Median of the values (not empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}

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
    let window = std::env::var_os("PWINDOW").is_some();
    let mut tracks: HashMap<u32, Track> = HashMap::new();
    let mut window_steps = 0usize;
    let mut sim = Simulation::from_scene(&sc).unwrap();
    while sim.time() < pz::END_TIME {
        sim.step().unwrap();
        if window && sim.time() > pz::END_TIME - 0.1 {
            window_steps += 1;
            for (row, particles) in pz::middle_rows(&sim, l0).iter().enumerate() {
                for p in particles {
                    let t = tracks.entry(p.id).or_default();
                    t.sum += p.shear_rate;
                    t.sum_sq += p.shear_rate * p.shear_rate;
                    t.n += 1;
                    t.row = row;
                }
            }
        }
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
    let exact = |s: f64| {
        if s < tau / g {
            g * s / eta_0
        } else {
            g * (s - tau / g) / pz::VISCOSITY
        }
    };
    if window {
        // (time mean, standard deviation in time) of the particles that stayed
        // in the middle third for at least half the window, by their last row
        let mut rows: Vec<Vec<(f64, f64)>> = vec![Vec::new(); particles.len()];
        for t in tracks.values().filter(|t| 2 * t.n >= window_steps) {
            let mean = t.sum / t.n as f64;
            let sd = (t.sum_sq / t.n as f64 - mean * mean).max(0.0).sqrt();
            rows[t.row].push((mean, sd));
        }
        println!("{window_steps} steps in the last 0.1 s, pi_c {pi_c:.4} 1/s");
        for (k, r) in rows.iter().enumerate().rev().filter(|(_, r)| !r.is_empty()) {
            let s = pz::HALF_WIDTH - (k as f64 + 0.5) * l0;
            println!(
                "s={s:.4} time-mean gdot {} exact {:.3} | sd in time median {:.3}",
                spread(r.iter().map(|v| v.0).collect()),
                exact(s),
                median(r.iter().map(|v| v.1).collect())
            );
        }
        return;
    }
    for (k, r) in particles
        .iter()
        .enumerate()
        .rev()
        .filter(|(_, r)| !r.is_empty())
    {
        let s = pz::HALF_WIDTH - (k as f64 + 0.5) * l0;
        println!(
            "s={s:.4} gdot {} exact {:.3} pi_c {pi_c:.3}",
            spread(r.iter().map(|p| p.shear_rate).collect()),
            exact(s)
        );
    }
}
