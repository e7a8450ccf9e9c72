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
/// Spacings, coarse to fine; the last is the reference. With
/// `--skip-lflow-3mm` the full run stops at 6 mm.
pub const FULL: &[f64] = &[0.024, 0.012, 0.006];
/// The full run's default, the spacings: 3 mm as the reference (3300
/// fluid and 3100 wall particles, 13704 steps, 313 s on one core).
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
/// Members per time step: the spacing moved by -2..=2 units in its last place.
pub const ENSEMBLE: usize = 5;
pub const QUICK_ENSEMBLE: usize = 3;

/// The `k` spacings of an ensemble around `l0`: `l0` itself first, then
/// `l0` moved by +-1, +-2, ... units in the last place. A change of 1e-16 in
/// the spacing moves this case's L-flow value at 6 s by 1-3 % (docs/BENCH.md,
/// sixth session), more than the time step does, so one run per step cannot
/// tell a time-step effect from rounding.
pub fn ensemble_spacings(l0: f64, k: usize) -> Vec<f64> {
    let bits = l0.to_bits();
    (0..k as u64)
        .map(|m| {
            let d = m.div_ceil(2);
            f64::from_bits(if m % 2 == 1 { bits + d } else { bits - d })
        })
        .collect()
}

/// Mean and sample standard deviation.
fn mean_spread(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

/// `lflow-timestep`: the same L-flow case at several `max_dt` (the Courant
/// number stays 0.2), each an ensemble of runs whose spacings differ in the
/// last place (`ensemble_spacings`); the mean L-flow value of each step is
/// compared with the smallest step's. The spacing study above runs at the
/// scene's `max_dt`, so it is only as converged as this one shows.
///
/// Each row: `l_flow_m` the ensemble mean, `l_flow_spread_m` its standard
/// deviation, `l_flow_members_m` the members, `difference_noise` two standard
/// errors of the difference of means (relative); `steps` and `wall_time_s`
/// are the ensemble's totals, the particle counts and PPE iterations the
/// nominal member's. The full run passes when the middle step's difference
/// from the reference is no larger than the coarse step's difference from the
/// middle one, or within the noise; the Richardson order is given only where
/// that difference is outside the noise.
pub fn run_timestep(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let l0 = if quick {
        0.024
    } else {
        Scene::builtin("lflow")
            .ok_or("no built-in scene")?
            .particle_spacing
    };
    let (steps, t_end, members) = if quick {
        (QUICK_TIME_STEPS, QUICK_END_TIME, QUICK_ENSEMBLE)
    } else {
        (TIME_STEPS, END_TIME, ENSEMBLE)
    };
    let mut rows = Vec::new();
    let mut stats = Vec::new();
    for &dt in steps {
        let mut row: Option<Row> = None;
        let mut values = Vec::new();
        for s in ensemble_spacings(l0, members) {
            let r = one_with("lflow-timestep", s, t_end, Some(dt))?;
            values.push(r.get("l_flow_m").unwrap_or(f64::NAN));
            match row.as_mut() {
                None => row = Some(r),
                Some(first) => {
                    first.steps += r.steps;
                    first.wall_time_s += r.wall_time_s;
                }
            }
        }
        let mut row = row.ok_or("empty ensemble")?;
        let (mean, spread) = mean_spread(&values);
        row.put("l_flow_nominal_m", values[0]);
        row.put("l_flow_m", mean);
        row.put("l_flow_spread_m", spread);
        row.put("ensemble_members", members as f64);
        row.extra
            .insert("l_flow_members_m".into(), serde_json::Value::from(values));
        rows.push(row);
        stats.push((mean, spread));
    }
    let n = rows.len();
    let (reference, ref_spread) = stats[n - 1];
    let n_members = members as f64;
    let errors: Vec<f64> = stats
        .iter()
        .map(|(m, _)| (m - reference).abs() / reference)
        .collect();
    let noise: Vec<f64> = stats
        .iter()
        .map(|(_, s)| 2.0 * ((s * s + ref_spread * ref_spread) / n_members).sqrt() / reference)
        .collect();
    let values: Vec<f64> = stats.iter().map(|(m, _)| *m).collect();
    // Richardson on the means, only where the middle difference stands out of
    // the noise (otherwise its ratio is a ratio of noise)
    let resolved = n >= 3 && errors[n - 2] > noise[n - 2];
    let richardson = resolved.then(|| {
        let ratio = steps[n - 3] / steps[n - 2];
        ((values[n - 3] - values[n - 2]).abs() / (values[n - 2] - values[n - 1]).abs()).ln()
            / ratio.ln()
    });
    let converges = n >= 3 && {
        let coarse = (values[n - 3] - values[n - 2]).abs() / reference;
        errors[n - 2] <= coarse.max(noise[n - 2])
    };
    for (k, mut r) in rows.into_iter().enumerate() {
        r.put_opt("richardson_order", richardson.filter(|p| p.is_finite()));
        if k + 1 == n {
            r.note = "reference (smallest max_dt), ensemble mean".into();
        } else {
            r.put("difference_noise", noise[k]);
            if quick {
                r.judge(errors[k], QUICK_THRESHOLD);
                r.note = "quick bound against max_dt = 1e-3 s, ensemble means".into();
            } else {
                r.error = Some(errors[k]);
                if k + 2 == n && n >= 3 {
                    r.passed = Some(converges);
                    r.note = "passes if its difference of means is no larger than the coarser step's, or within the noise".into();
                } else {
                    r.note = "against the smallest max_dt, ensemble means".into();
                }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ensemble_spacings_are_distinct_neighbours_of_the_nominal_one() {
        let l0 = 0.025 / 3.0;
        let s = ensemble_spacings(l0, 5);
        assert_eq!(s[0], l0);
        let ulps: Vec<i64> = s
            .iter()
            .map(|x| x.to_bits() as i64 - l0.to_bits() as i64)
            .collect();
        assert_eq!(ulps, [0, 1, -1, 2, -2]);
        assert_eq!(mean_spread(&[1.0, 2.0, 3.0]), (2.0, 1.0));
        assert_eq!(mean_spread(&[4.0]), (4.0, 0.0));
    }
}
