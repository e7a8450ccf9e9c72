//! Sparse symmetric systems: a CSR matrix with its diagonal kept apart, assembled
//! in parallel chunks, and a Jacobi-preconditioned conjugate-gradient solver with
//! warm start. Reductions go through `par::sum`, so a solve has the same bits on
//! any number of threads.

use rayon::prelude::*;

use crate::par;

/// Square sparse matrix: `diag[i] x_i + sum_k val[k] x_col[k]` over row i's entries.
#[derive(Debug, Clone, Default)]
pub struct Csr {
    pub diag: Vec<f64>,
    pub row_ptr: Vec<u32>,
    pub col: Vec<u32>,
    pub val: Vec<f64>,
}

impl Csr {
    pub fn rows(&self) -> usize {
        self.diag.len()
    }

    /// Assemble `n` rows; `row(i, entries)` pushes the off-diagonal `(col, value)`
    /// entries of row i and returns its diagonal.
    pub fn assemble<F>(n: usize, row: F) -> Csr
    where
        F: Fn(usize, &mut Vec<(u32, f64)>) -> f64 + Sync,
    {
        let n_chunks = n.div_ceil(par::CHUNK);
        let build = |ch: usize| {
            let lo = ch * par::CHUNK;
            let hi = (lo + par::CHUNK).min(n);
            let mut diag = Vec::with_capacity(hi - lo);
            let mut counts = Vec::with_capacity(hi - lo);
            let mut entries = Vec::with_capacity((hi - lo) * 24);
            for i in lo..hi {
                let before = entries.len();
                diag.push(row(i, &mut entries));
                // sorted columns: the incomplete Cholesky factor needs them
                entries[before..].sort_unstable_by_key(|e| e.0);
                counts.push((entries.len() - before) as u32);
            }
            (diag, counts, entries)
        };
        let parts: Vec<_> = if n < par::SERIAL_BELOW {
            (0..n_chunks).map(build).collect()
        } else {
            (0..n_chunks).into_par_iter().map(build).collect()
        };
        let nnz: usize = parts.iter().map(|p| p.2.len()).sum();
        let mut m = Csr {
            diag: Vec::with_capacity(n),
            row_ptr: Vec::with_capacity(n + 1),
            col: Vec::with_capacity(nnz),
            val: Vec::with_capacity(nnz),
        };
        m.row_ptr.push(0);
        for (diag, counts, entries) in parts {
            m.diag.extend_from_slice(&diag);
            for c in counts {
                let last = *m.row_ptr.last().unwrap_or(&0);
                m.row_ptr.push(last + c);
            }
            for (c, v) in entries {
                m.col.push(c);
                m.val.push(v);
            }
        }
        m
    }

    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (a, b) = (self.row_ptr[i] as usize, self.row_ptr[i + 1] as usize);
        let mut s = self.diag[i] * x[i];
        for (v, c) in self.val[a..b].iter().zip(&self.col[a..b]) {
            s += v * x[*c as usize];
        }
        s
    }

    /// y = A x
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        par::fill(y, |i| self.row_dot(i, x));
    }
}

/// Block incomplete Cholesky IC(0) preconditioner: the rows are cut into fixed
/// blocks of `par::CHUNK` (particles are sorted by cell, so a block is a compact
/// patch of space); within a block `A ~ L L^T` on A's own sparsity, couplings
/// between blocks are dropped. Blocks factor and solve in parallel, and the
/// result does not depend on the thread count.
#[derive(Debug, Clone, Default)]
pub struct BlockIc {
    /// Strictly lower entries of L per row (columns ascending), CSR.
    row_ptr: Vec<u32>,
    col: Vec<u32>,
    val: Vec<f64>,
    diag: Vec<f64>,
}

type IcBlock = (Vec<u32>, Vec<u32>, Vec<f64>, Vec<f64>);

impl BlockIc {
    pub fn factor(a: &Csr) -> BlockIc {
        let n = a.rows();
        let blocks = n.div_ceil(par::CHUNK);
        let factor_block = |b: usize| -> IcBlock {
            let lo = b * par::CHUNK;
            let hi = (lo + par::CHUNK).min(n);
            let mut ptr = vec![0u32; hi - lo + 1];
            let mut col: Vec<u32> = Vec::new();
            let mut val: Vec<f64> = Vec::new();
            let mut diag = vec![0.0; hi - lo];
            for i in lo..hi {
                let (s, e) = (a.row_ptr[i] as usize, a.row_ptr[i + 1] as usize);
                let start = col.len();
                for k in s..e {
                    let j = a.col[k] as usize;
                    if j >= lo && j < i {
                        // L_ij = (A_ij - sum_m L_im L_jm) / L_jj over common columns m < j
                        let (js, je) = (ptr[j - lo] as usize, ptr[j - lo + 1] as usize);
                        let mut sum = 0.0;
                        let (mut p, mut q) = (start, js);
                        while p < col.len() && q < je {
                            match col[p].cmp(&col[q]) {
                                std::cmp::Ordering::Less => p += 1,
                                std::cmp::Ordering::Greater => q += 1,
                                std::cmp::Ordering::Equal => {
                                    sum += val[p] * val[q];
                                    p += 1;
                                    q += 1;
                                }
                            }
                        }
                        col.push(j as u32);
                        val.push((a.val[k] - sum) / diag[j - lo]);
                    }
                }
                let sq: f64 = val[start..].iter().map(|v| v * v).sum();
                let d = a.diag[i] - sq;
                // A is a diagonally dominant M-matrix, so d > 0; guard anyway.
                diag[i - lo] = if d > 1e-12 * a.diag[i].abs() {
                    d.sqrt()
                } else {
                    a.diag[i].abs().sqrt().max(1e-150)
                };
                ptr[i - lo + 1] = col.len() as u32;
            }
            (ptr, col, val, diag)
        };
        let parts: Vec<IcBlock> = if n < par::SERIAL_BELOW {
            (0..blocks).map(factor_block).collect()
        } else {
            (0..blocks).into_par_iter().map(factor_block).collect()
        };
        let mut ic = BlockIc {
            row_ptr: vec![0],
            ..Default::default()
        };
        for (ptr, col, val, diag) in parts {
            let base = *ic.row_ptr.last().unwrap_or(&0);
            ic.row_ptr.extend(ptr[1..].iter().map(|p| p + base));
            ic.col.extend_from_slice(&col);
            ic.val.extend_from_slice(&val);
            ic.diag.extend_from_slice(&diag);
        }
        ic
    }

    /// z = (L L^T)^-1 r, block by block.
    pub fn apply(&self, r: &[f64], z: &mut [f64]) {
        let n = self.diag.len();
        let solve = |b: usize, zb: &mut [f64]| {
            let lo = b * par::CHUNK;
            let hi = lo + zb.len();
            for i in lo..hi {
                let (s, e) = (self.row_ptr[i] as usize, self.row_ptr[i + 1] as usize);
                let mut acc = r[i];
                for k in s..e {
                    acc -= self.val[k] * zb[self.col[k] as usize - lo];
                }
                zb[i - lo] = acc / self.diag[i];
            }
            for i in (lo..hi).rev() {
                let zi = zb[i - lo] / self.diag[i];
                zb[i - lo] = zi;
                let (s, e) = (self.row_ptr[i] as usize, self.row_ptr[i + 1] as usize);
                for k in s..e {
                    zb[self.col[k] as usize - lo] -= self.val[k] * zi;
                }
            }
        };
        if n < par::SERIAL_BELOW {
            for (b, zb) in z.chunks_mut(par::CHUNK).enumerate() {
                solve(b, zb);
            }
        } else {
            z.par_chunks_mut(par::CHUNK)
                .enumerate()
                .for_each(|(b, zb)| solve(b, zb));
        }
    }
}

/// Outcome of one linear solve.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SolveStats {
    pub iterations: usize,
    /// Final ||r|| / ||b||.
    pub relative_residual: f64,
    pub converged: bool,
}

/// Reused buffers of the conjugate-gradient solver.
#[derive(Debug, Clone, Default)]
pub struct Cg {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    inv_diag: Vec<f64>,
    /// Use the block IC(0) preconditioner (else Jacobi).
    pub incomplete_cholesky: bool,
    ic: BlockIc,
}

/// Dot product in fixed chunks (same bits on any thread count).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let chunk_dot = |(x, y): (&[f64], &[f64])| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>();
    if a.len() < par::SERIAL_BELOW {
        return chunk_dot((a, b));
    }
    let partial: Vec<f64> = a
        .par_chunks(par::CHUNK)
        .zip(b.par_chunks(par::CHUNK))
        .map(chunk_dot)
        .collect();
    partial.iter().sum()
}

impl Cg {
    pub fn with_incomplete_cholesky() -> Cg {
        Cg {
            incomplete_cholesky: true,
            ..Default::default()
        }
    }

    fn precondition(&mut self) {
        if self.incomplete_cholesky {
            self.ic.apply(&self.r, &mut self.z);
        } else {
            let (r, inv) = (&self.r, &self.inv_diag);
            par::fill(&mut self.z, |i| r[i] * inv[i]);
        }
    }

    /// Solve A x = b for symmetric positive definite A, starting from the given x
    /// (warm start). Stops at ||r|| <= tol ||b|| or after `max_iter` iterations.
    pub fn solve(
        &mut self,
        a: &Csr,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iter: usize,
    ) -> SolveStats {
        let n = a.rows();
        for v in [
            &mut self.r,
            &mut self.z,
            &mut self.p,
            &mut self.q,
            &mut self.inv_diag,
        ] {
            v.resize(n, 0.0);
        }
        let b_norm = dot(b, b).sqrt();
        if n == 0 || b_norm == 0.0 {
            x.iter_mut().for_each(|v| *v = 0.0);
            return SolveStats {
                iterations: 0,
                relative_residual: 0.0,
                converged: true,
            };
        }
        if self.incomplete_cholesky {
            self.ic = BlockIc::factor(a);
        } else {
            par::fill(&mut self.inv_diag, |i| {
                let d = a.diag[i];
                if d != 0.0 {
                    1.0 / d
                } else {
                    1.0
                }
            });
        }
        // r = b - A x
        a.mul(x, &mut self.q);
        {
            let q = &self.q;
            par::fill(&mut self.r, |i| b[i] - q[i]);
        }
        let mut res = dot(&self.r, &self.r).sqrt();
        if res <= tol * b_norm {
            return SolveStats {
                iterations: 0,
                relative_residual: res / b_norm,
                converged: true,
            };
        }
        self.precondition();
        self.p.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        let mut it = 0;
        while it < max_iter {
            it += 1;
            a.mul(&self.p, &mut self.q);
            let pq = dot(&self.p, &self.q);
            if pq.is_nan() || pq <= 0.0 {
                break;
            }
            let alpha = rz / pq;
            {
                let p = &self.p;
                par::update(x, |i, xi| *xi += alpha * p[i]);
                let q = &self.q;
                par::update(&mut self.r, |i, ri| *ri -= alpha * q[i]);
            }
            res = dot(&self.r, &self.r).sqrt();
            if res <= tol * b_norm {
                break;
            }
            self.precondition();
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            {
                let z = &self.z;
                if n < par::SERIAL_BELOW {
                    for i in 0..n {
                        self.p[i] = z[i] + beta * self.p[i];
                    }
                } else {
                    self.p
                        .par_chunks_mut(par::CHUNK)
                        .enumerate()
                        .for_each(|(c, chunk)| {
                            for (k, pi) in chunk.iter_mut().enumerate() {
                                *pi = z[c * par::CHUNK + k] + beta * *pi;
                            }
                        });
                }
            }
        }
        SolveStats {
            iterations: it,
            relative_residual: res / b_norm,
            converged: res <= tol * b_norm,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 1D Poisson matrix with a Dirichlet end: CG must reproduce a known solution.
    #[test]
    fn cg_solves_poisson() {
        let n = 200;
        let a = Csr::assemble(n, |i, e| {
            if i > 0 {
                e.push(((i - 1) as u32, -1.0));
            }
            if i + 1 < n {
                e.push(((i + 1) as u32, -1.0));
            }
            2.0 + 1e-3
        });
        let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.1).sin()).collect();
        let mut b = vec![0.0; n];
        a.mul(&x_true, &mut b);
        let mut x = vec![0.0; n];
        let mut cg = Cg::default();
        let st = cg.solve(&a, &b, &mut x, 1e-12, 10 * n);
        assert!(st.converged, "{st:?}");
        let err = x
            .iter()
            .zip(&x_true)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-8, "max error {err}");
        // warm start from the solution: zero iterations
        let st2 = cg.solve(&a, &b, &mut x, 1e-10, 10);
        assert_eq!(st2.iterations, 0);
        // incomplete Cholesky: same answer, fewer iterations
        let mut ic = Cg::with_incomplete_cholesky();
        let mut y = vec![0.0; n];
        let st3 = ic.solve(&a, &b, &mut y, 1e-12, 10 * n);
        assert!(
            st3.converged && st3.iterations < st.iterations,
            "{st3:?} vs {st:?}"
        );
        let err = y
            .iter()
            .zip(&x_true)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(err < 1e-8, "max error {err}");
    }
}
