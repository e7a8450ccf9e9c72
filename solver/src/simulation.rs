//! The one API the command line, the FMU and the ROS 2 node use.
//!
//! [`Simulation`] hides the dimension (2D and 3D run the same generic solver) and
//! checks every value that comes in from outside: a bad value is an
//! [`SimError::InvalidValue`] naming the variable, and the state is unchanged.

use serde::{Deserialize, Serialize};

use crate::error::SimError;
use crate::limits;
use crate::observe::Observables;
use crate::rheology::Rheology;
use crate::scene::Scene;
use crate::solver::Solver;

/// One particle as the outside world sees it (3 components; z = 0 in 2D).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ParticleState {
    /// Stable id (survives re-sorting).
    pub id: u32,
    pub position: [f64; 3],
    pub velocity: [f64; 3],
    /// Pa
    pub pressure: f64,
    /// Seed's unyielded flag (gdot < pi_c).
    pub unyielded: bool,
    /// Equivalent shear rate gdot (1/s). With a yield stress, the one of the
    /// yield test, measured at the start of the last step (one step behind
    /// the positions and velocities). Without one (Newtonian), where the
    /// steps do not need it, it is measured when the particles are read, at
    /// the current positions and velocities (`Solver::shear_rates`).
    pub shear_rate: f64,
}

enum Inner {
    D2(Box<Solver<2>>),
    D3(Box<Solver<3>>),
}

macro_rules! dispatch {
    ($self:expr, $s:ident => $body:expr) => {
        match &$self.inner {
            Inner::D2($s) => $body,
            Inner::D3($s) => $body,
        }
    };
    (mut $self:expr, $s:ident => $body:expr) => {
        match &mut $self.inner {
            Inner::D2($s) => $body,
            Inner::D3($s) => $body,
        }
    };
}

/// A running simulation of one scene.
pub struct Simulation {
    scene: Scene,
    inner: Inner,
}

/// A saved state: restore it into a simulation of the same scene to roll back.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    bytes: Vec<u8>,
}

/// Header of the snapshot format. Version 2 (twenty-second session) carries
/// the energy budget (`observe.energy_budget`) in the payload, version 3
/// (twenty-third) the time the inlet first blocked; an older payload would
/// not decode, so its header is refused up front.
const SNAPSHOT_MAGIC: &[u8; 8] = b"CMPSNAP3";

impl Snapshot {
    /// Serialized form (for fmi2SerializeFMUstate and files).
    pub fn as_bytes(&self) -> &[u8] {
        &self.bytes
    }

    pub fn to_bytes(&self) -> Vec<u8> {
        self.bytes.clone()
    }

    /// Checks the header; the payload is checked when restored.
    pub fn from_bytes(bytes: &[u8]) -> Result<Snapshot, SimError> {
        if bytes.len() < 8 + 8 || &bytes[..8] != SNAPSHOT_MAGIC {
            return Err(SimError::Snapshot(
                "not a concrete-mps snapshot of this version (bad header)".into(),
            ));
        }
        Ok(Snapshot {
            bytes: bytes.to_vec(),
        })
    }
}

/// A fingerprint of the scene: a snapshot restores only into the same scene.
fn scene_fingerprint(scene: &Scene) -> u64 {
    // FNV-1a over the TOML text of the scene (stable across runs and processes).
    let text = scene.to_toml();
    let mut h: u64 = 0xcbf29ce484222325;
    for b in text.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

fn check_finite(name: &str, v: f64) -> Result<(), SimError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SimError::invalid(
            name,
            format!("must be a finite number, got {v}"),
        ))
    }
}

/// A material value against the range every entry point shares ([`limits`]).
fn check_material(range: &limits::Range, v: f64) -> Result<(), SimError> {
    range
        .check(v)
        .map_err(|why| SimError::invalid(range.name, why))
}

impl Simulation {
    /// Build the particles of a (validated) scene.
    pub fn from_scene(scene: &Scene) -> Result<Simulation, SimError> {
        scene.validate()?;
        let inner = match scene.dimension {
            2 => Inner::D2(Box::new(Solver::<2>::new(scene)?)),
            3 => Inner::D3(Box::new(Solver::<3>::new(scene)?)),
            d => {
                return Err(SimError::Scene(crate::SceneError::invalid(
                    "dimension",
                    format!("must be 2 or 3, got {d}"),
                )))
            }
        };
        Ok(Simulation {
            scene: scene.clone(),
            inner,
        })
    }

    /// The scene this simulation runs (with any rheology changes made since).
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn dimension(&self) -> usize {
        self.scene.dimension
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        dispatch!(self, s => s.time())
    }

    /// One step of the adaptive (or fixed) size.
    pub fn step(&mut self) -> Result<(), SimError> {
        dispatch!(mut self, s => s.step(f64::INFINITY))
    }

    /// Advance to simulated time `t` exactly (sub-steps; the last one is shortened).
    /// Returns the number of steps taken. A `t` at or before the current time does nothing.
    pub fn advance_to(&mut self, t: f64) -> Result<usize, SimError> {
        check_finite("time", t)?;
        dispatch!(mut self, s => s.advance_to(t))
    }

    /// Advance by `dt` seconds of simulated time.
    pub fn advance_by(&mut self, dt: f64) -> Result<usize, SimError> {
        check_finite("step size", dt)?;
        if dt < 0.0 {
            return Err(SimError::invalid(
                "step size",
                format!("must be >= 0, got {dt}"),
            ));
        }
        let t = self.time() + dt;
        self.advance_to(t)
    }

    /// Volumetric pour rate (m3/s). In 2D it is spread over the scene's
    /// `out_of_plane_width`. It overrides the scene's schedule from now on. At
    /// most [`Scene::max_pour_rate`] (10 m/s through the nozzle): faster pours
    /// pushed particles through the walls and shrank the step without bound.
    pub fn set_pour_rate(&mut self, m3_per_s: f64) -> Result<(), SimError> {
        check_finite("pour_rate", m3_per_s)?;
        if m3_per_s < 0.0 {
            return Err(SimError::invalid(
                "pour_rate",
                format!("must be >= 0 m3/s, got {}", limits::number(m3_per_s)),
            ));
        }
        if let Some(max) = self.scene.max_pour_rate() {
            limits::check_pour_rate(m3_per_s, max)
                .map_err(|why| SimError::invalid("pour_rate", why))?;
        }
        dispatch!(mut self, s => s.set_pour_rate(m3_per_s))
    }

    /// Current pour rate (m3/s).
    pub fn pour_rate(&self) -> f64 {
        dispatch!(self, s => s.pour_rate())
    }

    /// Change yield stress (Pa) and plastic viscosity (Pa s); the next step uses them.
    /// Each must lie in its [`limits`] range; a refused pair changes nothing.
    pub fn set_rheology(
        &mut self,
        yield_stress: f64,
        plastic_viscosity: f64,
    ) -> Result<(), SimError> {
        check_material(&limits::YIELD_STRESS, yield_stress)?;
        check_material(&limits::PLASTIC_VISCOSITY, plastic_viscosity)?;
        self.scene.material.yield_stress = yield_stress;
        self.scene.material.plastic_viscosity = plastic_viscosity;
        let r = self.rheology();
        dispatch!(mut self, s => s.set_rheology(r));
        Ok(())
    }

    /// Change the bi-viscosity factor beta ([`limits::BETA`]: 1e-9 <= beta <= 1).
    pub fn set_beta(&mut self, beta: f64) -> Result<(), SimError> {
        check_material(&limits::BETA, beta)?;
        self.scene.material.beta = beta;
        let r = self.rheology();
        dispatch!(mut self, s => s.set_rheology(r));
        Ok(())
    }

    /// Change the density (kg/m3, within [`limits::DENSITY`]); the next step uses it.
    pub fn set_density(&mut self, density: f64) -> Result<(), SimError> {
        check_material(&limits::DENSITY, density)?;
        self.scene.material.density = density;
        dispatch!(mut self, s => s.set_density(density));
        Ok(())
    }

    /// The material law in force.
    pub fn rheology(&self) -> Rheology {
        Rheology::of(&self.scene.material)
    }

    /// Everything the CLI, the FMU and the node report.
    pub fn observables(&self) -> Observables {
        dispatch!(self, s => s.observables())
    }

    /// The fluid (concrete) particles. Without a yield stress the first read
    /// after a step measures the shear rates (the steps skip them; about the
    /// cost of a neighbour search).
    pub fn fluid_particles(&self) -> Vec<ParticleState> {
        let mut out = Vec::new();
        self.fill_fluid_particles(&mut out);
        out
    }

    /// The fluid particles into a reused buffer.
    pub fn fill_fluid_particles(&self, out: &mut Vec<ParticleState>) {
        dispatch!(self, s => s.fill_fluid(out))
    }

    /// [`Simulation::fill_fluid_particles`] for readers that do not use
    /// `shear_rate` (it is NaN): nothing is measured for them (for water
    /// the rates cost a pass over the neighbour list on the first read
    /// after a step).
    pub fn fill_fluid_particles_without_shear_rates(&self, out: &mut Vec<ParticleState>) {
        dispatch!(self, s => s.fill_fluid_without_shear_rates(out))
    }

    /// Positions of the wall and dummy particles still present (gates removed once open).
    pub fn wall_positions(&self) -> Vec<[f64; 3]> {
        dispatch!(self, s => s.wall_positions())
    }

    /// Box (lo, hi) outside which a particle counts as escaped.
    pub fn domain(&self) -> ([f64; 3], [f64; 3]) {
        dispatch!(self, s => s.domain())
    }

    /// The fluid's mechanical energy budget by phase of the step, when the
    /// scene sets `observe.energy_budget` (see [`crate::energy`]); None otherwise.
    pub fn energy_budget(&self) -> Option<crate::EnergyBudget> {
        dispatch!(self, s => s.energy_budget())
    }

    /// Positions of the tracer particles over time: (time, positions) rows.
    pub fn tracer_paths(&self) -> &[(f64, Vec<[f64; 3]>)] {
        dispatch!(self, s => s.tracer_paths())
    }

    /// Arrival times of the scene's `observe.arrival_distances` (distance m, time s).
    pub fn arrival_times(&self) -> Vec<(f64, Option<f64>)> {
        let times = dispatch!(self, s => s.arrivals().to_vec());
        self.scene
            .observe
            .arrival_distances
            .iter()
            .copied()
            .zip(times)
            .collect()
    }

    /// Height of the fluid (m above the lowest wall surface under it, taken as the
    /// lowest fluid particle minus l0/2) at each probe position along the flow axis:
    /// top of the fluid particles within 0.75 l0 of the probe, plus l0/2. 0 where dry.
    pub fn heights_at(&self, probes: &[f64]) -> Vec<f64> {
        let axis = self.scene.observe.axis;
        let up = self
            .scene
            .gravity
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, _)| k)
            .unwrap_or(1);
        let l0 = self.scene.particle_spacing;
        let mut ps = Vec::new();
        self.fill_fluid_particles_without_shear_rates(&mut ps);
        let floor = ps
            .iter()
            .map(|p| p.position[up])
            .fold(f64::INFINITY, f64::min)
            - 0.5 * l0;
        probes
            .iter()
            .map(|x| {
                ps.iter()
                    .filter(|p| (p.position[axis] - x).abs() <= 0.75 * l0)
                    .map(|p| p.position[up] + 0.5 * l0 - floor)
                    .fold(0.0, f64::max)
            })
            .collect()
    }

    /// Spread diameter (m) of the main body about the scene's
    /// `observe.spread_center` (the slump-flow measure of [`crate::spread`]);
    /// None when the scene sets no spread centre.
    pub fn spread_diameter(&self) -> Option<f64> {
        let c = self.scene.observe.spread_center.as_ref()?;
        let mut ps = Vec::new();
        self.fill_fluid_particles_without_shear_rates(&mut ps);
        let pts: Vec<[f64; 3]> = ps.iter().map(|p| p.position).collect();
        crate::spread::spread_diameter(&pts, c, self.scene.up_axis(), self.scene.particle_spacing)
    }

    /// Wall-clock split of the last step's phases (for benchmarks).
    pub fn phase_times(&self) -> crate::solver::PhaseTimes {
        dispatch!(self, s => s.phase_times)
    }

    /// Heap bytes of the solver's per-particle buffers, by name (capacities;
    /// see `Solver::memory_breakdown`).
    pub fn memory_breakdown(&self) -> Vec<(String, usize)> {
        dispatch!(self, s => s.memory_breakdown())
    }

    /// Make the next step build a fresh neighbour list instead of keeping the
    /// last one (`Solver::prepare_neighbors`); for benchmarks that time a step
    /// which cannot keep it. Results differ only in the order of sums.
    pub fn rebuild_neighbors_next_step(&self) {
        dispatch!(self, s => s.rebuild_neighbors_next_step())
    }

    /// Number of wall + dummy particles.
    pub fn wall_particle_count(&self) -> usize {
        dispatch!(self, s => s.particles().fluid_start())
    }

    /// Save the complete state.
    pub fn snapshot(&self) -> Snapshot {
        let payload = dispatch!(self, s => s.state_bytes());
        let mut bytes = Vec::with_capacity(payload.len() + 16);
        bytes.extend_from_slice(SNAPSHOT_MAGIC);
        bytes.extend_from_slice(&scene_fingerprint(&self.scene_without_rheology()).to_le_bytes());
        bytes.extend_from_slice(&payload);
        Snapshot { bytes }
    }

    /// Restore a state saved from a simulation of the same scene. On error the
    /// simulation is unchanged.
    pub fn restore(&mut self, snap: &Snapshot) -> Result<(), SimError> {
        let b = &snap.bytes;
        if b.len() < 16 || &b[..8] != SNAPSHOT_MAGIC {
            return Err(SimError::Snapshot("bad header".into()));
        }
        let mut fp = [0u8; 8];
        fp.copy_from_slice(&b[8..16]);
        if u64::from_le_bytes(fp) != scene_fingerprint(&self.scene_without_rheology()) {
            return Err(SimError::Snapshot(
                "the snapshot belongs to another scene (geometry, spacing or settings differ)"
                    .into(),
            ));
        }
        let material = dispatch!(mut self, s => s.restore_state_bytes(&b[16..]))?;
        self.scene.material = material;
        Ok(())
    }

    /// The scene with its material reset, so a snapshot taken before a rheology
    /// change still restores (the material travels inside the snapshot).
    fn scene_without_rheology(&self) -> Scene {
        let mut s = self.scene.clone();
        s.material.yield_stress = 0.0;
        s.material.plastic_viscosity = 1.0;
        s.material.density = 1.0;
        s.material.beta = 0.02;
        s
    }
}
