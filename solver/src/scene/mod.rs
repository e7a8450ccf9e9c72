//! Scene files (TOML): the format, its validation, and the built-in scenes.
//!
//! Every error names the field that is wrong (`material.plastic_viscosity`,
//! `walls[2].max`, ...); the TOML parser adds line and column for syntax and
//! type errors. Nothing here panics on user input.

mod builtin;
mod validate;
pub(crate) use validate::scene_bounds as validate_bounds;
pub(crate) use validate::walls_box;

pub use builtin::{builtin_names, builtin_text, BUILTINS};

use serde::{Deserialize, Serialize};

use crate::error::SceneError;
use crate::rheology::RheologyModel;

/// Hard ceiling on the particle count a scene may ask for (before any allocation).
pub const DEFAULT_MAX_PARTICLES: u64 = 5_000_000;

/// Largest scene file read (bytes): a path to a device or an endless file is refused.
pub const MAX_SCENE_FILE_BYTES: u64 = 16 << 20;

/// Read a text file of at most `limit` bytes.
fn read_bounded(path: &str, limit: u64) -> Result<String, String> {
    use std::io::Read;
    let f = std::fs::File::open(path).map_err(|e| e.to_string())?;
    let mut buf = Vec::new();
    f.take(limit + 1)
        .read_to_end(&mut buf)
        .map_err(|e| e.to_string())?;
    if buf.len() as u64 > limit {
        return Err(format!(
            "the file is larger than {} MiB; not a scene file",
            limit >> 20
        ));
    }
    String::from_utf8(buf).map_err(|_| "the file is not UTF-8 text".to_string())
}

/// A complete, validated description of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Short name (used for output folders).
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// 2 or 3.
    pub dimension: usize,
    /// Initial particle spacing l0 (m).
    pub particle_spacing: f64,
    /// Out-of-plane width of a 2D scene (m): turns areas into volumes and a
    /// volumetric pour rate (m3/s) into an area rate (m2/s). Ignored in 3D.
    #[serde(default = "default_width")]
    pub out_of_plane_width: f64,
    pub material: Material,
    /// Gravity (m/s2), one component per dimension.
    pub gravity: Vec<f64>,
    /// Solid regions; wall and dummy particle layers are generated where fluid can reach.
    #[serde(default)]
    pub walls: Vec<Solid>,
    /// Solid regions that are removed at `open_time` (the L-box gate).
    #[serde(default)]
    pub gates: Vec<Gate>,
    /// Regions filled with fluid at t = 0.
    #[serde(default)]
    pub fluid: Vec<BoxRegion>,
    /// Further fluid regions at t = 0 that are not boxes: cylinders and
    /// frustums (the slump-flow cone's content).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fluid_shapes: Vec<FluidShape>,
    #[serde(default)]
    pub inlet: Option<InletSpec>,
    pub time: TimeControl,
    #[serde(default)]
    pub observe: ObserveSpec,
    #[serde(default)]
    pub solver: SolverSpec,
}

fn default_width() -> f64 {
    1.0
}

/// The material: density and rheology.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    #[serde(default)]
    pub model: RheologyModel,
    /// kg/m3
    pub density: f64,
    /// Pa (0 = Newtonian)
    #[serde(default)]
    pub yield_stress: f64,
    /// Pa s (the consistency K for Herschel-Bulkley)
    pub plastic_viscosity: f64,
    /// Bi-viscosity factor of the seed: pi_c = beta tau_y / eta (default 0.02).
    #[serde(default = "default_beta")]
    pub beta: f64,
    /// Papanastasiou exponent m (s); default 100 s.
    #[serde(default = "default_m")]
    pub papanastasiou_m: f64,
    /// Herschel-Bulkley flow index n; default 1.
    #[serde(default = "default_n")]
    pub flow_index: f64,
}

fn default_beta() -> f64 {
    0.02
}
fn default_m() -> f64 {
    100.0
}
fn default_n() -> f64 {
    1.0
}

/// An axis-aligned box (`min`, `max`, one component per dimension).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxRegion {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
}

/// A solid: an axis-aligned box, or (2D) a polyline with a thickness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Solid {
    Box {
        min: Vec<f64>,
        max: Vec<f64>,
    },
    /// Every point within `thickness / 2` of the polyline is solid (2D).
    Polyline {
        points: Vec<Vec<f64>>,
        thickness: f64,
    },
    /// A cylinder (3D): axis from `a` to `b`, radius (reinforcing bars).
    Cylinder {
        a: Vec<f64>,
        b: Vec<f64>,
        radius: f64,
    },
}

/// A fluid region that is not a box: every lattice point strictly inside is fluid.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "kebab-case", deny_unknown_fields)]
pub enum FluidShape {
    /// A cylinder with axis from `a` to `b` and the given radius.
    Cylinder {
        a: Vec<f64>,
        b: Vec<f64>,
        radius: f64,
    },
    /// A frustum (truncated cone) with axis from `a` to `b`: radius `radius_a`
    /// at `a`, `radius_b` at `b`, linear in between (the slump cone of
    /// JIS A 1150 / EN 12350-8: 300 mm high, 200 mm and 100 mm diameters).
    Frustum {
        a: Vec<f64>,
        b: Vec<f64>,
        radius_a: f64,
        radius_b: f64,
    },
}

impl FluidShape {
    /// Axis end points and the radii at them.
    pub fn axis(&self) -> (&[f64], &[f64], f64, f64) {
        match self {
            FluidShape::Cylinder { a, b, radius } => (a, b, *radius, *radius),
            FluidShape::Frustum {
                a,
                b,
                radius_a,
                radius_b,
            } => (a, b, *radius_a, *radius_b),
        }
    }

    /// Exact volume (m3) in 3D: `pi h (ra^2 + ra rb + rb^2) / 3`; in 2D the
    /// area of the trapezoid `h (ra + rb)` (a cut through the axis).
    pub fn volume(&self, dimension: usize) -> f64 {
        let (a, b, ra, rb) = self.axis();
        let h = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt();
        if dimension == 3 {
            std::f64::consts::PI * h * (ra * ra + ra * rb + rb * rb) / 3.0
        } else {
            h * (ra + rb)
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gate {
    pub min: Vec<f64>,
    pub max: Vec<f64>,
    /// Simulated time (s) at which the gate is lifted (instantly).
    #[serde(default)]
    pub open_time: f64,
}

/// A pour inlet: a nozzle of `width` centred at `position`, pouring along `direction`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InletSpec {
    pub position: Vec<f64>,
    pub direction: Vec<f64>,
    /// Nozzle width (m): the slot length in 2D, the side of a square nozzle in 3D.
    pub width: f64,
    /// Volumetric pour rate (m3/s) from t = 0 (changed later through the API or `schedule`).
    #[serde(default)]
    pub rate: f64,
    /// Optional piecewise-constant schedule `[[t0, rate0], [t1, rate1], ...]` (s, m3/s).
    #[serde(default)]
    pub schedule: Vec<[f64; 2]>,
}

impl InletSpec {
    /// Lattice sites across the nozzle's width at spacing l0 (at least one).
    pub fn sites_across(&self, l0: f64) -> usize {
        ((self.width / l0).floor() as usize).max(1)
    }
}

/// Time control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeControl {
    /// End of the run (s).
    pub end_time: f64,
    /// Fixed time step (s). When absent, the step adapts to `courant`.
    #[serde(default)]
    pub dt: Option<f64>,
    /// Courant number u_max dt / l0 of the adaptive step. The water dam break
    /// kept its largest kinetic energy below the column's potential energy
    /// (61 J) up to 0.4 at l0 = 7.3, 5 and 3.65 mm; at 0.5 (5 mm) it reached
    /// 78 J and at 0.8 (7.3 mm) 1078 J (docs/BENCH.md, fourteenth session), so
    /// the default 0.2 leaves a factor of 2. `lflow`'s step is set by the
    /// gravity-wave limit, not by this number.
    #[serde(default = "default_courant")]
    pub courant: f64,
    /// Cap of the adaptive step (s).
    #[serde(default = "default_max_dt")]
    pub max_dt: f64,
    /// Gravity-wave Courant number `dt sqrt(g H) / l0` of the adaptive step, H the
    /// fluid's extent along gravity; 0 switches the limit off. Without it a deep
    /// column of water at rest (0.48 m, l0 = 8 mm) blew up at dt = 1.5e-3 s.
    #[serde(default = "default_wave_courant")]
    pub wave_courant: f64,
    /// End the run by the seed's stop rule (>= `stop_fraction` of the concrete unyielded).
    #[serde(default)]
    pub stop_rule: bool,
    #[serde(default = "default_stop_fraction")]
    pub stop_fraction: f64,
    /// The stop rule is not checked before this time (s).
    #[serde(default = "default_stop_min_time")]
    pub stop_min_time: f64,
}

fn default_courant() -> f64 {
    0.2
}
fn default_max_dt() -> f64 {
    2e-3
}
fn default_wave_courant() -> f64 {
    0.25
}
fn default_stop_fraction() -> f64 {
    0.9
}
fn default_stop_min_time() -> f64 {
    0.5
}

/// What to measure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObserveSpec {
    /// Axis of the flow distance (0 = x).
    #[serde(default)]
    pub axis: usize,
    /// Coordinate of the opening / inlet wall from which the flow distance is measured (m).
    #[serde(default)]
    pub origin: f64,
    /// Distances (m) whose arrival times are reported (L-box: T20, T40 at 0.2 and 0.4 m).
    #[serde(default)]
    pub arrival_distances: Vec<f64>,
    /// Positions along the axis (m) where the final fluid height is reported (L-box H1, H2).
    #[serde(default)]
    pub height_probes: Vec<f64>,
    /// Initial positions of tracer particles (the nearest fluid particle is followed).
    #[serde(default)]
    pub tracers: Vec<Vec<f64>>,
    /// A point on the vertical axis of an axisymmetric spread (the slump-flow
    /// cone's axis): when set, the spread diameter is measured about it (see
    /// [`crate::spread`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spread_center: Option<Vec<f64>>,
    /// Spread diameters (m) whose arrival times are reported (slump flow: T500 at 0.5 m).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spread_arrival_diameters: Vec<f64>,
    /// Book the fluid's mechanical energy phase by phase (`crate::energy`):
    /// `series.csv` gains the columns, `summary.json` the sums. Off by default.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub energy_budget: bool,
}

impl Default for ObserveSpec {
    fn default() -> Self {
        ObserveSpec {
            axis: 0,
            origin: 0.0,
            arrival_distances: Vec::new(),
            height_probes: Vec::new(),
            tracers: Vec::new(),
            spread_center: None,
            spread_arrival_diameters: Vec::new(),
            energy_budget: false,
        }
    }
}

/// Source term of the pressure Poisson equation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PpeSource {
    /// Koshizuka & Oka: number-density deviation, relaxed by `gamma`.
    Density,
    /// Tanaka & Masunaga (2010): velocity divergence plus `gamma` x density deviation.
    #[default]
    Mixed,
}

/// Form of the pressure gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum GradientForm {
    Standard,
    #[default]
    Corrected,
}

/// How the implicit viscous step is split from the pressure projection.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ViscousSplitting {
    /// The net force of the last step, `g - grad p^n / rho`, goes through the
    /// implicit viscous operator; its steady state is exact (Goda 1979 /
    /// van Kan 1986 incremental pressure correction).
    #[default]
    Incremental,
    /// Only the old velocity goes through the implicit operator; `dt g` is
    /// added after it (the textbook MPS split). Its steady state carries an
    /// error of the order of the viscous diffusion number `nu dt / l0^2` at
    /// no-slip walls.
    GravityAfter,
}

/// Numerical settings (defaults follow physics.md 1 / MPS-Basic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverSpec {
    /// Effective radius of number density and gradient, in l0.
    #[serde(default = "default_re_n")]
    pub re_number_density: f64,
    /// Effective radius of the Laplacian (PPE, viscosity), in l0.
    #[serde(default = "default_re_l")]
    pub re_laplacian: f64,
    #[serde(default)]
    pub ppe_source: PpeSource,
    /// Pressure gradient: `corrected` (first-order corrective matrix, default) or
    /// `standard` (Koshizuka & Oka's plain sum).
    #[serde(default)]
    pub pressure_gradient: GradientForm,
    /// Velocity gradient of the strain rate (the yield test): `corrected` (default)
    /// or `standard`. The plain sum is biased where the neighbourhood is cut (free
    /// surface, walls), which made the plug of a film look yielded.
    #[serde(default)]
    pub velocity_gradient: GradientForm,
    /// Split of the viscous step from the projection: `incremental` (default)
    /// or `gravity-after`.
    #[serde(default)]
    pub viscous_splitting: ViscousSplitting,
    /// Relaxation of the density term of the PPE source.
    #[serde(default = "default_gamma")]
    pub gamma: f64,
    /// Weak compressibility alpha (1/Pa) on the PPE diagonal.
    #[serde(default = "default_alpha")]
    pub compressibility: f64,
    /// Free-surface threshold beta_s (n* < beta_s n0). Default 0.97 (2D), 0.98 (3D).
    #[serde(default)]
    pub surface_threshold: Option<f64>,
    /// Ramp into the free-surface condition (opt-in; absent = off, the
    /// default): a PPE row with `beta_s n0 <= n* < surface_ramp n0` is pulled
    /// toward `p = 0` continuously instead of switching at beta_s (its
    /// diagonal over `1 - s`, s rising linearly from 0 at `surface_ramp` to 1
    /// at beta_s; `pressure::solve`). The switch kicks the particles beside a
    /// row that crosses beta_s by about `g dt` per crossing, and a settling
    /// Bingham deposit's base rows cross it every few steps (docs/BENCH.md,
    /// twelfth session): with 0.99 `lflow` runs from 10 to 30 s without one
    /// kick (70 with the switch), but the dam break's front error at 7.3 mm is
    /// 15.1 % against 14.2 %. Must lie in (beta_s, 1].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub surface_ramp: Option<f64>,
    /// Relative residual of the PPE Krylov solve.
    #[serde(default = "default_tol")]
    pub ppe_tolerance: f64,
    /// Relative residual of the implicit viscosity solve.
    #[serde(default = "default_tol")]
    pub viscosity_tolerance: f64,
    #[serde(default = "default_wall_layers")]
    pub wall_layers: u32,
    #[serde(default = "default_wall_layers")]
    pub dummy_layers: u32,
    /// Collision distance, in l0.
    #[serde(default = "default_collision")]
    pub collision_distance: f64,
    #[serde(default = "default_restitution")]
    pub restitution: f64,
    /// Refuse scenes that would need more particles than this (checked before allocating).
    #[serde(default = "default_max_particles")]
    pub max_particles: u64,
    /// Smooth the strain rate over the neighbourhood before the yield test.
    #[serde(default = "default_true")]
    pub smooth_strain_rate: bool,
    /// Particle shifting coefficient C (Xu, Stansby & Laurence 2009; the
    /// `shifting` module): each step a particle moves by about C |u| dt along
    /// the sum that spreads crowded neighbours apart; unyielded particles (a
    /// plug, which moves rigidly) do not. Default 0.3; 0 turns it off.
    #[serde(default = "default_shifting")]
    pub particle_shifting: f64,
    /// Sleeping particles (issue 7, `crate::sleep`), m/s: a fluid particle that
    /// has been unyielded and slower than this for `sleep_steps` steps in a row,
    /// among fluid neighbours (within re_laplacian) that are too, is held at rest
    /// and left out of the viscous solve until something near it moves. 0
    /// (default) turns sleeping off; 1e-3 is a value to start from.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub sleep_speed: f64,
    /// Steps in a row a particle must be a sleep candidate before it sleeps
    /// (again, after a wake-up). 1..=30000, default 20.
    #[serde(
        default = "default_sleep_steps",
        skip_serializing_if = "is_default_sleep_steps"
    )]
    pub sleep_steps: u32,
}

fn default_re_n() -> f64 {
    2.1
}
fn default_re_l() -> f64 {
    3.1
}
fn default_gamma() -> f64 {
    0.2
}
fn default_alpha() -> f64 {
    0.45e-9
}
fn default_tol() -> f64 {
    1e-5
}
fn default_wall_layers() -> u32 {
    2
}
fn default_collision() -> f64 {
    0.5
}
fn default_restitution() -> f64 {
    0.2
}
fn default_max_particles() -> u64 {
    DEFAULT_MAX_PARTICLES
}
/// Measured (12 mm hydrostatic tank, 3 s, mean kinetic energy after 1 s):
/// 0.141 J off, 0.092 / 0.070 / 0.079 / 0.86 J at C = 0.1 / 0.3 / 1 / 3; the
/// 5 mm mirrored slump blows up at C = 0.04 and holds from 0.1 on.
pub const DEFAULT_PARTICLE_SHIFTING: f64 = 0.3;

fn default_shifting() -> f64 {
    DEFAULT_PARTICLE_SHIFTING
}
fn default_true() -> bool {
    true
}
fn default_sleep_steps() -> u32 {
    20
}
fn is_zero(v: &f64) -> bool {
    *v == 0.0
}
fn is_default_sleep_steps(v: &u32) -> bool {
    *v == default_sleep_steps()
}

impl Default for SolverSpec {
    fn default() -> Self {
        SolverSpec {
            re_number_density: default_re_n(),
            re_laplacian: default_re_l(),
            ppe_source: PpeSource::default(),
            pressure_gradient: GradientForm::default(),
            velocity_gradient: GradientForm::default(),
            viscous_splitting: ViscousSplitting::default(),
            gamma: default_gamma(),
            compressibility: default_alpha(),
            surface_threshold: None,
            surface_ramp: None,
            ppe_tolerance: default_tol(),
            viscosity_tolerance: default_tol(),
            wall_layers: default_wall_layers(),
            dummy_layers: default_wall_layers(),
            collision_distance: default_collision(),
            restitution: default_restitution(),
            max_particles: default_max_particles(),
            particle_shifting: default_shifting(),
            smooth_strain_rate: default_true(),
            sleep_speed: 0.0,
            sleep_steps: default_sleep_steps(),
        }
    }
}

impl Scene {
    /// Parse and validate a TOML scene.
    pub fn from_toml_str(text: &str) -> Result<Scene, SceneError> {
        let scene: Scene = toml::from_str(text).map_err(|e| SceneError::Parse(e.to_string()))?;
        scene.validate()?;
        Ok(scene)
    }

    /// A built-in scene by name (`lflow`, `dam-break`, ...).
    pub fn builtin(name: &str) -> Option<Scene> {
        let text = builtin_text(name)?;
        // Built-ins are tested to parse; a failure here is a bug, reported as None.
        Scene::from_toml_str(text).ok()
    }

    /// A built-in name or a path to a TOML file.
    pub fn load(name_or_path: &str) -> Result<Scene, SceneError> {
        if let Some(text) = builtin_text(name_or_path) {
            return Scene::from_toml_str(text);
        }
        let text = read_bounded(name_or_path, MAX_SCENE_FILE_BYTES)
            .map_err(|e| SceneError::Unknown(name_or_path.to_string(), e))?;
        Scene::from_toml_str(&text)
    }

    /// Serialize back to TOML (used to write the scene a run actually used).
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Volume represented by one particle (m3): l0^3 in 3D, l0^2 x width in 2D.
    pub fn particle_volume(&self) -> f64 {
        let l0 = self.particle_spacing;
        if self.dimension == 2 {
            l0 * l0 * self.out_of_plane_width
        } else {
            l0 * l0 * l0
        }
    }

    /// The largest pour rate (m3/s) the inlet accepts: [`limits::MAX_INFLOW_SPEED`]
    /// through the nozzle's lattice cross-section (the sites across its width
    /// times l0, squared in 3D; times the out-of-plane width in 2D). `None`
    /// without an inlet.
    ///
    /// [`limits::MAX_INFLOW_SPEED`]: crate::limits::MAX_INFLOW_SPEED
    pub fn max_pour_rate(&self) -> Option<f64> {
        let inlet = self.inlet.as_ref()?;
        let l0 = self.particle_spacing;
        let across = inlet.sites_across(l0) as f64 * l0;
        let area = if self.dimension == 2 {
            across * self.out_of_plane_width
        } else {
            across * across
        };
        Some(crate::limits::MAX_INFLOW_SPEED * area)
    }

    /// Re-validate after a change made through the API (e.g. a new spacing).
    pub fn validate(&self) -> Result<(), SceneError> {
        validate::validate(self)
    }

    /// Index of the "up" axis: the one gravity points most strongly against
    /// (the last axis when gravity is zero).
    pub fn up_axis(&self) -> usize {
        let d = self.dimension;
        let (k, g) = self
            .gravity
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, g)| (k, *g))
            .unwrap_or((d.saturating_sub(1), 0.0));
        if g < 0.0 {
            k
        } else {
            d.saturating_sub(1)
        }
    }

    /// The surface threshold beta_s in force (0.97 in 2D, 0.98 in 3D unless set).
    pub fn surface_threshold(&self) -> f64 {
        self.solver
            .surface_threshold
            .unwrap_or(if self.dimension == 3 { 0.98 } else { 0.97 })
    }
}
