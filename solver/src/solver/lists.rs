//! The neighbour lists of a step: the full list (built, or kept while it holds
//! every pair the step can bring within reach), its re_n filter `nbr_n` and the
//! motion tracked since that filter, and the sorts by cell behind a build.

use nalgebra::SVector;

use super::Solver;
use crate::neighbors::{build_list_into, sort_by_cell, Grid, GroupCells, NeighborList};
use crate::par;
use crate::particles::Particles;

/// How far beyond re_n (in spacings) the list at the predicted positions
/// reaches, so that it still holds every pair within re_n after the
/// correction and the collision guard have moved the particles, and the
/// shift can walk it ([`Solver::list_within`]). The re_n operators at x*
/// skip the extra pairs by their zero weight (same bits). 0.1 l0 makes the
/// list about 10 % longer in 2D (the area ratio (2.2 / 2.1)^2; not counted).
/// Measured (docs/BENCH.md, twentieth session): the
/// correction and the second guard moved no particle further than 0.014 l0
/// in 5 s of `lflow` or 0.015 l0 in the first 200 steps of a 1e4-particle
/// dam break; the built-in dam break's impact moves some up to 0.7 l0, and
/// 4 % of its shifts to 2 s walk the full list instead.
pub const PREDICTED_FILTER_SKIN: f64 = 0.1;

/// The largest Euclidean norm of `v`, infinite when one is NaN (so that a
/// bound built from it fails, where `f64::max` would drop the NaN).
/// The maximum is taken over the squared norms, with one square root in all
/// (the square root is monotone: the same maximum up to its rounding).
pub(super) fn largest_norm<const D: usize>(v: &[SVector<f64, D>]) -> f64 {
    par::max(v.len(), |f| {
        let n2 = v[f].norm_squared();
        if n2.is_nan() {
            f64::INFINITY
        } else {
            n2
        }
    })
    .sqrt()
}

impl<const D: usize> Solver<D> {
    /// Remove escaped fluid, sort by cell and build the neighbour list at the current positions.
    /// `vmax`: the largest fluid speed when known (any bound >= the speed of the
    /// particles that remain; it only widens the search skin).
    ///
    /// The list of the last build is kept instead (no sort, no search; only
    /// the re_n filter runs) while it still holds every pair this step can
    /// bring within the effective radius, with a quarter spacing to spare:
    /// `2 drift + 2 dt (vmax + g dt) + l0 / 4 <= skin`, where drift bounds how
    /// far any fluid particle has moved since the build (the pair moves apart
    /// or together by at most twice that) and the middle term is the step's own
    /// reach, the one a fresh build sizes its skin by. Walls and dummies do not
    /// move; a gate, an inlet particle, an escaped particle or a snapshot
    /// forces a build. A wall row exists when fluid was in an adjacent cell at
    /// the build, i.e. within at most two cells: a wall that gains fluid there
    /// later has that fluid beyond re + skin / 2 and gets its row at the next
    /// build. Slow flows (a creeping deposit, water at rest) build about every
    /// `l0 / (8 v dt)` steps; a fast one (dam break) every step, as before.
    pub(super) fn prepare_neighbors(&mut self, dt: f64, vmax: Option<f64>) {
        let fs = self.p.fluid_start();
        let grid = &self.grid;
        let outside: Vec<bool> = self.p.pos[fs..]
            .iter()
            .map(|x| !grid.contains(x) || !x.iter().all(|v| v.is_finite()))
            .collect();
        let n_out = outside.iter().filter(|o| **o).count();
        if n_out > 0 {
            self.escaped += n_out;
            self.p.retain(|i| i < fs || !outside[i - fs]);
        }
        let vmax = vmax.unwrap_or_else(|| self.fluid_vmax());
        let l0 = self.kernel.l0;
        let reach = 2.0 * dt * (vmax + self.gravity.norm() * dt);
        let forced = self
            .nbr_rebuild
            .swap(false, std::sync::atomic::Ordering::Relaxed);
        if !forced
            && n_out == 0
            && self.walls_sorted
            && 2.0 * self.nbr_drift + reach + 0.25 * l0 <= self.nbr_skin
        {
            // the same rows: `nbr_n` and its tracked motion stay valid
            return;
        }
        if !self.walls_sorted {
            sort_walls(&self.grid, &mut self.p, &mut self.cells);
            self.walls_sorted = true;
        }
        sort_fluid(&self.grid, &mut self.p, &mut self.cells);
        let cutoff = self.list_cutoff(reach);
        self.nbr_skin = cutoff - self.kernel.re_n.max(self.kernel.re_l);
        self.nbr_drift = 0.0;
        self.nbr_builds += 1;
        build_list_into(
            &self.grid,
            &self.cells,
            &self.p,
            &self.p.pos,
            cutoff,
            &mut self.nbr,
        );
        self.nbr_n_moved = None;
    }

    /// `nbr_n` holding every pair within re_n at the current positions,
    /// filtered unless it already does: only the viscous prediction's re_n
    /// operators need it (a water step that takes the explicit update skips
    /// this pass over the list; issue 7). It does when the neighbour list was
    /// kept and the last step moved no particle more than half of
    /// [`PREDICTED_FILTER_SKIN`] since its filter at x* (most steps of a
    /// creeping deposit, docs/BENCH.md twentieth session); the operators skip
    /// the pairs beyond re_n by their zero weight (same bits).
    pub(super) fn filter_at_positions(&mut self) {
        if std::ptr::eq(self.list_within(self.kernel.re_n), &self.nbr_n) {
            return;
        }
        self.nbr.filter_within(
            &self.p.pos,
            self.kernel.re_n,
            &mut self.filter_scratch,
            &mut self.nbr_n,
        );
        self.nbr_n_moved = Some(0.0);
    }

    /// The list an operator that only sums pairs closer than `reach` (at the
    /// positions the step has reached) walks: `nbr_n` when it holds every
    /// such pair of `nbr`, else `nbr`. It does when `reach` plus twice the
    /// displacement since its filter stays within its radius (by the
    /// triangle inequality; with a slack far above the round-off of the
    /// tracked displacements); with no displacement at all, when `reach` is
    /// within its radius (the filter pads its radius as `weight_sq` does).
    /// Its rows keep `nbr`'s order, so the operator
    /// sums the same terms in the same order: the same bits, over a third of
    /// the entries in 2D (issue 7).
    pub(super) fn list_within(&self, reach: f64) -> &NeighborList {
        let holds = match self.nbr_n_moved {
            Some(0.0) => reach <= self.nbr_n.cutoff,
            Some(moved) => reach + 2.0 * moved + 1e-6 * self.kernel.l0 <= self.nbr_n.cutoff,
            None => false,
        };
        if holds {
            &self.nbr_n
        } else {
            &self.nbr
        }
    }

    /// Add a displacement of every fluid particle of at most `d` to the
    /// tracked motion since `nbr_n`'s filter (a non-finite `d` ends it).
    pub(super) fn nbr_n_moved_by(&mut self, d: f64) {
        self.nbr_n_moved = match self.nbr_n_moved {
            Some(m) if d.is_finite() => Some(m + d),
            _ => None,
        };
    }

    /// Cutoff of a fresh neighbour list: the larger effective radius plus a
    /// skin of half a spacing or `reach` (how far a pair can close in the
    /// step), whichever is larger, at most a grid cell.
    pub(super) fn list_cutoff(&self, reach: f64) -> f64 {
        let re = self.kernel.re_n.max(self.kernel.re_l);
        (re + (0.5 * self.kernel.l0).max(reach)).min(self.grid.cell)
    }
}

/// Sort the dummy and the wall particles by cell (each group in its own index
/// range) and record their cell ranges in `cells`.
pub(super) fn sort_walls<const D: usize>(
    grid: &Grid<D>,
    p: &mut Particles<D>,
    cells: &mut GroupCells,
) {
    let nd = p.n_dummy;
    let fs = p.fluid_start();
    let (perm_d, dummy) = sort_by_cell(grid, &p.pos[..nd], 0);
    let (perm_w, wall) = sort_by_cell(grid, &p.pos[nd..fs], nd);
    permute_range(p, 0, &perm_d);
    permute_range(p, nd, &perm_w);
    cells.dummy = dummy;
    cells.wall = wall;
}

/// Sort the fluid particles by cell (after the walls: their index range
/// follows) and record their cell ranges in `cells`; returns the permutation,
/// `perm[new] = old` in fluid indices.
pub(super) fn sort_fluid<const D: usize>(
    grid: &Grid<D>,
    p: &mut Particles<D>,
    cells: &mut GroupCells,
) -> Vec<u32> {
    let fs = p.fluid_start();
    let (perm, fluid) = sort_by_cell(grid, &p.pos[fs..], fs);
    p.permute_fluid(&perm);
    cells.fluid = fluid;
    perm
}

fn permute_range<const D: usize>(p: &mut Particles<D>, base: usize, perm: &[u32]) {
    let n = perm.len();
    let old_pos: Vec<_> = p.pos[base..base + n].to_vec();
    let old_vel: Vec<_> = p.vel[base..base + n].to_vec();
    let old_p: Vec<_> = p.pressure[base..base + n].to_vec();
    let old_g: Vec<_> = p.shear_rate[base..base + n].to_vec();
    let old_id: Vec<_> = p.id[base..base + n].to_vec();
    let old_gate: Vec<_> = p.gate[base..base + n].to_vec();
    let old_depth: Vec<_> = p.depth[base..base + n].to_vec();
    for (k, &src) in perm.iter().enumerate() {
        let s = src as usize;
        p.pos[base + k] = old_pos[s];
        p.vel[base + k] = old_vel[s];
        p.pressure[base + k] = old_p[s];
        p.shear_rate[base + k] = old_g[s];
        p.id[base + k] = old_id[s];
        p.gate[base + k] = old_gate[s];
        p.depth[base + k] = old_depth[s];
    }
}
