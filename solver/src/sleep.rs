//! Sleeping particles (issue 7, "model only what the scene needs"): concrete
//! that has come to rest, among neighbours at rest, is held still and left out
//! of the viscous solve until something near it moves. Opt-in through
//! `[solver] sleep_speed` (m/s, 0 = off, the default) and `sleep_steps`.
//!
//! State: one `u16` per fluid particle in [`Particles::rest`] (so the per-step
//! cell sort and the removals carry it, and a snapshot holds it): the number of
//! steps in a row the particle has been a *candidate* (unyielded, `gdot <
//! pi_c`, and slower than `sleep_speed`), saturating, plus the [`ASLEEP`] bit.
//!
//! Falling asleep (start of a step, after the rheology fields): an awake
//! particle that has been a candidate for `sleep_steps` steps sleeps when every
//! fluid neighbour within re_laplacian is a candidate too (or asleep); its
//! velocity is set to exactly 0 (it was below `sleep_speed`).
//!
//! A sleeping particle keeps its position and a zero velocity; its strain rate
//! is not measured again (the stored one, unyielded, sets its viscosity, which
//! its awake neighbours see through the harmonic mean); in the implicit
//! viscous solve it is not an unknown but a Dirichlet `u = 0` neighbour, like a
//! wall particle at rest, so the system shrinks to the awake particles. It
//! still counts in the number density and has a pressure unknown in the PPE
//! (it carries weight), with the prediction `u* = dt g` of a body at rest:
//! with `u* = 0` the source term vanished inside a sleeping body, its
//! pressure decayed towards zero within a few steps and the pressure test
//! below woke everything (measured on rest-layer.toml). Its corrected state
//! is discarded at the end of the step (`Sleep::hold`), so neither the
//! collision guard nor the pressure correction moves it.
//!
//! Wake-up (the counter drops to 0, so it stays awake at least `sleep_steps`):
//! - an awake fluid neighbour within re_laplacian faster than `sleep_speed`
//!   (checked at the start of a step, before the strain rates; this covers
//!   poured particles arriving and any flow reaching the sleeping region; the
//!   wake front advances one neighbourhood, 3.1 l0, per step);
//! - a gate opening (every particle wakes: the support of the body changes);
//! - the unbalanced acceleration `g - grad p / rho` of the new pressure,
//!   averaged over its neighbourhood (radius re_l), exceeding
//!   [`SleepParams::wake_accel`] = `tau_y / (rho re_l)`: a sleeping
//!   neighbourhood is a rigid plug, and a plug of radius re_l can balance a net
//!   body force density of at most about `tau_y / re_l` (a stress difference of
//!   tau_y across it) before its stress exceeds the yield stress;
//! - the rheology losing its yield stress (`Simulation::set_rheology`): all.
//!
//! What it changes: the bi-viscous law never stops (an unyielded plug creeps
//! at up to about `pi_c` times its depth); a sleeping particle does stop. So
//! results with sleep on differ from sleep off by the creep of the sleeping
//! particles, each slower than `sleep_speed` when it fell asleep;
//! docs/BENCH.md has the measured differences.
//!
//! Choosing `sleep_speed`: a sleeping region is a no-slip wall at rest for its
//! awake neighbours, so an awake particle beside it moving at `v` shows a
//! strain rate of about `v / l0`; above `pi_c` it counts as yielded, and
//! neither it nor its neighbours fall asleep. Creep faster than about
//! `pi_c l0` (0.6 mm/s for 125 Pa, 50 Pa s, beta 0.02, l0 12.5 mm) therefore
//! stays partly awake whatever `sleep_speed` is; a resting body (0.1 mm/s in
//! rest-layer.toml) sleeps whole at 1 mm/s.

use nalgebra::SVector;

use crate::kernel::{weight_sq, Kernel};
use crate::neighbors::NeighborList;
use crate::par;
use crate::particles::Particles;
use crate::rheology::Rheology;
use crate::scene::SolverSpec;

/// The asleep bit of [`Particles::rest`].
pub const ASLEEP: u16 = 0x8000;
/// The candidate-step counter of [`Particles::rest`] (saturates here).
const COUNT: u16 = 0x7FFF;
/// Largest `solver.sleep_steps` (the counter's range, with room to spare).
pub const MAX_SLEEP_STEPS: u32 = 30_000;
/// Column of a fluid particle that is not an unknown of the viscous solve.
pub const NOT_AN_UNKNOWN: u32 = u32::MAX;

#[inline]
pub fn asleep(rest: u16) -> bool {
    rest & ASLEEP != 0
}

/// The sleep settings of one step (derived from the scene, the kernel and the
/// rheology in force).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SleepParams {
    /// `solver.sleep_speed` (m/s).
    pub speed: f64,
    /// `solver.sleep_steps`.
    pub steps: u16,
    /// Neighbourhood radius (m): re_laplacian, the reach of the viscous term.
    pub radius: f64,
    /// Unbalanced acceleration (m/s2) that wakes a sleeping particle,
    /// `tau_y / (rho re_l)` (module doc).
    pub wake_accel: f64,
}

impl SleepParams {
    /// `None` when sleeping is off: `sleep_speed` 0, or no yield stress (then
    /// nothing is ever unyielded, so nothing could sleep).
    pub fn of(spec: &SolverSpec, k: &Kernel, r: &Rheology, density: f64) -> Option<Self> {
        if spec.sleep_speed <= 0.0 || !r.has_yield_stress() {
            return None;
        }
        Some(SleepParams {
            speed: spec.sleep_speed,
            steps: spec.sleep_steps.clamp(1, MAX_SLEEP_STEPS) as u16,
            radius: k.re_l,
            wake_accel: r.yield_stress / (density * k.re_l),
        })
    }
}

/// The unknowns of the viscous solve when some particles sleep.
#[derive(Debug, Clone, Default)]
pub struct Awake {
    /// Fluid index of each unknown, ascending.
    pub rows: Vec<u32>,
    /// Unknown of each fluid particle, [`NOT_AN_UNKNOWN`] for a sleeping one.
    pub col: Vec<u32>,
}

/// Per-step work of the sleep rules, owned by the solver (nothing here is
/// state: the state is [`Particles::rest`]).
#[derive(Debug, Clone, Default)]
pub struct Sleep {
    /// The viscous unknowns, valid after [`Sleep::settle`] when `active`.
    pub awake: Awake,
    /// Some particle sleeps this step (after `settle`).
    pub active: bool,
    /// Sleeping particles after the last `settle` / correction.
    n_asleep: usize,
    scratch: Vec<u16>,
    /// The counters at the start of the step ([`Sleep::save`]), put back when
    /// the step is refused ([`Sleep::restore`]).
    saved: Vec<u16>,
}

impl Sleep {
    /// Heap bytes (capacities).
    pub fn heap_bytes(&self) -> usize {
        use crate::mem::vec_bytes;
        vec_bytes(&self.awake.rows)
            + vec_bytes(&self.awake.col)
            + vec_bytes(&self.scratch)
            + vec_bytes(&self.saved)
    }

    /// Keep the counters of the step's start (after the particle sort), when
    /// sleeping is on or some particle still sleeps.
    pub fn save<const D: usize>(&mut self, prm: Option<&SleepParams>, p: &Particles<D>) {
        self.saved.clear();
        if prm.is_some() || p.rest.iter().any(|r| *r != 0) {
            self.saved.extend_from_slice(&p.rest);
        }
    }

    /// A refused step: the counters as [`Sleep::save`] kept them, so a retry
    /// of the step replays it.
    pub fn restore<const D: usize>(&mut self, p: &mut Particles<D>) {
        if self.saved.len() == p.rest.len() {
            p.rest.copy_from_slice(&self.saved);
        }
    }

    /// The unknown map for the viscous solve (`None`: every fluid particle).
    pub fn unknowns(&self) -> Option<&Awake> {
        self.active.then_some(&self.awake)
    }

    /// Start of a step, on the neighbour list at the current positions and
    /// before the strain rates: wake the sleeping particles that an awake
    /// neighbour faster than `sleep_speed` reaches (or all of them when
    /// sleeping is off now, e.g. the yield stress was set to 0).
    pub fn wake<const D: usize>(
        &mut self,
        prm: Option<&SleepParams>,
        p: &mut Particles<D>,
        nbr: &NeighborList,
    ) {
        self.active = false;
        if !p.rest.iter().any(|r| asleep(*r)) {
            return;
        }
        let Some(prm) = prm else {
            wake_all(p);
            return;
        };
        // Scattered from the fast particles (few where most sleep) to their
        // neighbours: the fluid rows of the list are symmetric (same cutoff,
        // same positions), so this is the gather "a sleeper with a fast awake
        // neighbour" in O(fast x neighbours). A particle woken here has
        // velocity 0 and wakes nobody in turn.
        let fs = p.fluid_start();
        let (r2, v2) = (prm.radius * prm.radius, prm.speed * prm.speed);
        for f in 0..p.n_fluid() {
            let i = fs + f;
            if asleep(p.rest[f]) || p.vel[i].norm_squared() <= v2 {
                continue;
            }
            for &j in nbr.of(i) {
                let j = j as usize;
                if j >= fs && asleep(p.rest[j - fs]) && (p.pos[j] - p.pos[i]).norm_squared() < r2 {
                    p.rest[j - fs] = 0;
                }
            }
        }
    }

    /// After the rheology fields of the step (`p.derived.unyielded`): count
    /// the candidate steps, put to sleep who may, and build the viscous
    /// unknown map.
    pub fn settle<const D: usize>(
        &mut self,
        prm: Option<&SleepParams>,
        p: &mut Particles<D>,
        nbr: &NeighborList,
    ) {
        let Some(prm) = prm else {
            self.active = false;
            self.n_asleep = 0;
            return;
        };
        let fs = p.fluid_start();
        let nf = p.n_fluid();
        let v2 = prm.speed * prm.speed;
        // pass 1: the candidate counters
        {
            let vel = &p.vel[fs..];
            let unyielded = &p.derived.unyielded;
            par::update(&mut p.rest, |f, r| {
                if asleep(*r) {
                    return;
                }
                let candidate = unyielded[f] && vel[f].norm_squared() < v2;
                *r = if candidate { (*r + 1).min(COUNT) } else { 0 };
            });
        }
        // pass 2: asleep where the counter is full and every fluid neighbour
        // within re_l is a candidate (counter > 0) or asleep (rest != 0 either way)
        let r2 = prm.radius * prm.radius;
        let mut next = std::mem::take(&mut self.scratch);
        next.resize(nf, 0);
        {
            let (pos, rest) = (&p.pos, &p.rest);
            par::fill(&mut next, |f| {
                let r = rest[f];
                if asleep(r) || r < prm.steps {
                    return r;
                }
                let xi = pos[fs + f];
                for &j in nbr.of(fs + f) {
                    let j = j as usize;
                    if j >= fs && rest[j - fs] == 0 && (pos[j] - xi).norm_squared() < r2 {
                        return r;
                    }
                }
                r | ASLEEP
            });
        }
        // A particle that falls asleep keeps its (small) velocity in `p.vel`
        // until the step is accepted: nothing reads it before `hold` sets
        // its corrected velocity to 0, and a refused step leaves it as it was.
        p.rest.copy_from_slice(&next);
        self.scratch = next;
        self.n_asleep = p.rest.iter().filter(|r| asleep(**r)).count();
        self.active = self.n_asleep > 0;
        if self.active {
            let a = &mut self.awake;
            a.rows.clear();
            a.col.clear();
            a.col.reserve(nf);
            for (f, r) in p.rest.iter().enumerate() {
                if asleep(*r) {
                    a.col.push(NOT_AN_UNKNOWN);
                } else {
                    a.col.push(a.rows.len() as u32);
                    a.rows.push(f as u32);
                }
            }
        }
    }

    /// After the PPE, on the correction's `grad` (fluid-indexed, `grad p` at
    /// `x_star`): a sleeping particle wakes for the next step when the mean of
    /// the unbalanced acceleration `g - grad p / rho` over its neighbourhood
    /// (Shepard mean with the MPS weight, radius re_l) exceeds `wake_accel`.
    /// The mean, not the particle's own value, because the yield stress has to
    /// balance the net force on the plug, and because the particle-scale noise
    /// of the pressure gradient in a layer at rest (0.3 m/s2 median, up to 1.35
    /// m/s2 on single particles in rest-layer.toml) is close to the bound of
    /// that scene (1.40 m/s2), while its mean stays below 0.3 m/s2.
    #[allow(clippy::too_many_arguments)]
    pub fn screen_correction<const D: usize>(
        &mut self,
        prm: Option<&SleepParams>,
        p: &mut Particles<D>,
        grad: &[SVector<f64, D>],
        nbr: &NeighborList,
        x_star: &[SVector<f64, D>],
        gravity: &SVector<f64, D>,
        density: f64,
    ) {
        let Some(prm) = prm else { return };
        if !self.active {
            return;
        }
        let fs = p.fluid_start();
        let nf = p.n_fluid();
        let inv_rho = 1.0 / density;
        let acc = |f: usize| gravity - grad[f] * inv_rho;
        // Only a sleeper within re_l of a particle above the bound (or above
        // it itself) can have a mean above it: mark those from the few hot
        // particles (the fluid rows of the list are symmetric), then take the
        // mean there.
        let re = prm.radius;
        let hot = |f: usize| acc(f).norm() > prm.wake_accel;
        let mut mark = std::mem::take(&mut self.scratch);
        mark.clear();
        mark.resize(nf, 0);
        for f in 0..nf {
            if !hot(f) {
                continue;
            }
            mark[f] = 1;
            let xi = x_star[fs + f];
            for &j in nbr.of(fs + f) {
                let j = j as usize;
                if j >= fs && weight_sq((x_star[j] - xi).norm_squared(), re) != 0.0 {
                    mark[j - fs] = 1;
                }
            }
        }
        for f in 0..nf {
            if mark[f] == 0 || !asleep(p.rest[f]) {
                continue;
            }
            let xi = x_star[fs + f];
            let (mut num, mut den) = (acc(f), 1.0);
            for &j in nbr.of(fs + f) {
                let j = j as usize;
                if j < fs {
                    continue;
                }
                let w = weight_sq((x_star[j] - xi).norm_squared(), re);
                if w != 0.0 {
                    num += acc(j - fs) * w;
                    den += w;
                }
            }
            if (num / den).norm() > prm.wake_accel {
                p.rest[f] = 0;
                self.n_asleep -= 1;
            }
        }
        self.scratch = mark;
    }

    /// The end of the step (after the correction, the collision guard and
    /// the divergence check, before the state is copied into the particles):
    /// a sleeping particle keeps its place and a zero velocity.
    pub fn hold<const D: usize>(
        &self,
        p: &Particles<D>,
        u_star: &mut [SVector<f64, D>],
        x_star: &mut [SVector<f64, D>],
    ) {
        if !self.active {
            return;
        }
        let fs = p.fluid_start();
        for (f, r) in p.rest.iter().enumerate() {
            if asleep(*r) {
                u_star[f] = SVector::zeros();
                x_star[fs + f] = p.pos[fs + f];
            }
        }
    }
}

/// Wake every particle (a gate opened, or sleeping was switched off).
pub fn wake_all<const D: usize>(p: &mut Particles<D>) {
    p.rest.fill(0);
}

/// After the strain rates: a sleeping particle keeps the shear rate it had
/// when it fell asleep (`rates` fluid-indexed, `p.shear_rate` not yet updated).
pub fn keep_frozen<const D: usize>(p: &Particles<D>, rates: &mut [f64]) {
    let fs = p.fluid_start();
    for (f, r) in p.rest.iter().enumerate() {
        if asleep(*r) {
            rates[f] = p.shear_rate[fs + f];
        }
    }
}
