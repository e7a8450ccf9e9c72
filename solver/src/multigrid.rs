//! Aggregation multigrid preconditioner for the symmetric M-matrices of the PPE
//! (issue 7: keep the CG iteration count nearly flat as the particle count grows,
//! where block IC(0) went from 58 iterations at 1e4 particles to 237 at 1e5).
//!
//! Method: plain (unsmoothed) aggregation AMG used as a CG preconditioner
//! (Vanek, Mandel & Brezina 1996, Computing 56, for the aggregation; Notay 2010,
//! ETNA 37, for aggregation AMG as a Krylov preconditioner):
//!
//! - Aggregates: a row's strong couplings are the off-diagonals with
//!   `|a_ij| >= THETA max_k |a_ik|`; first pass, a row whose strong neighbours are all
//!   free forms an aggregate with them; second pass, a left-over row joins the
//!   aggregate of its strongest aggregated neighbour. With the MPS weight
//!   `re/r - 1` and THETA = 0.5 the strong couplings are the 8 (2D) nearest lattice
//!   neighbours, so the coarsening is about 3 per axis, like a geometric grid.
//!   Rows without off-diagonals (Dirichlet rows) get no aggregate.
//! - Prolongation P piecewise constant; Galerkin coarse matrix `P^T A P`.
//! - Symmetric V-cycle: a forward block Gauss-Seidel sweep of each level before
//!   the coarse correction and the backward sweep after it
//!   ([`crate::gauss_seidel`]: the adjoint pair, so the preconditioner is
//!   symmetric positive definite, as CG needs), or the level's block IC(0)
//!   factor before and after ([`Smoother`]: the sweeps in 2D, IC(0) in 3D),
//!   the correction scaled by [`OVERCORRECTION`], a dense Cholesky solve on
//!   the coarsest level. Until the nineteenth session every level smoothed
//!   with IC(0); the sweeps need no factor and do half an IC(0) apply's work,
//!   and in 2D the iterations per step stayed about the same (docs/BENCH.md).
//! - A W-cycle for large, deep hierarchies ([`W_CYCLE_ROWS`] rows and
//!   [`W_CYCLE_LEVELS`] levels or more): each level with two or more levels
//!   below it corrects twice with the next one.
//!
//! Determinism: aggregation is serial; every parallel loop writes disjoint outputs
//! or sums in fixed order, so the result is bit-identical on any thread count.

use crate::gauss_seidel::BlockGs;
use crate::linalg::{BlockIc, Csr};
use crate::mem::vec_bytes;
use crate::par;

/// Relative strength threshold of a coupling.
const THETA: f64 = 0.5;
/// A level with at most this many rows is solved directly.
const COARSE_MAX: usize = 200;
/// Stop coarsening when a level keeps more than this share of its rows.
const MIN_REDUCTION: f64 = 0.75;
/// Row without an aggregate.
const NONE: u32 = u32::MAX;
/// Scale of the coarse-grid correction. A piecewise-constant prolongation
/// represents a smooth error by a staircase whose energy is too high, so the
/// Galerkin correction falls short of the error; scaling it up (the
/// over-correction of plain aggregation: Braess 1995, Computing 55) restores
/// the reduction. The symmetric V-cycle stays positive definite
/// for factors in (0, 2): the coarse step is `I - alpha Q` with Q an
/// A-orthogonal projector, whose eigenvalues 1 and 1 - alpha stay within
/// [-1, 1]. Measured, PPE iterations per step of the dam break (the first 10
/// steps from rest, one thread, `examples/profile_step dam-break:N 10`): at
/// 1e4 particles 9.0 / 7.5 / 7.3 / 7.2 / 7.2 for 1.0 / 1.5 / 1.7 / 1.8 / 1.95,
/// at 1e5 19.9 / 13.3 / 11.6 / 10.9 / 10.4 (IC(0) smoothing, V-cycles); 1.8
/// keeps a margin below 2. With the Gauss-Seidel sweeps (first 30 steps, a
/// first version with the full residual) 9.3 / 9.0 / 9.0 / 9.0 at 1e4 for 1.5
/// / 1.7 / 1.8 / 1.95: the factor stayed.
const OVERCORRECTION: f64 = 1.8;

/// Matrices with at least this many rows take the W-cycle: a level l with
/// two or more levels below it solves its coarse problem twice, `x1 = B r`,
/// then `x = x1 + B (r - A x1)` (B the cycle of level l + 1), which is
/// `(2B - B A B) r`: symmetric, and positive definite while the eigenvalues
/// mu of `B A` lie in (0, 2) (`2 mu - mu^2 > 0`), which the symmetric
/// V-cycle's do, so the preconditioner stays one that CG can use. A W-cycle
/// works the coarse levels more, and the V-cycle's iterations grow with the
/// depth. Measured (PPE iterations per step and PPE ms per step of the dam
/// break, the first 10 steps from rest, one thread, `examples/profile_step
/// dam-break:N 10`, V against W, the W-cycle in a first version that copied
/// its two coarse vectors on every cycle): N = 1e5 (95583 rows, 5 levels) 10.9
/// against 8.0 iterations, 218 / 166 against 175 / 126 ms in two pairs of
/// runs (20-24 % less); N = 3e4 (27992 rows, 4 levels) 9.5 against 7.3,
/// 34.8 / 43.4 against 33.1 / 40.5 ms (5-7 %); N = 1e4 (8701 rows, 3 levels)
/// 7.2 against 6.6 iterations but the same time (12.6 / 12.3 against 12.6 /
/// 12.0 ms); the 3D dam break of `examples/bench3d 1 1e5` (66031 rows, 3
/// levels: the coarsening is about 27 per level) 0.465 / 0.498 against 0.483
/// / 0.510 s per step (3 % more). So a W-cycle needs both many rows and
/// [`W_CYCLE_LEVELS`]. The row count alone decides for small matrices: the
/// depth of the 2.5 mm film of `validate bingham-poiseuille` (10416 rows)
/// moves between 3 and 4 levels from step to step, and its seed-beta row read
/// 4.19 % instead of 4.06 % with W-cycles in the 10 of its 1851 steps that had
/// four. Below this size every built-in scene, validation case and
/// fingerprint keeps its bits.
pub const W_CYCLE_ROWS: usize = 20_000;

/// The fewest levels for a W-cycle ([`W_CYCLE_ROWS`]).
pub const W_CYCLE_LEVELS: usize = 4;

/// Dense Cholesky factor of a small SPD matrix (lower triangle, row-major).
#[derive(Debug, Clone, Default)]
struct DenseCholesky {
    n: usize,
    l: Vec<f64>,
}

impl DenseCholesky {
    fn factor(&mut self, a: &Csr) {
        let n = a.rows();
        self.n = n;
        self.l.clear();
        self.l.resize(n * n, 0.0);
        for i in 0..n {
            self.l[i * n + i] = a.diag[i];
            let (cols, vals) = a.row(i);
            for (&c, &v) in cols.iter().zip(vals) {
                self.l[i * n + c as usize] = v;
            }
        }
        for j in 0..n {
            let mut d = self.l[j * n + j];
            for k in 0..j {
                d -= self.l[j * n + k] * self.l[j * n + k];
            }
            // SPD in exact arithmetic; guard a round-off breakdown.
            let d = if d > 0.0 {
                d.sqrt()
            } else {
                self.l[j * n + j].abs().sqrt().max(1e-150)
            };
            self.l[j * n + j] = d;
            for i in j + 1..n {
                let mut s = self.l[i * n + j];
                for k in 0..j {
                    s -= self.l[i * n + k] * self.l[j * n + k];
                }
                self.l[i * n + j] = s / d;
            }
        }
    }

    fn solve(&self, b: &[f64], x: &mut [f64]) {
        let n = self.n;
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= self.l[i * n + k] * x[k];
            }
            x[i] = s / self.l[i * n + i];
        }
        for i in (0..n).rev() {
            let mut s = x[i];
            for k in i + 1..n {
                s -= self.l[k * n + i] * x[k];
            }
            x[i] = s / self.l[i * n + i];
        }
    }
}

/// Work vectors of one level.
#[derive(Debug, Clone, Default)]
struct LevelBuf {
    b: Vec<f64>,
    x: Vec<f64>,
    r: Vec<f64>,
    t: Vec<f64>,
    /// The first of a W-cycle's two corrections (coarse levels of a large
    /// matrix only; empty elsewhere).
    first: Vec<f64>,
}

impl LevelBuf {
    fn heap_bytes(&self) -> usize {
        vec_bytes(&self.b)
            + vec_bytes(&self.x)
            + vec_bytes(&self.r)
            + vec_bytes(&self.t)
            + vec_bytes(&self.first)
    }
}

/// The aggregation of one level into the next.
#[derive(Debug, Clone, Default)]
struct Aggregation {
    /// Row -> aggregate (row of the next level), or NONE.
    of: Vec<u32>,
    /// Rows of aggregate I: `rows[ptr[I]..ptr[I+1]]`, ascending.
    ptr: Vec<u32>,
    rows: Vec<u32>,
}

impl Aggregation {
    /// Aggregate the rows of `a`; returns the number of aggregates.
    fn build(&mut self, a: &Csr) -> usize {
        let n = a.rows();
        self.of.clear();
        self.of.resize(n, NONE);
        let strong_min =
            |vals: &[f64]| -> f64 { THETA * vals.iter().fold(0.0f64, |m, v| m.max(v.abs())) };
        let mut count = 0u32;
        // pass 1: seeds whose strong neighbourhood is entirely free
        for i in 0..n {
            let (cols, vals) = a.row(i);
            if self.of[i] != NONE || cols.is_empty() {
                continue;
            }
            let th = strong_min(vals);
            let free = cols
                .iter()
                .zip(vals)
                .all(|(&c, v)| v.abs() < th || self.of[c as usize] == NONE);
            if !free {
                continue;
            }
            self.of[i] = count;
            for (&c, v) in cols.iter().zip(vals) {
                if v.abs() >= th {
                    self.of[c as usize] = count;
                }
            }
            count += 1;
        }
        // pass 2: left-over rows join their strongest aggregated neighbour
        for i in 0..n {
            let (cols, vals) = a.row(i);
            if self.of[i] != NONE || cols.is_empty() {
                continue;
            }
            let mut best = (0.0, NONE);
            for (&c, v) in cols.iter().zip(vals) {
                let g = self.of[c as usize];
                if g != NONE && v.abs() > best.0 {
                    best = (v.abs(), g);
                }
            }
            if best.1 == NONE {
                // every neighbour is also left over: a new aggregate
                best.1 = count;
                count += 1;
            }
            self.of[i] = best.1;
        }
        // members of each aggregate (counting sort, rows ascending)
        let nc = count as usize;
        self.ptr.clear();
        self.ptr.resize(nc + 1, 0);
        for &g in &self.of {
            if g != NONE {
                self.ptr[g as usize + 1] += 1;
            }
        }
        for c in 0..nc {
            self.ptr[c + 1] += self.ptr[c];
        }
        self.rows.clear();
        self.rows.resize(self.ptr[nc] as usize, 0);
        let mut fill: Vec<u32> = self.ptr[..nc].to_vec();
        for (i, &g) in self.of.iter().enumerate() {
            if g != NONE {
                let slot = &mut fill[g as usize];
                self.rows[*slot as usize] = i as u32;
                *slot += 1;
            }
        }
        nc
    }

    fn members(&self, c: usize) -> &[u32] {
        &self.rows[self.ptr[c] as usize..self.ptr[c + 1] as usize]
    }

    /// Galerkin coarse matrix `P^T A P` into `out`.
    ///
    /// Each coarse row gathers the entries of its members' rows (about 9 x 28
    /// in 2D) into its ~25 distinct aggregates through a per-thread slot map,
    /// in the order met, and sorts only the distinct columns (issue 7: sorting
    /// all gathered entries before merging was 3.2 % of a 1e4 dam-break step).
    fn coarse_matrix(&self, a: &Csr, nc: usize, out: &mut Csr) {
        thread_local! {
            /// Aggregate -> its slot in the row being built, or NONE.
            static SLOT: std::cell::RefCell<Vec<u32>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        out.assemble_into(nc, |c, entries| {
            SLOT.with_borrow_mut(|slot| {
                if slot.len() < nc {
                    slot.resize(nc, NONE);
                }
                let mut diag = 0.0;
                for &i in self.members(c) {
                    let i = i as usize;
                    diag += a.diag[i];
                    let (cols, vals) = a.row(i);
                    for (&col, &v) in cols.iter().zip(vals) {
                        let g = self.of[col as usize];
                        if g == NONE {
                            continue;
                        }
                        if g as usize == c {
                            // the own aggregate goes to the diagonal
                            diag += v;
                            continue;
                        }
                        let s = &mut slot[g as usize];
                        if *s == NONE {
                            *s = entries.len() as u32;
                            entries.push((g, v));
                        } else {
                            entries[*s as usize].1 += v;
                        }
                    }
                }
                for &(g, _) in entries.iter() {
                    slot[g as usize] = NONE;
                }
                entries.sort_unstable_by_key(|e| e.0);
                diag
            })
        });
    }
}

/// The smoother of every level, chosen at [`Multigrid::setup`].
///
/// Block Gauss-Seidel sweeps for the 2D PPE, block IC(0) for 3D, chosen by
/// the solver from the dimension. Measured (nineteenth session,
/// docs/BENCH.md): on the 2D dam break the sweeps take 11 % fewer
/// instructions at 1e4 particles and 19 % fewer at 1e5 (PPE iterations per
/// step 7.2 -> 9.0 and 8.0 -> 8.0); on the 3D dam break of `examples/bench3d 1
/// 1e5` (rows of up to 122 neighbours, the lattice points within re_l = 3.1
/// l0, against 28 in 2D; coarsening by about 27 per level) the PPE took
/// 10-17 % longer with them in four concurrent pairs, so 3D keeps IC(0) and
/// its bits.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Smoother {
    /// A forward block Gauss-Seidel sweep before the coarse correction, the
    /// backward sweep after it ([`crate::gauss_seidel`]).
    #[default]
    GaussSeidel,
    /// The level's block IC(0) factor before and after (the smoother of
    /// every level until the nineteenth session).
    IncompleteCholesky,
}

/// One level's smoother, of the kind [`Multigrid::setup`] was given.
#[derive(Debug, Clone)]
enum LevelSmoother {
    Gs(BlockGs),
    Ic(BlockIc),
}

impl LevelSmoother {
    fn new(kind: Smoother) -> LevelSmoother {
        match kind {
            Smoother::GaussSeidel => LevelSmoother::Gs(BlockGs::default()),
            Smoother::IncompleteCholesky => LevelSmoother::Ic(BlockIc::default()),
        }
    }

    fn kind(&self) -> Smoother {
        match self {
            LevelSmoother::Gs(_) => Smoother::GaussSeidel,
            LevelSmoother::Ic(_) => Smoother::IncompleteCholesky,
        }
    }

    fn heap_bytes(&self) -> usize {
        match self {
            LevelSmoother::Gs(g) => g.heap_bytes(),
            LevelSmoother::Ic(f) => f.heap_bytes(),
        }
    }

    fn setup(&mut self, a: &Csr) {
        match self {
            LevelSmoother::Gs(g) => g.setup(a),
            LevelSmoother::Ic(f) => f.refactor(a),
        }
    }

    /// Pre-smoothing from zero, `x = M^-1 b`, and the residual `r = b - A x`.
    fn pre(&self, a: &Csr, b: &[f64], x: &mut [f64], r: &mut [f64]) {
        match self {
            LevelSmoother::Gs(g) => {
                g.forward(a, b, x);
                // from the sweep's upper half (`BlockGs::forward_residual`:
                // 3.2 % of the 1e4 dam break's instructions against the full product)
                g.forward_residual(a, x, r);
            }
            LevelSmoother::Ic(f) => {
                f.apply(a, b, x);
                let x: &[f64] = x;
                par::fill(r, |i| b[i] - a.row_times(i, x));
            }
        }
    }

    /// Post-smoothing of the residual `r`: `t = M^-T r`.
    fn post(&self, a: &Csr, r: &[f64], t: &mut [f64]) {
        match self {
            LevelSmoother::Gs(g) => g.backward(a, r, t),
            LevelSmoother::Ic(f) => f.apply(a, r, t),
        }
    }

    /// A symmetric positive definite approximate solve (a coarsest level
    /// without its dense factor).
    fn solve(&self, a: &Csr, b: &[f64], x: &mut [f64]) {
        match self {
            LevelSmoother::Gs(g) => g.symmetric(a, b, x),
            LevelSmoother::Ic(f) => f.apply(a, b, x),
        }
    }
}

/// Aggregation-AMG V-cycle preconditioner; all buffers are reused across setups.
#[derive(Debug, Clone, Default)]
pub struct Multigrid {
    /// `coarse[l]` is the matrix of level l + 1 (level 0 is the caller's matrix).
    coarse: Vec<Csr>,
    /// `aggs[l]` maps level l to level l + 1.
    aggs: Vec<Aggregation>,
    /// `smoothers[l]` smooths level l: every level but the coarsest (and the
    /// coarsest when `coarsest_by_smoother`).
    smoothers: Vec<LevelSmoother>,
    direct: DenseCholesky,
    /// The coarsest level is too large for the dense factor (coarsening stalled,
    /// e.g. on the decoupled wall rows of a pour scene that holds no fluid yet):
    /// it is solved approximately by its smoother instead (the symmetric
    /// Gauss-Seidel sweep, or the IC(0) factor in 3D).
    coarsest_by_smoother: bool,
    bufs: Vec<LevelBuf>,
    levels: usize,
    /// The last setup's hierarchy takes W-cycles: at least [`W_CYCLE_ROWS`]
    /// rows and [`W_CYCLE_LEVELS`] levels.
    w_cycle: bool,
}

impl Multigrid {
    /// Heap bytes of the hierarchy (capacities): smoothers, coarse matrices,
    /// aggregations, dense factor and level vectors.
    pub fn heap_bytes(&self) -> usize {
        let aggs: usize = self
            .aggs
            .iter()
            .map(|a| vec_bytes(&a.of) + vec_bytes(&a.ptr) + vec_bytes(&a.rows))
            .sum();
        let bufs: usize = self.bufs.iter().map(LevelBuf::heap_bytes).sum();
        self.smoothers
            .iter()
            .map(LevelSmoother::heap_bytes)
            .sum::<usize>()
            + self.coarse.iter().map(Csr::heap_bytes).sum::<usize>()
            + aggs
            + bufs
            + vec_bytes(&self.direct.l)
    }

    /// Heap bytes of level 0 alone: its smoother, aggregation and vectors.
    pub fn level0_bytes(&self) -> usize {
        self.aggs.first().map_or(0, |a| {
            vec_bytes(&a.of) + vec_bytes(&a.ptr) + vec_bytes(&a.rows)
        }) + self.bufs.first().map_or(0, LevelBuf::heap_bytes)
            + self.smoothers.first().map_or(0, LevelSmoother::heap_bytes)
    }

    /// Number of levels of the last setup (1 = direct solve only).
    pub fn levels(&self) -> usize {
        self.levels
    }

    /// Build the hierarchy of `a` (symmetric, positive definite M-matrix),
    /// every level smoothed by `kind`.
    pub fn setup(&mut self, a: &Csr, kind: Smoother) {
        let rows = a.rows();
        let mut l = 0;
        loop {
            let (n, next) = {
                let al = if l == 0 { a } else { &self.coarse[l - 1] };
                let n = al.rows();
                if n <= COARSE_MAX {
                    (n, None)
                } else {
                    if self.aggs.len() <= l {
                        self.aggs.push(Aggregation::default());
                    }
                    // Every level above COARSE_MAX rows needs its smoother,
                    // whatever the aggregation finds. The aggregation is
                    // serial and the smoother's setup parallel by blocks, and
                    // neither reads the other, so they run side by side on two
                    // threads and in turn on one. Each keeps its own bits.
                    if self.smoothers.len() <= l {
                        self.smoothers.push(LevelSmoother::new(kind));
                    } else if self.smoothers[l].kind() != kind {
                        self.smoothers[l] = LevelSmoother::new(kind);
                    }
                    let agg = &mut self.aggs[l];
                    let sm = &mut self.smoothers[l];
                    let nc = if n < par::SERIAL_BELOW {
                        sm.setup(al);
                        agg.build(al)
                    } else {
                        rayon::join(|| agg.build(al), || sm.setup(al)).0
                    };
                    if nc == 0 || nc as f64 > MIN_REDUCTION * n as f64 {
                        (n, None)
                    } else {
                        (n, Some(nc))
                    }
                }
            };
            if self.bufs.len() <= l {
                self.bufs.push(LevelBuf::default());
            }
            let buf = &mut self.bufs[l];
            for v in [&mut buf.b, &mut buf.x, &mut buf.r, &mut buf.t] {
                v.resize(n, 0.0);
            }
            let al = if l == 0 { a } else { &self.coarse[l - 1] };
            match next {
                None if n > COARSE_MAX => {
                    // A dense factor of n rows costs n^3 / 3: with a stalled
                    // coarsening at 2e4 rows that was minutes per step. The
                    // smoother, set up above, solves this level instead.
                    self.coarsest_by_smoother = true;
                    self.levels = l + 1;
                    self.size_w_cycle_buffers(rows);
                    return;
                }
                None => {
                    self.direct.factor(al);
                    self.coarsest_by_smoother = false;
                    self.levels = l + 1;
                    self.size_w_cycle_buffers(rows);
                    return;
                }
                Some(nc) => {
                    if self.coarse.len() <= l {
                        self.coarse.push(Csr::default());
                    }
                    let mut next_mat = std::mem::take(&mut self.coarse[l]);
                    let al = if l == 0 { a } else { &self.coarse[l - 1] };
                    self.aggs[l].coarse_matrix(al, nc, &mut next_mat);
                    self.coarse[l] = next_mat;
                }
            }
            l += 1;
        }
    }

    /// Whether level l corrects twice with level l + 1 ([`W_CYCLE_ROWS`]):
    /// in a W-cycle hierarchy, every level with two or more below it.
    fn w_cycle_at(w_cycle: bool, levels: usize, l: usize) -> bool {
        w_cycle && l + 2 < levels
    }

    /// Decide the cycle for a hierarchy of `self.levels` over `rows` rows,
    /// and size `first` of every level that a W-cycle corrects with (level k
    /// when level k - 1 corrects twice); the others keep theirs empty.
    fn size_w_cycle_buffers(&mut self, rows: usize) {
        let levels = self.levels;
        let w_cycle = rows >= W_CYCLE_ROWS && levels >= W_CYCLE_LEVELS;
        self.w_cycle = w_cycle;
        for (k, buf) in self.bufs.iter_mut().enumerate().take(levels) {
            let n = buf.b.len();
            buf.first.clear();
            if k >= 1 && Self::w_cycle_at(w_cycle, levels, k - 1) {
                buf.first.resize(n, 0.0);
            }
        }
    }

    /// z = B r, one V-cycle from zero (B symmetric positive definite), `a` the
    /// matrix of the last [`Multigrid::setup`].
    pub fn apply(&mut self, a: &Csr, r: &[f64], z: &mut [f64]) {
        let n = a.rows();
        self.bufs[0].b[..n].copy_from_slice(&r[..n]);
        let ctx = Ctx {
            coarse: &self.coarse,
            aggs: &self.aggs,
            smoothers: &self.smoothers,
            direct: &self.direct,
            coarsest_by_smoother: self.coarsest_by_smoother,
            levels: self.levels,
            w_cycle: self.w_cycle,
        };
        ctx.cycle(0, a, &mut self.bufs);
        z[..n].copy_from_slice(&self.bufs[0].x[..n]);
    }
}

/// The read-only hierarchy during a cycle.
struct Ctx<'a> {
    coarse: &'a [Csr],
    aggs: &'a [Aggregation],
    smoothers: &'a [LevelSmoother],
    direct: &'a DenseCholesky,
    coarsest_by_smoother: bool,
    levels: usize,
    w_cycle: bool,
}

impl Ctx<'_> {
    /// bufs[0].x = B_l bufs[0].b on level l with matrix `a`.
    fn cycle(&self, l: usize, a: &Csr, bufs: &mut [LevelBuf]) {
        let (cur, rest) = match bufs.split_first_mut() {
            Some(s) => s,
            None => return,
        };
        if l + 1 == self.levels {
            if self.coarsest_by_smoother {
                self.smoothers[l].solve(a, &cur.b, &mut cur.x);
            } else {
                self.direct.solve(&cur.b, &mut cur.x);
            }
            return;
        }
        let sm = &self.smoothers[l];
        let agg = &self.aggs[l];
        // pre-smoothing from zero, x = M^-1 b, and the residual r = b - A x
        sm.pre(a, &cur.b, &mut cur.x, &mut cur.r);
        // restricted: b_c[I] = sum_{i in I} r_i
        let next = &mut rest[0];
        {
            let r = &cur.r;
            par::fill(&mut next.b, |c| {
                agg.members(c).iter().map(|&i| r[i as usize]).sum()
            });
        }
        let ac = &self.coarse[l];
        self.cycle(l + 1, ac, rest);
        if Multigrid::w_cycle_at(self.w_cycle, self.levels, l) {
            // second correction: x_c = x1 + B_c (b_c - A_c x1), `W_CYCLE_ROWS`
            let LevelBuf { b, x, first, .. } = &mut rest[0];
            first.copy_from_slice(x);
            let x1: &[f64] = first;
            par::update(b, |c, bc| *bc -= ac.row_times(c, x1));
            self.cycle(l + 1, ac, rest);
            let LevelBuf { x, first, .. } = &mut rest[0];
            let x1: &[f64] = first;
            par::update(x, |c, xc| *xc += x1[c]);
        }
        // prolongate and correct
        {
            let xc = &rest[0].x;
            par::update(&mut cur.x, |i, xi| {
                let g = agg.of[i];
                if g != NONE {
                    *xi += OVERCORRECTION * xc[g as usize];
                }
            });
        }
        // post-smoothing: x += M^-T (b - A x)
        {
            let (b, x) = (&cur.b, &cur.x);
            par::fill(&mut cur.r, |i| b[i] - a.row_times(i, x));
        }
        sm.post(a, &cur.r, &mut cur.t);
        let t = &cur.t;
        par::update(&mut cur.x, |i, xi| *xi += t[i]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::Cg;

    /// Rows that do not couple (the walls of a pour scene before any fluid
    /// arrives) cannot be aggregated: the hierarchy stops at a large level that
    /// must not get a dense factor (that took minutes a step at 1.4e4 rows).
    #[test]
    fn stalled_coarsening_uses_the_smoother_not_a_dense_factor() {
        let n = 20_000;
        let a = Csr::assemble(n, |_, _| 2.0);
        let mut mg = Multigrid::default();
        mg.setup(&a, Smoother::default());
        assert_eq!(mg.levels(), 1);
        assert!(mg.coarsest_by_smoother);
        assert_eq!(
            mg.direct.n, 0,
            "a dense factor of {} rows was built",
            mg.direct.n
        );
        let b: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let mut cg = Cg::with_multigrid();
        let mut x = vec![0.0; n];
        let st = cg.solve(&a, &b, &mut x, 1e-12, 10);
        assert!(st.converged && st.iterations <= 2, "{st:?}");
        assert!((x[n - 1] - (n - 1) as f64 / 2.0).abs() < 1e-9);
    }

    /// The Galerkin coarse matrix equals `P^T A P` formed densely, for a
    /// 9-point operator with random weights (duplicates merged, the own
    /// aggregate on the diagonal, columns ascending).
    #[test]
    fn coarse_matrix_is_the_galerkin_product() {
        let m = 30usize;
        let n = m * m;
        let mut seed = 99u64;
        let mut weights = vec![0.0; n * n];
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            0.5 + (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for i in 0..n {
            let (x, y) = ((i % m) as i64, (i / m) as i64);
            for (dx, dy) in [(1, 0), (0, 1), (1, 1), (1, -1)] {
                let (u, v) = (x + dx, y + dy);
                if u >= 0 && v >= 0 && u < m as i64 && v < m as i64 {
                    let j = (v * m as i64 + u) as usize;
                    let w = rnd();
                    weights[i * n + j] = w;
                    weights[j * n + i] = w;
                }
            }
        }
        let a = Csr::assemble(n, |i, e| {
            let mut d = 1e-3;
            for j in 0..n {
                let w = weights[i * n + j];
                if w != 0.0 {
                    e.push((j as u32, -w));
                    d += w;
                }
            }
            d
        });
        let mut agg = Aggregation::default();
        let nc = agg.build(&a);
        assert!(nc > 1 && nc < n / 4, "{nc} aggregates");
        let mut coarse = Csr::default();
        agg.coarse_matrix(&a, nc, &mut coarse);
        let mut dense = vec![0.0; nc * nc];
        for i in 0..n {
            let gi = agg.of[i] as usize;
            dense[gi * nc + gi] += a.diag[i];
            let (cols, vals) = a.row(i);
            for (&j, &v) in cols.iter().zip(vals) {
                dense[gi * nc + agg.of[j as usize] as usize] += v;
            }
        }
        for c in 0..nc {
            assert!((coarse.diag[c] - dense[c * nc + c]).abs() < 1e-12);
            let (cols, vals) = coarse.row(c);
            assert!(cols.windows(2).all(|w| w[0] < w[1]), "row {c}: {cols:?}");
            let nonzero = (0..nc)
                .filter(|&g| g != c && dense[c * nc + g] != 0.0)
                .count();
            assert_eq!(cols.len(), nonzero, "row {c}");
            for (&g, &v) in cols.iter().zip(vals) {
                assert!((v - dense[c * nc + g as usize]).abs() < 1e-12, "({c}, {g})");
            }
        }
    }

    /// The shifted 2D 5-point Poisson matrix on an m x m grid.
    fn poisson(m: usize) -> Csr {
        Csr::assemble(m * m, |i, e| {
            let (x, y) = (i % m, i / m);
            if y > 0 {
                e.push(((i - m) as u32, -1.0));
            }
            if x > 0 {
                e.push(((i - 1) as u32, -1.0));
            }
            if x + 1 < m {
                e.push(((i + 1) as u32, -1.0));
            }
            if y + 1 < m {
                e.push(((i + m) as u32, -1.0));
            }
            4.0 + 1e-4
        })
    }

    /// In a hierarchy large and deep enough for the W-cycle, the preconditioner is
    /// still symmetric and positive definite (CG needs both): `u.Bv = v.Bu`
    /// to rounding and `v.Bv > 0` for a few vectors. A cycle that smooths on
    /// one side only is not symmetric (without the post-smoothing: -1.52
    /// against 0.041); a second correction that drops the first one (`B (b -
    /// A x1)`, indefinite where `B A` exceeds 1) shows in the iterations of
    /// the test below (36 / 43 at 160^2 / 320^2).
    #[test]
    fn the_w_cycle_is_symmetric_and_positive_definite() {
        for smoother in [Smoother::GaussSeidel, Smoother::IncompleteCholesky] {
            w_cycle_is_symmetric_and_positive_definite(smoother);
        }
    }

    fn w_cycle_is_symmetric_and_positive_definite(smoother: Smoother) {
        let m = 200;
        let a = poisson(m);
        let mut mg = Multigrid::default();
        mg.setup(&a, smoother);
        assert!(
            m * m >= W_CYCLE_ROWS && mg.levels() >= W_CYCLE_LEVELS,
            "{} levels",
            mg.levels()
        );
        let n = m * m;
        let vec_of = |k: f64| -> Vec<f64> {
            (0..n)
                .map(|i| ((i as f64 + 1.0) * k).sin() + 0.3 * ((i as f64) * 0.37 * k).cos())
                .collect()
        };
        let dot = |p: &[f64], q: &[f64]| p.iter().zip(q).map(|(x, y)| x * y).sum::<f64>();
        let vs: Vec<Vec<f64>> = [0.013, 0.71, 2.3].iter().map(|&k| vec_of(k)).collect();
        let bs: Vec<Vec<f64>> = vs
            .iter()
            .map(|v| {
                let mut z = vec![0.0; n];
                mg.apply(&a, v, &mut z);
                z
            })
            .collect();
        for i in 0..vs.len() {
            assert!(dot(&vs[i], &bs[i]) > 0.0);
            for j in 0..i {
                let (ub, vb) = (dot(&vs[i], &bs[j]), dot(&vs[j], &bs[i]));
                let scale = dot(&vs[i], &bs[i]).sqrt() * dot(&vs[j], &bs[j]).sqrt();
                assert!(
                    (ub - vb).abs() < 1e-10 * scale,
                    "{smoother:?}: {ub} against {vb}"
                );
            }
        }
    }

    /// 2D 5-point Poisson with a small shift: CG with the multigrid preconditioner
    /// reproduces a known solution with few iterations that hardly grow with n,
    /// and the same bits on 1 and 2 threads.
    #[test]
    fn multigrid_cg_solves_poisson_with_flat_iterations() {
        for smoother in [Smoother::GaussSeidel, Smoother::IncompleteCholesky] {
            poisson_iterations_stay_flat(smoother);
        }
    }

    fn poisson_iterations_stay_flat(smoother: Smoother) {
        let mut its = Vec::new();
        for m in [40usize, 80, 160, 320] {
            let n = m * m;
            let a = poisson(m);
            let x_true: Vec<f64> = (0..n).map(|i| (i as f64 * 0.01).sin()).collect();
            let mut b = vec![0.0; n];
            a.mul(&x_true, &mut b);
            let run = |threads: usize| {
                let pool = crate::par::pool(threads).unwrap();
                pool.install(|| {
                    let mut cg = Cg::with_multigrid();
                    cg.multigrid_smoother = smoother;
                    let mut x = vec![0.0; n];
                    let st = cg.solve(&a, &b, &mut x, 1e-10, 500);
                    (st, x)
                })
            };
            let (st, x) = run(1);
            let (_, x2) = run(2);
            assert!(st.converged, "{st:?}");
            assert!(x.iter().zip(&x2).all(|(p, q)| p.to_bits() == q.to_bits()));
            let err = crate::test_util::max_abs_diff(&x, &x_true);
            assert!(err < 1e-6, "max error {err}");
            its.push(st.iterations);
        }
        eprintln!("multigrid CG iterations on 40^2 .. 320^2, {smoother:?}: {its:?}");
        // measured 22 / 24 / 20 / 19 with the Gauss-Seidel sweeps (160^2 and
        // 320^2 rows take W-cycles, in 4 and 5 levels); 14 / 16 / 14 / 15 with
        // the block IC(0) smoother, which with V-cycles only took 14 / 16 / 18 /
        // 22, and without the over-correction 17 / 22 / 30 on the first three
        // (on the 2D MPS matrices the sweeps take about as many iterations as
        // IC(0): docs/BENCH.md, nineteenth session)
        assert!(
            its[2] <= its[0] + its[0] / 2 && its[3] <= its[0] + 3,
            "{smoother:?}: iterations {its:?}"
        );
    }
}
