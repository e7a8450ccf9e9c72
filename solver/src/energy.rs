//! The fluid's mechanical energy budget over the phases of a step (opt-in:
//! `observe.energy_budget`, or `concrete-mps run --energy-budget`).
//!
//! The fluid's mechanical energy is `E = sum m (|u|^2 / 2 - g.x)`, with
//! `m = rho V` the particle mass (`V` the particle volume, times the
//! out-of-plane width in 2D, as the kinetic energy of [`crate::Observables`]).
//! The potential energy is counted from the scene's origin. Each phase of a
//! step changes it by what [`PhaseEnergies`] records, in the order the step
//! runs them. Their sum is the step's change of `E` to round-off: the tests
//! hold the budget to that (`solver/tests/energy_budget.rs`).
//!
//! Why: a particle method has no energy equation of its own. Its energy
//! comes and goes phase by phase: gravity's work in the prediction, the
//! pressure correction, the collision guard's inelastic pushes, and particle
//! shifting, which moves positions only and so changes potential energy. In
//! water at rest, a case with a known answer (no motion), the steady noise is
//! fed by the shift's lifts of particles that then fall back. Over 6-12 s of
//! the 12 mm tank (`concrete-mps run hydrostatic --end-time 12
//! --energy-budget`) the shift supplies +4.07 J, and prediction (-70.18 J)
//! and correction (+66.40 J) dissipate 3.78 J (docs/BENCH.md, twenty-second
//! session). The budget makes such findings a column of `series.csv` rather
//! than a patch.
//!
//! A density changed between steps (the `Simulation` setters, the FMU's and
//! the node's inputs) changes the particle mass and so the energy outside any
//! step: the sums since the start then differ from the energy's change by it.
//!
//! The budget costs nine evaluations of the fluid's energy per step (two sums
//! over the fluid each) and one of the potential energy: at the step's end
//! the kinetic energy is the observables' own ([`kinetic`] serves both). It
//! only reads the state, so a run with it has the bits of a run without it;
//! off, it costs a test per phase.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::par;

/// Changes of the fluid's mechanical energy (J), one per phase of a step, in
/// the order the step runs them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseEnergies {
    /// Particles that left the domain, removed at the start of a step (with
    /// the round-off of the re-sort by cell there, about 1e-15 of the energy).
    pub escaped_j: f64,
    /// The viscous step and gravity: from `(u^n, x^n)` to `(u*, x^n + u* dt)`.
    pub prediction_j: f64,
    /// The collision guard at the predicted positions.
    pub first_guard_j: f64,
    /// The pressure correction (velocity and position).
    pub correction_j: f64,
    /// The collision guard after the correction.
    pub second_guard_j: f64,
    /// Particle shifting: positions only, so potential energy only.
    pub shift_j: f64,
    /// Fluid centres turned back out of walls and closed gates.
    pub wall_guard_j: f64,
    /// Sleeping particles held where they were (`solver.sleep_speed`).
    pub sleep_j: f64,
    /// Particles the inlet added.
    pub inlet_j: f64,
}

impl PhaseEnergies {
    /// The phases' names, in the order of [`PhaseEnergies::values`]
    /// (`series.csv` prefixes them with `budget_`).
    pub const NAMES: [&'static str; 9] = [
        "escaped_j",
        "prediction_j",
        "first_guard_j",
        "correction_j",
        "second_guard_j",
        "shift_j",
        "wall_guard_j",
        "sleep_j",
        "inlet_j",
    ];

    /// The phases in the order of [`PhaseEnergies::NAMES`].
    pub fn values(&self) -> [f64; 9] {
        [
            self.escaped_j,
            self.prediction_j,
            self.first_guard_j,
            self.correction_j,
            self.second_guard_j,
            self.shift_j,
            self.wall_guard_j,
            self.sleep_j,
            self.inlet_j,
        ]
    }

    /// The phases from values in the order of [`PhaseEnergies::NAMES`]
    /// (the inverse of [`PhaseEnergies::values`]).
    pub fn from_values(v: [f64; 9]) -> PhaseEnergies {
        let [escaped_j, prediction_j, first_guard_j, correction_j, second_guard_j, shift_j, wall_guard_j, sleep_j, inlet_j] =
            v;
        PhaseEnergies {
            escaped_j,
            prediction_j,
            first_guard_j,
            correction_j,
            second_guard_j,
            shift_j,
            wall_guard_j,
            sleep_j,
            inlet_j,
        }
    }

    /// The phases of a step from the fluid's energy `marks` before the first
    /// phase and after each (`marks[k + 1] - marks[k]` is phase k).
    pub fn between(marks: &[f64; 10]) -> PhaseEnergies {
        PhaseEnergies::from_values(std::array::from_fn(|k| marks[k + 1] - marks[k]))
    }

    /// The step's (or the run's) whole change of mechanical energy (J).
    pub fn total(&self) -> f64 {
        self.values().iter().sum()
    }

    /// Adds every phase of `other` to this one.
    pub fn add(&mut self, other: &PhaseEnergies) {
        let (a, b) = (self.values(), other.values());
        *self = PhaseEnergies::from_values(std::array::from_fn(|k| a[k] + b[k]));
    }
}

/// The budget of a run: the potential energy now, the last step's phases,
/// and their sums since the run started. The kinetic energy now is
/// [`crate::Observables::kinetic_energy_j`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyBudget {
    /// Potential energy of the fluid in gravity now, `-sum m g.x` (J; zero at
    /// the scene's origin).
    pub potential_energy_j: f64,
    /// The last step's changes.
    pub last_step: PhaseEnergies,
    /// The changes summed over every step since the run started.
    pub since_start: PhaseEnergies,
}

impl EnergyBudget {
    /// Header of the columns `series.csv` gains with the budget: the energy
    /// now, then the sums since the start (`budget_<phase>`).
    pub fn csv_header() -> String {
        let mut h = String::from("potential_energy_j");
        for n in PhaseEnergies::NAMES {
            h.push_str(",budget_");
            h.push_str(n);
        }
        h
    }

    /// The values of [`EnergyBudget::csv_header`]'s columns.
    pub fn csv(&self) -> String {
        let mut s = format!("{:.9e}", self.potential_energy_j);
        for v in self.since_start.values() {
            s.push_str(&format!(",{v:.9e}"));
        }
        s
    }
}

/// Kinetic energy `sum m |u|^2 / 2` (J) of particles of density `density`
/// and volume `volume` with velocities `vel`: the observables' kinetic
/// energy and the budget's. Fixed-chunk sums, so the figures do not depend
/// on the thread count.
pub fn kinetic<const D: usize>(density: f64, volume: f64, vel: &[SVector<f64, D>]) -> f64 {
    0.5 * density * volume * par::sum(vel.len(), |f| vel[f].norm_squared())
}

/// Potential energy `-sum m g.x` (J; zero at the scene's origin) of particles
/// of density `density` and volume `volume` at positions `pos`.
pub fn potential<const D: usize>(
    density: f64,
    volume: f64,
    gravity: &SVector<f64, D>,
    pos: &[SVector<f64, D>],
) -> f64 {
    -(density * volume) * par::sum(pos.len(), |f| gravity.dot(&pos[f]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    #[test]
    fn mechanical_energy_of_two_particles() {
        let g = Vector2::new(0.0, -10.0);
        let vel = [Vector2::new(3.0, 4.0), Vector2::new(0.0, -1.0)];
        let pos = [Vector2::new(1.0, 2.0), Vector2::new(-1.0, -0.5)];
        // mass 4 x 0.5: 2 (25 + 1) / 2 and 2 * 10 * (2 - 0.5)
        assert_eq!(kinetic(4.0, 0.5, &vel), 26.0);
        assert_eq!(potential(4.0, 0.5, &g, &pos), 30.0);
    }

    #[test]
    fn phases_sum_and_add_in_order() {
        let mut a = PhaseEnergies {
            escaped_j: 1.0,
            prediction_j: 2.0,
            first_guard_j: 3.0,
            correction_j: 4.0,
            second_guard_j: 5.0,
            shift_j: 6.0,
            wall_guard_j: 7.0,
            sleep_j: 8.0,
            inlet_j: 9.0,
        };
        assert_eq!(a.values(), [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(a.total(), 45.0);
        let b = a;
        assert_eq!(PhaseEnergies::from_values(b.values()), b);
        a.add(&b);
        assert_eq!(a.total(), 90.0);
        assert_eq!(a.shift_j, 12.0);
        // marks before and after each phase: phase k is the k-th difference
        let marks = [0.0, 1.0, 3.0, 6.0, 10.0, 15.0, 21.0, 28.0, 36.0, 45.0];
        assert_eq!(PhaseEnergies::between(&marks), b);
        // summary.json's keys are the names series.csv uses, in that order
        let json = serde_json::to_value(b).unwrap();
        let mut keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(|k| k.as_str())
            .collect();
        let mut names = PhaseEnergies::NAMES.to_vec();
        keys.sort_unstable();
        names.sort_unstable();
        assert_eq!(keys, names);
        let budget = EnergyBudget {
            potential_energy_j: 1.5,
            since_start: b,
            ..Default::default()
        };
        let header = EnergyBudget::csv_header();
        let row = budget.csv();
        assert_eq!(header.split(',').count(), row.split(',').count());
        assert!(header.starts_with("potential_energy_j,budget_escaped_j,budget_prediction_j"));
        assert!(header.ends_with("budget_inlet_j"));
        let parsed: Vec<f64> = row.split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(
            parsed,
            vec![1.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]
        );
    }
}
