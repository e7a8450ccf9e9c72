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

/// Pressure summed per particle row (bins of one spacing along the vertical
/// axis), for time averages of a tank at rest. Shared by this case and the 2D
/// and 3D hydrostatic tests.
pub struct RowProfile {
    l0: f64,
    axis: usize,
    sum_p: Vec<f64>,
    sum_y: Vec<f64>,
    count: Vec<usize>,
}

impl RowProfile {
    /// Rows of spacing `l0` up to `depth` along coordinate `axis` (1 in 2D, 2 in 3D).
    pub fn new(depth: f64, l0: f64, axis: usize) -> RowProfile {
        let rows = (depth / l0).round() as usize;
        RowProfile {
            l0,
            axis,
            sum_p: vec![0.0; rows],
            sum_y: vec![0.0; rows],
            count: vec![0; rows],
        }
    }

    /// Add the fluid particles of the current state.
    pub fn add(&mut self, sim: &Simulation) {
        for p in sim.fluid_particles() {
            let y = p.position[self.axis];
            let r = (y / self.l0).floor();
            if r >= 0.0 && (r as usize) < self.count.len() {
                let r = r as usize;
                self.sum_p[r] += p.pressure;
                self.sum_y[r] += y;
                self.count[r] += 1;
            }
        }
    }

    /// (mean height, mean pressure) of every row that held particles, bottom up.
    pub fn rows(&self) -> Vec<(f64, f64)> {
        (0..self.count.len())
            .filter(|r| self.count[*r] > 0)
            .map(|r| {
                let n = self.count[r] as f64;
                (self.sum_y[r] / n, self.sum_p[r] / n)
            })
            .collect()
    }

    /// H_s: mean height of the top row, where MPS imposes p = 0.
    pub fn surface(&self) -> Option<f64> {
        self.rows().last().map(|r| r.0)
    }
}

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
    let mut profile = RowProfile::new(DEPTH, l0, 1);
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
            profile.add(&sim);
        }
    }
    meter.finish(&sim, &mut row);
    let h_s = profile.surface().ok_or("hydrostatic: no particle rows")?;
    let rows = profile.rows();
    let (mut num_s, mut den_s, mut num_h, mut den_h) = (0.0, 0.0, 0.0, 0.0);
    for &(y, p) in &rows {
        let exact_s = rho * g * (h_s - y);
        let exact_h = rho * g * (DEPTH - y);
        num_s += (p - exact_s).powi(2);
        den_s += exact_s.powi(2);
        num_h += (p - exact_h).powi(2);
        den_h += exact_h.powi(2);
    }
    let err = (num_s / den_s).sqrt();
    let (bottom_y, bottom) = rows[0];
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
