//! Block Gauss-Seidel smoother of the PPE's aggregation multigrid in 2D
//! (issue 7; 3D keeps block IC(0), `multigrid::Smoother`).
//!
//! The rows are cut into the fixed blocks of `par::CHUNK` rows that the
//! matrix is stored in (particles are sorted by cell, so a block is a compact
//! patch of space). Within a block a sweep is Gauss-Seidel, couplings to other
//! blocks are dropped (block Jacobi between them): the "hybrid Gauss-Seidel"
//! of parallel algebraic multigrid (Baker, Falgout, Kolev & Yang 2011,
//! SIAM J. Sci. Comput. 33, 2864). Blocks sweep in parallel and the result
//! does not depend on the thread count.
//!
//! With `M = D + L_b` (D the diagonal, `L_b` the strictly lower in-block part
//! of the symmetric matrix A) the forward sweep is `M^-1` and the backward
//! sweep `M^-T`; a V-cycle that pre-smooths with one and post-smooths with the
//! other is symmetric. It is positive definite when the smoother converges in
//! the energy norm, i.e. when `M + M^T - A = D - O` is positive definite, O the
//! dropped couplings between blocks. The PPE matrices (and their Galerkin
//! coarse matrices, whose piecewise-constant prolongation keeps the property)
//! are diagonally dominant M-matrices, whose diagonal exceeds the sum of the
//! dropped couplings in every row that couples within its block.
//!
//! Against the block IC(0) smoother (every level's until the nineteenth
//! session, and still 3D's), a sweep does half the work of an IC(0) apply
//! (one triangle of A instead of both triangles of the factor) and its setup
//! factors nothing: per row it finds where the in-block entries start, split
//! at the diagonal and end, and takes the diagonal's reciprocal. Measured in
//! the nineteenth session (docs/BENCH.md).

use crate::linalg::{for_each_block, set_up_blocks, Csr, LOCAL};
use crate::mem::{vec_bytes, vec_bytes_with};
use crate::par;

/// One block's sweeps: per local row the offsets, in the chunk's column and
/// value arrays, of its in-block entries below the diagonal (`lower..mid`)
/// and above it (`mid..upper`), and the reciprocal of the diagonal.
#[derive(Debug, Clone, Default)]
struct GsBlock {
    lower: Vec<u32>,
    mid: Vec<u32>,
    upper: Vec<u32>,
    inv_diag: Vec<f64>,
}

impl GsBlock {
    /// Set up rows `lo..hi` of `a` (one chunk).
    fn setup(&mut self, a: &Csr, lo: usize, hi: usize) {
        debug_assert!(lo.is_multiple_of(par::CHUNK) && hi - lo <= par::CHUNK);
        let (cols, _, ptr) = a.chunk_full(lo / par::CHUNK);
        self.lower.clear();
        self.mid.clear();
        self.upper.clear();
        self.inv_diag.clear();
        for i in lo..hi {
            let (s, e) = (ptr[i - lo] as usize, ptr[i - lo + 1] as usize);
            let row = &cols[s..e];
            let offset = |bound: usize| (s + row.partition_point(|&j| (j as usize) < bound)) as u32;
            self.lower.push(offset(lo));
            self.mid.push(offset(i));
            self.upper.push(offset(hi));
            let d = a.diag[i];
            // A's diagonal is positive (an M-matrix); guard a zero anyway
            self.inv_diag.push(if d != 0.0 { 1.0 / d } else { 1.0 });
        }
    }

    /// zb = (D + L_b)^-1 rb.
    fn forward(&self, cols: &[u32], vals: &[f64], rb: &[f64], zb: &mut [f64]) {
        for i in 0..zb.len() {
            let (s, e) = (self.lower[i] as usize, self.mid[i] as usize);
            let mut acc = rb[i];
            for (v, c) in vals[s..e].iter().zip(&cols[s..e]) {
                acc -= v * zb[*c as usize & LOCAL];
            }
            zb[i] = acc * self.inv_diag[i];
        }
    }

    /// In place, zb = (D + U_b)^-1 zb, or with `times_diag` zb = (D + U_b)^-1 D zb
    /// (the second half of the symmetric sweep).
    fn backward(&self, cols: &[u32], vals: &[f64], zb: &mut [f64], times_diag: bool) {
        for i in (0..zb.len()).rev() {
            let (s, e) = (self.mid[i] as usize, self.upper[i] as usize);
            let mut acc = 0.0;
            for (v, c) in vals[s..e].iter().zip(&cols[s..e]) {
                acc += v * zb[*c as usize & LOCAL];
            }
            zb[i] = if times_diag {
                zb[i] - acc * self.inv_diag[i]
            } else {
                (zb[i] - acc) * self.inv_diag[i]
            };
        }
    }
}

/// Block Gauss-Seidel sweeps of one matrix (module doc). Valid only with the
/// matrix it was set up from, which every call passes back.
#[derive(Debug, Clone, Default)]
pub struct BlockGs {
    blocks: Vec<GsBlock>,
    n: usize,
}

impl BlockGs {
    /// Heap bytes of the buffers (capacities).
    pub fn heap_bytes(&self) -> usize {
        vec_bytes_with(&self.blocks, |b| {
            vec_bytes(&b.lower) + vec_bytes(&b.mid) + vec_bytes(&b.upper) + vec_bytes(&b.inv_diag)
        })
    }

    /// Set up the sweeps of `a` in this smoother's buffers.
    pub fn setup(&mut self, a: &Csr) {
        self.n = a.rows();
        set_up_blocks(&mut self.blocks, self.n, |blk, lo, hi| blk.setup(a, lo, hi));
    }

    /// `sweep(block, cols, vals, r_b, z_b)` on every block of `a` in
    /// parallel, with the block's rows of `r` and `z`.
    fn sweep_blocks(
        &self,
        a: &Csr,
        r: &[f64],
        z: &mut [f64],
        sweep: impl Fn(&GsBlock, &[u32], &[f64], &[f64], &mut [f64]) + Sync,
    ) {
        debug_assert_eq!(a.rows(), self.n);
        let blocks = &self.blocks;
        for_each_block(self.n, z, |b, lo, zb| {
            let (cols, vals, _) = a.chunk_full(b);
            sweep(&blocks[b], cols, vals, &r[lo..lo + zb.len()], zb);
        });
    }

    /// z = M^-1 r, the forward sweep from zero (pre-smoothing).
    pub fn forward(&self, a: &Csr, r: &[f64], z: &mut [f64]) {
        self.sweep_blocks(a, r, z, |blk, cols, vals, rb, zb| {
            blk.forward(cols, vals, rb, zb)
        });
    }

    /// `r = b - A x` for x = M^-1 b (just computed by [`BlockGs::forward`]):
    /// since `(D + L_b) x = b`, `r = -(U_b + O) x`, the row's entries above
    /// the diagonal and those outside the block, about half of A's entries.
    pub fn forward_residual(&self, a: &Csr, x: &[f64], r: &mut [f64]) {
        debug_assert_eq!(a.rows(), self.n);
        let blocks = &self.blocks;
        for_each_block(self.n, r, |b, _, rb| {
            let (cols, vals, ptr) = a.chunk_full(b);
            let blk = &blocks[b];
            for (k, ri) in rb.iter_mut().enumerate() {
                let (s, e) = (ptr[k] as usize, ptr[k + 1] as usize);
                let (l, m) = (blk.lower[k] as usize, blk.mid[k] as usize);
                let mut acc = 0.0;
                for (v, c) in vals[s..l].iter().zip(&cols[s..l]) {
                    acc += v * x[*c as usize];
                }
                for (v, c) in vals[m..e].iter().zip(&cols[m..e]) {
                    acc += v * x[*c as usize];
                }
                *ri = -acc;
            }
        });
    }

    /// z = M^-T r, the backward sweep from zero (post-smoothing; the adjoint of
    /// [`BlockGs::forward`]).
    pub fn backward(&self, a: &Csr, r: &[f64], z: &mut [f64]) {
        self.sweep_blocks(a, r, z, |blk, cols, vals, rb, zb| {
            zb.copy_from_slice(rb);
            blk.backward(cols, vals, zb, false);
        });
    }

    /// z = (M^T)^-1 D M^-1 r, the symmetric sweep (a symmetric positive definite
    /// approximate inverse: the coarsest level's solve where no dense factor
    /// is built).
    pub fn symmetric(&self, a: &Csr, r: &[f64], z: &mut [f64]) {
        self.sweep_blocks(a, r, z, |blk, cols, vals, rb, zb| {
            blk.forward(cols, vals, rb, zb);
            blk.backward(cols, vals, zb, true);
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Symmetric, diagonally dominant tridiagonal matrix of n rows (it spans
    /// several blocks when n > par::CHUNK).
    fn tridiagonal(n: usize) -> Csr {
        let off = |k: usize| -1.0 - 0.5 * ((k % 7) as f64) / 7.0;
        Csr::assemble(n, |i, e| {
            let mut d = 1e-2;
            if i > 0 {
                e.push(((i - 1) as u32, off(i - 1)));
                d -= off(i - 1);
            }
            if i + 1 < n {
                e.push(((i + 1) as u32, off(i)));
                d -= off(i);
            }
            d
        })
    }

    /// Dense `(D + L_b) z` and `(D + U_b) z` of `a`, with blocks of par::CHUNK.
    fn triangle_times(a: &Csr, z: &[f64], lower: bool) -> Vec<f64> {
        (0..a.rows())
            .map(|i| {
                let block = i / par::CHUNK;
                let (cols, vals) = a.row(i);
                let mut s = a.diag[i] * z[i];
                for (&j, &v) in cols.iter().zip(vals) {
                    let j = j as usize;
                    if j / par::CHUNK == block && (j < i) == lower {
                        s += v * z[j];
                    }
                }
                s
            })
            .collect()
    }

    /// The forward and backward sweeps invert `D + L_b` and `D + U_b` to
    /// rounding, across block boundaries (couplings between blocks dropped).
    /// Catches a sweep over the wrong triangle, a coupling to another block
    /// that is not dropped, or a row scaled by the wrong diagonal.
    #[test]
    fn sweeps_invert_their_block_triangles() {
        let n = par::CHUNK + 300;
        let a = tridiagonal(n);
        let mut gs = BlockGs::default();
        gs.setup(&a);
        let r: Vec<f64> = (0..n).map(|i| ((i * 37) % 11) as f64 - 5.0).collect();
        let mut z = vec![0.0; n];
        gs.forward(&a, &r, &mut z);
        let err = crate::test_util::max_abs_diff(&r, &triangle_times(&a, &z, true));
        assert!(err < 1e-10, "forward: {err}");
        gs.backward(&a, &r, &mut z);
        let err = crate::test_util::max_abs_diff(&r, &triangle_times(&a, &z, false));
        assert!(err < 1e-10, "backward: {err}");
    }

    /// The residual after the forward sweep, from the rows' upper halves and
    /// the couplings outside the block, is `b - A x` to rounding. Catches a
    /// coupling to an earlier block left out (the tridiagonal matrix couples
    /// each block's first row to the block before it).
    #[test]
    fn forward_residual_is_the_full_residual() {
        let n = 2 * par::CHUNK + 300;
        let a = tridiagonal(n);
        let mut gs = BlockGs::default();
        gs.setup(&a);
        let b: Vec<f64> = (0..n).map(|i| ((i * 37) % 11) as f64 - 5.0).collect();
        let mut x = vec![0.0; n];
        gs.forward(&a, &b, &mut x);
        let mut r = vec![0.0; n];
        gs.forward_residual(&a, &x, &mut r);
        let mut ax = vec![0.0; n];
        a.mul(&x, &mut ax);
        let full: Vec<f64> = b.iter().zip(&ax).map(|(p, q)| p - q).collect();
        let err = crate::test_util::max_abs_diff(&r, &full);
        assert!(err < 1e-9, "{err}");
        // the residual is not zero: the sweep leaves the upper couplings out
        assert!(full.iter().map(|v| v.abs()).fold(0.0, f64::max) > 0.1);
    }

    /// The symmetric sweep is `(D + U_b)^-1 D (D + L_b)^-1`: symmetric (x.Sy =
    /// y.Sx) and positive (x.Sx > 0), as CG needs of a preconditioner.
    #[test]
    fn symmetric_sweep_is_symmetric_and_positive() {
        let n = par::CHUNK + 300;
        let a = tridiagonal(n);
        let mut gs = BlockGs::default();
        gs.setup(&a);
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let y: Vec<f64> = (0..n).map(|i| (i as f64 * 1.91).cos()).collect();
        let (mut sx, mut sy) = (vec![0.0; n], vec![0.0; n]);
        gs.symmetric(&a, &x, &mut sx);
        gs.symmetric(&a, &y, &mut sy);
        let dot = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(u, v)| u * v).sum::<f64>();
        let (xsy, ysx) = (dot(&x, &sy), dot(&y, &sx));
        assert!(
            (xsy - ysx).abs() < 1e-9 * xsy.abs().max(1.0),
            "{xsy} vs {ysx}"
        );
        assert!(dot(&x, &sx) > 0.0);
    }
}
