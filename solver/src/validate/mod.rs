//! Validation against known answers (physics.md 3) and the speed-against-error
//! table: every case runs at several resolutions and reports its error next to
//! what it cost (wall time, steps, particles, PPE iterations).
//!
//! The numeric part lives here and needs no optional feature; the command
//! (`concrete-mps validate`) and its plot are in `cli::validate`.
//!
//! A case that misses its threshold is reported as failed: the thresholds are
//! the at the finest resolution, and, for `--quick`, regression bounds
//! at the coarse resolution (stated in each case's module and in the report).

pub mod dam_break;
pub mod hydrostatic;
pub mod lflow;
pub mod lubrication;
pub mod poiseuille;
pub mod report;
pub mod slump;

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::{Scene, Simulation};

/// The cases, in report order.
pub const CASES: &[&str] = &[
    "hydrostatic",
    "dam-break",
    "bingham-poiseuille",
    "slump-arrest",
    "lflow-convergence",
    "lflow-timestep",
];

/// One case at one resolution (one object of `validation.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub case: String,
    /// Particle spacing l0 (m); 0 for a case that did not run.
    pub spacing_m: f64,
    /// Fluid particles.
    pub particles: usize,
    /// Wall and dummy particles.
    pub wall_particles: usize,
    pub steps: u64,
    /// Wall-clock time of the run (s), setup included.
    pub wall_time_s: f64,
    /// Relative error (0.05 = 5 %); null where the case has no error measure.
    pub error: Option<f64>,
    pub threshold: Option<f64>,
    /// null where the case did not run or has no threshold at this resolution.
    pub passed: Option<bool>,
    /// Mean PPE iterations per step.
    pub ppe_iterations_mean: Option<f64>,
    /// Simulated end time (s).
    pub end_time_s: f64,
    /// Bi-viscosity factor (Bingham cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<f64>,
    /// Rheology model (non-Newtonian cases).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// The case's own measures (names carry their unit).
    #[serde(flatten)]
    pub extra: BTreeMap<String, serde_json::Value>,
    /// What the threshold means at this resolution, or why the case did not run.
    pub note: String,
}

impl Row {
    pub(crate) fn new(case: &str, scene: &Scene) -> Row {
        Row {
            case: case.to_string(),
            spacing_m: scene.particle_spacing,
            particles: 0,
            wall_particles: 0,
            steps: 0,
            wall_time_s: 0.0,
            error: None,
            threshold: None,
            passed: None,
            ppe_iterations_mean: None,
            end_time_s: 0.0,
            beta: None,
            model: None,
            extra: BTreeMap::new(),
            note: String::new(),
        }
    }

    pub(crate) fn put(&mut self, key: &str, v: f64) {
        let v = serde_json::Number::from_f64(v)
            .map(serde_json::Value::Number)
            .unwrap_or(serde_json::Value::Null);
        self.extra.insert(key.to_string(), v);
    }

    pub(crate) fn put_opt(&mut self, key: &str, v: Option<f64>) {
        match v {
            Some(v) => self.put(key, v),
            None => {
                self.extra.insert(key.to_string(), serde_json::Value::Null);
            }
        }
    }

    /// Set error and threshold, and decide `passed`.
    pub(crate) fn judge(&mut self, error: f64, threshold: f64) {
        self.error = Some(error);
        self.threshold = Some(threshold);
        self.passed = Some(error.is_finite() && error < threshold);
    }

    /// A numeric extra, if present.
    pub fn get(&self, key: &str) -> Option<f64> {
        self.extra.get(key).and_then(|v| v.as_f64())
    }
}

/// What to run.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Coarse resolutions only, with thresholds for that resolution.
    pub quick: bool,
    /// Cases to run (empty = all).
    pub cases: Vec<String>,
    /// Print a line per finished row to stderr.
    pub progress: bool,
    /// Full run: l0 = 3 mm in the L-flow convergence (as its reference); the
    /// command line sets it unless `--skip-lflow-3mm`.
    pub lflow_3mm: bool,
}

/// Run the selected cases; rows in report order.
pub fn run(opts: &Options) -> Result<Vec<Row>, String> {
    for c in &opts.cases {
        if !CASES.contains(&c.as_str()) {
            return Err(format!(
                "no validation case `{c}` (cases: {})",
                CASES.join(", ")
            ));
        }
    }
    let selected = |c: &str| opts.cases.is_empty() || opts.cases.iter().any(|s| s == c);
    let mut rows = Vec::new();
    let mut emit = |r: Row| {
        if opts.progress {
            eprintln!("{}", report::row_line(&r));
        }
        rows.push(r);
    };
    if selected("hydrostatic") {
        hydrostatic::run(opts.quick, &mut emit)?;
    }
    if selected("dam-break") {
        dam_break::run(opts.quick, &mut emit)?;
    }
    if selected("bingham-poiseuille") {
        poiseuille::run(opts.quick, &mut emit)?;
    }
    if selected("slump-arrest") {
        slump::run(opts.quick, &mut emit)?;
    }
    if selected("lflow-convergence") {
        lflow::run(opts.quick, opts.lflow_3mm, &mut emit)?;
    }
    if selected("lflow-timestep") {
        lflow::run_timestep(opts.quick, &mut emit)?;
    }
    Ok(rows)
}

/// Cost of a run, accumulated step by step.
pub(crate) struct Meter {
    start: Instant,
    steps: u64,
    ppe_sum: u64,
}

impl Meter {
    /// Start the clock (before the particles are built, so setup counts).
    pub(crate) fn start() -> Meter {
        Meter {
            start: Instant::now(),
            steps: 0,
            ppe_sum: 0,
        }
    }

    /// One step, counted.
    pub(crate) fn step(&mut self, sim: &mut Simulation) -> Result<(), String> {
        sim.step().map_err(|e| e.to_string())?;
        self.steps += 1;
        self.ppe_sum += sim.observables().ppe_iterations as u64;
        Ok(())
    }

    /// Write cost and size into the row.
    pub(crate) fn finish(&self, sim: &Simulation, row: &mut Row) {
        row.wall_time_s = self.start.elapsed().as_secs_f64();
        row.steps = self.steps;
        row.particles = sim.observables().particle_count;
        row.wall_particles = sim.wall_particle_count();
        row.end_time_s = sim.time();
        row.ppe_iterations_mean = Some(if self.steps > 0 {
            self.ppe_sum as f64 / self.steps as f64
        } else {
            0.0
        });
        row.put(
            "escaped_particles",
            sim.observables().escaped_particles as f64,
        );
        row.put(
            "blocked_wall_crossings",
            sim.observables().blocked_wall_crossings as f64,
        );
    }
}

/// Observed order of convergence from errors at spacings h (pairs (h, e)),
/// least squares on log e = p log h + c; None with fewer than two usable points.
/// The bench uses it too, for the growth exponent of time per step against N.
pub fn observed_order(points: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(h, e)| *h > 0.0 && *e > 0.0 && e.is_finite())
        .map(|(h, e)| (h.ln(), e.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx <= 0.0 {
        return None;
    }
    Some(sxy / sxx)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A row read back from `validation.json` (`validate --from-json`) keeps
    /// every bit of its figures, its extra fields included. The finest
    /// dam-break spacing, a / 40 = 0.0036499999999999996 in f64, came back one
    /// unit in the last place off (0.00365) before serde_json parsed floats
    /// exactly (`float_roundtrip`), so the re-rendered docs named another
    /// spacing than the run's.
    #[test]
    fn a_row_survives_its_json_bit_for_bit() {
        let a = 0.146f64;
        let mut row = Row {
            case: "dam-break".into(),
            spacing_m: a / 40.0,
            particles: 3200,
            wall_particles: 1752,
            steps: 581,
            wall_time_s: 7.129704373,
            error: Some(0.14570807470129826),
            threshold: Some(0.1),
            passed: Some(false),
            ppe_iterations_mean: Some(9.805507745266782),
            end_time_s: 0.5,
            beta: None,
            model: Some("newtonian".into()),
            extra: BTreeMap::new(),
            note: String::new(),
        };
        row.extra.insert(
            "worst".into(),
            serde_json::Value::from(0.20561234567890123f64),
        );
        let text = serde_json::to_string(&row).unwrap();
        let back: Row = serde_json::from_str(&text).unwrap();
        assert_eq!(back.spacing_m.to_bits(), row.spacing_m.to_bits(), "{text}");
        assert_eq!(back, row);
    }

    #[test]
    fn order_of_a_second_order_sequence() {
        let p = observed_order(&[(0.04, 0.16), (0.02, 0.04), (0.01, 0.01)]).unwrap();
        assert!((p - 2.0).abs() < 1e-12);
        assert!(observed_order(&[(0.02, 0.1)]).is_none());
    }
}
