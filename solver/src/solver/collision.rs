//! The guards that keep particles apart and out of the walls: the collision
//! guard of MPS-Basic on the predicted state (riding on the filter of the
//! list at x*) and on the corrected state, and the wall guard that turns
//! back a fluid step ending inside a wall or a closed gate.

use nalgebra::SVector;

use super::lists::{largest_norm, PREDICTED_FILTER_SKIN};
use super::Solver;
use crate::par;
use crate::particles::Particles;

/// The collision guard of MPS-Basic ([`Solver::collide`]) for one pair.
struct CollisionGuard<'a, const D: usize> {
    /// `collision_distance l0`.
    distance: f64,
    restitution: f64,
    /// First non-dummy particle (dummies take no part).
    first: usize,
    fluid_start: usize,
    /// u*, fluid-indexed (walls at rest).
    vel: &'a [SVector<f64, D>],
}

impl<'a, const D: usize> CollisionGuard<'a, D> {
    /// The scene's guard on particles `p` with fluid velocities `vel` (u*).
    fn of(
        spec: &crate::scene::SolverSpec,
        l0: f64,
        p: &Particles<D>,
        vel: &'a [SVector<f64, D>],
    ) -> Self {
        CollisionGuard {
            distance: spec.collision_distance * l0,
            restitution: spec.restitution,
            first: p.n_dummy,
            fluid_start: p.fluid_start(),
            vel,
        }
    }

    /// Into `acc`: fluid particle i's velocity change from neighbour j at
    /// `d = x_j - x_i`, `r2 = |d|^2`, when they are closer than the distance
    /// and approach (walls: infinite mass).
    #[inline]
    fn add(&self, acc: &mut SVector<f64, D>, i: usize, j: usize, d: SVector<f64, D>, r2: f64) {
        let fs = self.fluid_start;
        if j < self.first {
            return;
        }
        let r = r2.sqrt();
        if r >= self.distance || r == 0.0 {
            return;
        }
        let n = d / r;
        let vj = if j >= fs {
            self.vel[j - fs]
        } else {
            SVector::zeros()
        };
        let approach = (self.vel[i - fs] - vj).dot(&n);
        if approach > 0.0 {
            let share = if j >= fs { 0.5 } else { 1.0 };
            *acc -= n * ((1.0 + self.restitution) * share * approach);
        }
    }
}

impl<const D: usize> Solver<D> {
    /// Turns back the fluid steps from the current positions to x* that end
    /// inside a wall or a closed gate ([`crate::solid_cells::SolidCells::keep_out`]), and counts
    /// them. One cell lookup per particle where nothing enters a wall.
    pub(super) fn keep_out_of_walls(&mut self) {
        let fs = self.p.fluid_start();
        let Solver {
            solid,
            p,
            x_star,
            u_star,
            gate_open,
            ..
        } = self;
        let mut blocked = 0;
        let mut turned_back = 0.0f64;
        for (f, v) in u_star.iter_mut().enumerate() {
            let was = x_star[fs + f];
            if solid.keep_out(&p.pos[fs + f], &mut x_star[fs + f], v, gate_open) {
                blocked += 1;
                let d = (x_star[fs + f] - was).norm();
                turned_back = turned_back.max(if d.is_nan() { f64::INFINITY } else { d });
            }
        }
        self.blocked += blocked;
        self.nbr_n_moved_by(turned_back);
    }

    /// Collision guard of MPS-Basic: particles closer than `collision_distance l0`
    /// and approaching exchange an impulse with restitution e (walls: infinite mass).
    /// Applied to the predicted state (x*, u*) before the PPE, as in the
    /// textbook code, so a near-coincident pair never reaches the number density
    /// (w = re/r - 1 is singular at r = 0; there inside
    /// [`Solver::collide_and_filter`]), and again after the correction (here,
    /// over `nbr_n` when it holds the close pairs: [`Solver::list_within`]).
    pub(super) fn collide(&mut self, dt: f64) {
        let fs = self.p.fluid_start();
        let nf = self.p.n_fluid();
        // `grad` is free here: not yet computed (predicted), or already applied
        let mut dv = std::mem::take(&mut self.grad);
        let guard = CollisionGuard::of(&self.spec, self.kernel.l0, &self.p, &self.u_star);
        let nbr = self.list_within(guard.distance);
        let pos = &self.x_star;
        dv.resize(nf, SVector::zeros());
        par::fill(&mut dv, |f| {
            let i = fs + f;
            let mut acc = SVector::<f64, D>::zeros();
            for &j in nbr.of(i) {
                let j = j as usize;
                let d = pos[j] - pos[i];
                // most pairs of the list lie far beyond dc: skipped without
                // a square root; the others take the exact test, so no bit
                // changes
                let r2 = d.norm_squared();
                if !crate::kernel::clearly_beyond(r2, guard.distance) {
                    guard.add(&mut acc, i, j, d, r2);
                }
            }
            acc
        });
        self.apply_collisions(dt, dv);
    }

    /// The first collision guard (on the predicted state) in one walk of the
    /// full list with the filter of `nbr_n` at x*, within re_n +
    /// [`PREDICTED_FILTER_SKIN`] (issue 7). The filter sees the positions
    /// before the guard moves them; should the guard move a particle more
    /// than half the skin, the filter is taken again after it.
    pub(super) fn collide_and_filter(&mut self, dt: f64) {
        let nf = self.p.n_fluid();
        let mut dv = std::mem::take(&mut self.grad);
        let guard = CollisionGuard::of(&self.spec, self.kernel.l0, &self.p, &self.u_star);
        dv.clear();
        dv.resize(nf, SVector::zeros());
        let radius = self.kernel.re_n + PREDICTED_FILTER_SKIN * self.kernel.l0;
        // the fluid's rows are the list's last `nf` (it covers every particle
        // here: an inlet's new ones force a build)
        debug_assert_eq!(self.nbr.rows() + self.nbr.first, self.p.len());
        self.nbr.filter_within_visiting(
            &self.x_star,
            radius,
            &mut self.filter_scratch,
            &mut self.nbr_n,
            guard.distance,
            &mut dv,
            |acc, i, j, d, r2| guard.add(acc, i, j, d, r2),
        );
        self.nbr_n_moved = Some(0.0);
        self.apply_collisions(dt, dv);
        if !std::ptr::eq(self.list_within(self.kernel.re_n), &self.nbr_n) {
            self.nbr.filter_within(
                &self.x_star,
                radius,
                &mut self.filter_scratch,
                &mut self.nbr_n,
            );
            self.nbr_n_moved = Some(0.0);
        }
    }

    /// Add the collision guard's velocity changes `dv` (fluid-indexed) to
    /// (x*, u*), and the displacement to `nbr_n`'s tracked motion.
    fn apply_collisions(&mut self, dt: f64, dv: Vec<SVector<f64, D>>) {
        let fs = self.p.fluid_start();
        let nf = self.p.n_fluid();
        for f in 0..nf {
            if dv[f] != SVector::<f64, D>::zeros() {
                self.u_star[f] += dv[f];
                self.x_star[fs + f] += dv[f] * dt;
            }
        }
        self.nbr_n_moved_by(largest_norm(&dv) * dt);
        self.grad = dv;
    }
}
