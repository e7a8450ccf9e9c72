//! The MPS step pipeline for dimension D (the seed's flow chart, physics.md 1):
//! viscous prediction (implicit) -> number density -> PPE -> correction ->
//! collision guard -> observers. One neighbour list per step serves every operator.

use std::mem::take;
use std::sync::OnceLock;

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::energy::{self, EnergyBudget, PhaseEnergies};
use crate::error::SimError;
use crate::inlet::Inlet;
use crate::kernel::Kernel;
use crate::limits::MAX_FIXED_STEP_COURANT;
use crate::linalg::{MultiSystem, SolveStats, System};
use crate::multigrid::Smoother;
use crate::neighbors::{build_list, Grid, GroupCells, NeighborList};
use crate::observe::{Clusters, Observables, Observer};
use crate::par;
use crate::particles::{Particles, NO_GATE};
use crate::pressure::{self, PpeParams};
use crate::rheology::Rheology;
use crate::scene::{Material, ObserveSpec, Scene, SolverSpec, TimeControl};
use crate::setup;
use crate::shifting;
use crate::sleep::{self, Awake, Sleep, SleepParams};
use crate::solid_cells::SolidCells;
use crate::viscosity;

mod collision;
mod lists;
mod snapshot;

pub use lists::PREDICTED_FILTER_SKIN;
use lists::{largest_norm, sort_fluid, sort_walls};

/// PPE systems with at least this many rows are preconditioned by aggregation
/// multigrid (`multigrid.rs`), smaller ones by block IC(0). Measured on the 2D dam
/// break (issue 7, docs/BENCH.md): multigrid takes 7.5 instead of 25 iterations at
/// 3e3 particles and wins from there on; at 1.3e3 (lflow) IC(0) is still cheaper.
/// `usize::MAX` switches multigrid off.
pub const PPE_MULTIGRID_MIN_ROWS: usize = 2048;

/// The PPE multigrid's smoother in D dimensions: Gauss-Seidel sweeps in 2D,
/// block IC(0) in 3D, where the sweeps were slower (`multigrid::Smoother`).
pub fn ppe_multigrid_smoother(d: usize) -> Smoother {
    if d >= 3 {
        Smoother::IncompleteCholesky
    } else {
        Smoother::GaussSeidel
    }
}

/// Wall-clock split of the last step's phases (s), for benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PhaseTimes {
    pub neighbors: f64,
    pub viscosity: f64,
    pub ppe_assembly_and_solve: f64,
    pub rest: f64,
}

pub struct Solver<const D: usize> {
    kernel: Kernel,
    material: Material,
    rheology: Rheology,
    gravity: SVector<f64, D>,
    time_ctl: TimeControl,
    spec: SolverSpec,
    observe_spec: ObserveSpec,
    particle_volume: f64,
    surface_threshold: f64,
    domain_lo: SVector<f64, D>,
    domain_hi: SVector<f64, D>,
    tracer_ids: Vec<u32>,

    p: Particles<D>,
    time: f64,
    steps: u64,
    dt: f64,
    gate_times: Vec<f64>,
    gate_open: Vec<bool>,
    inlet: Option<Inlet<D>>,
    observer: Observer,
    /// Union-find of the main-body detection (`observe`), kept over steps.
    clusters: Clusters,
    escaped: usize,
    /// Fluid steps into a wall that [`SolidCells::keep_out`] turned back.
    blocked: u64,
    obs: Observables,
    /// The cells fluid must not enter (`solid_cells`).
    solid: SolidCells<D>,
    /// The mechanical energy budget (`observe.energy_budget`; the `energy` module).
    budget: Option<EnergyBudget>,

    grid: Grid<D>,
    cells: GroupCells,
    walls_sorted: bool,
    nbr: NeighborList,
    /// Reuse of `nbr` over steps (a Verlet list; issue 7): the skin the list
    /// was built with (its cutoff less the larger effective radius) and an
    /// upper bound of how far any fluid particle has moved since (the sum of
    /// each step's largest displacement).
    nbr_skin: f64,
    nbr_drift: f64,
    /// Neighbour-list builds so far (the other steps kept the list).
    nbr_builds: u64,
    /// The next step builds a fresh list: set when particles were added (the
    /// inlet) and by [`Solver::state_bytes`], so that a run restored from that
    /// snapshot (which builds one) and the original stay bit-identical.
    /// Removals (a gate, an escape) rebuild through `walls_sorted` and the
    /// escape count.
    nbr_rebuild: std::sync::atomic::AtomicBool,
    /// The pairs of `nbr` within re_n, which the re_n operators (gradients,
    /// strain rate, number density) walk: at the current positions when the
    /// viscous prediction needs them (a yield stress's strain rates, the
    /// incremental split's gradient; [`Solver::filter_at_positions`]), then
    /// (rebuilt in the same buffers) within re_n + [`PREDICTED_FILTER_SKIN`]
    /// at x*. Nothing reads the first after the second is built, so one
    /// buffer serves both.
    nbr_n: NeighborList,
    /// How far any fluid particle has moved since `nbr_n` was filtered (an
    /// upper bound: the sum of the largest displacement of each change);
    /// None when `nbr_n` was filtered at positions no longer tracked (the
    /// last step's). While it is small enough, the collision guard and the
    /// shift walk `nbr_n` instead of `nbr` ([`Solver::list_within`]).
    nbr_n_moved: Option<f64>,
    /// Per-chunk bit masks of `NeighborList::filter_within`.
    filter_scratch: Vec<Vec<u64>>,
    x_star: Vec<SVector<f64, D>>,
    u_star: Vec<SVector<f64, D>>,
    /// Pressure gradient of the correction; `collide` borrows the buffer for
    /// its velocity changes (never needed at once).
    grad: Vec<SVector<f64, D>>,
    /// Acceleration the pressure is taken to supply in the viscous step
    /// (`viscosity::implicit_predict`).
    pressure_accel: Vec<SVector<f64, D>>,
    n_star: Vec<f64>,
    surface: Vec<bool>,
    strain_raw: Vec<SMatrix<f64, D, D>>,
    gdot_smooth: Vec<f64>,
    /// Distance of each fluid particle from the nearest solid surface (m).
    wall_gap: Vec<f64>,
    /// `p.shear_rate` holds the rates the last step measured at its start
    /// (they set its viscosity and unyielded flags): the rheology needs them
    /// ([`Rheology::needs_shear_rate`]). When false the steps skip them and
    /// [`Solver::shear_rates`] measures them on demand.
    shear_rates_stepped: bool,
    /// The rates [`Solver::shear_rates`] measured on demand at the current
    /// state; emptied whenever the state may change (a step, a restore).
    shear_on_demand: OnceLock<Vec<f64>>,
    /// The viscous and the PPE systems; between steps the PPE holds the
    /// matrix and factor buffers that both use in turn.
    visc_sys: MultiSystem<D>,
    ppe_sys: System,
    /// Work buffers of the sleeping particles (`sleep`; off by default).
    sleep: Sleep,
    pub phase_times: PhaseTimes,
}

fn vec_of<const D: usize>(v: &[f64]) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|k, _| v.get(k).copied().unwrap_or(0.0))
}

fn to3<const D: usize>(v: &SVector<f64, D>) -> [f64; 3] {
    let mut o = [0.0; 3];
    for k in 0..D.min(3) {
        o[k] = v[k];
    }
    o
}

impl<const D: usize> Solver<D> {
    pub fn new(scene: &Scene) -> Result<Self, SimError> {
        let built = setup::build::<D>(scene)?;
        let l0 = scene.particle_spacing;
        let kernel = Kernel::new(
            D,
            l0,
            scene.solver.re_number_density,
            scene.solver.re_laplacian,
        );
        let cell = kernel.re_n.max(kernel.re_l) + 0.6 * l0;
        let grid = Grid::new(built.domain_lo, built.domain_hi, cell);
        let particle_volume = scene.particle_volume();
        let inlet = scene
            .inlet
            .as_ref()
            .map(|s| Inlet::new(s, l0, particle_volume));
        let mut solver = Solver {
            kernel,
            material: scene.material.clone(),
            rheology: Rheology::of(&scene.material),
            gravity: vec_of(&scene.gravity),
            time_ctl: scene.time.clone(),
            spec: scene.solver.clone(),
            observe_spec: scene.observe.clone(),
            particle_volume,
            surface_threshold: scene.surface_threshold(),
            domain_lo: built.domain_lo,
            domain_hi: built.domain_hi,
            tracer_ids: built.tracer_ids,
            p: {
                // setup pushed them one by one: drop the doubling's spare room
                let mut p = built.particles;
                p.shrink_to_fit();
                p
            },
            time: 0.0,
            steps: 0,
            dt: 0.0,
            gate_open: vec![false; built.gate_open_times.len()],
            gate_times: built.gate_open_times,
            inlet,
            observer: Observer::new(scene.observe.arrival_distances.len()),
            clusters: Clusters::default(),
            escaped: 0,
            blocked: 0,
            obs: Observables::default(),
            solid: built.solid,
            budget: scene.observe.energy_budget.then(EnergyBudget::default),
            grid,
            cells: GroupCells::default(),
            walls_sorted: false,
            nbr: NeighborList::default(),
            nbr_skin: 0.0,
            nbr_drift: f64::INFINITY,
            nbr_builds: 0,
            nbr_rebuild: std::sync::atomic::AtomicBool::new(true),
            nbr_n: NeighborList::default(),
            nbr_n_moved: None,
            filter_scratch: Vec::new(),
            x_star: Vec::new(),
            u_star: Vec::new(),
            grad: Vec::new(),
            pressure_accel: Vec::new(),
            n_star: Vec::new(),
            surface: Vec::new(),
            strain_raw: Vec::new(),
            gdot_smooth: Vec::new(),
            wall_gap: Vec::new(),
            shear_rates_stepped: false,
            shear_on_demand: OnceLock::new(),
            visc_sys: MultiSystem::with_incomplete_cholesky(),
            ppe_sys: {
                let mut s = System::with_incomplete_cholesky();
                s.cg.multigrid_min_rows = PPE_MULTIGRID_MIN_ROWS;
                s.cg.multigrid_smoother = ppe_multigrid_smoother(D);
                s
            },
            sleep: Sleep::default(),
            phase_times: PhaseTimes::default(),
        };
        solver.open_due_gates();
        solver.prepare_neighbors(0.0, None);
        solver.rheology_inputs();
        solver.observe();
        if solver.budget.is_some() {
            solver.budget = Some(EnergyBudget {
                potential_energy_j: solver.potential_now(),
                ..Default::default()
            });
        }
        solver.record_tracers();
        Ok(solver)
    }

    pub fn time(&self) -> f64 {
        self.time
    }

    /// Heap bytes of every per-particle buffer (capacities), by name (issue 7:
    /// memory per particle). Allocator overhead and transient buffers of a
    /// step are not included.
    pub fn memory_breakdown(&self) -> Vec<(String, usize)> {
        use crate::mem::vec_bytes;
        let (state, derived) = self.p.heap_bytes();
        let mut out: Vec<(String, usize)> = vec![
            ("particles: state".into(), state),
            ("particles: derived".into(), derived),
            (
                "grid cells".into(),
                [&self.cells.dummy, &self.cells.wall, &self.cells.fluid]
                    .iter()
                    .map(|c| vec_bytes(&c.start))
                    .sum(),
            ),
            ("nbr (full list)".into(), self.nbr.heap_bytes()),
            (
                "nbr_n (re_n at x, re_n + skin at x*)".into(),
                self.nbr_n.heap_bytes(),
            ),
            (
                "filter_scratch".into(),
                crate::mem::vec_bytes_with(&self.filter_scratch, vec_bytes),
            ),
            ("x_star".into(), vec_bytes(&self.x_star)),
            ("u_star".into(), vec_bytes(&self.u_star)),
            ("grad (and collide's dv)".into(), vec_bytes(&self.grad)),
            ("pressure_accel".into(), vec_bytes(&self.pressure_accel)),
            ("n_star".into(), vec_bytes(&self.n_star)),
            ("surface".into(), vec_bytes(&self.surface)),
            ("strain_raw".into(), vec_bytes(&self.strain_raw)),
            ("gdot_smooth".into(), vec_bytes(&self.gdot_smooth)),
            ("wall_gap".into(), vec_bytes(&self.wall_gap)),
            (
                "sleep (unknown map, scratch)".into(),
                self.sleep.heap_bytes(),
            ),
            ("solid cells".into(), self.solid.heap_bytes()),
            ("main-body union-find".into(), self.clusters.heap_bytes()),
        ];
        for (k, v) in self.visc_sys.heap_bytes() {
            out.push((format!("viscous: {k}"), v));
        }
        for (k, v) in self.ppe_sys.heap_bytes() {
            out.push((format!("ppe: {k}"), v));
        }
        out.push((
            "ppe: multigrid level 0 (of the above)".into(),
            self.ppe_sys.cg.mg_level0_bytes(),
        ));
        out
    }

    /// Make the next step build a fresh neighbour list instead of keeping the
    /// last one (benchmarks time a step that cannot keep it); the results
    /// differ only in the order of sums.
    pub fn rebuild_neighbors_next_step(&self) {
        self.nbr_rebuild
            .store(true, std::sync::atomic::Ordering::Relaxed);
    }

    /// How many times the neighbour list has been built (at construction, at
    /// a restore, and at the steps that could not keep the last one).
    pub fn neighbor_builds(&self) -> u64 {
        self.nbr_builds
    }

    pub fn kernel(&self) -> &Kernel {
        &self.kernel
    }

    pub fn particles(&self) -> &Particles<D> {
        &self.p
    }

    pub fn set_rheology(&mut self, r: Rheology) {
        self.rheology = r;
        self.material.yield_stress = r.yield_stress;
        self.material.plastic_viscosity = r.plastic_viscosity;
        self.material.beta = r.beta;
    }

    pub fn set_density(&mut self, rho: f64) {
        self.material.density = rho;
    }

    pub fn set_pour_rate(&mut self, q: f64) -> Result<(), SimError> {
        match &mut self.inlet {
            Some(inlet) => {
                inlet.override_rate = Some(q);
                Ok(())
            }
            None if q == 0.0 => Ok(()),
            None => Err(SimError::invalid(
                "pour_rate",
                "this scene has no inlet ([inlet] in the scene file); only 0 is accepted",
            )),
        }
    }

    pub fn pour_rate(&self) -> f64 {
        self.inlet
            .as_ref()
            .map(|i| i.rate(self.time))
            .unwrap_or(0.0)
    }

    /// Largest fluid speed.
    fn fluid_vmax(&self) -> f64 {
        let fs = self.p.fluid_start();
        par::max(self.p.n_fluid(), |f| self.p.vel[fs + f].norm())
    }

    /// Refuse a fixed step (`time.dt`) that would carry the fastest particle
    /// more than [`MAX_FIXED_STEP_COURANT`] spacings, before anything changes.
    /// Found on `lflow` with `time.dt` = 0.02 s: no error, 211 of 432
    /// particles through the walls in 2 s (5e-3 s held: 0 lost, 0.3228 m).
    fn check_fixed_step(&self, dt: f64, vmax: f64) -> Result<(), SimError> {
        let courant = vmax * dt / self.kernel.l0;
        if courant <= MAX_FIXED_STEP_COURANT {
            return Ok(());
        }
        Err(SimError::invalid(
            "time.dt",
            format!(
                "{} s carries the fastest particle ({vmax:.3} m/s) {courant:.2} spacings in one step; \
                 a fixed step must keep u_max dt / l0 <= {MAX_FIXED_STEP_COURANT}: lower it, or drop it for the adaptive step",
                crate::limits::number(dt),
            ),
        ))
    }

    /// Time step the adaptive rule (or the scene's fixed dt) asks for, given the
    /// largest fluid speed `vmax`.
    fn natural_dt_for(&self, vmax: f64) -> f64 {
        if let Some(dt) = self.time_ctl.dt {
            return dt;
        }
        let inflow = self
            .inlet
            .as_ref()
            .map(|i| i.inflow_speed(i.rate(self.time), self.kernel.l0))
            .unwrap_or(0.0);
        let v = vmax.max(inflow);
        let dt = if v > 0.0 {
            self.time_ctl.courant * self.kernel.l0 / v
        } else {
            self.time_ctl.max_dt
        };
        dt.min(self.time_ctl.max_dt).min(self.gravity_wave_dt())
    }

    /// Step limit `C_w l0 / sqrt(g H)` of the gravity-wave Courant number, with H the
    /// extent of the fluid along gravity (plus one spacing). Found by measurement:
    /// water at rest in a 0.48 m tank ran at dt = 2e-3 s with l0 = 12 mm
    /// (C_w = 0.37) and with a 0.12 m depth at 8 mm (0.27), but blew up within
    /// 0.5 s with 0.48 m at 8 mm and dt = 1.5e-3 s (0.41); 1e-3 s (0.27) held.
    fn gravity_wave_dt(&self) -> f64 {
        let cw = self.time_ctl.wave_courant;
        let g = self.gravity.norm();
        let nf = self.p.n_fluid();
        if cw <= 0.0 || g <= 0.0 || nf == 0 {
            return f64::INFINITY;
        }
        let fs = self.p.fluid_start();
        let down = self.gravity / g;
        // highest and lowest point along gravity, in one pass
        let (top, bottom) = par::max2(nf, |f| {
            let h = self.p.pos[fs + f].dot(&down);
            (-h, h)
        });
        let depth = (top + bottom).max(0.0) + self.kernel.l0;
        cw * self.kernel.l0 / (g * depth).sqrt()
    }

    /// Advance to time t (the last step shortened to land on it).
    pub fn advance_to(&mut self, t: f64) -> Result<usize, SimError> {
        let mut n = 0;
        // Steps shorter than this are merged into the previous one.
        let eps = 1e-12 * t.abs().max(1.0);
        while self.time < t - eps {
            let remaining = t - self.time;
            let vmax = self.fluid_vmax();
            let natural = self.natural_dt_for(vmax);
            // Spread what is left evenly over the steps still needed: a step much
            // shorter than its neighbours shifts the PPE's balance against gravity
            // (the predicted positions fall by dt^2 g) and kicks a resting body by
            // mm/s, so no sliver is left for the last step.
            let steps_left = (remaining / natural * (1.0 - 1e-9)).ceil().max(1.0);
            let limit = remaining / steps_left;
            self.step_with(limit, vmax, natural)?;
            n += 1;
        }
        if (self.time - t).abs() <= eps {
            self.time = t;
            self.obs.time_s = t;
        }
        Ok(n)
    }

    fn open_due_gates(&mut self) -> bool {
        let mut changed = false;
        for g in 0..self.gate_times.len() {
            if !self.gate_open[g] && self.gate_times[g] <= self.time {
                self.gate_open[g] = true;
                changed = true;
            }
        }
        if changed {
            let open = self.gate_open.clone();
            let gate = self.p.gate.clone();
            self.p
                .retain(|i| gate[i] == NO_GATE || !open[gate[i] as usize]);
            self.walls_sorted = false;
            // the body lost a support: nothing sleeps through that
            sleep::wake_all(&mut self.p);
        }
        changed
    }

    /// Effective viscosity and unyielded flag from the stored shear rates.
    fn update_rheology_fields(&mut self) {
        let nf = self.p.n_fluid();
        let fs = self.p.fluid_start();
        let r = self.rheology;
        let gdot = &self.p.shear_rate[fs..];
        let d = &mut self.p.derived;
        d.viscosity.resize(nf, 0.0);
        d.unyielded.resize(nf, false);
        par::fill(&mut d.viscosity, |f| r.effective_viscosity(gdot[f]));
        par::fill(&mut d.unyielded, |f| r.is_unyielded(gdot[f]));
    }

    /// What the viscous step needs of the current state besides the
    /// velocities: the wall distances, and the effective viscosity and
    /// unyielded flags. The shear rates that set those are measured only when
    /// the rheology depends on them ([`Rheology::needs_shear_rate`]: a yield
    /// stress); without, every viscosity is the plastic one, nothing is
    /// unyielded (so nothing sleeps), and the rates are left to
    /// [`Solver::shear_rates`].
    fn rheology_inputs(&mut self) {
        self.shear_on_demand = OnceLock::new();
        self.shear_rates_stepped = self.rheology.needs_shear_rate();
        if self.shear_rates_stepped {
            self.measure_shear_rates();
        } else {
            viscosity::wall_distances(&self.p, &self.nbr, &mut self.wall_gap);
        }
        self.update_rheology_fields();
    }

    /// Equivalent shear rate gdot (1/s) of every fluid particle,
    /// fluid-indexed (the order of [`Solver::particles`]).
    ///
    /// With a rheology that depends on it (a yield stress): the rates that
    /// set the last step's effective viscosity and unyielded flags, measured
    /// at the start of that step, one step behind the positions and
    /// velocities. Without (Newtonian): the steps do not measure them, so they
    /// are measured here, on the first call after a step, at the current
    /// positions and velocities (those of the particles a reader gets with
    /// them), equal to what [`Solver::measure_shear_rates`] gives there up to
    /// the order of the sums. A particle with no neighbours within re_n (one
    /// that has left the domain, which the next step drops) reads 0. Kept
    /// until the state changes. Costs one pass over the neighbour list.
    pub fn shear_rates(&self) -> &[f64] {
        if self.shear_rates_stepped {
            &self.p.shear_rate[self.p.fluid_start()..]
        } else {
            self.shear_on_demand
                .get_or_init(|| self.measure_shear_rates_now())
        }
    }

    /// [`Solver::measure_shear_rates`] at the current state, without changing
    /// the solver. Between steps the neighbour list holds every pair within
    /// the effective radii at the current positions (its skin covers the last
    /// step's motion, `prepare_neighbors`), and the operators skip the pairs
    /// beyond re_n by their zero weight, so they walk it directly instead of
    /// its re_n filter (built at the predicted positions).
    ///
    /// When the list does not cover the particles (the inlet added some at
    /// the end of the step, or a refused step removed gate walls), a sorted
    /// copy of the particles gets a list of its own, as the next step's build
    /// would give, and the rates go back to the solver's order.
    fn measure_shear_rates_now(&self) -> Vec<f64> {
        let (mut gaps, mut raw, mut rates) = (Vec::new(), Vec::new(), Vec::new());
        let (k, spec, grid) = (&self.kernel, &self.spec, &self.grid);
        let rows = self.p.len() - self.p.n_dummy;
        if self.walls_sorted && self.nbr.rows() == rows {
            let (p, nbr) = (&self.p, &self.nbr);
            measure_rates(k, spec, p, nbr, nbr, &mut gaps, &mut raw, &mut rates);
            return rates;
        }
        let mut q = self.p.clone();
        let mut cells = self.cells.clone();
        if !self.walls_sorted {
            sort_walls(grid, &mut q, &mut cells);
        }
        let perm = sort_fluid(grid, &mut q, &mut cells);
        // the cutoff of a build at rest
        let list = build_list(grid, &cells, &q, &q.pos, self.list_cutoff(0.0));
        measure_rates(k, spec, &q, &list, &list, &mut gaps, &mut raw, &mut rates);
        let mut out = vec![0.0; rates.len()];
        for (sorted, &orig) in perm.iter().enumerate() {
            out[orig as usize] = rates[sorted];
        }
        out
    }

    /// Shear rates of the current velocities (smoothed when asked), stored per particle.
    fn measure_shear_rates(&mut self) {
        self.filter_at_positions();
        let mut rates = std::mem::take(&mut self.gdot_smooth);
        measure_rates(
            &self.kernel,
            &self.spec,
            &self.p,
            &self.nbr,
            &self.nbr_n,
            &mut self.wall_gap,
            &mut self.strain_raw,
            &mut rates,
        );
        let fs = self.p.fluid_start();
        self.p.shear_rate[fs..].copy_from_slice(&rates);
        self.gdot_smooth = rates;
    }

    /// The acceleration the pressure is taken to supply in the viscous step
    /// (`viscosity` module doc): incremental, `grad p^n / rho` of the current
    /// pressure at the current positions; gravity-after, `g` (the weight taken
    /// as balanced, so nothing but the old velocity goes through the solve).
    /// `split`: the one this step takes ([`Solver::viscous_split`]).
    fn pressure_acceleration(&mut self, split: crate::scene::ViscousSplitting) {
        match split {
            crate::scene::ViscousSplitting::GravityAfter => {
                self.pressure_accel.clear();
                self.pressure_accel.resize(self.p.n_fluid(), self.gravity);
            }
            crate::scene::ViscousSplitting::Incremental => {
                self.filter_at_positions();
                pressure::gradient(
                    &self.kernel,
                    &self.p,
                    &self.nbr_n,
                    &self.p.pos,
                    self.spec.pressure_gradient == crate::scene::GradientForm::Corrected,
                    &mut self.pressure_accel,
                );
                let inv_rho = 1.0 / self.material.density;
                for a in &mut self.pressure_accel {
                    *a *= inv_rho;
                }
            }
        }
    }

    /// The split this step's viscous prediction takes: the scene's
    /// (`solver.viscous_splitting`), whose incremental form needs the
    /// pressure gradient at the current positions (a gradient pass over the
    /// list: 3.1 % of the instructions of a 1e4 water step, about 2 % of its
    /// wall time), unless the split does not matter: when the explicit
    /// update will serve ([`viscosity::explicit_may_suffice`], no sleepers):
    /// the two splits then differ by `M (g - grad p / rho) dt` with
    /// `M = A - I`, `||M|| <= 2 max(A_ii - 1)`, at most 3e-3 of the step's
    /// velocity change at the explicit bound and 3e-5 of it on the 14.6 mm
    /// dam break (m = 1.3e-5 there, growing as 1/l0;
    /// `tests::the_split_is_chosen_by_the_viscous_update_and_differs_within_its_bound`):
    /// gravity-after's error is of the order of the diffusion number (the
    /// `viscosity` module doc), negligible here, so it is taken and the
    /// gradient skipped (issue 7: model only what the scene needs).
    /// Measured on the finest validation dam break, over four spacings one
    /// ulp apart: 14.33-14.60 % against 14.20-14.58 % (docs/BENCH.md,
    /// eighteenth session). Should the explicit update then fail its row
    /// bound, the implicit solve takes the gravity-after split for that step.
    fn viscous_split(&self, dt: f64) -> crate::scene::ViscousSplitting {
        let explicit = self.sleep.unknowns().is_none()
            && viscosity::explicit_may_suffice(
                &self.kernel,
                viscosity::max_viscosity(&self.p.derived.viscosity),
                self.material.density,
                dt,
                self.spec.viscosity_tolerance,
            );
        if explicit {
            crate::scene::ViscousSplitting::GravityAfter
        } else {
            self.spec.viscous_splitting
        }
    }

    /// One step of at most `limit` seconds.
    pub fn step(&mut self, limit: f64) -> Result<(), SimError> {
        // one speed scan serves the time step and the neighbour skin
        let vmax = self.fluid_vmax();
        let natural = self.natural_dt_for(vmax);
        self.step_with(limit, vmax, natural)
    }

    /// [`Solver::step`] with the largest fluid speed and the natural step already
    /// measured on the current state (opening a gate removes walls only, so
    /// neither changes before the step uses them).
    fn step_with(&mut self, limit: f64, vmax: f64, natural: f64) -> Result<(), SimError> {
        let stepped = self.step_unchecked(limit, vmax, natural);
        if stepped.is_err() {
            // a refused step leaves the particles where they were, not where
            // `nbr_n`'s tracked motion had reached
            self.nbr_n_moved = None;
        }
        stepped
    }

    /// [`Solver::step_with`] without its clean-up of a refused step.
    fn step_unchecked(&mut self, limit: f64, vmax: f64, natural: f64) -> Result<(), SimError> {
        let t0 = std::time::Instant::now();
        if let Some(fixed) = self.time_ctl.dt {
            self.check_fixed_step(fixed.min(limit), vmax)?;
        }
        // whatever becomes of the step, the state may change from here
        self.shear_on_demand = OnceLock::new();
        self.open_due_gates();
        let dt = natural.min(limit);
        if dt.is_nan() || dt <= 0.0 || !dt.is_finite() {
            return Err(SimError::Diverged {
                time: self.time,
                reason: format!("time step is {dt}"),
            });
        }
        // The energy budget's marks: the fluid's mechanical energy before
        // and after each phase, in the order of `PhaseEnergies` (all 0 while
        // the budget is off).
        let mut e = [0.0; 10];
        e[0] = self.budget_energy(&self.p.vel[self.p.fluid_start()..], &self.p.pos);
        self.prepare_neighbors(dt, Some(vmax));
        e[1] = self.budget_energy(&self.p.vel[self.p.fluid_start()..], &self.p.pos);
        let sleep_prm = SleepParams::of(
            &self.spec,
            &self.kernel,
            &self.rheology,
            self.material.density,
        );
        self.sleep.save(sleep_prm.as_ref(), &self.p);
        self.sleep.wake(sleep_prm.as_ref(), &mut self.p, &self.nbr);
        let t1 = std::time::Instant::now();

        let fs = self.p.fluid_start();
        let nf = self.p.n_fluid();
        let rho = self.material.density;

        // 1. rheology and implicit viscous prediction
        self.rheology_inputs();
        self.sleep
            .settle(sleep_prm.as_ref(), &mut self.p, &self.nbr);
        self.pressure_acceleration(self.viscous_split(dt));
        // The viscous system borrows the PPE's matrix and factor buffers for
        // its solve and hands them back: one set serves both systems.
        self.visc_sys.swap_storage(&mut self.ppe_sys);
        let (mut sys, mut u_star) = (take(&mut self.visc_sys), take(&mut self.u_star));
        let visc_stats = self.viscous_predict(
            dt,
            &self.pressure_accel,
            self.sleep.unknowns(),
            self.spec.viscosity_tolerance,
            &mut sys,
            &mut u_star,
        );
        (self.visc_sys, self.u_star) = (sys, u_star);
        self.visc_sys.swap_storage(&mut self.ppe_sys);
        let t2 = std::time::Instant::now();

        // 2. predicted positions
        self.x_star.clear();
        self.x_star.extend_from_slice(&self.p.pos);
        for f in 0..nf {
            self.x_star[fs + f] += self.u_star[f] * dt;
        }

        e[2] = self.budget_energy(&self.u_star, &self.x_star);
        self.collide_and_filter(dt);
        e[3] = self.budget_energy(&self.u_star, &self.x_star);

        // 3. number density and PPE at x*
        pressure::number_density(
            &self.kernel,
            &self.p,
            &self.nbr_n,
            &self.x_star,
            &mut self.n_star,
        );
        let prm = PpeParams {
            density: rho,
            dt,
            dt_ref: natural,
            gamma: self.spec.gamma,
            alpha: self.spec.compressibility,
            source: self.spec.ppe_source,
            surface_threshold: self.surface_threshold,
            surface_ramp: self.spec.surface_ramp,
            tol: self.spec.ppe_tolerance,
            max_iter: 5000,
        };
        let ppe_stats = pressure::solve(
            &self.kernel,
            &mut self.p,
            &self.nbr,
            &self.nbr_n,
            &self.x_star,
            &self.u_star,
            &self.n_star,
            &mut self.surface,
            &|x| self.solid.is_thin(x),
            &prm,
            &mut self.ppe_sys,
        );
        let t3 = std::time::Instant::now();

        // 4. correction
        pressure::gradient(
            &self.kernel,
            &self.p,
            &self.nbr_n,
            &self.x_star,
            self.spec.pressure_gradient == crate::scene::GradientForm::Corrected,
            &mut self.grad,
        );
        self.sleep.screen_correction(
            sleep_prm.as_ref(),
            &mut self.p,
            &self.grad,
            &self.nbr,
            &self.x_star,
            &self.gravity,
            rho,
        );
        // The corrected state is built in (x*, u*) and copied into the
        // particles only when finite: a refused step leaves them as they were.
        for f in 0..nf {
            let du = -self.grad[f] * (dt / rho);
            self.u_star[f] += du;
            self.x_star[fs + f] += du * dt;
        }
        self.nbr_n_moved_by(largest_norm(&self.grad) * (dt * dt / rho));

        e[4] = self.budget_energy(&self.u_star, &self.x_star);

        // 5. collision guard
        self.collide(dt);
        e[5] = self.budget_energy(&self.u_star, &self.x_star);

        // 5b. particle shifting (the `shifting` module), on the corrected state
        if self.spec.particle_shifting > 0.0 {
            self.shift(dt);
        }

        e[6] = self.budget_energy(&self.u_star, &self.x_star);

        // 5c. no fluid centre inside a wall or a closed gate
        self.keep_out_of_walls();
        e[7] = self.budget_energy(&self.u_star, &self.x_star);

        // 6. divergence check: refuse the step, keep the previous state
        let finite = |v: &SVector<f64, D>| v.iter().all(|c| c.is_finite());
        if !(self.u_star.iter().all(finite) && self.x_star[fs..].iter().all(finite)) {
            self.sleep.restore(&mut self.p);
            return Err(SimError::Diverged {
                time: self.time,
                reason: "a particle position or velocity became non-finite".into(),
            });
        }
        if self.sleep.active {
            // held particles go back to where they were: not tracked
            self.nbr_n_moved = None;
        }
        self.sleep.hold(&self.p, &mut self.u_star, &mut self.x_star);
        e[8] = self.budget_energy(&self.u_star, &self.x_star);
        let moved = par::max(nf, |f| (self.x_star[fs + f] - self.p.pos[fs + f]).norm());
        self.nbr_drift += moved;
        self.p.pos[fs..].copy_from_slice(&self.x_star[fs..]);
        self.p.vel[fs..].copy_from_slice(&self.u_star);

        self.time += dt;
        self.steps += 1;
        self.dt = dt;

        // 7. inlet
        if self.inlet.is_some() {
            self.emit(dt);
        }
        self.obs.ppe_iterations = ppe_stats.iterations;
        self.obs.ppe_converged = ppe_stats.converged;
        self.obs.viscosity_iterations = visc_stats.iterations;
        self.observe();
        if self.budget.is_some() {
            // the step's end: the kinetic energy is the one just observed
            let potential = self.potential_now();
            e[9] = self.obs.kinetic_energy_j + potential;
            self.record_budget(&e, potential);
        }
        self.record_tracers();
        let t4 = std::time::Instant::now();
        self.phase_times = PhaseTimes {
            neighbors: (t1 - t0).as_secs_f64(),
            viscosity: (t2 - t1).as_secs_f64(),
            ppe_assembly_and_solve: (t3 - t2).as_secs_f64(),
            rest: (t4 - t3).as_secs_f64(),
        };
        Ok(())
    }

    /// Moves the corrected positions x* by the shifts of the `shifting`
    /// module (scale `|u| dt` of each particle's corrected velocity, 0 for an
    /// unyielded particle: a plug moves rigidly), with the free-surface flags
    /// of this step's PPE.
    fn shift(&mut self, dt: f64) {
        let fs = self.p.fluid_start();
        let nf = self.p.n_fluid();
        let first = self.p.n_dummy;
        let surface = &self.surface;
        let u_star = &self.u_star;
        let unyielded = &self.p.derived.unyielded;
        // `grad` is free here: the correction has been applied
        let mut shift = std::mem::take(&mut self.grad);
        shifting::displacements(
            &self.kernel,
            self.list_within(self.kernel.re_n),
            &self.x_star,
            |f| {
                if unyielded.get(f).copied().unwrap_or(false) {
                    0.0
                } else {
                    u_star[f].norm() * dt
                }
            },
            nf,
            fs,
            |f| surface.get(fs + f - first).copied().unwrap_or(true),
            self.spec.particle_shifting,
            &mut shift,
        );
        for (x, d) in self.x_star[fs..].iter_mut().zip(&shift) {
            *x += d;
        }
        self.nbr_n_moved_by(largest_norm(&shift));
        self.grad = shift;
    }

    fn emit(&mut self, dt: f64) {
        let l0 = self.kernel.l0;
        let fs = self.p.fluid_start();
        let pos = &self.p.pos[fs..];
        let min2 = (0.9 * l0) * (0.9 * l0);
        let occupied = |x: &SVector<f64, D>| pos.iter().any(|y| (y - x).norm_squared() < min2);
        let t = self.time;
        let new = match &mut self.inlet {
            Some(inlet) => inlet.advance(t, dt, l0, occupied),
            None => Vec::new(),
        };
        if !new.is_empty() {
            self.rebuild_neighbors_next_step();
        }
        for (x, v) in new {
            self.p.push_fluid(x, v);
        }
    }

    fn observe(&mut self) {
        let fs = self.p.fluid_start();
        let nf = self.p.n_fluid();
        let l0 = self.kernel.l0;
        let rho = self.material.density;
        let axis = self.observe_spec.axis;
        let ke = energy::kinetic(rho, self.particle_volume, &self.p.vel[fs..]);
        let vmax = par::max(nf, |f| self.p.vel[fs + f].norm());
        // Main body: largest cluster of fluid particles linked closer than 1.5 l0
        // (neighbour list is from the start of the step; new particles are ignored).
        let listed = self.nbr.rows() + self.nbr.first;
        let limit = listed.min(self.p.len());
        let mut front = 0.0;
        if nf > 0 {
            let mut cl = std::mem::take(&mut self.clusters);
            cl.reset(nf);
            let link = 1.5 * l0;
            let link2 = link * link;
            // the same links in the same order from `nbr_n` when it holds them
            let (nbr, pos) = (self.list_within(link), &self.p.pos);
            // The links are found in parallel (the distance tests over the
            // whole list are most of the work: 1.6 % of a two-thread step at
            // 1e5 ran on one thread) and united in the serial loop's order, so
            // the forest is the same; a window of rows at a time bounds the
            // links held (about four per particle) whatever the size.
            let window = 16 * par::CHUNK;
            let mut lo = fs;
            while lo < limit {
                let hi = (lo + window).min(limit);
                let links = par::collect_chunks(lo, hi, |i, out: &mut Vec<(u32, u32)>| {
                    for &j in nbr.of(i) {
                        let j = j as usize;
                        if j > i && j < limit && (pos[j] - pos[i]).norm_squared() < link2 {
                            out.push(((i - fs) as u32, (j - fs) as u32));
                        }
                    }
                });
                for &(a, b) in links.iter().flatten() {
                    cl.union(a, b);
                }
                lo = hi;
            }
            if let Some(root) = cl.largest() {
                let mut best = f64::NEG_INFINITY;
                for f in 0..nf {
                    if cl.find(f as u32) == root {
                        best = best.max(self.p.pos[fs + f][axis]);
                    }
                }
                front = (best + 0.5 * l0 - self.observe_spec.origin).max(0.0);
            }
            self.clusters = cl;
        }
        let (flow, vel) =
            self.observer
                .update_front(self.time, front, &self.observe_spec.arrival_distances);
        let unyielded = &self.p.derived.unyielded;
        let n_un = unyielded.iter().filter(|u| **u).count();
        let frac = if unyielded.is_empty() {
            0.0
        } else {
            n_un as f64 / unyielded.len() as f64
        };
        let stopped = self.rheology.has_yield_stress()
            && self.observer.update_stop(
                self.time,
                frac,
                self.time_ctl.stop_fraction,
                self.time_ctl.stop_min_time,
            );
        let inlet = self.inlet.as_ref();
        let inlet_blocked = inlet.is_some_and(|i| i.blocked);
        let inlet_first_blocked_s = self.observer.update_inlet(self.time, inlet_blocked);
        self.obs = Observables {
            time_s: self.time,
            steps: self.steps,
            dt_s: self.dt,
            flow_distance_m: flow,
            front_position_m: front,
            front_velocity_m_s: vel,
            unyielded_fraction: frac,
            kinetic_energy_j: ke,
            max_speed_m_s: vmax,
            particle_count: nf,
            escaped_particles: self.escaped,
            blocked_wall_crossings: self.blocked,
            poured_volume_m3: inlet.map(|i| i.poured_volume(l0)).unwrap_or(0.0),
            fluid_volume_m3: nf as f64 * self.particle_volume,
            stopped,
            stop_time_s: self.observer.stop_time,
            inlet_blocked,
            inlet_first_blocked_s,
            ppe_iterations: self.obs.ppe_iterations,
            viscosity_iterations: self.obs.viscosity_iterations,
            ppe_converged: self.obs.ppe_converged,
            sleeping_particles: self.p.rest.iter().filter(|r| sleep::asleep(**r)).count(),
        };
    }

    fn record_tracers(&mut self) {
        if self.tracer_ids.is_empty() || !self.observer.tracer_due(self.time) {
            return;
        }
        let fs = self.p.fluid_start();
        let pos: Vec<[f64; 3]> = self
            .tracer_ids
            .iter()
            .map(|id| {
                (fs..self.p.len())
                    .find(|&i| self.p.id[i] == *id)
                    .map(|i| to3(&self.p.pos[i]))
                    .unwrap_or([f64::NAN; 3])
            })
            .collect();
        self.observer.push_tracers(self.time, pos);
    }

    pub fn observables(&self) -> Observables {
        self.obs
    }

    /// The viscous prediction `u*` of the current state over a step `dt`
    /// (`viscosity::implicit_predict`) with the pressure acceleration `accel`
    /// (fluid-indexed), for the unknowns of `awake` (None: every fluid
    /// particle), solved in `sys` into `out`.
    fn viscous_predict(
        &self,
        dt: f64,
        accel: &[SVector<f64, D>],
        awake: Option<&Awake>,
        tol: f64,
        sys: &mut MultiSystem<D>,
        out: &mut Vec<SVector<f64, D>>,
    ) -> SolveStats {
        viscosity::implicit_predict(
            &self.kernel,
            &self.p,
            &self.nbr,
            &self.p.derived.viscosity,
            &self.wall_gap,
            self.material.density,
            dt,
            &self.gravity,
            accel,
            awake,
            tol,
            sys,
            out,
        )
    }

    /// The mechanical energy budget, when the scene asks for it
    /// (`observe.energy_budget`; the `energy` module).
    pub fn energy_budget(&self) -> Option<EnergyBudget> {
        self.budget
    }

    /// The fluid's mechanical energy (J) with fluid velocities `u` (indexed
    /// from the first fluid particle) at positions `x` (every particle), while
    /// the budget is on; 0 otherwise, at the cost of a test.
    fn budget_energy(&self, u: &[SVector<f64, D>], x: &[SVector<f64, D>]) -> f64 {
        if self.budget.is_none() {
            return 0.0;
        }
        let (rho, v) = (self.material.density, self.particle_volume);
        let x = &x[self.p.fluid_start()..];
        energy::kinetic(rho, v, u) + energy::potential(rho, v, &self.gravity, x)
    }

    /// Potential energy (J) of the fluid particles as they are.
    fn potential_now(&self) -> f64 {
        let x = &self.p.pos[self.p.fluid_start()..];
        energy::potential(
            self.material.density,
            self.particle_volume,
            &self.gravity,
            x,
        )
    }

    /// Books a step's energies `e` (taken before and after each phase, in the
    /// order of [`PhaseEnergies`]) and the potential energy now.
    fn record_budget(&mut self, e: &[f64; 10], potential: f64) {
        let step = PhaseEnergies::between(e);
        if let Some(b) = self.budget.as_mut() {
            b.potential_energy_j = potential;
            b.last_step = step;
            b.since_start.add(&step);
        }
    }

    /// Arrival times of the scene's `observe.arrival_distances`.
    pub fn arrivals(&self) -> &[Option<f64>] {
        &self.observer.arrivals
    }

    /// The fluid particles, with their shear rates ([`Solver::shear_rates`]).
    pub fn fill_fluid(&self, out: &mut Vec<crate::ParticleState>) {
        self.fill_fluid_with(out, Some(self.shear_rates()));
    }

    /// [`Solver::fill_fluid`] for readers that do not use the shear rate
    /// (NaN there): nothing is measured.
    pub(crate) fn fill_fluid_without_shear_rates(&self, out: &mut Vec<crate::ParticleState>) {
        self.fill_fluid_with(out, None);
    }

    fn fill_fluid_with(&self, out: &mut Vec<crate::ParticleState>, rates: Option<&[f64]>) {
        let fs = self.p.fluid_start();
        out.clear();
        let un = &self.p.derived.unyielded;
        for f in 0..self.p.n_fluid() {
            let i = fs + f;
            out.push(crate::ParticleState {
                id: self.p.id[i],
                position: to3(&self.p.pos[i]),
                velocity: to3(&self.p.vel[i]),
                pressure: self.p.pressure[i],
                unyielded: un.get(f).copied().unwrap_or(false),
                shear_rate: rates.map_or(f64::NAN, |r| r[f]),
            });
        }
    }

    pub fn wall_positions(&self) -> Vec<[f64; 3]> {
        self.p.pos[..self.p.fluid_start()].iter().map(to3).collect()
    }

    pub fn domain(&self) -> ([f64; 3], [f64; 3]) {
        (to3(&self.domain_lo), to3(&self.domain_hi))
    }

    pub fn tracer_paths(&self) -> &[(f64, Vec<[f64; 3]>)] {
        &self.observer.tracer_paths
    }
}

/// Shear rates `gdot` of the current velocities (Shepard-smoothed when the
/// scene asks) into `rates`, fluid-indexed, with the wall distances into
/// `gaps` and the strain-rate tensors into `raw`. `nbr` supplies the walls near
/// each fluid particle; `nbr_n` must hold every pair within re_n at the current
/// positions: the step's re_n filter, or `nbr` itself (its pairs beyond re_n
/// weigh 0, so the terms and their order are the same).
#[allow(clippy::too_many_arguments)]
fn measure_rates<const D: usize>(
    k: &Kernel,
    spec: &SolverSpec,
    p: &Particles<D>,
    nbr: &NeighborList,
    nbr_n: &NeighborList,
    gaps: &mut Vec<f64>,
    raw: &mut Vec<SMatrix<f64, D, D>>,
    rates: &mut Vec<f64>,
) {
    viscosity::wall_distances(p, nbr, gaps);
    let corrected = spec.velocity_gradient == crate::scene::GradientForm::Corrected;
    let vel = &p.vel[p.fluid_start()..];
    viscosity::strain_rates(k, p, nbr_n, vel, gaps, corrected, raw);
    if spec.smooth_strain_rate {
        viscosity::smooth(k, p, nbr_n, raw, rates);
    } else {
        rates.clear();
        rates.extend(raw.iter().map(viscosity::equivalent_rate));
    }
    sleep::keep_frozen(p, rates);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The wall guard works on the step's own buffers: a fluid particle
    /// whose x* lies inside the floor goes back to its height, keeps its
    /// sideways motion and loses its speed into the floor, and the step
    /// counts it; the others are left alone.
    #[test]
    fn the_wall_guard_turns_back_a_step_into_the_floor() {
        let mut s = stepped("lflow", 1.0 / 60.0, 2);
        let fs = s.p.fluid_start();
        let nf = s.p.n_fluid();
        s.x_star = s.p.pos.clone();
        s.u_star = vec![SVector::zeros(); nf];
        // the fluid particle nearest the floor under the column
        let f = (0..nf)
            .min_by(|&a, &b| s.p.pos[fs + a][1].total_cmp(&s.p.pos[fs + b][1]))
            .unwrap();
        let from = s.p.pos[fs + f];
        s.x_star[fs + f] = from + SVector::<f64, 2>::new(0.001, -0.02);
        s.u_star[f] = SVector::<f64, 2>::new(0.5, -3.0);
        let blocked = s.blocked;
        s.keep_out_of_walls();
        assert_eq!(s.blocked, blocked + 1);
        assert_eq!(s.x_star[fs + f], from + SVector::<f64, 2>::new(0.001, 0.0));
        assert_eq!(s.u_star[f], SVector::<f64, 2>::new(0.5, 0.0));
        for g in (0..nf).filter(|&g| g != f) {
            assert_eq!(s.x_star[fs + g], s.p.pos[fs + g]);
        }
    }

    /// The incremental split's pressure gradient is skipped only where the
    /// explicit viscous update serves (water at its Courant step), and there
    /// the two splits' predictions differ by no more than the bound of
    /// `viscous_split`, `2 m |g - a| dt` with `m = max(A_ii - 1)`;
    /// concrete (a stiff viscous operator) keeps the gradient.
    #[test]
    fn the_split_is_chosen_by_the_viscous_update_and_differs_within_its_bound() {
        let concrete = stepped("lflow", 1.0 / 60.0, 5);
        assert_eq!(
            concrete.viscous_split(concrete.dt),
            crate::scene::ViscousSplitting::Incremental
        );
        let mut s = stepped("dam-break", 0.0146, 30);
        let dt = s.dt;
        assert_eq!(
            s.viscous_split(dt),
            crate::scene::ViscousSplitting::GravityAfter
        );
        s.rheology_inputs();
        s.pressure_acceleration(crate::scene::ViscousSplitting::Incremental);
        let incremental = s.pressure_accel.clone();
        let gravity_after = vec![s.gravity; s.p.n_fluid()];
        let tol = s.spec.viscosity_tolerance;
        let (u_inc, st) = predict_with(&mut s, &incremental, tol);
        let (u_ga, _) = predict_with(&mut s, &gravity_after, tol);
        assert_eq!(st.iterations, 0, "water takes the explicit update");
        // the explicit path reports its bound (2 m)^2 as the residual
        let m = st.relative_residual.sqrt() / 2.0;
        let force = incremental
            .iter()
            .map(|a| (s.gravity - a).norm())
            .fold(0.0, f64::max);
        let bound = 2.0 * m * force * dt;
        let diff = crate::test_util::max_norm_diff(&u_inc, &u_ga);
        assert!(
            diff > 0.0,
            "the splits differ where the pressure does not balance gravity"
        );
        assert!(
            diff <= bound * (1.0 + 1e-9),
            "difference {diff:e} m/s, bound {bound:e} m/s"
        );
        // the bound is small against the step's velocity change
        assert!(bound < 1e-3 * force * dt, "m = {m:e}");
    }

    /// The collision guard and the shift walk the short list `nbr_n` where it
    /// holds their pairs, with the bits of a walk of the full list: the
    /// first guard inside the filter at x*, the second guard and the shift
    /// after further motion; beyond the skin they walk the full list.
    #[test]
    fn the_guard_and_the_shift_on_the_short_list_keep_the_bits_of_the_full_list() {
        let mut s = stepped("dam-break", 0.0073, 20);
        let (fs, nf, l0, dt) = (s.p.fluid_start(), s.p.n_fluid(), s.kernel.l0, s.dt);
        s.x_star = s.p.pos.clone();
        s.u_star = s.p.vel[fs..].to_vec();
        // every fifth fluid particle closes in on its nearest fluid
        // neighbour, to 0.3 l0, at 1 m/s: the guard has work to do
        let mut pushed = 0;
        for f in (0..nf).step_by(5) {
            let i = fs + f;
            let near = s
                .nbr
                .of(i)
                .iter()
                .map(|&j| j as usize)
                .filter(|&j| j >= fs)
                .min_by(|&a, &b| {
                    let (da, db) = (
                        (s.p.pos[a] - s.p.pos[i]).norm(),
                        (s.p.pos[b] - s.p.pos[i]).norm(),
                    );
                    da.total_cmp(&db)
                });
            if let Some(j) = near {
                let n = (s.p.pos[j] - s.p.pos[i]).normalize();
                s.x_star[i] = s.p.pos[j] - n * (0.3 * l0);
                s.u_star[f] = n;
                pushed += 1;
            }
        }
        assert!(pushed > 100);
        let (x0, u0) = (s.x_star.clone(), s.u_star.clone());
        // the first guard: the full list, then fused with the filter
        s.nbr_n_moved = None;
        s.collide(dt);
        let (mut x_full, mut u_full) = (s.x_star.clone(), s.u_star.clone());
        assert!(
            crate::test_util::max_norm_diff(&u_full, &u0) > 0.1,
            "the guard acted"
        );
        s.x_star = x0;
        s.u_star = u0;
        s.collide_and_filter(dt);
        assert_eq!((&s.x_star, &s.u_star), (&x_full, &u_full));
        let dc = s.spec.collision_distance * l0;
        assert!(std::ptr::eq(s.list_within(dc), &s.nbr_n));
        // further motion within the skin: the second guard and the shift
        for (f, x) in s.x_star[fs..].iter_mut().enumerate() {
            x[0] += 0.02 * l0 * ((f % 5) as f64 - 2.0) / 2.0;
        }
        s.nbr_n_moved_by(0.02 * l0);
        let (x1, u1, moved) = (s.x_star.clone(), s.u_star.clone(), s.nbr_n_moved);
        for short in [false, true] {
            s.x_star = x1.clone();
            s.u_star = u1.clone();
            s.nbr_n_moved = if short { moved } else { None };
            assert_eq!(std::ptr::eq(s.list_within(s.kernel.re_n), &s.nbr_n), short);
            s.collide(dt);
            s.shift(dt);
            if short {
                assert_eq!((&s.x_star, &s.u_star), (&x_full, &u_full));
            } else {
                assert!(
                    crate::test_util::max_norm_diff(&s.x_star, &x1) > 0.0,
                    "shifted"
                );
                x_full.clone_from(&s.x_star);
                u_full.clone_from(&s.u_star);
            }
        }
        // beyond the skin: the full list
        s.nbr_n_moved = Some(0.5 * PREDICTED_FILTER_SKIN * l0);
        assert!(std::ptr::eq(s.list_within(s.kernel.re_n), &s.nbr));
        s.nbr_n_moved_by(f64::NAN);
        assert_eq!(s.nbr_n_moved, None);
    }

    /// A step that keeps the neighbour list and moves little measures the
    /// strain rates of the next on the last step's `nbr_n` (no filter at the
    /// current positions), with the bits of a fresh filter.
    #[test]
    fn strain_rates_on_the_last_steps_list_keep_the_bits_of_a_fresh_filter() {
        let mut s = stepped("lflow", 1.0 / 60.0, 1);
        let mut reused = 0;
        for _ in 0..60 {
            s.step(1.0).unwrap();
            let dt = s.dt;
            s.prepare_neighbors(dt, None);
            if !std::ptr::eq(s.list_within(s.kernel.re_n), &s.nbr_n) {
                continue;
            }
            assert!(s.nbr_n.cutoff > s.kernel.re_n, "the list of x*");
            s.measure_shear_rates();
            assert!(s.nbr_n.cutoff > s.kernel.re_n, "no filter taken");
            let on_last = s.p.shear_rate.clone();
            s.nbr_n_moved = None;
            s.measure_shear_rates();
            assert_eq!(s.nbr_n.cutoff, s.kernel.re_n, "a fresh filter");
            let fresh = s.p.shear_rate.clone();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&on_last), bits(&fresh));
            assert!(fresh.iter().any(|&r| r > 0.0));
            reused += 1;
        }
        assert!(reused > 10, "{reused} of 60 steps kept a short list");
    }

    /// The built-in scene `name` at spacing `l0`, after `steps` steps.
    fn stepped(name: &str, l0: f64, steps: usize) -> Solver<2> {
        let mut scene = Scene::builtin(name).unwrap();
        scene.particle_spacing = l0;
        let mut s = Solver::<2>::new(&scene).unwrap();
        for _ in 0..steps {
            s.step(1.0).unwrap();
        }
        s
    }

    /// Every pair within the larger effective radius at the positions a step
    /// ended at is in the list that step used, whether built or kept
    /// (`prepare_neighbors`); an empty wall row has no fluid within reach.
    fn assert_list_holds_every_pair_in_reach(s: &Solver<2>) {
        let p = &s.p;
        let re = s.kernel.re_n.max(s.kernel.re_l);
        let fs = p.fluid_start();
        for i in p.n_dummy..p.len() {
            let row = s.nbr.of(i);
            for j in 0..p.len() {
                if j == i || (p.pos[j] - p.pos[i]).norm() >= re {
                    continue;
                }
                if i < fs && row.is_empty() {
                    assert!(j < fs, "wall {i} has no row but fluid {j} within re");
                    continue;
                }
                assert!(row.contains(&(j as u32)), "pair ({i}, {j}) missing");
            }
        }
    }

    #[test]
    fn a_kept_neighbour_list_holds_every_pair_in_reach() {
        // lflow at 16.7 mm: the first steps flow fast (a build each step),
        // then the column slows down and the list is kept for many steps
        let mut s = stepped("lflow", 0.1 / 6.0, 0);
        let steps = 1200;
        for _ in 0..steps {
            s.step(1.0).unwrap();
            assert_list_holds_every_pair_in_reach(&s);
        }
        let builds = s.neighbor_builds();
        assert!(
            builds < steps / 2,
            "{builds} builds in {steps} steps: the list is never kept"
        );
        assert!(builds > 5, "{builds} builds: the list is never renewed");
    }

    #[test]
    fn a_snapshot_forces_a_fresh_list_on_both_sides() {
        let mut a = stepped("lflow", 0.1 / 6.0, 300);
        let bytes = a.state_bytes();
        let mut b = stepped("lflow", 0.1 / 6.0, 0);
        b.restore_state_bytes(&bytes).unwrap();
        for _ in 0..50 {
            a.step(1.0).unwrap();
            b.step(1.0).unwrap();
        }
        assert_eq!(a.p.pos, b.p.pos);
        assert_eq!(a.p.vel, b.p.vel);
    }

    /// Water (no yield stress) skips the shear rates in its steps; a reader
    /// gets them measured on demand at the current state, equal (to the
    /// order of the sums) to a step's own measurement from a fresh sort and
    /// neighbour list (a restored copy of the state): not the stale stored
    /// ones, not those of the start of the last step, not zeros. Concrete
    /// still reads the rates its last step measured.
    #[test]
    fn water_shear_rates_are_measured_on_demand_at_the_current_state() {
        let mut scene = Scene::builtin("dam-break").unwrap();
        scene.particle_spacing = 0.01;
        let mut s = Solver::<2>::new(&scene).unwrap();
        for _ in 0..15 {
            s.step(1.0).unwrap();
        }
        assert!(!s.rheology.needs_shear_rate() && !s.shear_rates_stepped);
        fn by_id(s: &Solver<2>, rates: &[f64]) -> Vec<(u32, u64)> {
            let fs = s.p.fluid_start();
            assert_eq!(rates.len(), s.p.n_fluid());
            let mut v: Vec<(u32, u64)> = (0..s.p.n_fluid())
                .map(|f| (s.p.id[fs + f], rates[f].to_bits()))
                .collect();
            v.sort();
            v
        }
        // the same state in a fresh solver, measured as a step measures it
        fn eager(scene: &Scene, s: &Solver<2>) -> Vec<(u32, u64)> {
            let mut e = Solver::<2>::new(scene).unwrap();
            e.restore_state_bytes(&s.state_bytes()).unwrap();
            assert_eq!(e.p.n_fluid(), s.p.n_fluid(), "nothing left the domain");
            e.measure_shear_rates();
            by_id(&e, &e.p.shear_rate[e.p.fluid_start()..])
        }
        // the same particles, the same rates but for the order of the sums
        fn close(a: &[(u32, u64)], b: &[(u32, u64)]) -> bool {
            a.len() == b.len()
                && a.iter().zip(b).all(|(x, y)| {
                    let (u, v) = (f64::from_bits(x.1), f64::from_bits(y.1));
                    x.0 == y.0 && (u - v).abs() <= 1e-9 * u.abs().max(v.abs()) + 1e-12
                })
        }
        let stale = by_id(&s, &s.p.shear_rate[s.p.fluid_start()..]);
        let now = by_id(&s, s.shear_rates());
        assert!(close(&now, &eager(&scene, &s)));
        assert_ne!(now, stale);
        let moving = now.iter().filter(|(_, g)| f64::from_bits(*g) > 1.0).count();
        assert!(
            moving > now.len() / 2,
            "{moving} of {} above 1/s",
            now.len()
        );
        // the particles a reader sees carry them
        let mut ps = Vec::new();
        s.fill_fluid(&mut ps);
        let mut read: Vec<(u32, u64)> = ps.iter().map(|p| (p.id, p.shear_rate.to_bits())).collect();
        read.sort();
        assert_eq!(read, now);
        // one step on, they follow the state
        s.step(1.0).unwrap();
        let next = by_id(&s, s.shear_rates());
        assert_ne!(next, now);
        assert!(close(&next, &eager(&scene, &s)));
        // the other forms of the measurement agree as well
        use crate::scene::GradientForm;
        for (form, smooth) in [
            (GradientForm::Standard, true),
            (GradientForm::Corrected, false),
        ] {
            s.spec.velocity_gradient = form;
            s.spec.smooth_strain_rate = smooth;
            scene.solver = s.spec.clone();
            s.shear_on_demand = OnceLock::new();
            let other = by_id(&s, s.shear_rates());
            assert_ne!(other, next);
            assert!(
                close(&other, &eager(&scene, &s)),
                "{form:?}, smoothed {smooth}"
            );
        }
        // concrete: the rates its last step measured, as before
        let c = stepped("lflow", 0.02, 5);
        assert!(c.shear_rates_stepped);
        assert!(std::ptr::eq(
            c.shear_rates(),
            &c.p.shear_rate[c.p.fluid_start()..]
        ));
    }

    /// Water poured by an inlet: the step that adds particles leaves a list
    /// without rows for them, and the on-demand rates must still cover every
    /// particle (they did not: an index past the list), equal to an eager
    /// measurement on a restored copy.
    #[test]
    fn water_shear_rates_on_demand_cover_particles_the_inlet_added() {
        let mut scene = Scene::builtin("channel-pour").unwrap();
        scene.material.model = crate::RheologyModel::Newtonian;
        scene.material.yield_stress = 0.0;
        scene.material.plastic_viscosity = 1e-3;
        scene.particle_spacing = 0.02;
        let mut s = Solver::<2>::new(&scene).unwrap();
        let mut added = 0;
        for _ in 0..200 {
            let before = s.p.n_fluid();
            s.step(1.0).unwrap();
            if s.p.n_fluid() > before {
                added += 1;
                let rates = s.shear_rates().to_vec();
                assert_eq!(rates.len(), s.p.n_fluid());
                let mut e = Solver::<2>::new(&scene).unwrap();
                e.restore_state_bytes(&s.state_bytes()).unwrap();
                e.measure_shear_rates();
                let by_id = |q: &Solver<2>, r: &[f64]| {
                    let fs = q.p.fluid_start();
                    let mut v: Vec<(u32, f64)> =
                        (0..r.len()).map(|f| (q.p.id[fs + f], r[f])).collect();
                    v.sort_by_key(|x| x.0);
                    v
                };
                let (a, b) = (
                    by_id(&s, &rates),
                    by_id(&e, &e.p.shear_rate[e.p.fluid_start()..]),
                );
                for (x, y) in a.iter().zip(&b) {
                    assert_eq!(x.0, y.0);
                    assert!(
                        (x.1 - y.1).abs() <= 1e-9 * x.1.abs().max(y.1.abs()) + 1e-12,
                        "particle {}: {} on demand, {} eager",
                        x.0,
                        x.1,
                        y.1
                    );
                }
                if added == 3 {
                    return;
                }
            }
        }
        panic!("the inlet added particles in {added} of 200 steps");
    }

    /// Every row of the neighbour list (dummy, wall and fluid particles) is in
    /// ascending index order, so the matrices assembled from it arrive with
    /// sorted columns (`linalg::Csr::assemble_into` then skips its sort).
    #[test]
    fn neighbour_rows_come_sorted() {
        let s = stepped("lflow", 0.01, 20);
        let mut walls_with_rows = 0;
        for i in s.p.n_dummy..s.p.len() {
            let row = s.nbr.of(i);
            assert!(row.is_sorted(), "row {i}: {row:?}");
            if i < s.p.fluid_start() && !row.is_empty() {
                walls_with_rows += 1;
            }
            // rows mix the groups: a fluid particle on the floor sees walls
        }
        assert!(walls_with_rows > 0);
        let fs = s.p.fluid_start() as u32;
        assert!((s.p.fluid_start()..s.p.len())
            .any(|i| s.nbr.of(i).iter().any(|&j| j < fs) && s.nbr.of(i).iter().any(|&j| j >= fs)));
    }

    /// The viscous prediction of `s` at its current state with tolerance
    /// `tol`: (u*, statistics).
    fn predict(s: &mut Solver<2>, tol: f64) -> (Vec<SVector<f64, 2>>, SolveStats) {
        s.measure_shear_rates();
        s.update_rheology_fields();
        s.pressure_acceleration(s.spec.viscous_splitting);
        let a = s.pressure_accel.clone();
        predict_with(s, &a, tol)
    }

    /// The viscous prediction of the current state with the pressure
    /// acceleration `a` (fluid-indexed), into a fresh system.
    fn predict_with(
        s: &mut Solver<2>,
        a: &[SVector<f64, 2>],
        tol: f64,
    ) -> (Vec<SVector<f64, 2>>, SolveStats) {
        let mut u = Vec::new();
        let mut sys = MultiSystem::with_incomplete_cholesky();
        let st = s.viscous_predict(s.dt, a, None, tol, &mut sys, &mut u);
        (u, st)
    }

    /// Water at the Courant step takes the explicit viscous update, and it
    /// agrees with a tightly converged implicit solve within the default
    /// tolerance; concrete never takes it.
    #[test]
    fn explicit_viscous_update_solves_the_implicit_system() {
        let mut s = stepped("dam-break", 0.01, 60);
        let (fast, st) = predict(&mut s, 1e-5);
        assert_eq!(st.iterations, 0, "water should take the explicit update");
        assert!(st.relative_residual < 1e-6, "{st:?}");
        let (exact, st_exact) = predict(&mut s, 1e-13);
        assert!(st_exact.iterations > 0);
        let fs = s.p.fluid_start();
        let scale = (0..s.p.n_fluid())
            .map(|f| s.p.vel[fs + f].norm())
            .fold(0.0f64, f64::max);
        assert!(scale > 0.1, "the column should be moving: {scale}");
        let worst = crate::test_util::max_norm_diff(&fast, &exact);
        assert!(
            worst <= 1e-5 * scale,
            "explicit {worst} m/s off, scale {scale}"
        );
        // the viscous update is there: u* is not just u + dt (g - grad p / rho)
        let mut c = stepped("lflow", 0.02, 20);
        let (_, st_c) = predict(&mut c, 1e-5);
        assert!(
            st_c.iterations > 0,
            "concrete must be solved implicitly: {st_c:?}"
        );
    }

    /// A step whose correction goes non-finite is refused and leaves the
    /// particles' positions and velocities as they were (the corrected state
    /// is built in x*, u* and copied only when finite).
    #[test]
    fn a_non_finite_step_is_refused_and_leaves_the_state() {
        let mut scene = Scene::builtin("lflow").unwrap();
        scene.particle_spacing = 0.02;
        let mut s = Solver::<2>::new(&scene).unwrap();
        s.step(1.0).unwrap();
        let fs = s.p.fluid_start();
        // a NaN pressure (the warm start of the PPE and the force of the
        // viscous step) poisons the correction, not the time step
        s.p.pressure[fs] = f64::NAN;
        let by_id = |s: &Solver<2>| {
            let fs = s.p.fluid_start();
            let mut v: Vec<(u32, [u64; 4])> = (fs..s.p.len())
                .map(|i| {
                    let (x, u) = (s.p.pos[i], s.p.vel[i]);
                    (
                        s.p.id[i],
                        [
                            x[0].to_bits(),
                            x[1].to_bits(),
                            u[0].to_bits(),
                            u[1].to_bits(),
                        ],
                    )
                })
                .collect();
            v.sort();
            v
        };
        let before = by_id(&s);
        let (t, steps) = (s.time, s.steps);
        let err = s.step(1.0).expect_err("the step should be refused");
        assert!(matches!(err, SimError::Diverged { .. }), "{err}");
        assert_eq!(by_id(&s), before);
        assert_eq!((s.time, s.steps), (t, steps));
    }

    /// With sleeping on, a refused step also leaves the sleep counters and the
    /// velocities of the particles it would have put to sleep.
    #[test]
    fn a_refused_step_leaves_the_sleep_state() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../examples/scenes/hard/rest-layer.toml");
        let mut scene = Scene::load(path.to_str().unwrap()).unwrap();
        scene.solver.sleep_speed = 1e-3;
        scene.validate().unwrap();
        let mut s = Solver::<2>::new(&scene).unwrap();
        // until the counters run and the first particles are about to sleep
        let steps = scene.solver.sleep_steps;
        while !s.p.rest.iter().any(|r| u32::from(*r) == steps - 1) {
            s.step(1.0).unwrap();
            assert!(s.time < 2.0, "no particle became a sleep candidate");
        }
        let fs = s.p.fluid_start();
        s.p.pressure[fs] = f64::NAN;
        let state = |s: &Solver<2>| {
            let fs = s.p.fluid_start();
            let mut v: Vec<(u32, u16, [u64; 4])> = (fs..s.p.len())
                .map(|i| {
                    let (x, u) = (s.p.pos[i], s.p.vel[i]);
                    let bits = [x[0], x[1], u[0], u[1]].map(f64::to_bits);
                    (s.p.id[i], s.p.rest[i - fs], bits)
                })
                .collect();
            v.sort();
            v
        };
        let before = state(&s);
        s.step(1.0).expect_err("the step should be refused");
        assert_eq!(state(&s), before);
    }
}
