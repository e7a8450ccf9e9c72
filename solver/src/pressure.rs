//! Pressure: number density at the predicted positions, the pressure Poisson
//! equation (PPE) and the pressure gradient.
//!
//! PPE (Koshizuka & Oka 1996, eq. 13; mixed source of Tanaka & Masunaga 2010,
//! physics.md 1 step 3), written as the symmetric positive definite system
//! `-lap(p)_i + rho alpha / dt^2 p_i = b_i` over fluid and wall particles, with
//! Dirichlet `p = 0` at the free surface (`n* < beta_s n0`). Negative pressures
//! are clipped. The gradient uses the neighbourhood minimum `p_hat` for
//! stability (Koshizuka & Oka 1996, eq. 11).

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
    prm: &PpeParams,
    sys: &mut System,
) -> SolveStats {
    let first = p.n_dummy;
    let fs = p.fluid_start();
    let rows = p.len() - first;
    let n0 = k.n0_n;
    surface.resize(rows, false);
    par::fill(surface, |r| {
        let i = first + r;
        nbr.of(i).is_empty() || n_star[r] < prm.surface_threshold * n0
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
        diag
    });
    b.resize(rows, 0.0);
    par::fill(b, |r| {
        if surface[r] {
            return 0.0;
        }
        let i = first + r;
        let mut rhs = density_coef * (n_star[r] - n0) / n0;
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
