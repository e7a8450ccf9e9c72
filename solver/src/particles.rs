//! Particle storage: structure of arrays, laid out as `[dummy | wall | fluid]`.
//!
//! Dummy ("wall" in the seed) particles only complete the number density; wall
//! ("boundary" in the seed) particles take part in the pressure Poisson equation;
//! fluid particles move. With this layout the pressure unknowns are the
//! contiguous range `n_dummy..len` and the velocity unknowns `fluid_start()..len`,
//! and poured particles are appended at the end.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// Marks a particle that belongs to no gate.
pub const NO_GATE: u16 = u16::MAX;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[repr(u8)]
pub enum Kind {
    Fluid = 0,
    Wall = 1,
    Dummy = 2,
}

/// All particles of one simulation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Particles<const D: usize> {
    pub pos: Vec<SVector<f64, D>>,
    pub vel: Vec<SVector<f64, D>>,
    /// Pressure (Pa); kept between steps to warm-start the PPE solve.
    pub pressure: Vec<f64>,
    /// Equivalent shear rate sqrt(2 D:D) (1/s) measured at the start of the step;
    /// sets the effective viscosity and the unyielded flag (fluid entries only).
    /// Only measured by the steps whose rheology depends on it (a yield
    /// stress, `Rheology::needs_shear_rate`); otherwise left as it was, and
    /// `Solver::shear_rates` is the one to read.
    pub shear_rate: Vec<f64>,
    /// Stable identity (tracers follow it through re-sorting).
    pub id: Vec<u32>,
    /// Gate index of a wall/dummy particle, `NO_GATE` otherwise.
    pub gate: Vec<u16>,
    /// Depth (m) of a wall/dummy particle below the solid's surface, half a
    /// spacing for the first layer; 0 for fluid. Sets the mirrored no-slip
    /// velocity of the viscous term (`viscosity::no_slip_factor`).
    pub depth: Vec<f64>,
    pub n_dummy: usize,
    pub n_wall: usize,
    /// Next id to hand out.
    pub next_id: u32,
    /// Sleep state of each fluid particle (fluid-indexed, `crate::sleep`): the
    /// steps it has been a sleep candidate in a row, and the `sleep::ASLEEP`
    /// bit. Always 0 unless the scene sets `solver.sleep_speed`.
    pub rest: Vec<u16>,
    /// Per-step values (recomputed every step; kept for output).
    #[serde(skip)]
    pub derived: Derived,
}

/// Values recomputed every step; not part of the state.
#[derive(Debug, Clone, Default)]
pub struct Derived {
    /// Effective viscosity (Pa s), fluid only.
    pub viscosity: Vec<f64>,
    /// Unyielded flag (gdot < pi_c), fluid only.
    pub unyielded: Vec<bool>,
    /// Number density at the predicted positions, for every non-dummy particle.
    pub number_density: Vec<f64>,
}

impl<const D: usize> Particles<D> {
    pub fn empty() -> Self {
        Particles {
            pos: Vec::new(),
            vel: Vec::new(),
            pressure: Vec::new(),
            shear_rate: Vec::new(),
            id: Vec::new(),
            gate: Vec::new(),
            depth: Vec::new(),
            n_dummy: 0,
            n_wall: 0,
            next_id: 0,
            rest: Vec::new(),
            derived: Derived::default(),
        }
    }

    /// Heap bytes of the particle arrays (capacities), state and derived values.
    pub fn heap_bytes(&self) -> (usize, usize) {
        use crate::mem::vec_bytes;
        let state = vec_bytes(&self.pos)
            + vec_bytes(&self.vel)
            + vec_bytes(&self.pressure)
            + vec_bytes(&self.shear_rate)
            + vec_bytes(&self.id)
            + vec_bytes(&self.gate)
            + vec_bytes(&self.depth)
            + vec_bytes(&self.rest);
        let d = &self.derived;
        let derived =
            vec_bytes(&d.viscosity) + vec_bytes(&d.unyielded) + vec_bytes(&d.number_density);
        (state, derived)
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Index of the first fluid particle.
    #[inline]
    pub fn fluid_start(&self) -> usize {
        self.n_dummy + self.n_wall
    }

    #[inline]
    pub fn n_fluid(&self) -> usize {
        self.len() - self.fluid_start()
    }

    #[inline]
    pub fn kind(&self, i: usize) -> Kind {
        if i < self.n_dummy {
            Kind::Dummy
        } else if i < self.fluid_start() {
            Kind::Wall
        } else {
            Kind::Fluid
        }
    }

    /// Whether fluid particle `f` (fluid-indexed) sleeps (`crate::sleep`).
    #[inline]
    pub fn is_asleep(&self, f: usize) -> bool {
        self.rest.get(f).is_some_and(|r| crate::sleep::asleep(*r))
    }

    /// Append a fluid particle.
    pub fn push_fluid(&mut self, x: SVector<f64, D>, v: SVector<f64, D>) {
        self.pos.push(x);
        self.vel.push(v);
        self.pressure.push(0.0);
        self.shear_rate.push(0.0);
        self.id.push(self.next_id);
        self.gate.push(NO_GATE);
        self.depth.push(0.0);
        self.rest.push(0);
        self.next_id = self.next_id.wrapping_add(1);
    }

    /// Release the spare capacity of every array.
    pub fn shrink_to_fit(&mut self) {
        self.pos.shrink_to_fit();
        self.vel.shrink_to_fit();
        self.pressure.shrink_to_fit();
        self.shear_rate.shrink_to_fit();
        self.id.shrink_to_fit();
        self.gate.shrink_to_fit();
        self.depth.shrink_to_fit();
        self.rest.shrink_to_fit();
    }

    /// Keep only the particles for which `keep(i)` holds (order and layout preserved).
    pub fn retain(&mut self, keep: impl Fn(usize) -> bool) {
        let flags: Vec<bool> = (0..self.len()).map(keep).collect();
        let fs = self.fluid_start();
        let dummy_kept = flags[..self.n_dummy].iter().filter(|k| **k).count();
        let wall_kept = flags[self.n_dummy..fs].iter().filter(|k| **k).count();
        let mut k = 0;
        retain_by(&mut self.pos, &flags, &mut k);
        k = 0;
        retain_by(&mut self.vel, &flags, &mut k);
        k = 0;
        retain_by(&mut self.pressure, &flags, &mut k);
        k = 0;
        retain_by(&mut self.shear_rate, &flags, &mut k);
        k = 0;
        retain_by(&mut self.id, &flags, &mut k);
        k = 0;
        retain_by(&mut self.gate, &flags, &mut k);
        k = 0;
        retain_by(&mut self.depth, &flags, &mut k);
        // fluid-indexed: the flags of the fluid range
        k = 0;
        retain_by(&mut self.rest, &flags[fs..], &mut k);
        self.n_dummy = dummy_kept;
        self.n_wall = wall_kept;
    }

    /// Reorder the fluid range by `perm` (new position k holds old fluid index perm[k]).
    pub fn permute_fluid(&mut self, perm: &[u32]) {
        let fs = self.fluid_start();
        permute(&mut self.pos[fs..], perm);
        permute(&mut self.vel[fs..], perm);
        permute(&mut self.pressure[fs..], perm);
        permute(&mut self.shear_rate[fs..], perm);
        permute(&mut self.id[fs..], perm);
        permute(&mut self.rest, perm);
    }
}

fn retain_by<T>(v: &mut Vec<T>, flags: &[bool], k: &mut usize) {
    v.retain(|_| {
        let keep = flags[*k];
        *k += 1;
        keep
    });
}

fn permute<T: Copy>(v: &mut [T], perm: &[u32]) {
    let old: Vec<T> = v.to_vec();
    for (k, &src) in perm.iter().enumerate() {
        v[k] = old[src as usize];
    }
}
