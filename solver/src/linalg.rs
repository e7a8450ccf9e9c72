//! Sparse symmetric systems: a CSR matrix with its diagonal kept apart, assembled
//! in parallel chunks into reused buffers, and a conjugate-gradient solver
//! (block IC(0) or Jacobi preconditioned) with warm start. Reductions are summed in
//! fixed chunks (see `par`), so a solve has the same bits on any number of threads.
//!
//! Performance notes (issue 7): every buffer (matrix, factor, CG vectors) lives
//! across steps and is only cleared, never reallocated once grown; the IC(0)
//! factorisation uses a dense per-block work row instead of a sorted merge
//! (same operations in the same order, so the same bits); the CG vector updates
//! are fused with the reductions that follow them (one pass over memory instead
//! of two or three, same summation order).

use rayon::prelude::*;

use crate::mem::{vec_bytes, vec_bytes_with};
use crate::multigrid::{Multigrid, Smoother};
use crate::par;

/// The rows `c CHUNK .. (c+1) CHUNK` of a matrix: local row pointers and entries.
#[derive(Debug, Clone, Default)]
struct ChunkRows {
    /// `ptr[r]..ptr[r+1]` are local row r's entries.
    ptr: Vec<u32>,
    col: Vec<u32>,
    val: Vec<f64>,
    /// Assembly scratch of one row.
    entries: Vec<(u32, f64)>,
}

/// Square sparse matrix: `diag[i] x_i + sum_k val[k] x_col[k]` over row i's entries.
///
/// The off-diagonal entries are stored per chunk of `par::CHUNK` rows, exactly as
/// the parallel assembly produces them: no concatenation pass and no second copy
/// of the matrix (issue 7: memory per particle and a memmove per assembly).
#[derive(Debug, Clone, Default)]
pub struct Csr {
    pub diag: Vec<f64>,
    parts: Vec<ChunkRows>,
}

/// Appends row `i` (diagonal into `diag`, entries sorted by column) to `out`.
#[inline]
fn push_row<F>(i: usize, row: &F, out: &mut ChunkRows, diag: &mut f64)
where
    F: Fn(usize, &mut Vec<(u32, f64)>) -> f64,
{
    out.entries.clear();
    *diag = row(i, &mut out.entries);
    // sorted columns: the incomplete Cholesky factor needs them. Rows built
    // from a neighbour list come sorted (`neighbors::build_list_into`); the
    // check is one pass, the sort only for other callers.
    if !out.entries.is_sorted_by_key(|e| e.0) {
        out.entries.sort_unstable_by_key(|e| e.0);
    }
    grow_by_eighth(&mut out.col, out.entries.len());
    grow_by_eighth(&mut out.val, out.entries.len());
    // two exact-size extends: one reservation check each, not one per entry
    out.col.extend(out.entries.iter().map(|e| e.0));
    out.val.extend(out.entries.iter().map(|e| e.1));
    out.ptr.push(out.col.len() as u32);
}

/// Room for `more` further entries in `v`, growing by an eighth instead of
/// doubling: the chunk buffers live across steps, so the doubling's spare room
/// (a third of the matrix on average) would be kept for good (issue 7).
#[inline]
fn grow_by_eighth<T>(v: &mut Vec<T>, more: usize) {
    let need = v.len() + more;
    if v.capacity() < need {
        v.reserve_exact(more + need / 8);
    }
}

impl Csr {
    pub fn rows(&self) -> usize {
        self.diag.len()
    }

    /// Off-diagonal entries of row i: (columns ascending, values).
    #[inline]
    pub fn row(&self, i: usize) -> (&[u32], &[f64]) {
        let part = &self.parts[i / par::CHUNK];
        let r = i % par::CHUNK;
        let (a, b) = (part.ptr[r] as usize, part.ptr[r + 1] as usize);
        (&part.col[a..b], &part.val[a..b])
    }

    /// The column array of the rows `c CHUNK .. (c+1) CHUNK` and the offset
    /// of local row r's first entry in it (`ptr[r]`).
    #[inline]
    fn chunk(&self, c: usize) -> (&[u32], &[u32]) {
        let part = &self.parts[c];
        (&part.col, &part.ptr)
    }

    /// The column and value arrays of the rows `c CHUNK .. (c+1) CHUNK` and
    /// the offsets of their rows in them (`ptr[r]..ptr[r + 1]`).
    #[inline]
    pub(crate) fn chunk_full(&self, c: usize) -> (&[u32], &[f64], &[u32]) {
        let part = &self.parts[c];
        (&part.col, &part.val, &part.ptr)
    }

    /// Heap bytes of the matrix's buffers (capacities).
    pub fn heap_bytes(&self) -> usize {
        vec_bytes(&self.diag)
            + vec_bytes_with(&self.parts, |p| {
                vec_bytes(&p.ptr) + vec_bytes(&p.col) + vec_bytes(&p.val) + vec_bytes(&p.entries)
            })
    }

    /// Number of stored off-diagonal entries.
    pub fn off_diagonal_len(&self) -> usize {
        let n_chunks = self.rows().div_ceil(par::CHUNK);
        self.parts[..n_chunks].iter().map(|p| p.col.len()).sum()
    }

    /// Assemble `n` rows; `row(i, entries)` pushes the off-diagonal `(col, value)`
    /// entries of row i and returns its diagonal.
    pub fn assemble<F>(n: usize, row: F) -> Csr
    where
        F: Fn(usize, &mut Vec<(u32, f64)>) -> f64 + Sync,
    {
        let mut m = Csr::default();
        m.assemble_into(n, row);
        m
    }

    /// As [`Csr::assemble`], into this matrix's buffers (no allocation once they
    /// have grown to the size of the system).
    pub fn assemble_into<F>(&mut self, n: usize, row: F)
    where
        F: Fn(usize, &mut Vec<(u32, f64)>) -> f64 + Sync,
    {
        let n_chunks = n.div_ceil(par::CHUNK);
        if self.parts.len() < n_chunks {
            self.parts.resize_with(n_chunks, Default::default);
        }
        self.diag.resize(n, 0.0);
        let build = |ch: usize, part: &mut ChunkRows, diag: &mut [f64]| {
            part.ptr.clear();
            part.ptr.push(0);
            part.col.clear();
            part.val.clear();
            let lo = ch * par::CHUNK;
            for (k, d) in diag.iter_mut().enumerate() {
                push_row(lo + k, &row, part, d);
            }
        };
        if n < par::SERIAL_BELOW {
            for (ch, (part, diag)) in self.parts[..n_chunks]
                .iter_mut()
                .zip(self.diag.chunks_mut(par::CHUNK))
                .enumerate()
            {
                build(ch, part, diag);
            }
        } else {
            self.parts[..n_chunks]
                .par_iter_mut()
                .zip(self.diag.par_chunks_mut(par::CHUNK))
                .enumerate()
                .for_each(|(ch, (part, diag))| build(ch, part, diag));
        }
    }

    /// Row i of `A x`.
    #[inline]
    pub fn row_times(&self, i: usize, x: &[f64]) -> f64 {
        self.row_dot(i, x)
    }

    /// Four running sums (entries k mod 4), added pairwise at the end: the
    /// row is a gather-and-add chain, and one accumulator waits out the
    /// floating-point add latency at every entry (issue 7: the sparse product is
    /// the largest single cost of the PPE).
    #[inline]
    fn row_dot(&self, i: usize, x: &[f64]) -> f64 {
        let (cols, vals) = self.row(i);
        let mut s = [self.diag[i] * x[i], 0.0, 0.0, 0.0];
        let (c4, c_rest) = cols.split_at(cols.len() & !3);
        let (v4, v_rest) = vals.split_at(c4.len());
        for (v, c) in v4.chunks_exact(4).zip(c4.chunks_exact(4)) {
            for k in 0..4 {
                s[k] += v[k] * x[c[k] as usize];
            }
        }
        for (k, (v, c)) in v_rest.iter().zip(c_rest).enumerate() {
            s[k] += v * x[*c as usize];
        }
        (s[0] + s[1]) + (s[2] + s[3])
    }

    /// y = A x
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        par::fill(y, |i| self.row_dot(i, x));
    }

    /// y = A x, returning `x . y` summed like `dot` (same bits as `mul` then `dot`).
    fn mul_dot(&self, x: &[f64], y: &mut [f64]) -> f64 {
        chunked_sum(y, |i, yi| {
            *yi = self.row_dot(i, x);
            x[i] * *yi
        })
    }

    /// Row i of `A x` for D interleaved vectors: component c has the bits of
    /// `row_dot` on the c-th entries (one pass over the row for all D).
    #[inline]
    fn row_dot_multi<const D: usize>(&self, i: usize, x: &[[f64; D]]) -> [f64; D] {
        let (cols, vals) = self.row(i);
        let d = self.diag[i];
        // the four running sums of `row_dot`, per component
        let mut s = [x[i].map(|xi| d * xi), [0.0; D], [0.0; D], [0.0; D]];
        let (c4, c_rest) = cols.split_at(cols.len() & !3);
        let (v4, v_rest) = vals.split_at(c4.len());
        for (v, c) in v4.chunks_exact(4).zip(c4.chunks_exact(4)) {
            for q in 0..4 {
                let xc = &x[c[q] as usize];
                for k in 0..D {
                    s[q][k] += v[q] * xc[k];
                }
            }
        }
        for (q, (v, c)) in v_rest.iter().zip(c_rest).enumerate() {
            let xc = &x[*c as usize];
            for k in 0..D {
                s[q][k] += v * xc[k];
            }
        }
        std::array::from_fn(|k| (s[0][k] + s[1][k]) + (s[2][k] + s[3][k]))
    }

    /// Y = A X for D interleaved vectors.
    pub fn mul_multi<const D: usize>(&self, x: &[[f64; D]], y: &mut [[f64; D]]) {
        par::fill(y, |i| self.row_dot_multi(i, x));
    }

    /// [`Csr::mul_dot`] for D interleaved vectors (same bits per component).
    fn mul_dot_multi<const D: usize>(&self, x: &[[f64; D]], y: &mut [[f64; D]]) -> [f64; D] {
        chunked_sum_multi(y, |i, yi| {
            *yi = self.row_dot_multi(i, x);
            std::array::from_fn(|k| x[i][k] * yi[k])
        })
    }
}

/// `f(i, &mut out[i])` for every i, returning the sum of what it returns in the
/// order of `dot`: one running sum below `par::SERIAL_BELOW`, else per-chunk sums
/// added in chunk order. Bit-identical for any thread count.
fn chunked_sum<F>(out: &mut [f64], f: F) -> f64
where
    F: Fn(usize, &mut f64) -> f64 + Sync,
{
    if out.len() < par::SERIAL_BELOW {
        let mut s = 0.0;
        for (i, o) in out.iter_mut().enumerate() {
            s += f(i, o);
        }
        return s;
    }
    let mut partial: Vec<f64> = Vec::new();
    out.par_chunks_mut(par::CHUNK)
        .enumerate()
        .map(|(c, chunk)| {
            let mut s = 0.0;
            for (k, o) in chunk.iter_mut().enumerate() {
                s += f(c * par::CHUNK + k, o);
            }
            s
        })
        .collect_into_vec(&mut partial);
    partial.iter().sum()
}

/// The neutral element that `Iterator::sum` of f64 starts from, so that fused
/// multi-component sums add their terms exactly as `dot` does.
#[inline]
fn sum_start() -> f64 {
    std::iter::empty::<f64>().sum()
}

/// Per-component [`dot`] of D interleaved vectors: component c has the bits of
/// `dot` over the c-th entries.
fn dot_multi<const D: usize>(a: &[[f64; D]], b: &[[f64; D]]) -> [f64; D] {
    let chunk_dot = |(x, y): (&[[f64; D]], &[[f64; D]])| {
        let mut s = [sum_start(); D];
        for (p, q) in x.iter().zip(y) {
            for c in 0..D {
                s[c] += p[c] * q[c];
            }
        }
        s
    };
    if a.len() < par::SERIAL_BELOW {
        return chunk_dot((a, b));
    }
    let partial: Vec<[f64; D]> = a
        .par_chunks(par::CHUNK)
        .zip(b.par_chunks(par::CHUNK))
        .map(chunk_dot)
        .collect();
    std::array::from_fn(|c| partial.iter().map(|s| s[c]).sum())
}

/// Per-component [`chunked_sum`]: `f(i, &mut out[i])` returns D terms, summed per
/// component in the order (and with the bits) of `chunked_sum`.
fn chunked_sum_multi<const D: usize, F>(out: &mut [[f64; D]], f: F) -> [f64; D]
where
    F: Fn(usize, &mut [f64; D]) -> [f64; D] + Sync,
{
    let run = |lo: usize, chunk: &mut [[f64; D]]| {
        let mut s = [0.0; D];
        for (k, o) in chunk.iter_mut().enumerate() {
            let t = f(lo + k, o);
            for c in 0..D {
                s[c] += t[c];
            }
        }
        s
    };
    if out.len() < par::SERIAL_BELOW {
        return run(0, out);
    }
    let mut partial: Vec<[f64; D]> = Vec::new();
    out.par_chunks_mut(par::CHUNK)
        .enumerate()
        .map(|(c, chunk)| run(c * par::CHUNK, chunk))
        .collect_into_vec(&mut partial);
    std::array::from_fn(|c| partial.iter().map(|s| s[c]).sum())
}

/// Mask of a block-local column (`par::CHUNK` is a power of two).
pub(crate) const LOCAL: usize = par::CHUNK - 1;
const _: () = assert!(par::CHUNK.is_power_of_two());

/// The IC(0) factor of one diagonal block. L has A's own sparsity, so it keeps
/// only values: row r's strictly lower in-block entries are entries of A's row
/// (columns ascending, `lo <= j < i`), and their columns are read from A's
/// column array of the same chunk (issue 7: a column array of its own was
/// 56 B per particle). The factor is therefore only valid with the matrix it
/// was factored from, which every caller passes back.
#[derive(Debug, Clone, Default)]
struct IcBlock {
    /// L's row r is `val[ptr[r]..ptr[r+1]]`.
    ptr: Vec<u32>,
    /// Where L's row r starts in the chunk's column array of A.
    start: Vec<u32>,
    val: Vec<f64>,
    /// Reciprocals of L's diagonal: the triangular solves multiply by them
    /// instead of dividing. Each row of a solve waits on the row before it
    /// (row i's sum reads the z just computed), so the division's latency sat
    /// on that chain twice per row (issue 7: a scratch bench of a 29-point
    /// MPS stencil, 1e4 rows, 21 -> 15.5 ns per row for one apply).
    inv_diag: Vec<f64>,
    /// Dense work row (zero between rows).
    work: Vec<f64>,
}

impl IcBlock {
    /// Columns of L's local row r (global; `c & LOCAL` is local) in `cols`,
    /// the column array of A's chunk that this block factored.
    #[inline]
    fn cols<'a>(&self, cols: &'a [u32], r: usize) -> &'a [u32] {
        let s = self.start[r] as usize;
        let n = (self.ptr[r + 1] - self.ptr[r]) as usize;
        &cols[s..s + n]
    }

    /// Factor rows `lo..hi` of `a`, couplings outside the block dropped.
    ///
    /// `L_ij = (A_ij - sum_{m<j} L_im L_jm) / L_jj` (up-looking IC(0), Saad 2003,
    /// Iterative Methods for Sparse Linear Systems, sec. 10.3). The sum runs over
    /// row j's entries with row i's values scattered into a dense work row: the
    /// terms of columns missing from row i are exact zeros, the others come in
    /// ascending column order as in a sorted merge, so the result has the same
    /// bits as the merge at a fraction of its branches.
    fn factor(&mut self, a: &Csr, lo: usize, hi: usize) {
        debug_assert!(hi - lo <= par::CHUNK);
        debug_assert!(lo.is_multiple_of(par::CHUNK));
        let (chunk_cols, chunk_ptr) = a.chunk(lo / par::CHUNK);
        let IcBlock {
            ptr,
            start: starts,
            val,
            inv_diag,
            work,
        } = self;
        ptr.clear();
        ptr.push(0);
        starts.clear();
        val.clear();
        inv_diag.clear();
        work.clear();
        work.resize(par::CHUNK, 0.0);
        // A view of known length CHUNK: a local column masked by LOCAL (a no-op,
        // local columns are below the block length <= CHUNK) needs no bounds
        // check in the inner loop (issue 7: 7 % of the factor's instructions).
        let work = &mut work[..par::CHUNK];
        for i in lo..hi {
            let (cols, vals) = a.row(i);
            let start = val.len();
            let before = cols.partition_point(|&j| (j as usize) < lo);
            starts.push(chunk_ptr[i - lo] + before as u32);
            let mut sq = 0.0;
            for (&j, &aij) in cols[before..].iter().zip(&vals[before..]) {
                let j = j as usize;
                if j >= i {
                    break;
                }
                let jl = j - lo;
                let (js, je) = (ptr[jl] as usize, ptr[jl + 1] as usize);
                let jcols = &chunk_cols[starts[jl] as usize..][..je - js];
                let mut sum = 0.0;
                for (c, v) in jcols.iter().zip(&val[js..je]) {
                    sum += work[*c as usize & LOCAL] * v;
                }
                let l = (aij - sum) * inv_diag[jl];
                work[jl] = l;
                val.push(l);
            }
            let n_l = val.len() - start;
            for (c, v) in cols[before..before + n_l].iter().zip(&val[start..]) {
                sq += v * v;
                work[*c as usize & LOCAL] = 0.0;
            }
            let d = a.diag[i] - sq;
            // A is a diagonally dominant M-matrix, so d > 0; guard anyway.
            let l_ii = if d > 1e-12 * a.diag[i].abs() {
                d.sqrt()
            } else {
                a.diag[i].abs().sqrt().max(1e-150)
            };
            inv_diag.push(1.0 / l_ii);
            ptr.push(val.len() as u32);
        }
    }

    /// zb = (L L^T)^-1 rb on this block; `cols` is the column array of the
    /// chunk of A that it factored.
    fn apply(&self, cols: &[u32], rb: &[f64], zb: &mut [f64]) {
        for i in 0..zb.len() {
            let (s, e) = (self.ptr[i] as usize, self.ptr[i + 1] as usize);
            let mut acc = rb[i];
            for (v, c) in self.val[s..e].iter().zip(self.cols(cols, i)) {
                acc -= v * zb[*c as usize & LOCAL];
            }
            zb[i] = acc * self.inv_diag[i];
        }
        for i in (0..zb.len()).rev() {
            let zi = zb[i] * self.inv_diag[i];
            zb[i] = zi;
            let (s, e) = (self.ptr[i] as usize, self.ptr[i + 1] as usize);
            for (v, c) in self.val[s..e].iter().zip(self.cols(cols, i)) {
                zb[*c as usize & LOCAL] -= v * zi;
            }
        }
    }

    /// [`IcBlock::apply`] on D interleaved vectors: one pass over the factor
    /// serves every component, each with the scalar solve's bits.
    fn apply_multi<const D: usize>(&self, cols: &[u32], rb: &[[f64; D]], zb: &mut [[f64; D]]) {
        for i in 0..zb.len() {
            let (s, e) = (self.ptr[i] as usize, self.ptr[i + 1] as usize);
            let mut acc = rb[i];
            for (v, c) in self.val[s..e].iter().zip(self.cols(cols, i)) {
                let zc = zb[*c as usize & LOCAL];
                for k in 0..D {
                    acc[k] -= v * zc[k];
                }
            }
            let inv = self.inv_diag[i];
            zb[i] = acc.map(|a| a * inv);
        }
        for i in (0..zb.len()).rev() {
            let inv = self.inv_diag[i];
            let zi = zb[i].map(|z| z * inv);
            zb[i] = zi;
            let (s, e) = (self.ptr[i] as usize, self.ptr[i + 1] as usize);
            for (v, c) in self.val[s..e].iter().zip(self.cols(cols, i)) {
                let zc = &mut zb[*c as usize & LOCAL];
                for k in 0..D {
                    zc[k] -= v * zi[k];
                }
            }
        }
    }
}

/// Block incomplete Cholesky IC(0) preconditioner: the rows are cut into fixed
/// blocks of `par::CHUNK` (particles are sorted by cell, so a block is a compact
/// patch of space); within a block `A ~ L L^T` on A's own sparsity, couplings
/// between blocks are dropped. Blocks factor and solve in parallel, and the
/// result does not depend on the thread count.
#[derive(Debug, Clone, Default)]
pub struct BlockIc {
    blocks: Vec<IcBlock>,
    n: usize,
}

impl BlockIc {
    /// Heap bytes of the factor's buffers (capacities).
    pub fn heap_bytes(&self) -> usize {
        vec_bytes_with(&self.blocks, |b| {
            vec_bytes(&b.ptr)
                + vec_bytes(&b.start)
                + vec_bytes(&b.val)
                + vec_bytes(&b.inv_diag)
                + vec_bytes(&b.work)
        })
    }

    pub fn factor(a: &Csr) -> BlockIc {
        let mut ic = BlockIc::default();
        ic.refactor(a);
        ic
    }

    /// Factor `a` into this preconditioner's buffers.
    pub fn refactor(&mut self, a: &Csr) {
        self.n = a.rows();
        set_up_blocks(&mut self.blocks, self.n, |blk, lo, hi| {
            blk.factor(a, lo, hi)
        });
    }

    /// z = (L L^T)^-1 r, block by block; `a` is the matrix this factor was
    /// last factored from (the factor reads its columns).
    pub fn apply(&self, a: &Csr, r: &[f64], z: &mut [f64]) {
        debug_assert_eq!(a.rows(), self.n);
        let blocks = &self.blocks;
        for_each_block(self.n, z, |b, lo, zb| {
            blocks[b].apply(a.chunk(b).0, &r[lo..lo + zb.len()], zb)
        });
    }

    /// [`BlockIc::apply`] on D interleaved vectors (same bits per component).
    pub fn apply_multi<const D: usize>(&self, a: &Csr, r: &[[f64; D]], z: &mut [[f64; D]]) {
        debug_assert_eq!(a.rows(), self.n);
        let blocks = &self.blocks;
        for_each_block(self.n, z, |b, lo, zb| {
            blocks[b].apply_multi(a.chunk(b).0, &r[lo..lo + zb.len()], zb)
        });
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
#[derive(Debug, Clone)]
pub struct Cg {
    r: Vec<f64>,
    z: Vec<f64>,
    p: Vec<f64>,
    q: Vec<f64>,
    inv_diag: Vec<f64>,
    /// Use the block IC(0) preconditioner (else Jacobi).
    pub incomplete_cholesky: bool,
    /// Block IC(0) factor of the matrix, the preconditioner where the
    /// multigrid is not used (the multigrid keeps its own smoothers, of the
    /// kind `multigrid_smoother`).
    ic: BlockIc,
    /// Systems with at least this many rows use the aggregation multigrid
    /// preconditioner instead (`usize::MAX`, the default: never).
    pub multigrid_min_rows: usize,
    /// The multigrid's smoother (Gauss-Seidel sweeps by default).
    pub multigrid_smoother: Smoother,
    mg: Multigrid,
    use_mg: bool,
}

impl Default for Cg {
    /// Jacobi preconditioner.
    fn default() -> Cg {
        Cg {
            r: Vec::new(),
            z: Vec::new(),
            p: Vec::new(),
            q: Vec::new(),
            inv_diag: Vec::new(),
            incomplete_cholesky: false,
            ic: BlockIc::default(),
            multigrid_min_rows: usize::MAX,
            multigrid_smoother: Smoother::default(),
            mg: Multigrid::default(),
            use_mg: false,
        }
    }
}

/// A linear system's reused storage: matrix, right-hand side, solution and solver.
/// Assembling and solving one every step allocates nothing once it has grown.
#[derive(Debug, Clone, Default)]
pub struct System {
    pub mat: Csr,
    pub b: Vec<f64>,
    pub x: Vec<f64>,
    pub cg: Cg,
}

impl System {
    /// Heap bytes by part: matrix, b and x, CG work vectors, IC(0) factor,
    /// multigrid hierarchy.
    pub fn heap_bytes(&self) -> [(&'static str, usize); 5] {
        let cg = &self.cg;
        [
            ("matrix", self.mat.heap_bytes()),
            ("b, x", vec_bytes(&self.b) + vec_bytes(&self.x)),
            ("cg vectors", cg.vector_bytes()),
            ("ic(0) factor", cg.ic.heap_bytes()),
            ("multigrid", cg.mg.heap_bytes()),
        ]
    }

    pub fn with_incomplete_cholesky() -> System {
        System {
            cg: Cg::with_incomplete_cholesky(),
            ..Default::default()
        }
    }
}

/// Work vectors of [`Cg::solve_prepared_multi`], D components interleaved per row.
#[derive(Debug, Clone, Default)]
pub struct MultiWork<const D: usize> {
    r: Vec<[f64; D]>,
    z: Vec<[f64; D]>,
    p: Vec<[f64; D]>,
    q: Vec<[f64; D]>,
    /// One component's right-hand side and solution, where the solve goes
    /// component by component (multigrid preconditioner).
    b1: Vec<f64>,
    x1: Vec<f64>,
}

/// D systems with one matrix: the right-hand sides and solutions interleaved per
/// row, with the solver and its work vectors (reused across steps).
#[derive(Debug, Clone, Default)]
pub struct MultiSystem<const D: usize> {
    pub mat: Csr,
    pub b: Vec<[f64; D]>,
    pub x: Vec<[f64; D]>,
    pub cg: Cg,
    pub work: MultiWork<D>,
}

impl<const D: usize> MultiSystem<D> {
    /// Heap bytes by part, as [`System::heap_bytes`] (the interleaved work
    /// vectors with the CG's own).
    pub fn heap_bytes(&self) -> [(&'static str, usize); 5] {
        let (cg, w) = (&self.cg, &self.work);
        let work = [&w.r, &w.z, &w.p, &w.q]
            .iter()
            .map(|v| vec_bytes(v))
            .sum::<usize>()
            + vec_bytes(&w.b1)
            + vec_bytes(&w.x1);
        [
            ("matrix", self.mat.heap_bytes()),
            ("b, x", vec_bytes(&self.b) + vec_bytes(&self.x)),
            ("cg vectors", cg.vector_bytes() + work),
            ("ic(0) factor", cg.ic.heap_bytes()),
            ("multigrid", cg.mg.heap_bytes()),
        ]
    }

    /// Exchange the matrix and the IC(0) factor buffers with `other`. Every
    /// assembly and every [`Cg::prepare`] rebuilds both from scratch, so two
    /// systems that are never solved at the same time (the viscous step and
    /// the PPE) can share one set of their largest buffers (issue 7: memory
    /// per particle); the results do not change.
    pub fn swap_storage(&mut self, other: &mut System) {
        std::mem::swap(&mut self.mat, &mut other.mat);
        std::mem::swap(&mut self.cg.ic, &mut other.cg.ic);
    }

    pub fn with_incomplete_cholesky() -> MultiSystem<D> {
        MultiSystem {
            cg: Cg::with_incomplete_cholesky(),
            ..Default::default()
        }
    }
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
    /// Heap bytes of the work vectors r, z, p, q and the inverse diagonal.
    fn vector_bytes(&self) -> usize {
        [&self.r, &self.z, &self.p, &self.q, &self.inv_diag]
            .iter()
            .map(|v| vec_bytes(v))
            .sum()
    }

    pub fn with_incomplete_cholesky() -> Cg {
        Cg {
            incomplete_cholesky: true,
            multigrid_min_rows: usize::MAX,
            ..Default::default()
        }
    }

    /// Aggregation multigrid preconditioner (see `multigrid`) for every size.
    pub fn with_multigrid() -> Cg {
        Cg {
            incomplete_cholesky: true,
            multigrid_min_rows: 0,
            ..Default::default()
        }
    }

    /// Heap bytes of level 0 of the multigrid hierarchy (its smoother,
    /// aggregation and vectors).
    pub fn mg_level0_bytes(&self) -> usize {
        self.mg.level0_bytes()
    }

    /// Levels of the multigrid hierarchy of the last solve (0: not used).
    pub fn multigrid_levels(&self) -> usize {
        if self.use_mg {
            self.mg.levels()
        } else {
            0
        }
    }

    fn precondition(&mut self, a: &Csr) {
        if self.use_mg {
            self.mg.apply(a, &self.r, &mut self.z);
        } else if self.incomplete_cholesky {
            self.ic.apply(a, &self.r, &mut self.z);
        } else {
            let (r, inv) = (&self.r, &self.inv_diag);
            par::fill(&mut self.z, |i| r[i] * inv[i]);
        }
    }

    /// z = M^-1 r for D interleaved vectors (block IC(0) or Jacobi), each
    /// component with the bits of [`Cg::precondition`].
    fn precondition_multi<const D: usize>(&self, a: &Csr, r: &[[f64; D]], z: &mut [[f64; D]]) {
        if self.incomplete_cholesky {
            self.ic.apply_multi(a, r, z);
        } else {
            let inv = &self.inv_diag;
            par::fill(z, |i| std::array::from_fn(|c| r[i][c] * inv[i]));
        }
    }

    /// [`Cg::solve_prepared`] for D right-hand sides with the same matrix, solved
    /// together: one pass over the matrix (and over the IC(0) factor) serves every
    /// component still iterating. Each component keeps its own CG scalars and
    /// stops where its own solve would, and its arithmetic is the scalar solve's,
    /// term for term, so every component has the bits (and iteration count) of
    /// `solve_prepared` on it alone. The multigrid preconditioner has no
    /// multi-vector form: there the components are solved one after another.
    pub fn solve_prepared_multi<const D: usize>(
        &mut self,
        a: &Csr,
        b: &[[f64; D]],
        x: &mut [[f64; D]],
        w: &mut MultiWork<D>,
        tol: f64,
        max_iter: usize,
    ) -> [SolveStats; D] {
        if self.use_mg {
            return std::array::from_fn(|c| {
                w.b1.clear();
                w.b1.extend(b.iter().map(|v| v[c]));
                w.x1.clear();
                w.x1.extend(x.iter().map(|v| v[c]));
                let s = self.solve_prepared(a, &w.b1, &mut w.x1, tol, max_iter);
                for (v, xc) in x.iter_mut().zip(&w.x1) {
                    v[c] = *xc;
                }
                s
            });
        }
        let n = a.rows();
        for v in [&mut w.r, &mut w.z, &mut w.p, &mut w.q] {
            v.resize(n, [0.0; D]);
        }
        let b_norm = dot_multi(b, b).map(f64::sqrt);
        let mut stats = [SolveStats {
            iterations: 0,
            relative_residual: 0.0,
            converged: true,
        }; D];
        let mut active = [true; D];
        for c in 0..D {
            if n == 0 || b_norm[c] == 0.0 {
                active[c] = false;
                x.iter_mut().for_each(|v| v[c] = 0.0);
            }
        }
        if !active.contains(&true) {
            return stats;
        }
        // r = b - A x
        a.mul_multi(x, &mut w.q);
        let mut res = {
            let q = &w.q;
            chunked_sum_multi(&mut w.r, |i, ri| {
                std::array::from_fn(|c| {
                    ri[c] = b[i][c] - q[i][c];
                    ri[c] * ri[c]
                })
            })
            .map(f64::sqrt)
        };
        for c in 0..D {
            if active[c] && res[c] <= tol * b_norm[c] {
                active[c] = false;
                stats[c].relative_residual = res[c] / b_norm[c];
            }
        }
        // the components that iterate (the others' entries are left as they are)
        let started = active;
        if !active.contains(&true) {
            return stats;
        }
        self.precondition_multi(a, &w.r, &mut w.z);
        w.p.copy_from_slice(&w.z);
        let mut rz = dot_multi(&w.r, &w.z);
        let mut it = 0;
        while it < max_iter {
            it += 1;
            let pq = a.mul_dot_multi(&w.p, &mut w.q);
            let mut alpha = [0.0; D];
            for c in 0..D {
                if active[c] {
                    stats[c].iterations = it;
                    if pq[c].is_nan() || pq[c] <= 0.0 {
                        active[c] = false;
                    } else {
                        alpha[c] = rz[c] / pq[c];
                    }
                }
            }
            {
                let p = &w.p;
                par::update(x, |i, xi| {
                    for c in 0..D {
                        if active[c] {
                            xi[c] += alpha[c] * p[i][c];
                        }
                    }
                });
                let q = &w.q;
                let sums = chunked_sum_multi(&mut w.r, |i, ri| {
                    std::array::from_fn(|c| {
                        if active[c] {
                            ri[c] -= alpha[c] * q[i][c];
                        }
                        ri[c] * ri[c]
                    })
                });
                for c in 0..D {
                    if active[c] {
                        res[c] = sums[c].sqrt();
                        if res[c] <= tol * b_norm[c] {
                            active[c] = false;
                        }
                    }
                }
            }
            if !active.contains(&true) {
                break;
            }
            self.precondition_multi(a, &w.r, &mut w.z);
            let rz_new = dot_multi(&w.r, &w.z);
            let mut beta = [0.0; D];
            for c in 0..D {
                if active[c] {
                    beta[c] = rz_new[c] / rz[c];
                    rz[c] = rz_new[c];
                }
            }
            let z = &w.z;
            par::update(&mut w.p, |i, pi| {
                for c in 0..D {
                    if active[c] {
                        pi[c] = z[i][c] + beta[c] * pi[c];
                    }
                }
            });
        }
        for c in 0..D {
            if started[c] {
                stats[c].relative_residual = res[c] / b_norm[c];
                stats[c].converged = res[c] <= tol * b_norm[c];
            }
        }
        stats
    }

    /// Build the preconditioner of `a` (factor or inverse diagonal), for one or
    /// more [`Cg::solve_prepared`] calls with the same matrix.
    pub fn prepare(&mut self, a: &Csr) {
        let n = a.rows();
        self.use_mg = n >= self.multigrid_min_rows;
        if self.use_mg {
            self.mg.setup(a, self.multigrid_smoother);
        } else if self.incomplete_cholesky {
            self.ic.refactor(a);
        } else {
            self.inv_diag.resize(n, 0.0);
            par::fill(&mut self.inv_diag, |i| {
                let d = a.diag[i];
                if d != 0.0 {
                    1.0 / d
                } else {
                    1.0
                }
            });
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
        self.prepare(a);
        self.solve_prepared(a, b, x, tol, max_iter)
    }

    /// As [`Cg::solve`], with the preconditioner that [`Cg::prepare`] built for `a`.
    pub fn solve_prepared(
        &mut self,
        a: &Csr,
        b: &[f64],
        x: &mut [f64],
        tol: f64,
        max_iter: usize,
    ) -> SolveStats {
        let n = a.rows();
        // the scalar work vectors, grown here and not in `prepare`: the
        // interleaved solve has its own (issue 7: memory per particle)
        for v in [&mut self.r, &mut self.z, &mut self.p, &mut self.q] {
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
        // r = b - A x
        a.mul(x, &mut self.q);
        let mut res = {
            let q = &self.q;
            chunked_sum(&mut self.r, |i, ri| {
                *ri = b[i] - q[i];
                *ri * *ri
            })
            .sqrt()
        };
        if res <= tol * b_norm {
            return SolveStats {
                iterations: 0,
                relative_residual: res / b_norm,
                converged: true,
            };
        }
        self.precondition(a);
        self.p.copy_from_slice(&self.z);
        let mut rz = dot(&self.r, &self.z);
        let mut it = 0;
        while it < max_iter {
            it += 1;
            let pq = a.mul_dot(&self.p, &mut self.q);
            if pq.is_nan() || pq <= 0.0 {
                break;
            }
            let alpha = rz / pq;
            {
                let p = &self.p;
                par::update(x, |i, xi| *xi += alpha * p[i]);
                let q = &self.q;
                res = chunked_sum(&mut self.r, |i, ri| {
                    *ri -= alpha * q[i];
                    *ri * *ri
                })
                .sqrt();
            }
            if res <= tol * b_norm {
                break;
            }
            self.precondition(a);
            let rz_new = dot(&self.r, &self.z);
            let beta = rz_new / rz;
            rz = rz_new;
            let z = &self.z;
            par::update(&mut self.p, |i, pi| *pi = z[i] + beta * *pi);
        }
        SolveStats {
            iterations: it,
            relative_residual: res / b_norm,
            converged: res <= tol * b_norm,
        }
    }
}

/// `set_up(block, lo, hi)` for the `par::CHUNK`-row blocks `lo..hi` of `n`
/// rows, `blocks` grown to their number (kept across set-ups): serially below
/// `par::SERIAL_BELOW` rows, else on the rayon pool. Each block writes only
/// its own buffers, so the result does not depend on the threads.
pub(crate) fn set_up_blocks<B: Default + Send>(
    blocks: &mut Vec<B>,
    n: usize,
    set_up: impl Fn(&mut B, usize, usize) + Sync,
) {
    let nb = n.div_ceil(par::CHUNK);
    if blocks.len() < nb {
        blocks.resize_with(nb, Default::default);
    }
    let go = |b: usize, blk: &mut B| {
        let lo = b * par::CHUNK;
        set_up(blk, lo, (lo + par::CHUNK).min(n));
    };
    if n < par::SERIAL_BELOW {
        for (b, blk) in blocks[..nb].iter_mut().enumerate() {
            go(b, blk);
        }
    } else {
        blocks[..nb]
            .par_iter_mut()
            .enumerate()
            .for_each(|(b, blk)| go(b, blk));
    }
}

/// Run `solve(block, first_row, rows)` on the `par::CHUNK`-row blocks of
/// `z[..n]`: serially below `par::SERIAL_BELOW` rows, else on the rayon pool.
/// The blocks are independent, so the result does not depend on the threads.
pub(crate) fn for_each_block<T: Send>(
    n: usize,
    z: &mut [T],
    solve: impl Fn(usize, usize, &mut [T]) + Sync,
) {
    if n < par::SERIAL_BELOW {
        for (b, zb) in z[..n].chunks_mut(par::CHUNK).enumerate() {
            solve(b, b * par::CHUNK, zb);
        }
    } else {
        z[..n]
            .par_chunks_mut(par::CHUNK)
            .enumerate()
            .for_each(|(b, zb)| solve(b, b * par::CHUNK, zb));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A tridiagonal matrix has no fill-in, so within one block IC(0) is its
    /// exact Cholesky factor: the preconditioner inverts A to rounding. Catches
    /// a factor or a triangular solve that scales a row by the wrong diagonal
    /// (the solves multiply by stored reciprocals).
    #[test]
    fn ic0_of_a_tridiagonal_block_inverts_it() {
        let n = 300; // one block (par::CHUNK rows or fewer)
        assert!(n <= par::CHUNK);
        // symmetric: the coupling of rows k and k + 1 depends on k only
        let off = |k: usize| -1.0 - 0.5 * ((k % 7) as f64) / 7.0;
        let a = Csr::assemble(n, |i, e| {
            if i > 0 {
                e.push(((i - 1) as u32, off(i - 1)));
            }
            if i + 1 < n {
                e.push(((i + 1) as u32, off(i)));
            }
            4.0 + (i % 5) as f64
        });
        let ic = BlockIc::factor(&a);
        let x: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).cos()).collect();
        let mut ax = vec![0.0; n];
        a.mul(&x, &mut ax);
        let mut z = vec![0.0; n];
        ic.apply(&a, &ax, &mut z);
        let err = crate::test_util::max_abs_diff(&z, &x);
        assert!(err < 1e-12, "max |M^-1 A x - x| = {err}");
    }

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
        let err = crate::test_util::max_abs_diff(&x, &x_true);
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
        let err = crate::test_util::max_abs_diff(&y, &x_true);
        assert!(err < 1e-8, "max error {err}");
    }

    /// The interleaved solve of D right-hand sides gives every component the
    /// bits and the statistics of its own scalar solve, with components that
    /// converge at different iterations (and one with b = 0), serial and
    /// chunked sizes, IC(0) and Jacobi.
    #[test]
    fn multi_solve_matches_scalar_solves_bitwise() {
        for n in [300usize, 9000] {
            let a = Csr::assemble(n, |i, e| {
                for j in [i.wrapping_sub(7), i.wrapping_sub(1), i + 1, i + 7] {
                    if j < n {
                        e.push((j as u32, -1.0 - 0.1 * ((i + j) % 3) as f64));
                    }
                }
                4.5 + 0.2 * (i % 5) as f64
            });
            let rhs = |c: usize, i: usize| match c {
                0 => (i as f64 * 0.01).sin(),
                1 => ((i * 7919) % 13) as f64 - 6.0,
                _ => 0.0,
            };
            for ic in [true, false] {
                let mut cg = if ic {
                    Cg::with_incomplete_cholesky()
                } else {
                    Cg::default()
                };
                cg.prepare(&a);
                let b: Vec<[f64; 3]> = (0..n).map(|i| std::array::from_fn(|c| rhs(c, i))).collect();
                let mut x: Vec<[f64; 3]> =
                    (0..n).map(|i| [1e4 * (i % 2) as f64, 0.0, 1.0]).collect();
                let x0 = x.clone();
                let mut w = MultiWork::default();
                let st = cg.solve_prepared_multi(&a, &b, &mut x, &mut w, 1e-10, 500);
                for c in 0..3 {
                    let bc: Vec<f64> = b.iter().map(|v| v[c]).collect();
                    let mut xc: Vec<f64> = x0.iter().map(|v| v[c]).collect();
                    let s1 = cg.solve_prepared(&a, &bc, &mut xc, 1e-10, 500);
                    assert_eq!(st[c], s1, "n {n} ic {ic} component {c}");
                    for i in 0..n {
                        assert_eq!(x[i][c].to_bits(), xc[i].to_bits(), "n {n} c {c} i {i}");
                    }
                }
                assert!(
                    st[0].iterations != st[1].iterations && st[2].iterations == 0,
                    "{st:?}"
                );
            }
        }
    }
}
