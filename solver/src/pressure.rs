//! Pressure: number density at the predicted positions, the pressure Poisson
//! equation (PPE) and the pressure gradient.
//!
//! PPE (Koshizuka & Oka 1996, eq. 13; mixed source of Tanaka & Masunaga 2010,
//! physics.md 1 step 3), written as the symmetric positive definite system
//! `-lap(p)_i + rho alpha / dt^2 p_i = b_i` over fluid and wall particles, with
//! Dirichlet `p = 0` at the free surface (`n* < beta_s n0`). Negative pressures
//! are clipped. The gradient uses the neighbourhood minimum `p_hat` for
//! stability (Koshizuka & Oka 1996, eq. 11).
//!
//! The Dirichlet test is a switch: a row whose n* crosses beta_s loses or
//! gains its pressure in one step, and the particles beside it are kicked
//! by about `g dt`. Wall rows take the same test, so under a settling
//! Bingham deposit the floor's top wall row, whose fluid half is disordered,
//! sits at n* = 0.970 n0 and flips every few steps (docs/BENCH.md, twelfth
//! session). The opt-in `solver.surface_ramp` (`PpeParams::surface_ramp`)
//! replaces the switch by a ramp: a row with `beta_s <= n*/n0 < ramp` has its
//! diagonal divided by `1 - s`, `s = (ramp - n*/n0) / (ramp - beta_s)` (at
//! most [`RAMP_MAX`]), so its pressure falls continuously to zero as n*
//! approaches beta_s. A larger diagonal keeps the matrix symmetric positive
//! definite.
//!
//! Thin walls: a wall or gate one lattice layer thick with reachable space on
//! both sides (the L's front wall and gate at 24 mm, 20 mm and 1/60 m, the
//! reinforcing bars of `formwork-pour`; `SolidCells::is_thin`) has no solid
//! behind it, so its particles read about 0.6 n0 whatever the fluid does.
//! The free-surface test would hold them at p = 0 and the fluid beside them
//! would press into a wall that pushes back with nothing but the collision
//! guard. Water at rest in the L's column with the gate closed rattled up to
//! 5.5 m/s that way (kinetic energy up to 7.2 J against 0.024 J beside a
//! two-layer wall, 20 mm; docs/BENCH.md, sixteenth session). So such a
//! particle is a Dirichlet row only when no fluid lies within re_n of it, and
//! its row has no density term (its deficit is not a compression): its
//! pressure comes from the fluid beside it through the Laplacian and the
//! velocity divergence, as at a thick wall's surface. Walls two layers thick
//! or more keep the rules above (no bit of them changes).

use nalgebra::{SMatrix, SVector};

use crate::kernel::{weight_sq, Kernel};
use crate::linalg::{SolveStats, System};
use crate::neighbors::NeighborList;
use crate::par;
use crate::particles::Particles;
use crate::scene::PpeSource;

/// Number density with re_n at positions `x`, for the rows `n_dummy..len`.
pub fn number_density<const D: usize>(
    k: &Kernel,
    p: &Particles<D>,
    nbr: &NeighborList,
    x: &[SVector<f64, D>],
    out: &mut Vec<f64>,
) {
    let first = p.n_dummy;
    out.resize(p.len() - first, 0.0);
    par::fill(out, |r| {
        let i = first + r;
        let xi = x[i];
        nbr.of(i)
            .iter()
            .map(|&j| weight_sq((x[j as usize] - xi).norm_squared(), k.re_n))
            .sum()
    });
}

/// Largest `s` of the surface ramp: the diagonal of a row just above beta_s is
/// at most 1000 times its own, so the row carries about a thousandth of the
/// pressure it would without the ramp, next to the zero of the Dirichlet row
/// it turns into below beta_s.
pub const RAMP_MAX: f64 = 0.999;

/// The ramp's factor on a row's diagonal (module doc): 1 outside the ramp,
/// `1 / (1 - s)` inside, for `q = n*/n0`, threshold `lo`, ramp top `hi`; 1
/// everywhere for an empty ramp (`hi <= lo`, which scene validation refuses).
#[inline]
pub fn ramp_factor(q: f64, lo: f64, hi: f64) -> f64 {
    if q >= hi || hi <= lo {
        1.0
    } else {
        1.0 / (1.0 - ((hi - q) / (hi - lo)).clamp(0.0, RAMP_MAX))
    }
}

/// Settings of one PPE solve.
pub struct PpeParams {
    pub density: f64,
    pub dt: f64,
    /// Step the adaptive rule would take: scales the density term and the
    /// compressibility so a shortened step (to hit a communication point) stays tame.
    pub dt_ref: f64,
    pub gamma: f64,
    pub alpha: f64,
    pub source: PpeSource,
    pub surface_threshold: f64,
    /// `solver.surface_ramp`: n*/n0 where the ramp into the Dirichlet
    /// condition starts (module doc); None switches at the threshold.
    pub surface_ramp: Option<f64>,
    pub tol: f64,
    pub max_iter: usize,
}

/// Assemble and solve the PPE at positions `x` with fluid velocities `u_star`
/// (fluid-indexed). `p.pressure` holds the warm start and receives the result.
/// `nbr_n` may be `nbr` or its pairs within re_n at `x` (the divergence term).
/// `surface[r]` marks Dirichlet rows. Returns the solve statistics.
#[allow(clippy::too_many_arguments)]
pub fn solve<const D: usize>(
    k: &Kernel,
    p: &mut Particles<D>,
    nbr: &NeighborList,
    nbr_n: &NeighborList,
    x: &[SVector<f64, D>],
    u_star: &[SVector<f64, D>],
    n_star: &[f64],
    surface: &mut Vec<bool>,
    thin: &(dyn Fn(&SVector<f64, D>) -> bool + Sync),
    prm: &PpeParams,
    sys: &mut System,
) -> SolveStats {
    let first = p.n_dummy;
    let fs = p.fluid_start();
    let rows = p.len() - first;
    let n0 = k.n0_n;
    let re_n2 = k.re_n * k.re_n;
    // a thin wall's particle touching fluid: its number density lacks the
    // solid behind it, not fluid (`SolidCells::is_thin`)
    let wet_thin = |i: usize| {
        i < fs
            && thin(&x[i])
            && nbr
                .of(i)
                .iter()
                .any(|&j| j as usize >= fs && (x[j as usize] - x[i]).norm_squared() < re_n2)
    };
    surface.resize(rows, false);
    par::fill(surface, |r| {
        let i = first + r;
        nbr.of(i).is_empty() || (n_star[r] < prm.surface_threshold * n0 && !wet_thin(i))
    });
    let surface: &[bool] = surface;
    let a = k.laplacian_coefficient();
    let grad_c = k.gradient_coefficient();
    let rho = prm.density;
    let diag_extra = rho * prm.alpha / (prm.dt_ref * prm.dt_ref);
    let density_coef = prm.gamma * rho / (prm.dt_ref * prm.dt_ref);
    let div_coef = match prm.source {
        PpeSource::Density => 0.0,
        PpeSource::Mixed => (1.0 - prm.gamma) * rho / prm.dt,
    };
    let vel = |j: usize| -> SVector<f64, D> {
        if j >= fs {
            u_star[j - fs]
        } else {
            SVector::zeros()
        }
    };
    let System { mat, b, x: sol, cg } = sys;
    mat.assemble_into(rows, |r, entries| {
        if surface[r] {
            return 1.0;
        }
        let i = first + r;
        let xi = x[i];
        let mut diag = diag_extra;
        for &j in nbr.of(i) {
            let j = j as usize;
            if j < first {
                continue;
            }
            let w = weight_sq((x[j] - xi).norm_squared(), k.re_l);
            if w == 0.0 {
                continue;
            }
            let v = a * w;
            diag += v;
            if !surface[j - first] {
                entries.push(((j - first) as u32, -v));
            }
        }
        match prm.surface_ramp {
            Some(hi) => diag * ramp_factor(n_star[r] / n0, prm.surface_threshold, hi),
            None => diag,
        }
    });
    b.resize(rows, 0.0);
    par::fill(b, |r| {
        if surface[r] {
            return 0.0;
        }
        let i = first + r;
        let mut rhs = if i < fs && thin(&x[i]) {
            0.0
        } else {
            density_coef * (n_star[r] - n0) / n0
        };
        if div_coef != 0.0 {
            let xi = x[i];
            let ui = vel(i);
            let mut div = 0.0;
            for &j in nbr_n.of(i) {
                let j = j as usize;
                let d = x[j] - xi;
                let r2 = d.norm_squared();
                let w = weight_sq(r2, k.re_n);
                if w != 0.0 {
                    div += (vel(j) - ui).dot(&d) * w / r2;
                }
            }
            rhs -= div_coef * grad_c * div;
        }
        rhs
    });
    sol.clear();
    sol.extend_from_slice(&p.pressure[first..]);
    for (r, s) in sol.iter_mut().enumerate() {
        if surface[r] {
            *s = 0.0;
        }
    }
    let stats = cg.solve(mat, b, sol, prm.tol, prm.max_iter);
    for (r, s) in sol.iter().enumerate() {
        p.pressure[first + r] = if s.is_finite() { s.max(0.0) } else { *s };
    }
    for v in &mut p.pressure[..first] {
        *v = 0.0;
    }
    stats
}

/// Pressure gradient at positions `x` for every fluid particle (fluid-indexed),
/// with the neighbourhood minimum `p_hat` (Koshizuka & Oka 1996, eq. 11).
///
/// `corrected`: the sum is multiplied by the inverse of the first-order corrective
/// matrix `C_i = d/n0 sum (x_ij x_ij^T) w / r^2` (Khayyer & Gotoh 2011, JCP 230),
/// exact for linear fields even where the neighbourhood is cut by the free
/// surface; falls back to the plain sum where `C_i` is near-singular. In our
/// hydrostatic tank the plain form let a surface sloshing mode grow until the
/// run blew up; the corrected form keeps it bounded (see the issue note).
pub fn gradient<const D: usize>(
    k: &Kernel,
    p: &Particles<D>,
    nbr: &NeighborList,
    x: &[SVector<f64, D>],
    corrected: bool,
    out: &mut Vec<SVector<f64, D>>,
) {
    let first = p.n_dummy;
    let fs = p.fluid_start();
    out.resize(p.n_fluid(), SVector::zeros());
    let coef = k.gradient_coefficient();
    let re2 = k.re_n * k.re_n;
    par::fill(out, |f| {
        let i = fs + f;
        let xi = x[i];
        let mut p_hat = p.pressure[i];
        for &j in nbr.of(i) {
            let j = j as usize;
            if j >= first && (x[j] - xi).norm_squared() < re2 {
                p_hat = p_hat.min(p.pressure[j]);
            }
        }
        let mut g = SVector::<f64, D>::zeros();
        let mut c = SMatrix::<f64, D, D>::zeros();
        for &j in nbr.of(i) {
            let j = j as usize;
            if j < first {
                continue;
            }
            let d = x[j] - xi;
            let r2 = d.norm_squared();
            let w = weight_sq(r2, k.re_n);
            if w != 0.0 {
                g += d * ((p.pressure[j] - p_hat) * w / r2);
                if corrected {
                    c += d * d.transpose() * (w / r2);
                }
            }
        }
        g *= coef;
        if corrected {
            let c = c * coef;
            let scale = c.trace() / D as f64;
            if let Some(inv) = c.try_inverse() {
                if inv.norm() * scale < 10.0 {
                    return inv * g;
                }
            }
        }
        g
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    const L0: f64 = 0.01;
    const N: usize = 11;

    /// A square block of `N x N` fluid particles at spacing l0 that converges
    /// on its centre (`u* = -(x - centre)`, so the divergence source makes
    /// every interior pressure positive), with a brute-force neighbour list.
    fn converging_block() -> (Particles<2>, NeighborList, Vec<Vector2<f64>>) {
        let mut p = Particles::<2>::empty();
        let c = (N - 1) as f64 * L0 / 2.0;
        for k in 0..N * N {
            let x = Vector2::new((k % N) as f64 * L0, (k / N) as f64 * L0);
            p.push_fluid(x, Vector2::zeros());
        }
        let mut offsets = vec![0u32];
        let mut index = Vec::new();
        for i in 0..p.len() {
            for j in 0..p.len() {
                if i != j && (p.pos[i] - p.pos[j]).norm() < 3.1 * L0 {
                    index.push(j as u32);
                }
            }
            offsets.push(index.len() as u32);
        }
        let nbr = NeighborList {
            first: 0,
            offsets,
            index,
            cutoff: 3.1 * L0,
        };
        let u: Vec<_> = p.pos.iter().map(|x| -(x - Vector2::new(c, c))).collect();
        (p, nbr, u)
    }

    /// Pressure of the centre particle with its n* set to `q n0`.
    fn centre_pressure(q: f64, ramp: Option<f64>) -> f64 {
        let k = Kernel::new(2, L0, 2.1, 3.1);
        let (mut p, nbr, u) = converging_block();
        let x = p.pos.clone();
        let mut n_star = Vec::new();
        number_density(&k, &p, &nbr, &x, &mut n_star);
        let centre = (N / 2) * N + N / 2;
        n_star[centre] = q * k.n0_n;
        let prm = PpeParams {
            density: 1000.0,
            dt: 1e-3,
            dt_ref: 1e-3,
            gamma: 0.0,
            alpha: 0.0,
            source: PpeSource::Mixed,
            surface_threshold: 0.97,
            surface_ramp: ramp,
            tol: 1e-12,
            max_iter: 1000,
        };
        let mut surface = Vec::new();
        let mut sys = System::with_incomplete_cholesky();
        let stats = solve(
            &k,
            &mut p,
            &nbr,
            &nbr,
            &x,
            &u,
            &n_star,
            &mut surface,
            &|_| false,
            &prm,
            &mut sys,
        );
        assert!(stats.converged, "{stats:?}");
        assert_eq!(surface[centre], q < 0.97);
        p.pressure[centre]
    }

    #[test]
    fn the_ramp_factor_rises_from_one_to_its_cap() {
        assert_eq!(ramp_factor(0.99, 0.97, 0.99), 1.0);
        assert_eq!(ramp_factor(1.2, 0.97, 0.99), 1.0);
        assert!((ramp_factor(0.98, 0.97, 0.99) - 2.0).abs() < 1e-12);
        assert!((ramp_factor(0.97, 0.97, 0.99) - 1.0 / (1.0 - RAMP_MAX)).abs() < 1e-9);
        // an empty ramp (hi <= lo) changes nothing instead of dividing by zero
        assert_eq!(ramp_factor(0.9, 0.97, 0.97), 1.0);
        assert_eq!(ramp_factor(0.9, 0.97, 0.96), 1.0);
        let mut last = 1.0;
        for k in 0..=200 {
            let f = ramp_factor(0.99 - 0.02 * k as f64 / 200.0, 0.97, 0.99);
            assert!(f >= last, "not monotone at step {k}: {f} < {last}");
            last = f;
        }
    }

    /// Without the ramp a row's pressure drops from its full value to zero
    /// when its n* crosses the threshold (the kick of the module doc); with
    /// it the pressure falls continuously and is already near zero just above
    /// the threshold, and a row above the ramp is untouched.
    #[test]
    fn the_surface_ramp_takes_a_row_to_zero_pressure_continuously() {
        let full = centre_pressure(1.0, None);
        assert!(full > 1.0, "centre pressure {full} Pa");
        // the switch: the same pressure just above the threshold, 0 below
        let above = centre_pressure(0.9701, None);
        assert!((above - full).abs() < 1e-9 * full, "{above} against {full}");
        assert_eq!(centre_pressure(0.9699, None), 0.0);
        // the ramp (which also softens the block's outer rows, so compare
        // with the ramped block's own centre at n* = n0)
        let full_r = centre_pressure(1.0, Some(0.99));
        assert!(
            (full_r - full).abs() < 0.05 * full,
            "{full_r} against {full}"
        );
        assert_eq!(centre_pressure(0.995, Some(0.99)), full_r);
        let p98 = centre_pressure(0.98, Some(0.99));
        let p975 = centre_pressure(0.975, Some(0.99));
        let p9701 = centre_pressure(0.9701, Some(0.99));
        assert!(
            p98 < 0.9 * full_r && p98 > 0.2 * full_r,
            "{p98} of {full_r}"
        );
        assert!(p975 < p98 && p9701 < p975, "{p98} {p975} {p9701}");
        assert!(
            p9701 < 1e-2 * full_r,
            "{p9701} of {full_r} just above the threshold"
        );
        assert_eq!(centre_pressure(0.9699, Some(0.99)), 0.0);
    }
}
