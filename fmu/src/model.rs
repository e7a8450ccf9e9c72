//! The concrete-mps model behind the generic FMI layer: the variable table
//! (the single source of the value-reference dispatch and of
//! `modelDescription.xml`) and its mapping onto [`Simulation`].

use std::path::{Path, PathBuf};

use concrete_mps::limits::{self, Range};
use concrete_mps::{Scene, SimError, Simulation};

use crate::fmi2::{
    Causality, Logger, Model, ModelInfo, Start, StepOutcome, UnitDef, VarType, Variability,
    Variable,
};
use crate::recording::{self, RunRecorder};

pub const MODEL_IDENTIFIER: &str = "ConcreteMPS";
pub const DEFAULT_SCENE: &str = "channel-pour";

// Value references (unique across types).
pub const VR_POUR_RATE: u32 = 0;
pub const VR_YIELD_STRESS: u32 = 1;
pub const VR_PLASTIC_VISCOSITY: u32 = 2;
pub const VR_DENSITY: u32 = 3;
pub const VR_BETA: u32 = 4;
pub const VR_PARTICLE_SPACING: u32 = 5;
pub const VR_SCENE: u32 = 6;
pub const VR_MCAP_PATH: u32 = 7;
pub const VR_FLOW_DISTANCE: u32 = 8;
pub const VR_POURED_VOLUME: u32 = 9;
pub const VR_UNYIELDED_FRACTION: u32 = 10;
pub const VR_FRONT_VELOCITY: u32 = 11;
pub const VR_PARTICLE_COUNT: u32 = 12;
pub const VR_STOPPED: u32 = 13;
pub const VR_SPREAD_DIAMETER: u32 = 14;
pub const VR_ESCAPED_PARTICLES: u32 = 15;
pub const VR_BLOCKED_AT_WALLS: u32 = 16;
pub const VR_KINETIC_ENERGY: u32 = 17;
pub const VR_MAX_SPEED: u32 = 18;
pub const VR_INLET_BLOCKED: u32 = 19;

const fn input(
    name: &'static str,
    vr: u32,
    start: f64,
    unit: &'static str,
    description: &'static str,
) -> Variable {
    Variable {
        name,
        vr,
        ty: VarType::Real,
        causality: Causality::Input,
        variability: Variability::Continuous,
        start: Some(Start::Real(start)),
        unit: Some(unit),
        bounds: None,
        description,
    }
}

const fn param(
    name: &'static str,
    vr: u32,
    ty: VarType,
    variability: Variability,
    start: Start,
    unit: Option<&'static str>,
    description: &'static str,
) -> Variable {
    Variable {
        name,
        vr,
        ty,
        causality: Causality::Parameter,
        variability,
        start: Some(start),
        unit,
        bounds: None,
        description,
    }
}

const fn output(
    name: &'static str,
    vr: u32,
    ty: VarType,
    unit: Option<&'static str>,
    description: &'static str,
) -> Variable {
    Variable {
        name,
        vr,
        ty,
        causality: Causality::Output,
        variability: if matches!(ty, VarType::Real) {
            Variability::Continuous
        } else {
            Variability::Discrete
        },
        start: None,
        unit,
        bounds: None,
        description,
    }
}

/// `v` with the inclusive bounds of a solver range ([`concrete_mps::limits`]).
const fn bounded(mut v: Variable, range: Range) -> Variable {
    v.bounds = Some((range.min, range.max));
    v
}

/// The variable table.
pub static VARIABLES: &[Variable] = &[
    input(
        "pour_rate",
        VR_POUR_RATE,
        2.0e-3,
        "m3/s",
        "Volumetric pour rate at the scene's inlet (in a 2D scene spread over its out-of-plane width); at most 10 m/s through the nozzle (channel-pour at its own spacing: 0.12 m3/s); must be 0 for a scene without inlet",
    ),
    bounded(
        input("yield_stress", VR_YIELD_STRESS, 125.0, "Pa", "Bingham yield stress; may change between steps"),
        limits::YIELD_STRESS,
    ),
    bounded(
        input(
            "plastic_viscosity",
            VR_PLASTIC_VISCOSITY,
            50.0,
            "Pa.s",
            "Bingham plastic viscosity; may change between steps",
        ),
        limits::PLASTIC_VISCOSITY,
    ),
    bounded(
        param("density", VR_DENSITY, VarType::Real, Variability::Tunable, Start::Real(2300.0), Some("kg/m3"), "Density of the concrete"),
        limits::DENSITY,
    ),
    bounded(
        param(
            "beta",
            VR_BETA,
            VarType::Real,
            Variability::Tunable,
            Start::Real(0.02),
            None,
            "Bi-viscosity factor: critical shear rate = beta * yield_stress / plastic_viscosity, 1e-9 <= beta <= 1",
        ),
        limits::BETA,
    ),
    param(
        "particle_spacing",
        VR_PARTICLE_SPACING,
        VarType::Real,
        Variability::Fixed,
        Start::Real(0.0),
        Some("m"),
        "Initial particle spacing l0; 0 = the scene's own",
    ),
    param(
        "scene",
        VR_SCENE,
        VarType::String,
        Variability::Fixed,
        Start::String(DEFAULT_SCENE),
        None,
        "Built-in scene (lflow, dam-break, hydrostatic, slump, channel-pour, lflow-3d, slump-flow, formwork-pour) or path to a scene TOML file (relative paths are looked up in the FMU's resources first)",
    ),
    param(
        "mcap_path",
        VR_MCAP_PATH,
        VarType::String,
        Variability::Fixed,
        Start::String(""),
        None,
        "MCAP file to record the run to; empty = no recording",
    ),
    output(
        "flow_distance",
        VR_FLOW_DISTANCE,
        VarType::Real,
        Some("m"),
        "Furthest distance the front of the main body has reached from the inlet wall / opening (never decreases)",
    ),
    output("poured_volume", VR_POURED_VOLUME, VarType::Real, Some("m3"), "Volume that has passed the inlet: the particles placed plus the part of a row still in the nozzle (at most one row)"),
    output(
        "unyielded_fraction",
        VR_UNYIELDED_FRACTION,
        VarType::Real,
        None,
        "Fraction of the concrete particles that are not flowing (shear rate below the critical one)",
    ),
    output(
        "front_velocity",
        VR_FRONT_VELOCITY,
        VarType::Real,
        Some("m/s"),
        "Rate of advance of the flow distance over the last 0.1 s",
    ),
    output("particle_count", VR_PARTICLE_COUNT, VarType::Integer, None, "Concrete particles in the domain"),
    output(
        "stopped",
        VR_STOPPED,
        VarType::Boolean,
        None,
        "The seed's stop rule has fired (at least 90 % of the concrete unyielded after the flow started)",
    ),
    output(
        "spread_diameter",
        VR_SPREAD_DIAMETER,
        VarType::Real,
        Some("m"),
        "Slump-flow spread: twice the mean over 16 sectors of the radial extent of the main body about the scene's observe.spread_center (scene slump-flow); 0 for a scene without a spread centre",
    ),
    output(
        "escaped_particles",
        VR_ESCAPED_PARTICLES,
        VarType::Integer,
        None,
        "Concrete particles that left the domain since the start (a splash over a wall, or a leak): particle_count plus this is what was poured or placed",
    ),
    output(
        "blocked_at_walls",
        VR_BLOCKED_AT_WALLS,
        VarType::Integer,
        None,
        "Particle steps into a wall or a closed gate that the solver turned back since the start; 0 where the wall particles held the concrete on their own",
    ),
    output(
        "kinetic_energy",
        VR_KINETIC_ENERGY,
        VarType::Real,
        Some("J"),
        "Kinetic energy of the concrete, sum of rho V |u|^2 / 2 over its particles (a 2D scene's particles are l0^2 times its out-of-plane width); near 0 once the pour has come to rest",
    ),
    output(
        "max_speed",
        VR_MAX_SPEED,
        VarType::Real,
        Some("m/s"),
        "Speed of the fastest concrete particle",
    ),
    output(
        "inlet_blocked",
        VR_INLET_BLOCKED,
        VarType::Boolean,
        None,
        "The formwork is full at the nozzle: at its last try to place a row, every site of the inlet was covered by concrete, so the pour waits (poured_volume stops growing while pour_rate > 0, and the volume asked for meanwhile is not poured later); false again once a row fits or pour_rate is 0",
    ),
];

static UNITS: &[UnitDef] = &[
    UnitDef {
        name: "m",
        kg: 0,
        m: 1,
        s: 0,
    },
    UnitDef {
        name: "m3",
        kg: 0,
        m: 3,
        s: 0,
    },
    UnitDef {
        name: "m3/s",
        kg: 0,
        m: 3,
        s: -1,
    },
    UnitDef {
        name: "J",
        kg: 1,
        m: 2,
        s: -2,
    },
    UnitDef {
        name: "m/s",
        kg: 0,
        m: 1,
        s: -1,
    },
    UnitDef {
        name: "Pa",
        kg: 1,
        m: -1,
        s: -2,
    },
    UnitDef {
        name: "Pa.s",
        kg: 1,
        m: -1,
        s: -1,
    },
    UnitDef {
        name: "kg/m3",
        kg: 1,
        m: -3,
        s: 0,
    },
];

pub static INFO: ModelInfo = ModelInfo {
    model_name: "ConcreteMPS",
    model_identifier: MODEL_IDENTIFIER,
    description: "Fresh-concrete flow (MPS particle method, Bingham material): pour rate and rheology in, flow distance out",
    variables: VARIABLES,
    units: UNITS,
    default_experiment: (0.0, 10.0, 0.1),
};

/// Values of the inputs and parameters.
#[derive(Debug, Clone, PartialEq)]
struct Values {
    pour_rate: f64,
    yield_stress: f64,
    plastic_viscosity: f64,
    density: f64,
    beta: f64,
    particle_spacing: f64,
    scene: String,
    mcap_path: String,
}

fn start_real(vr: u32) -> f64 {
    match VARIABLES.iter().find(|v| v.vr == vr).and_then(|v| v.start) {
        Some(Start::Real(x)) => x,
        _ => 0.0,
    }
}

fn start_string(vr: u32) -> String {
    match VARIABLES.iter().find(|v| v.vr == vr).and_then(|v| v.start) {
        Some(Start::String(s)) => s.to_string(),
        _ => String::new(),
    }
}

impl Values {
    fn start() -> Self {
        Values {
            pour_rate: start_real(VR_POUR_RATE),
            yield_stress: start_real(VR_YIELD_STRESS),
            plastic_viscosity: start_real(VR_PLASTIC_VISCOSITY),
            density: start_real(VR_DENSITY),
            beta: start_real(VR_BETA),
            particle_spacing: start_real(VR_PARTICLE_SPACING),
            scene: start_string(VR_SCENE),
            mcap_path: start_string(VR_MCAP_PATH),
        }
    }

    fn real(&self, vr: u32) -> Option<f64> {
        Some(match vr {
            VR_POUR_RATE => self.pour_rate,
            VR_YIELD_STRESS => self.yield_stress,
            VR_PLASTIC_VISCOSITY => self.plastic_viscosity,
            VR_DENSITY => self.density,
            VR_BETA => self.beta,
            VR_PARTICLE_SPACING => self.particle_spacing,
            _ => return None,
        })
    }

    fn real_mut(&mut self, vr: u32) -> Option<&mut f64> {
        Some(match vr {
            VR_POUR_RATE => &mut self.pour_rate,
            VR_YIELD_STRESS => &mut self.yield_stress,
            VR_PLASTIC_VISCOSITY => &mut self.plastic_viscosity,
            VR_DENSITY => &mut self.density,
            VR_BETA => &mut self.beta,
            VR_PARTICLE_SPACING => &mut self.particle_spacing,
            _ => return None,
        })
    }
}

/// Check a Real input or parameter value; the message names the variable and
/// the reason. The material values use the solver's ranges
/// ([`concrete_mps::limits`]), the same the scene file and the node use.
pub fn check_real(name: &str, v: f64) -> Result<(), String> {
    let shown = limits::number(v);
    if !v.is_finite() {
        return Err(format!("`{name}` = {shown}: must be a finite number"));
    }
    if let Some(range) = limits::range(name) {
        return range.check(v).map_err(|why| format!("`{name}`: {why}"));
    }
    let why = match name {
        "pour_rate" if v < 0.0 => "must be >= 0 m3/s (a pour cannot remove concrete)",
        "particle_spacing" if v < 0.0 => "must be > 0 m, or 0 for the scene's own",
        _ => return Ok(()),
    };
    Err(format!("`{name}` = {shown}: {why}"))
}

fn sim_err(e: SimError) -> String {
    e.to_string()
}

/// A built-in scene name, or a path (relative ones are looked up in the
/// FMU's resources folder first, then as given).
fn load_scene(name: &str, resource_dir: Option<&Path>) -> Result<Scene, String> {
    if name.trim().is_empty() {
        return Err(
            "`scene` is empty: give a built-in scene name or a path to a scene file".into(),
        );
    }
    let is_builtin = concrete_mps::scene::builtin_text(name).is_some();
    let mut target = name.to_string();
    if !is_builtin {
        let p = Path::new(name);
        if p.is_relative() {
            if let Some(dir) = resource_dir {
                let candidate = dir.join(p);
                if candidate.is_file() {
                    target = candidate.to_string_lossy().into_owned();
                }
            }
        }
    }
    Scene::load(&target).map_err(|e| format!("`scene` = {name:?}: {e}"))
}

/// The running simulation and what it was built from.
struct Running {
    sim: Simulation,
    /// (scene, particle_spacing) the simulation was built from.
    built_from: (String, f64),
    recorder: Option<Box<dyn RunRecorder>>,
}

pub struct ConcreteMps {
    resource_dir: Option<PathBuf>,
    values: Values,
    running: Option<Running>,
}

impl ConcreteMps {
    fn build(values: &Values, resource_dir: Option<&Path>) -> Result<Simulation, String> {
        let mut scene = load_scene(&values.scene, resource_dir)?;
        if values.particle_spacing > 0.0 {
            scene.particle_spacing = values.particle_spacing;
        }
        let m = &mut scene.material;
        m.yield_stress = values.yield_stress;
        m.plastic_viscosity = values.plastic_viscosity;
        m.density = values.density;
        m.beta = values.beta;
        scene.validate().map_err(|e| {
            format!(
                "`scene` = {:?} with particle_spacing = {} and the material given: {e}",
                values.scene,
                limits::number(scene.particle_spacing)
            )
        })?;
        let mut sim = Simulation::from_scene(&scene).map_err(sim_err)?;
        if scene.inlet.is_none() && values.pour_rate != 0.0 {
            return Err(format!(
                "`pour_rate` = {}: the scene {:?} has no inlet, so pour_rate must be 0",
                values.pour_rate, values.scene
            ));
        }
        sim.set_pour_rate(values.pour_rate).map_err(sim_err)?;
        Ok(sim)
    }

    fn observables(&self) -> concrete_mps::Observables {
        self.running
            .as_ref()
            .map(|r| r.sim.observables())
            .unwrap_or_default()
    }

    /// Close the recording, if any.
    fn finish_recorder(&mut self, log: &Logger) -> Result<(), String> {
        if let Some(r) = self.running.as_mut() {
            if let Some(mut rec) = r.recorder.take() {
                return rec
                    .finish()
                    .inspect_err(|e| log.warning(&format!("recording: {e}")));
            }
        }
        Ok(())
    }
}

impl Model for ConcreteMps {
    fn info() -> &'static ModelInfo {
        &INFO
    }

    fn instantiate(resource_dir: Option<PathBuf>, _log: &Logger) -> Self {
        ConcreteMps {
            resource_dir,
            values: Values::start(),
            running: None,
        }
    }

    fn get_real(&self, var: &Variable) -> Result<f64, String> {
        let o = self.observables();
        Ok(match var.vr {
            VR_FLOW_DISTANCE => o.flow_distance_m,
            VR_POURED_VOLUME => o.poured_volume_m3,
            VR_UNYIELDED_FRACTION => o.unyielded_fraction,
            VR_FRONT_VELOCITY => o.front_velocity_m_s,
            VR_KINETIC_ENERGY => o.kinetic_energy_j,
            VR_MAX_SPEED => o.max_speed_m_s,
            VR_SPREAD_DIAMETER => self
                .running
                .as_ref()
                .and_then(|r| r.sim.spread_diameter())
                .unwrap_or(0.0),
            vr => match self.values.real(vr) {
                Some(x) => x,
                None => return Err(format!("no Real value for `{}`", var.name)),
            },
        })
    }

    fn get_integer(&self, var: &Variable) -> Result<i32, String> {
        let o = self.observables();
        let count = match var.vr {
            VR_PARTICLE_COUNT => o.particle_count as u64,
            VR_ESCAPED_PARTICLES => o.escaped_particles as u64,
            VR_BLOCKED_AT_WALLS => o.blocked_wall_crossings,
            _ => return Err(format!("no Integer value for `{}`", var.name)),
        };
        // a count past fmi2Integer's range reads as its largest value
        Ok(i32::try_from(count).unwrap_or(i32::MAX))
    }

    fn get_boolean(&self, var: &Variable) -> Result<bool, String> {
        match var.vr {
            VR_STOPPED => Ok(self.observables().stopped),
            VR_INLET_BLOCKED => Ok(self.observables().inlet_blocked),
            _ => Err(format!("no Boolean value for `{}`", var.name)),
        }
    }

    fn get_string(&self, var: &Variable) -> Result<String, String> {
        match var.vr {
            VR_SCENE => Ok(self.values.scene.clone()),
            VR_MCAP_PATH => Ok(self.values.mcap_path.clone()),
            _ => Err(format!("no String value for `{}`", var.name)),
        }
    }

    fn set_real(&mut self, var: &Variable, value: f64, running: bool) -> Result<(), String> {
        check_real(var.name, value)?;
        if running {
            if let Some(r) = self.running.as_mut() {
                let v = &self.values;
                let res = match var.vr {
                    VR_POUR_RATE => r.sim.set_pour_rate(value),
                    VR_YIELD_STRESS => r.sim.set_rheology(value, v.plastic_viscosity),
                    VR_PLASTIC_VISCOSITY => r.sim.set_rheology(v.yield_stress, value),
                    VR_DENSITY => r.sim.set_density(value),
                    VR_BETA => r.sim.set_beta(value),
                    _ => Err(SimError::invalid(
                        var.name,
                        "cannot be changed after initialization",
                    )),
                };
                res.map_err(sim_err)?;
            }
        }
        match self.values.real_mut(var.vr) {
            Some(x) => *x = value,
            None => return Err(format!("`{}` cannot be set", var.name)),
        }
        Ok(())
    }

    fn set_integer(&mut self, var: &Variable, _value: i32, _running: bool) -> Result<(), String> {
        Err(format!("`{}` cannot be set", var.name))
    }

    fn set_boolean(&mut self, var: &Variable, _value: bool, _running: bool) -> Result<(), String> {
        Err(format!("`{}` cannot be set", var.name))
    }

    fn set_string(&mut self, var: &Variable, value: &str, _running: bool) -> Result<(), String> {
        match var.vr {
            VR_SCENE => {
                // Refuse an unknown scene at once (it is built at fmi2ExitInitializationMode).
                load_scene(value, self.resource_dir.as_deref())?;
                self.values.scene = value.to_string();
                Ok(())
            }
            VR_MCAP_PATH => {
                self.values.mcap_path = value.to_string();
                Ok(())
            }
            _ => Err(format!("`{}` cannot be set", var.name)),
        }
    }

    fn exit_initialization(&mut self, log: &Logger) -> Result<(), String> {
        let sim = Self::build(&self.values, self.resource_dir.as_deref())?;
        let recorder = if self.values.mcap_path.is_empty() {
            None
        } else {
            let path = recording::check_output_path(&self.values.mcap_path)?;
            recording::open_recorder(&path, sim.scene(), log)?
        };
        log.event(&format!(
            "scene {:?}: {} particles of concrete, spacing {} m",
            self.values.scene,
            sim.observables().particle_count,
            sim.scene().particle_spacing
        ));
        self.running = Some(Running {
            sim,
            built_from: (self.values.scene.clone(), self.values.particle_spacing),
            recorder,
        });
        Ok(())
    }

    fn do_step(&mut self, t: f64, log: &Logger) -> StepOutcome {
        let Some(r) = self.running.as_mut() else {
            return StepOutcome::Error("no simulation (not initialized)".into());
        };
        let was_blocked = r.sim.observables().inlet_blocked;
        match r.sim.advance_to(t) {
            Ok(n) => {
                log.debug(&format!("advanced to t = {t} s in {n} solver steps"));
                let o = r.sim.observables();
                if o.inlet_blocked && !was_blocked {
                    log.warning(&format!(
                        "the formwork is full at the nozzle by t = {t} s: the pour waits (inlet_blocked); \
                         poured_volume is {:.6e} m3 and grows only as rows fit again",
                        o.poured_volume_m3
                    ));
                } else if was_blocked && !o.inlet_blocked {
                    log.event(&format!("by t = {t} s the inlet places concrete again"));
                }
                if let Some(rec) = r.recorder.as_mut() {
                    if let Err(e) = rec.record(&r.sim) {
                        return StepOutcome::Error(format!("recording to `mcap_path` failed: {e}"));
                    }
                }
                StepOutcome::Ok
            }
            Err(e @ SimError::Diverged { .. }) => StepOutcome::Discard(e.to_string()),
            Err(e) => StepOutcome::Error(e.to_string()),
        }
    }

    fn time(&self) -> f64 {
        self.running.as_ref().map(|r| r.sim.time()).unwrap_or(0.0)
    }

    fn terminate(&mut self, log: &Logger) -> Result<(), String> {
        self.finish_recorder(log)
    }

    fn save(&self) -> Vec<u8> {
        let v = &self.values;
        let mut w = Vec::new();
        for x in [
            v.pour_rate,
            v.yield_stress,
            v.plastic_viscosity,
            v.density,
            v.beta,
            v.particle_spacing,
        ] {
            w.extend_from_slice(&x.to_le_bytes());
        }
        for s in [&v.scene, &v.mcap_path] {
            w.extend_from_slice(&(s.len() as u64).to_le_bytes());
            w.extend_from_slice(s.as_bytes());
        }
        match &self.running {
            None => w.push(0),
            Some(r) => {
                w.push(1);
                let snap = r.sim.snapshot();
                let b = snap.as_bytes();
                w.extend_from_slice(&(b.len() as u64).to_le_bytes());
                w.extend_from_slice(b);
            }
        }
        w
    }

    fn load(&mut self, bytes: &[u8], log: &Logger) -> Result<(), String> {
        let mut rd = Reader { b: bytes, pos: 0 };
        let mut reals = [0.0; 6];
        for x in reals.iter_mut() {
            *x = rd.f64()?;
        }
        let scene = rd.string()?;
        let mcap_path = rd.string()?;
        let values = Values {
            pour_rate: reals[0],
            yield_stress: reals[1],
            plastic_viscosity: reals[2],
            density: reals[3],
            beta: reals[4],
            particle_spacing: reals[5],
            scene,
            mcap_path,
        };
        for (name, x) in [
            "pour_rate",
            "yield_stress",
            "plastic_viscosity",
            "density",
            "beta",
            "particle_spacing",
        ]
        .iter()
        .zip(reals)
        {
            check_real(name, x).map_err(|e| format!("saved state: {e}"))?;
        }
        let has_sim = rd.u8()?;
        if has_sim == 0 {
            rd.end()?;
            self.finish_recorder(log)?;
            self.values = values;
            self.running = None;
            return Ok(());
        }
        let n = rd.len()?;
        let snap_bytes = rd.take(n)?;
        rd.end()?;
        let snap = concrete_mps::Snapshot::from_bytes(snap_bytes).map_err(sim_err)?;
        let key = (values.scene.clone(), values.particle_spacing);
        let same = self.running.as_ref().is_some_and(|r| r.built_from == key);
        if same {
            if let Some(r) = self.running.as_mut() {
                r.sim.restore(&snap).map_err(sim_err)?;
            }
        } else {
            let mut sim = Self::build(&values, self.resource_dir.as_deref())
                .map_err(|e| format!("saved state: cannot rebuild its simulation: {e}"))?;
            sim.restore(&snap).map_err(sim_err)?;
            self.finish_recorder(log)?;
            let recorder = if values.mcap_path.is_empty() {
                None
            } else {
                let path = recording::check_output_path(&values.mcap_path)?;
                recording::open_recorder(&path, sim.scene(), log)?
            };
            self.running = Some(Running {
                sim,
                built_from: key,
                recorder,
            });
        }
        self.values = values;
        Ok(())
    }
}

/// Bounds-checked little-endian reader over a saved state.
struct Reader<'a> {
    b: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.b.len())
            .ok_or_else(|| {
                format!(
                    "saved state truncated at byte {} (wanted {n} more)",
                    self.pos
                )
            })?;
        let s = &self.b[self.pos..end];
        self.pos = end;
        Ok(s)
    }

    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    fn u64(&mut self) -> Result<u64, String> {
        let mut a = [0u8; 8];
        a.copy_from_slice(self.take(8)?);
        Ok(u64::from_le_bytes(a))
    }

    fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }

    /// A length that fits in what is left.
    fn len(&mut self) -> Result<usize, String> {
        let n = self.u64()?;
        let left = self.b.len() - self.pos;
        usize::try_from(n)
            .ok()
            .filter(|n| *n <= left)
            .ok_or_else(|| format!("saved state: length {n} exceeds the {left} bytes left"))
    }

    fn string(&mut self) -> Result<String, String> {
        let n = self.len()?;
        let s = self.take(n)?;
        String::from_utf8(s.to_vec()).map_err(|_| "saved state: a string is not UTF-8".to_string())
    }

    fn end(&self) -> Result<(), String> {
        if self.pos == self.b.len() {
            Ok(())
        } else {
            Err(format!(
                "saved state: {} trailing bytes",
                self.b.len() - self.pos
            ))
        }
    }
}
