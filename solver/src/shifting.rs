//! Particle shifting: a small displacement per step that keeps the particle
//! distribution isotropic (Xu, Stansby & Laurence 2009, J. Comput. Phys. 228,
//! eq. 15), with the free-surface rule of Lind et al. (2012, J. Comput.
//! Phys. 231): a particle in the free surface keeps only the part of its shift
//! along the surface. As written, that part is nothing: the normal is taken
//! from the shift's own sum, so the shift is parallel to it and a surface
//! particle does not shift (round-off only; found in the eleventh session,
//! `a_surface_particle_does_not_shift`). A normal from a separate estimate
//! (the kernel-weighted sum over re_l, tried with a temporary switch) lets
//! surface particles shift along the surface: water at rest has 16-22 % less
//! kinetic energy (12 mm tank after 1 s 0.054 against 0.069 J, max 0.25
//! against 0.29 m/s over 3 s; the 1.44 m tank 0.249 against 0.297 J), the
//! dam-break front runs 0.5-1.2 points further ahead of Martin & Moyce, and
//! the seed-beta film at 2.5 mm reads 4.26 % against 4.06 %, its plug 0.2
//! against 2.6 mm (docs/BENCH.md). Not done here: it changes every
//! free-surface result, so it needs the full re-validation. Nor is the
//! projection replaced by a plain zero: the round-off it leaves is part of
//! the validated bits (the dam-break fingerprint changes without it).
//!
//! `dr_i = C alpha_i sum_j (rbar_i / r_ij)^2 (x_i - x_j) / r_ij`, the sum over
//! the neighbours within `re_n`, `rbar_i` their mean distance (Xu et al. 2009),
//! and `alpha_i = |u_i| dt` the distance the particle travels in the step: the
//! local scale of Skillen et al. (2013, Comput. Methods Appl. Mech. Eng. 265),
//! so a particle at rest does not shift (a settled deposit stays where it
//! is). At most `MAX_SHIFT_L0 l0` per step. Off (C = 0) unless the scene sets
//! `solver.particle_shifting`.
//!
//! Unyielded particles (the seed's flag `gdot < pi_c`, only where the material
//! has a yield stress) do not shift: a plug moves as a rigid body and its
//! lattice does not deform, while `|u| dt` is not Galilean invariant and would
//! move a moving plug's particles against each other, shear it and yield it.
//! Measured (`validate bingham-poiseuille`, the inclined film, plug theory
//! 15 mm): at 2.5 mm and beta 0.2 the plug from the profile is 13.3 mm with
//! this rule, 2.3 mm with every particle shifting, 15.9 mm without shifting;
//! a free-falling block keeps its shape to round-off
//! (`physics::a_falling_unyielded_block_keeps_its_shape`; 0.25 l0 of
//! distortion in 0.15 s without the rule). Water never has the flag, so its
//! results do not change.
//!
//! Why: without it a lattice under a steady pure strain (a column spreading on
//! a floor) keeps its rows and columns; the MPS number density of such a
//! stretched lattice is not that of an isotropic one at the same area per
//! particle, so the PPE, which holds `n* = n0`, holds the wrong volume. At the
//! bottom of the 5 mm mirrored slump the centre rows opened to about 1.5 l0
//! apart sideways, fell below the free-surface threshold, lost their pressure
//! and collapsed within 0.13 s (`hard_cases::mirrored_slump_at_5_mm_stays_finite`).
//! A shift also rearranges the lattice a sheared flow builds, and it cuts the
//! spurious motion of water at rest (kinetic energy of the 12 mm hydrostatic
//! tank halved at C = 0.3).

use nalgebra::SVector;

use crate::kernel::Kernel;
use crate::neighbors::NeighborList;
use crate::par;

/// The largest shift of one step, in l0.
pub const MAX_SHIFT_L0: f64 = 0.2;

/// Shifts of the `nf` fluid particles (fluid-indexed; row `fluid_start + f`
/// of `x` and `nbr`). `alpha_of(f)`: the length scale alpha of particle f (m);
/// `surface(f)`: whether fluid particle f is in the
/// free surface. Every neighbour within `re_n` takes part, wall and dummy
/// particles too (as in the number density), so the fluid keeps its spacing
/// from the walls.
#[allow(clippy::too_many_arguments)]
pub fn displacements<const D: usize>(
    k: &Kernel,
    nbr: &NeighborList,
    x: &[SVector<f64, D>],
    alpha_of: impl Fn(usize) -> f64 + Sync,
    nf: usize,
    fluid_start: usize,
    surface: impl Fn(usize) -> bool + Sync,
    coefficient: f64,
    out: &mut Vec<SVector<f64, D>>,
) {
    out.resize(nf, SVector::zeros());
    let re2 = k.re_n * k.re_n;
    let cap = MAX_SHIFT_L0 * k.l0;
    par::fill(out, |f| {
        let i = fluid_start + f;
        let xi = x[i];
        let alpha = alpha_of(f);
        if alpha == 0.0 {
            return SVector::zeros();
        }
        let mut sum_r = 0.0;
        let mut count = 0usize;
        let mut dir = SVector::<f64, D>::zeros();
        for &j in nbr.of(i) {
            let d = xi - x[j as usize];
            let r2 = d.norm_squared();
            if r2 >= re2 || r2 == 0.0 {
                continue;
            }
            let r = r2.sqrt();
            sum_r += r;
            count += 1;
            // (x_i - x_j) / r^3; rbar^2 applied after the loop
            dir += d / (r2 * r);
        }
        if count == 0 {
            return SVector::zeros();
        }
        let rbar = sum_r / count as f64;
        let mut dr = dir * (coefficient * alpha * rbar * rbar);
        if surface(f) {
            // the sum points away from the neighbours: along the outward normal.
            // `dr` is parallel to `dir`, so this leaves round-off only (module doc).
            let n = dir.norm();
            if n > 0.0 {
                let normal = dir / n;
                dr -= normal * normal.dot(&dr);
            }
        }
        let len = dr.norm();
        if len > cap {
            dr *= cap / len;
        }
        dr
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    const L0: f64 = 0.01;

    /// Brute-force neighbour list (cutoff 3.1 l0) of points that are all "fluid".
    fn list(x: &[Vector2<f64>]) -> NeighborList {
        let mut offsets = vec![0u32];
        let mut index = Vec::new();
        for (i, xi) in x.iter().enumerate() {
            for (j, xj) in x.iter().enumerate() {
                if i != j && (xi - xj).norm() < 3.1 * L0 {
                    index.push(j as u32);
                }
            }
            offsets.push(index.len() as u32);
        }
        NeighborList {
            first: 0,
            offsets,
            index,
            cutoff: 3.1 * L0,
        }
    }

    /// A square block of `n x n` particles at spacing l0, row-major from (0, 0).
    fn block(n: usize) -> Vec<Vector2<f64>> {
        (0..n * n)
            .map(|k| Vector2::new((k % n) as f64 * L0, (k / n) as f64 * L0))
            .collect()
    }

    fn shifts(x: &[Vector2<f64>], surface: impl Fn(usize) -> bool + Sync) -> Vec<Vector2<f64>> {
        let k = Kernel::new(2, L0, 2.1, 3.1);
        let mut out = Vec::new();
        displacements(
            &k,
            &list(x),
            x,
            |_| 0.1 * L0,
            x.len(),
            0,
            surface,
            1.0,
            &mut out,
        );
        out
    }

    #[test]
    fn a_regular_lattice_does_not_shift_inside() {
        let x = block(9);
        let centre = 4 * 9 + 4;
        let d = shifts(&x, |_| false)[centre];
        assert!(d.norm() < 1e-15 * L0, "shift {d:?}");
    }

    #[test]
    fn a_crowded_particle_moves_away_from_its_closest_neighbour() {
        let mut x = block(9);
        let centre = 4 * 9 + 4;
        x[centre].x += 0.3 * L0; // towards its right neighbour
        let d = shifts(&x, |_| false)[centre];
        assert!(d.x < -1e-4 * L0, "shift {d:?} should point back to -x");
        assert!(
            d.y.abs() < 1e-12 * L0,
            "no sideways shift by symmetry: {d:?}"
        );
        assert!(d.norm() <= MAX_SHIFT_L0 * L0 * (1.0 + 1e-12));
    }

    /// What the surface rule does as written (module doc): the normal comes
    /// from the shift's own sum, so nothing is left of a surface particle's
    /// shift. Fails when a separate normal estimate comes in (then assert the
    /// tangential part instead: back towards -x).
    #[test]
    fn a_surface_particle_does_not_shift() {
        let n = 9;
        let mut x = block(n);
        let top = (n - 1) * n + 4; // in the top row, the free surface
        x[top].x += 0.3 * L0;
        let free = shifts(&x, |_| false)[top];
        let d = shifts(&x, |f| f == top)[top];
        // without the surface rule it is pushed out of the fluid (+y) and back (-x)
        assert!(free.y > 1e-3 * L0, "free shift {free:?}");
        assert!(free.x < -1e-3 * L0, "free shift {free:?}");
        // with it: round-off only (measured 4e-19 m)
        assert!(d.norm() < 1e-12 * L0, "surface shift {d:?}");
    }

    #[test]
    fn a_particle_at_rest_does_not_shift() {
        let mut x = block(5);
        x[12].x += 0.3 * L0;
        let k = Kernel::new(2, L0, 2.1, 3.1);
        let mut out = Vec::new();
        displacements(
            &k,
            &list(&x),
            &x,
            |_| 0.0,
            x.len(),
            0,
            |_| false,
            1.0,
            &mut out,
        );
        assert!(out.iter().all(|d| *d == Vector2::zeros()));
    }
}
