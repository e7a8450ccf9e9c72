//! Convergence of the seed's L-flow case (no analytic answer): the `lflow` scene
//! at several spacings, each against the finest run. Error: relative difference
//! of the L-flow value (flow distance at the fixed end time) from the finest
//! run's; the stop time (seed's rule), when it fires, is compared the same way
//! (`stop_time_error`). Observed order: least squares of log error against
//! log l0 over the non-reference rows, and Richardson's estimate from the three
//! finest runs, log(|L1 - L2| / |L2 - L3|) / log(l0_1 / l0_2).
//!
//! Threshold: the issue sets none; the full run passes when the error falls with
//! resolution (the row next to the reference has the smaller error). The quick
//! run compares 24 mm against 12 mm with a regression bound.

use super::{observed_order, Meter, Row};
use crate::{Scene, Simulation};

/// Fixed end time (s): the flow has (nearly) stopped by then at the seed's values.
pub const END_TIME: f64 = 6.0;
pub const QUICK_END_TIME: f64 = 4.0;
/// Spacings, coarse to fine; the last is the reference.
pub const FULL: &[f64] = &[0.024, 0.012, 0.006];
/// With `--lflow-3mm`: 3 mm as the reference (about 3300 particles, minutes).
pub const FULL_FINE: &[f64] = &[0.024, 0.012, 0.006, 0.003];
pub const QUICK: &[f64] = &[0.024, 0.012];
/// Quick bound on |L(24 mm) - L(12 mm)| / L(12 mm).
pub const QUICK_THRESHOLD: f64 = 0.25;

pub fn run(quick: bool, fine: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    run_with(
        match (quick, fine) {
            (true, _) => QUICK,
            (false, false) => FULL,
            (false, true) => FULL_FINE,
        },
        if quick { QUICK_END_TIME } else { END_TIME },
        quick,
        emit,
    )
}

pub fn run_with(
    spacings: &[f64],
    t_end: f64,
    quick: bool,
    emit: &mut dyn FnMut(Row),
) -> Result<(), String> {
    let mut rows = Vec::new();
    for &l0 in spacings {
        rows.push(one(l0, t_end)?);
    }
    let n = rows.len();
    let reference = rows[n - 1].get("l_flow_m").unwrap_or(f64::NAN);
    let ref_stop = rows[n - 1].get("stop_time_s");
    let mut pts = Vec::new();
    for r in rows.iter_mut().take(n - 1) {
        let l = r.get("l_flow_m").unwrap_or(f64::NAN);
        let e = (l - reference).abs() / reference;
        r.error = Some(e);
        pts.push((r.spacing_m, e));
        let se = match (r.get("stop_time_s"), ref_stop) {
            (Some(a), Some(b)) => Some((a - b).abs() / b),
            _ => None,
        };
        r.put_opt("stop_time_error", se);
        r.put("reference_spacing_m", spacings[n - 1]);
    }
    let order = observed_order(&pts);
    let richardson = if n >= 3 {
        let f: Vec<f64> = rows[n - 3..]
            .iter()
            .map(|r| r.get("l_flow_m").unwrap_or(f64::NAN))
            .collect();
        let ratio = spacings[n - 3] / spacings[n - 2];
        let q = (f[0] - f[1]).abs() / (f[1] - f[2]).abs();
        (q.is_finite() && q > 0.0).then(|| q.ln() / ratio.ln())
    } else {
        None
    };
    let falls = pts.windows(2).all(|w| w[1].1 < w[0].1);
    let values: Vec<f64> = rows
        .iter()
        .map(|r| r.get("l_flow_m").unwrap_or(f64::NAN))
        .collect();
    let monotone =
        values.windows(2).all(|w| w[1] >= w[0]) || values.windows(2).all(|w| w[1] <= w[0]);
    for (k, r) in rows.iter_mut().enumerate() {
        r.put_opt("observed_order", order);
        r.put_opt("richardson_order", richardson);
        if k + 1 == n {
            r.error = None;
            r.note = if monotone {
                "reference (finest)".into()
            } else {
                "reference (finest); the L-flow value is not monotone in l0 (oscillatory convergence), so the orders are rough".into()
            };
        } else if quick {
            let e = r.error.unwrap_or(f64::NAN);
            r.judge(e, QUICK_THRESHOLD);
            r.note = "quick bound against the 12 mm run".into();
        } else if k + 2 == n && n >= 3 {
            r.passed = Some(falls);
            r.note = "passes if the error falls with resolution".into();
        } else {
            r.note = "against the finest run".into();
        }
    }
    for r in rows {
        emit(r);
    }
    Ok(())
}

pub fn one(l0: f64, t_end: f64) -> Result<Row, String> {
    one_with("lflow-convergence", l0, t_end, None)
}

/// Cap of the time step (s) of the time-step study, coarse to fine; the last is
/// the reference. Full: at the built-in spacing; quick: at 24 mm.
pub const TIME_STEPS: &[f64] = &[2e-3, 1e-3, 5e-4];
pub const QUICK_TIME_STEPS: &[f64] = &[2e-3, 1e-3];

/// `lflow-timestep`: the same L-flow case at several `max_dt` (the Courant
/// number stays 0.2), each against the smallest. The spacing study above runs
/// at the scene's `max_dt`, so it is only as converged as this one shows.
pub fn run_timestep(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let l0 = if quick {
        0.024
    } else {
        Scene::builtin("lflow")
            .ok_or("no built-in scene")?
            .particle_spacing
    };
    let (steps, t_end) = if quick {
        (QUICK_TIME_STEPS, QUICK_END_TIME)
    } else {
        (TIME_STEPS, END_TIME)
    };
    let mut rows = Vec::new();
    for &dt in steps {
        rows.push(one_with("lflow-timestep", l0, t_end, Some(dt))?);
    }
    let n = rows.len();
    let reference = rows[n - 1].get("l_flow_m").unwrap_or(f64::NAN);
    let errors: Vec<f64> = rows
        .iter()
        .map(|r| (r.get("l_flow_m").unwrap_or(f64::NAN) - reference).abs() / reference)
        .collect();
    // Differences against the smallest step always fall for a monotone sequence;
    // what shows convergence is successive differences that shrink (Richardson).
    let values: Vec<f64> = rows
        .iter()
        .map(|r| r.get("l_flow_m").unwrap_or(f64::NAN))
        .collect();
    let richardson = (n >= 3).then(|| {
        let ratio = steps[n - 3] / steps[n - 2];
        ((values[n - 3] - values[n - 2]).abs() / (values[n - 2] - values[n - 1]).abs()).ln()
            / ratio.ln()
    });
    let converges = richardson.is_some_and(|p| p.is_finite() && p > 0.0);
    for (k, mut r) in rows.into_iter().enumerate() {
        r.put_opt("richardson_order", richardson.filter(|p| p.is_finite()));
        if k + 1 == n {
            r.note = "reference (smallest max_dt)".into();
        } else if quick {
            r.judge(errors[k], QUICK_THRESHOLD);
            r.note = "quick bound against max_dt = 1e-3 s".into();
        } else {
            r.error = Some(errors[k]);
            if k + 2 == n && n >= 3 {
                r.passed = Some(converges);
                r.note = "passes if successive differences shrink (Richardson order > 0)".into();
            } else {
                r.note = "against the smallest max_dt".into();
            }
        }
        emit(r);
    }
    Ok(())
}

fn one_with(case: &str, l0: f64, t_end: f64, max_dt: Option<f64>) -> Result<Row, String> {
    let mut scene = Scene::builtin("lflow").ok_or("no built-in scene")?;
    scene.particle_spacing = l0;
    scene.time.end_time = t_end;
    if let Some(dt) = max_dt {
        scene.time.max_dt = dt;
    }
    let mut row = Row::new(case, &scene);
    row.put("max_dt_s", scene.time.max_dt);
    row.beta = Some(scene.material.beta);
    row.model = Some("bingham".into());
    let mut meter = Meter::start();
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    while sim.time() < t_end - 1e-9 {
        meter.step(&mut sim)?;
    }
    meter.finish(&sim, &mut row);
    let o = sim.observables();
    row.put("l_flow_m", o.flow_distance_m);
    row.put_opt("stop_time_s", o.stop_time_s);
    row.put("front_velocity_end_m_s", o.front_velocity_m_s);
    for (d, t) in sim.arrival_times() {
        row.put_opt(&format!("t{:.0}_s", 100.0 * d), t);
    }
    Ok(row)
}
