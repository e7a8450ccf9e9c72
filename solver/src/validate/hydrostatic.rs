//! Hydrostatic tank (physics.md 3.1): water 0.36 m wide, 0.48 m deep, g = 10.
//!
//! Error: relative L2 norm, over the particle rows, of the time-averaged pressure
//! against rho g (H_s - y), H_s the mean height of the top particle row (MPS puts
//! p = 0 at the surface particles' centres, l0/2 below the material surface).
//! The error against the physical H = 0.48 m is reported beside it
//! (`error_vs_physical_h`), as are the max and rms spurious speeds.

use super::{Meter, Row};
use crate::{Scene, Simulation};

/// Physical depth (m).
const DEPTH: f64 = 0.48;

/// (spacing m, end time s, averaging window s) of the full run, coarse to fine.
pub const FULL: &[(f64, f64, f64)] = &[(0.024, 4.0, 1.0), (0.012, 4.0, 1.0), (0.008, 4.0, 1.0)];
/// The quick run.
pub const QUICK: &[(f64, f64, f64)] = &[(0.024, 2.0, 1.0)];
/// Issue threshold at the finest resolution.
pub const THRESHOLD: f64 = 0.02;
/// Quick threshold at l0 = 24 mm (20 rows of particles): the 2 % holds there too.
pub const QUICK_THRESHOLD: f64 = 0.02;

pub fn run(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let list = if quick { QUICK } else { FULL };
    for (k, &(l0, t_end, t_avg)) in list.iter().enumerate() {
        let mut row = one(l0, t_end, t_avg)?;
        let finest = k + 1 == list.len();
        let e = row.error.unwrap_or(f64::NAN);
        if quick {
            row.judge(e, QUICK_THRESHOLD);
            row.note = "quick: the issue threshold at the coarse resolution".into();
        } else if finest {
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

/// One resolution: run to `t_end`, average the pressure per particle row over the
/// last `t_avg` seconds.
pub fn one(l0: f64, t_end: f64, t_avg: f64) -> Result<Row, String> {
    let mut scene = Scene::builtin("hydrostatic").ok_or("no built-in scene")?;
    scene.particle_spacing = l0;
    scene.time.end_time = t_end;
    let rho = scene.material.density;
    let g = -scene.gravity[1];
    let mut row = Row::new("hydrostatic", &scene);
    let mut meter = Meter::start();
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let rows = (DEPTH / l0).round() as usize;
    let mut sum_p = vec![0.0; rows];
    let mut sum_y = vec![0.0; rows];
    let mut count = vec![0usize; rows];
    let mut vmax: f64 = 0.0;
    let mut vmax_late: f64 = 0.0;
    let mut ke_max_late: f64 = 0.0;
    let mut samples = 0usize;
    while sim.time() < t_end - 1e-9 {
        meter.step(&mut sim)?;
        let o = sim.observables();
        vmax = vmax.max(o.max_speed_m_s);
        if sim.time() >= t_end - t_avg {
            vmax_late = vmax_late.max(o.max_speed_m_s);
            ke_max_late = ke_max_late.max(o.kinetic_energy_j);
            samples += 1;
            for p in sim.fluid_particles() {
                let r = (p.position[1] / l0).floor();
                if r >= 0.0 && (r as usize) < rows {
                    sum_p[r as usize] += p.pressure;
                    sum_y[r as usize] += p.position[1];
                    count[r as usize] += 1;
                }
            }
        }
    }
    meter.finish(&sim, &mut row);
    let top = (0..rows)
        .rev()
        .find(|r| count[*r] > 0)
        .ok_or("hydrostatic: no particle rows")?;
    let h_s = sum_y[top] / count[top] as f64;
    let (mut num_s, mut den_s, mut num_h, mut den_h) = (0.0, 0.0, 0.0, 0.0);
    for r in 0..rows {
        if count[r] == 0 {
            continue;
        }
        let y = sum_y[r] / count[r] as f64;
        let p = sum_p[r] / count[r] as f64;
        let exact_s = rho * g * (h_s - y);
        let exact_h = rho * g * (DEPTH - y);
        num_s += (p - exact_s).powi(2);
        den_s += exact_s.powi(2);
        num_h += (p - exact_h).powi(2);
        den_h += exact_h.powi(2);
    }
    let err = (num_s / den_s).sqrt();
    let bottom = sum_p[0] / count[0].max(1) as f64;
    let bottom_y = sum_y[0] / count[0].max(1) as f64;
    let mass = rho * sim.observables().fluid_volume_m3;
    let v_rms = (2.0 * ke_max_late / mass).sqrt();
    row.error = Some(err);
    row.put("error_vs_physical_h", (num_h / den_h).sqrt());
    row.put("surface_height_m", h_s);
    row.put("bottom_pressure_pa", bottom);
    row.put("bottom_pressure_exact_pa", rho * g * (DEPTH - bottom_y));
    row.put("max_speed_m_s", vmax);
    row.put("max_speed_late_m_s", vmax_late);
    row.put("rms_speed_late_m_s", v_rms);
    row.put("max_speed_over_sqrt_gh", vmax_late / (g * DEPTH).sqrt());
    row.put("averaging_window_s", t_avg);
    row.put("averaged_steps", samples as f64);
    Ok(row)
}
