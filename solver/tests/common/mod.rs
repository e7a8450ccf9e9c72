//! Shared by the integration tests that check the invariants of issue 6
//! (`hard_cases.rs`, `sleep.rs`): the invariant checker and the bit-exact
//! state fingerprint. Each test crate uses a part of it.
#![allow(dead_code)]

use concrete_mps::scene::Solid;
use concrete_mps::{Observables, ParticleState, Scene, Simulation};

/// What the invariant checker remembers between calls.
pub struct Checker {
    pub label: String,
    /// Initial fluid particle count.
    pub n0: usize,
    /// Mechanical energy at the start (J).
    pub e0: f64,
    /// Largest mechanical energy seen (J).
    pub e_max: f64,
    /// Largest kinetic energy seen (J).
    pub ke_max: f64,
    /// Energy scale for tolerances: m g (height of the scene) summed over particles (J).
    pub e_scale: f64,
    /// Bounding box of the wall particles at the start (x, y, z).
    pub wall_lo: [f64; 3],
    pub wall_hi: [f64; 3],
    /// Vertical axis (against gravity).
    pub up: usize,
    pub has_inlet: bool,
    /// Nozzle row volume (m3): sites x particle volume.
    pub row_volume: f64,
    pub last_count: usize,
    pub checks: usize,
    /// Allowed growth of the mechanical energy, as a fraction of `e_scale`.
    pub tol: f64,
}

pub fn up_axis(scene: &Scene) -> usize {
    scene
        .gravity
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(k, _)| k)
        .unwrap_or(1)
}

/// Potential energy of the fluid relative to z = 0 (J): sum of -m g.x.
pub fn potential_energy(sim: &Simulation, ps: &[ParticleState]) -> f64 {
    let s = sim.scene();
    let m = s.material.density * s.particle_volume();
    ps.iter()
        .map(|p| {
            -m * s
                .gravity
                .iter()
                .enumerate()
                .map(|(k, g)| g * p.position[k])
                .sum::<f64>()
        })
        .sum()
}

pub fn observables_finite(o: &Observables) -> bool {
    [
        o.time_s,
        o.dt_s,
        o.flow_distance_m,
        o.front_position_m,
        o.front_velocity_m_s,
        o.unyielded_fraction,
        o.kinetic_energy_j,
        o.max_speed_m_s,
        o.poured_volume_m3,
        o.fluid_volume_m3,
    ]
    .iter()
    .all(|v| v.is_finite())
}

impl Checker {
    pub fn new(label: &str, sim: &Simulation) -> Checker {
        let ps = sim.fluid_particles();
        let walls = sim.wall_positions();
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        let d = sim.dimension();
        for w in &walls {
            for k in 0..d {
                lo[k] = lo[k].min(w[k]);
                hi[k] = hi[k].max(w[k]);
            }
        }
        for k in d..3 {
            lo[k] = 0.0;
            hi[k] = 0.0;
        }
        let s = sim.scene();
        let up = up_axis(s);
        let g = s.gravity.iter().map(|g| g * g).sum::<f64>().sqrt();
        let m = s.material.density * s.particle_volume();
        let height = (hi[up] - lo[up]).max(s.particle_spacing);
        let row_volume = s
            .inlet
            .as_ref()
            .map(|i| {
                let m = ((i.width / s.particle_spacing).floor()).max(1.0);
                if d == 2 {
                    m
                } else {
                    m * m
                }
            })
            .unwrap_or(0.0)
            * s.particle_volume();
        let ke = sim.observables().kinetic_energy_j;
        let e0 = ke + potential_energy(sim, &ps);
        let c = Checker {
            label: label.to_string(),
            n0: ps.len(),
            e0,
            e_max: e0,
            ke_max: ke,
            e_scale: (ps.len().max(1) as f64) * m * g * height,
            wall_lo: lo,
            wall_hi: hi,
            up,
            has_inlet: s.inlet.is_some(),
            row_volume,
            last_count: ps.len(),
            checks: 0,
            tol: 0.01,
        };
        c.check_particles(sim, &ps);
        c
    }

    pub fn check_particles(&self, sim: &Simulation, ps: &[ParticleState]) {
        let l = &self.label;
        let t = sim.time();
        let s = sim.scene();
        let l0 = s.particle_spacing;
        let d = sim.dimension();
        let (dom_lo, dom_hi) = sim.domain();
        for p in ps {
            let all = p
                .position
                .iter()
                .chain(p.velocity.iter())
                .chain(std::iter::once(&p.pressure));
            assert!(
                all.clone().all(|v| v.is_finite()),
                "{l}: t = {t}: particle {} is not finite: {p:?}",
                p.id
            );
            for k in 0..d {
                let x = p.position[k];
                let top_open = k == self.up;
                let hi = if top_open { dom_hi[k] } else { self.wall_hi[k] };
                assert!(
                    x >= self.wall_lo[k] && x <= hi && x >= dom_lo[k],
                    "{l}: t = {t}: particle {} at {:?} is outside the walls \
                     (wall box {:?}..{:?}, domain top {})",
                    p.id,
                    p.position,
                    self.wall_lo,
                    self.wall_hi,
                    dom_hi[self.up]
                );
            }
            // Not through a wall: no fluid particle deeper than l0/2 inside a box wall.
            for (wi, w) in s.walls.iter().enumerate() {
                if let Solid::Box { min, max } = w {
                    let depth = (0..d)
                        .map(|k| (p.position[k] - min[k]).min(max[k] - p.position[k]))
                        .fold(f64::INFINITY, f64::min);
                    assert!(
                        depth < 0.5 * l0,
                        "{l}: t = {t}: particle {} at {:?} is {depth:.4} m inside walls[{wi}]",
                        p.id,
                        p.position
                    );
                }
            }
        }
        // ids are unique (no particle duplicated, e.g. by the inlet)
        let mut ids: Vec<u32> = ps.iter().map(|p| p.id).collect();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), ps.len(), "{l}: t = {t}: duplicated particle ids");
    }

    /// Check every invariant now. `source_energy` bounds the energy the inlet may
    /// have brought in since the start (J); 0 without an inlet.
    pub fn check(&mut self, sim: &Simulation, source_energy: f64) {
        self.checks += 1;
        let l = self.label.clone();
        let o = sim.observables();
        let t = o.time_s;
        assert!(
            observables_finite(&o),
            "{l}: t = {t}: non-finite observable {o:?}"
        );
        assert_eq!(o.escaped_particles, 0, "{l}: t = {t}: escaped particles");
        let ps = sim.fluid_particles();
        assert_eq!(ps.len(), o.particle_count, "{l}: t = {t}");
        self.check_particles(sim, &ps);
        // particle count changes only by the inlet
        if self.has_inlet {
            assert!(
                ps.len() >= self.last_count,
                "{l}: t = {t}: particle count fell from {} to {}",
                self.last_count,
                ps.len()
            );
            let pv = sim.scene().particle_volume();
            let added = (ps.len() - self.n0) as f64 * pv;
            let poured = o.poured_volume_m3;
            assert!(
                added <= poured + 1e-9 * pv && added >= poured - self.row_volume - 1e-9 * pv,
                "{l}: t = {t}: {added:e} m3 of particles added for {poured:e} m3 poured \
                 (one row is {:e} m3)",
                self.row_volume
            );
        } else {
            assert_eq!(ps.len(), self.n0, "{l}: t = {t}: particle count changed");
        }
        self.last_count = ps.len();
        // energy: no growth without a source (`tol` x m g H of slack, 1 % unless a
        // case states otherwise, for the projection and the collision guard, plus
        // what the inlet brought)
        let ke = o.kinetic_energy_j;
        let e = ke + potential_energy(sim, &ps);
        self.e_max = self.e_max.max(e);
        self.ke_max = self.ke_max.max(ke);
        let allowed = self.e0 + self.tol * self.e_scale + source_energy;
        assert!(
            e <= allowed,
            "{l}: t = {t}: mechanical energy {e:.6e} J grew beyond {allowed:.6e} J \
             (start {:.6e} J, source {source_energy:.3e} J)",
            self.e0
        );
        assert!(
            ke <= self.e_scale + source_energy + 1e-12,
            "{l}: t = {t}: kinetic energy {ke:e} J beyond the whole potential drop"
        );
    }

    /// Energy growth relative to the scale (for reports).
    pub fn energy_growth(&self) -> f64 {
        (self.e_max - self.e0) / self.e_scale
    }
}

/// Step (natural step size) until `t_end`, checking every `every` steps and at the end.
pub fn run_checked(sim: &mut Simulation, c: &mut Checker, t_end: f64, every: usize) -> usize {
    let mut n = 0;
    while sim.time() < t_end {
        if let Err(e) = sim.step() {
            panic!("{}: t = {}: {e}", c.label, sim.time());
        }
        n += 1;
        if n % every == 0 {
            c.check(sim, 0.0);
        }
    }
    c.check(sim, 0.0);
    n
}

/// Ids, positions, velocities, pressures and yield flags of the fluid (sorted
/// by id) and the main observables, as bits: what "the same output" means.
pub fn all_bits(sim: &Simulation) -> Vec<u64> {
    let mut ps = sim.fluid_particles();
    ps.sort_by_key(|p| p.id);
    let mut v = Vec::new();
    for p in &ps {
        v.push(p.id as u64);
        for x in p.position.iter().chain(p.velocity.iter()) {
            v.push(x.to_bits());
        }
        v.push(p.pressure.to_bits());
        v.push(p.unyielded as u64);
    }
    let o = sim.observables();
    for x in [
        o.time_s,
        o.flow_distance_m,
        o.kinetic_energy_j,
        o.unyielded_fraction,
        o.poured_volume_m3,
    ] {
        v.push(x.to_bits());
    }
    v.push(o.steps);
    v
}
