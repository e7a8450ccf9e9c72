//! Dam break (physics.md 3.2): Martin & Moyce's water column, a = 0.146 m,
//! height 2a. Error: mean relative error of the front Z = z/a against the
//! experiment at the table's points with 1 <= T <= 2.5, T = t sqrt(2 g / a).
//! The residual height at the back wall is reported (no reference value in
//! physics.md, so it is not judged).

use super::{Meter, Row};
use crate::{Scene, Simulation};

/// Martin & Moyce's front table, (T, Z).
pub const MARTIN_MOYCE: [(f64, f64); 14] = [
    (0.0, 1.0),
    (0.41, 1.11),
    (0.84, 1.23),
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.82, 2.11),
    (1.97, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.50, 3.00),
    (2.64, 3.22),
    (2.82, 3.44),
    (2.96, 3.67),
];

const A: f64 = 0.146;

/// Spacings of the full run (a/10, a/20 = the scene's default, a/40).
pub const FULL: &[f64] = &[A / 10.0, A / 20.0, A / 40.0];
pub const QUICK: &[f64] = &[A / 10.0];
/// Issue threshold at the finest resolution.
pub const THRESHOLD: f64 = 0.10;
/// Quick threshold at a/10 (10 particles across the column): a regression bound
/// (measured 13.8 % when set, 13.5 % with particle shifting), not an accuracy claim.
pub const QUICK_THRESHOLD: f64 = 0.20;

pub fn run(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let list = if quick { QUICK } else { FULL };
    for (k, &l0) in list.iter().enumerate() {
        let mut row = one(l0)?;
        let e = row.error.unwrap_or(f64::NAN);
        if quick {
            row.judge(e, QUICK_THRESHOLD);
            row.note = "quick bound at the coarse resolution".into();
        } else if k + 1 == list.len() {
            row.judge(e, THRESHOLD);
            row.note = "issue threshold, finest resolution".into();
        } else {
            row.threshold = Some(THRESHOLD);
            row.note = "threshold binds at the finest resolution only".into();
        }
        emit(row);
    }
    Ok(())
}

pub fn one(l0: f64) -> Result<Row, String> {
    let mut scene = Scene::builtin("dam-break").ok_or("no built-in scene")?;
    scene.particle_spacing = l0;
    let g = -scene.gravity[1];
    let s = (2.0 * g / A).sqrt();
    let t_end = 2.6 / s;
    scene.time.end_time = t_end;
    let mut row = Row::new("dam-break", &scene);
    let mut meter = Meter::start();
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let mut curve = vec![(0.0, 1.0)];
    let mut wall_height_at_2_5 = None;
    while sim.time() < t_end - 1e-12 {
        meter.step(&mut sim)?;
        curve.push((sim.time() * s, sim.observables().flow_distance_m / A));
        if wall_height_at_2_5.is_none() && sim.time() * s >= 2.5 {
            wall_height_at_2_5 = sim.heights_at(&[0.5 * l0]).first().copied();
        }
    }
    meter.finish(&sim, &mut row);
    let at = |t: f64| -> f64 {
        let k = curve
            .iter()
            .position(|(tt, _)| *tt >= t)
            .unwrap_or(curve.len() - 1)
            .max(1);
        let (t0, z0) = curve[k - 1];
        let (t1, z1) = curve[k];
        if t1 > t0 {
            z0 + (z1 - z0) * (t - t0) / (t1 - t0)
        } else {
            z1
        }
    };
    let errs: Vec<f64> = MARTIN_MOYCE
        .iter()
        .filter(|(t, _)| (1.0..=2.5).contains(t))
        .map(|(t, z)| (at(*t) - z) / z)
        .collect();
    let mean = errs.iter().map(|e| e.abs()).sum::<f64>() / errs.len() as f64;
    let signed = errs.iter().sum::<f64>() / errs.len() as f64;
    let worst = errs.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    row.error = Some(mean);
    row.put("mean_signed_error", signed);
    row.put("worst_error", worst);
    row.put("front_z_at_t2_5", at(2.5));
    row.put_opt(
        "back_wall_height_over_a_at_t2_5",
        wall_height_at_2_5.map(|h| h / A),
    );
    Ok(row)
}
