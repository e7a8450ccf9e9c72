//! The viscous step: strain rate, effective viscosity, and the implicit solve.
//!
//! Strain rate `D = (grad u + grad u^T)/2` from the MPS gradient of velocity
//! (Koshizuka & Oka 1996, eq. 4, without the minimum), `gdot = sqrt(2 D:D)`
//! (physics.md 2). The viscous term `div(eta grad u)` uses the MPS Laplacian
//! with the harmonic mean `eta_ij = 2 eta_i eta_j / (eta_i + eta_j)`, treated
//! implicitly: `v - dt/rho L_eta(v) = u`, a symmetric positive definite
//! system (one per component) solved by conjugate gradients, so the stiff plug
//! viscosity eta_0 = eta (1 + 1/beta) of the seed's bi-viscosity law needs no
//! time-step cut. Wall and dummy particles do not move; the viscous term and
//! the strain rate see them with a mirrored no-slip velocity (below).
//!
//! No-slip walls (Morris, Fox & Zhu 1997, JCP 136): a wall particle at depth
//! `d_w` below the surface carries, for a fluid particle at distance `d_i`
//! above it, the mirrored velocity `-(d_w/d_i) u_i`, so a linear profile is
//! continued through the wall and vanishes on the surface itself. The pair
//! term then only scales the diagonal by `1 + min(d_w/d_i, 1.5)` (Morris's
//! cap), keeping the system symmetric positive definite. With the walls at
//! rest instead, the no-slip plane sat 0.5-0.8 l0 inside the wall: an inclined
//! Bingham film (validate bingham-poiseuille) slid at 6 mm/s on its floor and
//! ran 20-40 % fast.
//!
//! Splitting from the projection (`solver.viscous_splitting`). The implicit
//! operator `S = (I - dt/rho L_eta)^-1` acts on `u^n + dt f`, with `f = g -
//! grad p^n / rho` the net force of the last step, and `dt grad p^n / rho` is
//! added back after it: `u* = S(u^n + dt f) + dt grad p^n / rho`; the
//! projection then removes `dt grad p^(n+1) / rho` as before (incremental
//! pressure correction, Goda 1979, JCP 30; van Kan 1986, SIAM J. Sci. Stat.
//! Comput. 7). Its steady state solves `-L_eta u / rho = f` exactly.
//!
//! Two plainer splits were measured and left behind:
//! - `dt g` inside `S` (physics.md 1, step 1): under a hydrostatic balance the
//!   pressure carries the weight, but `S` damps `dt g` next to no-slip walls
//!   and the damped part is rotational, so the projection cannot remove it. A
//!   concrete layer at rest (examples/scenes/hard/rest-layer.toml) circulated
//!   at 1.4 mm/s rms, rising along the side walls.
//! - `u* = S u^n + dt g` (`gravity-after`): rests, but its steady state solves
//!   `-L_eta u / rho = f - dt L_eta f / rho`. Where `f` does not vanish at a
//!   no-slip wall (any sheared flow), the extra term is of the order of the
//!   viscous diffusion number `eta dt / (rho l0^2)` times `f` on the first
//!   rows: about 20 in the seed's unyielded concrete at dt = 2e-3 s. The
//!   L-flow value then depended on the time step (0.427 / 0.410 / 0.385 m at
//!   6 s for max_dt 2e-3 / 1e-3 / 5e-4 s).

use nalgebra::{SMatrix, SVector};

use crate::kernel::{weight_sq, Kernel};
use crate::linalg::{MultiSystem, SolveStats};
use crate::neighbors::NeighborList;
use crate::par;
use crate::particles::Particles;
use crate::sleep::{Awake, NOT_AN_UNKNOWN};

/// Largest ratio `d_w / d_i` of the mirrored wall velocity (Morris et al. 1997).
pub const MIRROR_CAP: f64 = 1.5;

/// Distance of every fluid particle (fluid-indexed) from the nearest solid
/// surface, estimated as the distance to the nearest wall/dummy particle minus
/// that particle's depth; infinite where no wall particle is a neighbour.
pub fn wall_distances<const D: usize>(p: &Particles<D>, nbr: &NeighborList, out: &mut Vec<f64>) {
    let fs = p.fluid_start();
    out.resize(p.n_fluid(), f64::INFINITY);
    par::fill(out, |f| {
        if p.is_asleep(f) {
            // read only for the rows of awake particles
            return f64::INFINITY;
        }
        let i = fs + f;
        let xi = p.pos[i];
        let mut best = f64::INFINITY;
        for &j in nbr.of(i) {
            let j = j as usize;
            if j < fs {
                best = best.min((p.pos[j] - xi).norm() - p.depth[j]);
            }
        }
        best
    });
}

/// Factor `1 + min(d_w/d_i, cap)` by which the mirrored velocity of a wall
/// particle at depth `d_w` scales a fluid particle's velocity difference to it.
#[inline]
pub fn no_slip_factor(depth: f64, gap: f64) -> f64 {
    if gap > 0.0 {
        1.0 + (depth / gap).min(MIRROR_CAP)
    } else {
        1.0 + MIRROR_CAP
    }
}

/// Strain-rate tensor `D = (grad u + grad u^T)/2` of every fluid particle
/// (indexed from 0 = first fluid) for the fluid velocity field `vel`
/// (fluid-indexed); wall particles carry the mirrored no-slip velocity.
///
/// `corrected`: the velocity gradient is multiplied by the inverse of the
/// first-order corrective matrix `C_i = sum x_ij x_ij^T w / r^2` (Khayyer &
/// Gotoh 2011, JCP 230; Randles & Libersky 1996), exact for linear velocity
/// fields where the neighbourhood is cut by the free surface. The plain sum
/// there sees only the slower particles below a surface particle and reports
/// the shear of the layer beneath: on an inclined film it flagged the whole
/// plug as yielded. Falls back to the plain sum where `C_i` is near-singular.
pub fn strain_rates<const D: usize>(
    k: &Kernel,
    p: &Particles<D>,
    nbr: &NeighborList,
    vel: &[SVector<f64, D>],
    gaps: &[f64],
    corrected: bool,
    out: &mut Vec<SMatrix<f64, D, D>>,
) {
    let fs = p.fluid_start();
    let nf = p.n_fluid();
    out.resize(nf, SMatrix::zeros());
    let coef = k.gradient_coefficient();
    par::fill(out, |f| {
        if p.is_asleep(f) {
            // at rest among neighbours at rest; its rate stays frozen (`sleep`)
            return SMatrix::zeros();
        }
        let i = fs + f;
        let xi = p.pos[i];
        let ui = vel[f];
        let mut g = SMatrix::<f64, D, D>::zeros();
        let mut c = SMatrix::<f64, D, D>::zeros();
        for &j in nbr.of(i) {
            let j = j as usize;
            let d = p.pos[j] - xi;
            let r2 = d.norm_squared();
            let w = weight_sq(r2, k.re_n);
            if w == 0.0 {
                continue;
            }
            let du = if j >= fs {
                vel[j - fs] - ui
            } else {
                -ui * no_slip_factor(p.depth[j], gaps[f])
            };
            g += du * d.transpose() * (w / r2);
            if corrected {
                c += d * d.transpose() * (w / r2);
            }
        }
        g *= coef;
        if corrected {
            let c = c * coef;
            let scale = c.trace() / D as f64;
            if let Some(inv) = c.try_inverse() {
                if inv.norm() * scale < 10.0 {
                    g *= inv;
                }
            }
        }
        (g + g.transpose()) * 0.5
    });
}

/// Equivalent shear rate `gdot = sqrt(2 D:D)` of a strain-rate tensor.
#[inline]
pub fn equivalent_rate<const D: usize>(d: &SMatrix<f64, D, D>) -> f64 {
    (2.0 * d.norm_squared()).sqrt()
}

/// Equivalent shear rate of the Shepard-smoothed strain-rate tensor over the
/// fluid neighbours within re_n. The tensor is averaged before its norm is
/// taken, so particle-scale fluctuations of the velocity cancel instead of
/// adding up: averaging the magnitude (tried first) kept a film's plug, sheared
/// at a tenth of pi_c on average, above the yield threshold everywhere
/// (physics.md 5: the noise that keeps a plug yielded).
pub fn smooth<const D: usize>(
    k: &Kernel,
    p: &Particles<D>,
    nbr: &NeighborList,
    raw: &[SMatrix<f64, D, D>],
    out: &mut Vec<f64>,
) {
    let fs = p.fluid_start();
    out.resize(raw.len(), 0.0);
    par::fill(out, |f| {
        if p.is_asleep(f) {
            // replaced by the frozen rate (`sleep::keep_frozen`)
            return 0.0;
        }
        let i = fs + f;
        let mut num = raw[f];
        let mut den = 1.0;
        for &j in nbr.of(i) {
            let j = j as usize;
            if j < fs {
                continue;
            }
            let w = weight_sq((p.pos[j] - p.pos[i]).norm_squared(), k.re_n);
            if w == 0.0 {
                // beyond re_n: adds nothing (a list may hold such pairs)
                continue;
            }
            num += raw[j - fs] * w;
            den += w;
        }
        equivalent_rate(&(num / den))
    });
}

/// The viscous matrix `A = I - dt/rho L_eta` of one step, row by row (module
/// doc; `c = dt/rho * 2d/(lambda n0)`).
struct ViscousOperator<'a, const D: usize> {
    k: &'a Kernel,
    p: &'a Particles<D>,
    nbr: &'a NeighborList,
    eta: &'a [f64],
    gaps: &'a [f64],
    c: f64,
    /// The one viscosity of every fluid particle, when they share it (a
    /// Newtonian fluid): a pair's harmonic mean is then that value, and the
    /// row takes it without the division (a third of the long operations of
    /// a water row, with the weight's square root and division). The mean's
    /// own rounding `(2 e e) / (e + e)` is at most an ulp from `e`, and none at
    /// water's 1e-3 Pa s (the fingerprints kept their bits).
    uniform: Option<f64>,
}

impl<const D: usize> ViscousOperator<'_, D> {
    /// Row of fluid particle `f`: calls `entry(g, -c eta_fg w_fg)` for every
    /// fluid neighbour `g` (fluid-indexed) within re_l and returns the
    /// diagonal, on which the wall pairs sit (Morris et al. 1997 mirror).
    #[inline]
    fn row(&self, f: usize, mut entry: impl FnMut(usize, f64)) -> f64 {
        let (k, p, eta) = (self.k, self.p, self.eta);
        let fs = p.fluid_start();
        let i = fs + f;
        let xi = p.pos[i];
        let mut diag = 1.0;
        for &j in self.nbr.of(i) {
            let j = j as usize;
            let w = weight_sq((p.pos[j] - xi).norm_squared(), k.re_l);
            if w == 0.0 {
                continue;
            }
            let eta_ij = if j >= fs {
                match self.uniform {
                    Some(e) => e,
                    None => {
                        let (a, b) = (eta[f], eta[j - fs]);
                        2.0 * a * b / (a + b)
                    }
                }
            } else {
                eta[f] * no_slip_factor(p.depth[j], self.gaps[f])
            };
            let v = self.c * eta_ij * w;
            diag += v;
            if j >= fs {
                entry(j - fs, -v);
            }
        }
        diag
    }

    /// The explicit update `u*_f = (2 b_f - (A b)_f) + dt a_f` of every fluid
    /// particle (`b` the right-hand side, `a` the pressure acceleration, both
    /// fluid-indexed), or None (with nothing written that the implicit path
    /// does not overwrite) when its residual bound exceeds `tol`.
    fn explicit(
        &self,
        tol: f64,
        b: &[[f64; D]],
        dt: f64,
        a: &[SVector<f64, D>],
        u_star: &mut [SVector<f64, D>],
    ) -> Option<SolveStats> {
        let m = par::fill_max(u_star, |f| {
            let bf = SVector::<f64, D>::from(b[f]);
            let mut ab = SVector::<f64, D>::zeros();
            let diag = self.row(f, |g, v| ab += SVector::<f64, D>::from(b[g]) * v);
            ab += bf * diag;
            (bf * 2.0 - ab + a[f] * dt, diag - 1.0)
        });
        let bound = explicit_residual_bound(m);
        (bound <= tol).then_some(SolveStats {
            iterations: 0,
            relative_residual: bound,
            converged: true,
        })
    }
}

/// Relative residual that the explicit update `v = (2I - A) b` leaves in the
/// implicit system `A v = b`, at most: with `A = I + M`, `b - A v = M^2 b`,
/// and Gershgorin bounds `||M||` by twice the largest `A_ii - 1` (the wall
/// pairs add to the diagonal only). `m` is that largest `A_ii - 1`.
#[inline]
pub fn explicit_residual_bound(m: f64) -> f64 {
    (2.0 * m) * (2.0 * m)
}

/// Whether the explicit update can be tried at all this step: its residual
/// bound on a full lattice row with the largest viscosity `eta_max`, doubled
/// for wall pairs (factor up to 1 + MIRROR_CAP) and compression, is within
/// `tol` ([`explicit_residual_bound`]). Water at its Courant step passes
/// (`A_ii - 1` about 1e-4); a yield-stress material never does.
pub fn explicit_may_suffice(k: &Kernel, eta_max: f64, density: f64, dt: f64, tol: f64) -> bool {
    let c = dt / density * k.laplacian_coefficient();
    explicit_residual_bound(2.0 * c * eta_max * k.n0_l) <= tol
}

/// The value every entry of `eta` holds, if they hold one (None when empty).
fn uniform_value(eta: &[f64]) -> Option<f64> {
    let first = *eta.first()?;
    eta.iter().all(|&e| e == first).then_some(first)
}

/// The largest effective viscosity (0 with no fluid).
pub fn max_viscosity(eta: &[f64]) -> f64 {
    eta.iter().fold(0.0f64, |a, &e| a.max(e))
}

/// Implicit viscous prediction. `pressure_accel[f]` (fluid-indexed) is the
/// acceleration the pressure is taken to supply this step: `grad p^n / rho`
/// for the incremental split, `g` for gravity-after (see the module doc).
/// `u_star[f]` receives `S(u^n + dt (g - a)) + dt a` with `a = pressure_accel[f]`.
///
/// When the viscous diffusion number is so small that the explicit update
/// `v = b + dt/rho L_eta b` already solves the implicit system to `tol`
/// ([`explicit_residual_bound`]; water at the Courant step: `A_ii - 1` about
/// 1e-4, bound 4e-8 against the default 1e-5), that update is the result and
/// no matrix is assembled, factored or iterated (issue 7: model only what the
/// scene needs). The statistics then report 0 iterations and the bound as
/// the residual. Stiff materials (concrete: `A_ii - 1` of order 1 to 100)
/// go to the implicit solve without that pass, from an estimate with the
/// largest viscosity.
///
/// `awake`: when some particles sleep (`crate::sleep`), the unknowns are the
/// awake ones only; a sleeping fluid neighbour enters like a wall at rest (its
/// pair term on the diagonal, `u = 0` on the right-hand side) and gets
/// `u_star = dt g`, the prediction of a body at rest for the PPE (its
/// corrected state is discarded: `sleep::Sleep::hold`). `None`: every fluid
/// particle is an unknown.
#[allow(clippy::too_many_arguments)]
pub fn implicit_predict<const D: usize>(
    k: &Kernel,
    p: &Particles<D>,
    nbr: &NeighborList,
    eta: &[f64],
    gaps: &[f64],
    density: f64,
    dt: f64,
    gravity: &SVector<f64, D>,
    pressure_accel: &[SVector<f64, D>],
    awake: Option<&Awake>,
    tol: f64,
    sys: &mut MultiSystem<D>,
    u_star: &mut Vec<SVector<f64, D>>,
) -> SolveStats {
    let fs = p.fluid_start();
    let nf = p.n_fluid();
    let op = ViscousOperator {
        k,
        p,
        nbr,
        eta,
        gaps,
        c: dt / density * k.laplacian_coefficient(),
        uniform: uniform_value(eta),
    };
    u_star.resize(nf, SVector::zeros());
    let rhs = |f: usize| -> SVector<f64, D> { p.vel[fs + f] + (gravity - pressure_accel[f]) * dt };
    if awake.is_none() && explicit_may_suffice(k, max_viscosity(eta), density, dt, tol) {
        sys.b.resize(nf, [0.0; D]);
        par::fill(&mut sys.b, |f| rhs(f).into());
        if let Some(stats) = op.explicit(tol, &sys.b, dt, pressure_accel, u_star) {
            return stats;
        }
    }
    // unknown k <-> fluid particle f (the identity without sleepers)
    let n = awake.map_or(nf, |a| a.rows.len());
    let fluid_of = |k: usize| awake.map_or(k, |a| a.rows[k] as usize);
    let unknown_of = |f: usize| match awake {
        None => f as u32,
        Some(a) => a.col[f],
    };
    sys.mat.assemble_into(n, |row, entries| {
        op.row(fluid_of(row), |g, v| {
            let col = unknown_of(g);
            if col != NOT_AN_UNKNOWN {
                entries.push((col, v));
            }
        })
    });
    let mut stats = SolveStats {
        converged: true,
        ..Default::default()
    };
    let MultiSystem {
        mat,
        b,
        x,
        cg,
        work,
    } = sys;
    b.resize(n, [0.0; D]);
    x.resize(n, [0.0; D]);
    // one factorisation serves the D component solves (same matrix)
    cg.prepare(mat);
    par::fill(b, |row| rhs(fluid_of(row)).into());
    // warm start from the right-hand side (the old velocity plus the kick)
    x.copy_from_slice(b);
    // the D components iterate together, each as its own solve would
    let per_comp = cg.solve_prepared_multi(mat, b, x, work, tol, 2000);
    for s in per_comp {
        stats.iterations += s.iterations;
        stats.relative_residual = stats.relative_residual.max(s.relative_residual);
        stats.converged &= s.converged;
    }
    if awake.is_some() {
        // a sleeping particle predicts like a body at rest without viscous
        // force or pressure yet (u^n = 0): the gravity kick, which the PPE
        // then balances, so the sleeping body keeps its hydrostatic pressure
        u_star.fill(*gravity * dt);
    }
    for row in 0..n {
        let f = fluid_of(row);
        for comp in 0..D {
            u_star[f][comp] = x[row][comp] + dt * pressure_accel[f][comp];
        }
    }
    stats
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shared_viscosity_is_found_and_a_varied_one_is_not() {
        assert_eq!(uniform_value(&[1e-3; 5]), Some(1e-3));
        assert_eq!(uniform_value(&[]), None);
        assert_eq!(uniform_value(&[50.0, 50.0, 2550.0]), None);
        // the pair mean it stands for, at water's viscosity, to the bit
        let e = 1e-3f64;
        assert_eq!((2.0 * e * e / (e + e)).to_bits(), e.to_bits());
    }
}
