//! Arrest of a 2D yield-stress slump (physics.md 3.4): the `slump` scene, a
//! 0.10 x 0.50 m column (A = 0.05 m2 per unit depth) against a back wall on a
//! no-slip floor. Lubrication theory: it stops at
//! x_f = (3A/2)^(2/3) (rho g / (2 tau_y))^(1/3) with the profile
//! h = sqrt(2 tau_y (x_f - x)/(rho g)).
//!
//! The stop rule of the seed rarely fires here (the bi-viscous "unyielded"
//! material creeps), so every run ends at a fixed simulated time (`END_TIME`),
//! and the run-out is the flow distance then. The front speed at the end is
//! reported so the reader sees how far from arrest the run still is.
//!
//! Error: |run-out - x_f| / x_f. `profile_error` is the relative L2 error of the
//! heights against the arrest shape measured back from the simulated front, on
//! the thin part of the deposit (0.3 x_f_sim <= x <= x_f_sim - 2 l0).

use super::{Meter, Row};
use crate::{RheologyModel, Scene, Simulation};

/// Fixed end of every slump run (s).
pub const END_TIME: f64 = 6.0;
/// Quick end time (s).
pub const QUICK_END_TIME: f64 = 4.0;

/// One slump run: spacing, beta, model.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub spacing: f64,
    pub beta: f64,
    pub model: RheologyModel,
}

const fn bingham(spacing: f64, beta: f64) -> Variant {
    Variant {
        spacing,
        beta,
        model: RheologyModel::Bingham,
    }
}

/// Full run: beta 0.02 and 0.001 at three spacings, beta 0.005 and Papanastasiou
/// (m = 100 s, the default) at the middle one.
pub const FULL: &[Variant] = &[
    bingham(0.02, 0.02),
    bingham(0.01, 0.02),
    bingham(0.005, 0.02),
    bingham(0.01, 0.005),
    bingham(0.02, 0.001),
    bingham(0.01, 0.001),
    bingham(0.005, 0.001),
    Variant {
        spacing: 0.01,
        beta: 0.02,
        model: RheologyModel::Papanastasiou,
    },
];
/// Quick: the coarse spacing at the seed's beta and at the smallest beta.
pub const QUICK: &[Variant] = &[bingham(0.02, 0.02), bingham(0.02, 0.001)];
/// Issue threshold on the run-out, at the smallest beta.
pub const THRESHOLD: f64 = 0.05;
/// Quick threshold at l0 = 20 mm (4 s): a regression bound, not an accuracy
/// claim. Measured 8.7 % with the gravity-after split, 15.0 % with the
/// incremental split (the deposit stops shorter: no extra forcing at the floor).
pub const QUICK_THRESHOLD: f64 = 0.20;

/// Theoretical arrest run-out (m) of a release of area `a` (m2).
pub fn arrest_runout(a: f64, rho: f64, g: f64, tau: f64) -> f64 {
    (1.5 * a).powf(2.0 / 3.0) * (rho * g / (2.0 * tau)).powf(1.0 / 3.0)
}

pub fn run(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let (list, t_end) = if quick {
        (QUICK, QUICK_END_TIME)
    } else {
        (FULL, END_TIME)
    };
    let bingham_runs = || list.iter().filter(|v| v.model == RheologyModel::Bingham);
    let beta_min = bingham_runs().map(|v| v.beta).fold(f64::INFINITY, f64::min);
    let finest = bingham_runs()
        .filter(|v| v.beta == beta_min)
        .map(|v| v.spacing)
        .fold(f64::INFINITY, f64::min);
    for v in list {
        let mut row = one(*v, t_end)?;
        let e = row.error.unwrap_or(f64::NAN);
        let binding =
            v.model == RheologyModel::Bingham && v.beta == beta_min && v.spacing == finest;
        if quick {
            if binding {
                row.judge(e, QUICK_THRESHOLD);
                row.note = "quick bound at the coarse resolution, smallest beta".into();
            } else {
                row.note = "no threshold (it binds at the smallest beta, finest spacing)".into();
            }
        } else if binding {
            row.judge(e, THRESHOLD);
            row.note = "issue threshold, smallest beta, finest spacing".into();
        } else {
            row.threshold = Some(THRESHOLD);
            row.note = "threshold binds at the smallest beta, finest spacing only".into();
        }
        emit(row);
    }
    Ok(())
}

pub fn one(v: Variant, t_end: f64) -> Result<Row, String> {
    let mut scene = Scene::builtin("slump").ok_or("no built-in scene")?;
    scene.particle_spacing = v.spacing;
    scene.material.beta = v.beta;
    scene.material.model = v.model;
    scene.time.end_time = t_end;
    let l0 = v.spacing;
    let rho = scene.material.density;
    let tau = scene.material.yield_stress;
    let g = -scene.gravity[1];
    let area: f64 = scene
        .fluid
        .iter()
        .map(|b| (b.max[0] - b.min[0]) * (b.max[1] - b.min[1]))
        .sum();
    let x_theory = arrest_runout(area, rho, g, tau);
    let mut row = Row::new("slump-arrest", &scene);
    row.model = Some(
        match v.model {
            RheologyModel::Papanastasiou => "papanastasiou",
            _ => "bingham",
        }
        .into(),
    );
    if v.model == RheologyModel::Papanastasiou {
        row.put("papanastasiou_m_s", scene.material.papanastasiou_m);
    } else {
        row.beta = Some(v.beta);
    }
    let mut meter = Meter::start();
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let mut at_half = None;
    while sim.time() < t_end - 1e-9 {
        meter.step(&mut sim)?;
        if at_half.is_none() && sim.time() >= 0.5 * t_end {
            at_half = Some(sim.observables().flow_distance_m);
        }
    }
    meter.finish(&sim, &mut row);
    let o = sim.observables();
    let x_f = o.flow_distance_m;
    // Profile on the thin part of the deposit, measured back from the front.
    let probes: Vec<f64> = {
        let (lo, hi) = (0.3 * x_f, x_f - 2.0 * l0);
        let n = ((hi - lo) / l0).floor().max(0.0) as usize;
        (0..=n).map(|k| lo + k as f64 * l0).collect()
    };
    let hs = sim.heights_at(&probes);
    let (mut num, mut den) = (0.0, 0.0);
    for (x, h) in probes.iter().zip(&hs) {
        let exact = (2.0 * tau * (x_f - x) / (rho * g)).sqrt();
        num += (h - exact).powi(2);
        den += exact.powi(2);
    }
    row.error = Some((x_f - x_theory).abs() / x_theory);
    row.put("run_out_m", x_f);
    row.put("run_out_theory_m", x_theory);
    row.put("run_out_signed_error", (x_f - x_theory) / x_theory);
    row.put_opt("profile_error", (den > 0.0).then(|| (num / den).sqrt()));
    row.put("max_height_m", sim.heights_at(&[0.5 * l0])[0]);
    row.put_opt("run_out_at_half_time_m", at_half);
    row.put("front_velocity_end_m_s", o.front_velocity_m_s);
    row.put("unyielded_fraction_end", o.unyielded_fraction);
    row.put_opt("stop_time_s", o.stop_time_s);
    Ok(row)
}
