//! Neighbour search: a uniform cell grid, fluid particles re-sorted by cell every
//! step (walls once), and one compressed neighbour list per step that every
//! operator of the step reuses.

use nalgebra::SVector;
use rayon::prelude::*;

use crate::par;
use crate::particles::Particles;

/// A dense uniform grid over the domain box.
#[derive(Debug, Clone)]
pub struct Grid<const D: usize> {
    pub origin: SVector<f64, D>,
    pub cell: f64,
    pub dims: [usize; D],
    pub n_cells: usize,
}

impl<const D: usize> Grid<D> {
    pub fn new(lo: SVector<f64, D>, hi: SVector<f64, D>, cell: f64) -> Self {
        let mut dims = [1usize; D];
        let mut n = 1usize;
        for k in 0..D {
            dims[k] = (((hi[k] - lo[k]) / cell).ceil() as usize).max(1);
            n = n.saturating_mul(dims[k]);
        }
        Grid {
            origin: lo,
            cell,
            dims,
            n_cells: n,
        }
    }

    /// Cell coordinates of a point, or None outside the grid.
    #[inline]
    pub fn coords(&self, x: &SVector<f64, D>) -> Option<[usize; D]> {
        let mut c = [0usize; D];
        for k in 0..D {
            let f = (x[k] - self.origin[k]) / self.cell;
            if f.is_nan() || f < 0.0 || f >= self.dims[k] as f64 {
                return None;
            }
            c[k] = f as usize;
        }
        Some(c)
    }

    #[inline]
    pub fn index(&self, c: &[usize; D]) -> usize {
        let mut idx = 0;
        for k in (0..D).rev() {
            idx = idx * self.dims[k] + c[k];
        }
        idx
    }

    /// Cell index of a point (the point must lie inside the grid).
    #[inline]
    pub fn cell_of(&self, x: &SVector<f64, D>) -> usize {
        match self.coords(x) {
            Some(c) => self.index(&c),
            None => 0,
        }
    }

    /// Whether a point lies inside the grid.
    #[inline]
    pub fn contains(&self, x: &SVector<f64, D>) -> bool {
        self.coords(x).is_some()
    }

    /// Calls `f(cc)` for each cell that differs from `c` by -1, 0 or +1
    /// along the axes `from..D` (the first of them fastest) and lies inside
    /// the grid; the axes below `from` keep `c`'s coordinates.
    #[inline]
    fn for_each_offset(&self, c: &[usize; D], from: usize, mut f: impl FnMut([usize; D])) {
        let total = 3usize.pow((D - from) as u32);
        'outer: for m in 0..total {
            let mut rem = m;
            let mut cc = *c;
            for k in from..D {
                let off = (rem % 3) as i64 - 1;
                rem /= 3;
                let v = c[k] as i64 + off;
                if v < 0 || v >= self.dims[k] as i64 {
                    continue 'outer;
                }
                cc[k] = v as usize;
            }
            f(cc);
        }
    }

    /// Calls `f(first, last)` for the rows of cells around (and including)
    /// `c` along the first axis: the cells `first..=last` are `c`'s neighbours
    /// `x - 1 ..= x + 1` (clipped to the grid) at one of the 3^(D-1) offsets
    /// of the other axes that exist, in ascending cell order. Cells are
    /// numbered first axis fastest ([`Grid::index`]), so each row is a run of
    /// consecutive cells, and a group's particles in it (sorted by cell) are
    /// one index range: the same cells, in the same order, as
    /// [`Grid::for_each_adjacent`].
    #[inline]
    pub fn for_each_adjacent_row(&self, c: &[usize; D], mut f: impl FnMut(usize, usize)) {
        let lo0 = c[0].saturating_sub(1);
        let hi0 = (c[0] + 1).min(self.dims[0] - 1);
        self.for_each_offset(c, 1, |mut cc| {
            cc[0] = lo0;
            let first = self.index(&cc);
            f(first, first + (hi0 - lo0));
        });
    }

    /// Calls `f(cell)` for the 3^D cells around (and including) `c` that exist.
    #[inline]
    pub fn for_each_adjacent(&self, c: &[usize; D], mut f: impl FnMut(usize)) {
        self.for_each_offset(c, 0, |cc| f(self.index(&cc)));
    }
}

/// Start offsets of each cell's particles within one group of the particle array.
#[derive(Debug, Clone, Default)]
pub struct CellRanges {
    /// Absolute index of the first particle of the group.
    pub base: usize,
    /// `start[c]..start[c+1]` (relative to `base`) are the group's particles in cell c.
    pub start: Vec<u32>,
}

impl CellRanges {
    #[inline]
    pub fn range(&self, c: usize) -> std::ops::Range<usize> {
        self.base + self.start[c] as usize..self.base + self.start[c + 1] as usize
    }
}

/// Counting sort of `pos[range]` by cell: returns the permutation (new -> old, relative)
/// and the cell ranges.
pub fn sort_by_cell<const D: usize>(
    grid: &Grid<D>,
    pos: &[SVector<f64, D>],
    base: usize,
) -> (Vec<u32>, CellRanges) {
    let cells: Vec<u32> = pos.iter().map(|x| grid.cell_of(x) as u32).collect();
    let mut start = vec![0u32; grid.n_cells + 1];
    for &c in &cells {
        start[c as usize + 1] += 1;
    }
    for c in 0..grid.n_cells {
        start[c + 1] += start[c];
    }
    let mut fill = start.clone();
    let mut perm = vec![0u32; pos.len()];
    for (i, &c) in cells.iter().enumerate() {
        let slot = &mut fill[c as usize];
        perm[*slot as usize] = i as u32;
        *slot += 1;
    }
    (perm, CellRanges { base, start })
}

/// Compressed neighbour lists of the non-dummy particles (`n_dummy..len`).
#[derive(Debug, Clone, Default)]
pub struct NeighborList {
    /// First particle that has a row (= n_dummy).
    pub first: usize,
    /// Row `i - first` spans `offsets[i-first]..offsets[i-first+1]` in `index`.
    pub offsets: Vec<u32>,
    pub index: Vec<u32>,
    /// Cutoff radius (m) of the search.
    pub cutoff: f64,
}

impl NeighborList {
    /// Neighbours of particle i (empty for dummies and for walls far from fluid).
    #[inline]
    pub fn of(&self, i: usize) -> &[u32] {
        if i < self.first {
            return &[];
        }
        let r = i - self.first;
        &self.index[self.offsets[r] as usize..self.offsets[r + 1] as usize]
    }

    /// Heap bytes of the list (capacities).
    pub fn heap_bytes(&self) -> usize {
        crate::mem::vec_bytes(&self.offsets) + crate::mem::vec_bytes(&self.index)
    }

    /// Total entries (for statistics).
    pub fn len(&self) -> usize {
        self.index.len()
    }

    pub fn is_empty(&self) -> bool {
        self.index.is_empty()
    }

    /// Into `out`: the entries of this list closer than `radius` at positions
    /// `pos`, in this list's order, with the padding of [`weight_sq`]: every pair
    /// with `r2 < radius^2 (1 + 1e-9)` is kept, so an operator that skips the
    /// pairs whose `weight_sq(r2, radius)` is 0 sees the same terms in the same
    /// order on `out` as on this list (issue 7: most listed pairs lie outside
    /// re_n, and the re_n operators visit each of them up to twice a step).
    ///
    /// Two passes: per chunk of rows, the kept entries as one bit each in
    /// `scratch` (reused across steps) and the row counts; then the prefix sum
    /// and the copy of the kept entries straight into `out`, whose buffer is
    /// sized to the result (issue 7: a per-chunk copy of the kept entries cost
    /// as much memory as `out` itself).
    ///
    /// [`weight_sq`]: crate::kernel::weight_sq
    pub fn filter_within<const D: usize>(
        &self,
        pos: &[SVector<f64, D>],
        radius: f64,
        scratch: &mut Vec<Vec<u64>>,
        out: &mut NeighborList,
    ) {
        let none: &mut [()] = &mut [];
        self.filter_within_visiting(pos, radius, scratch, out, 0.0, none, |_, _, _, _, _| {});
    }

    /// [`NeighborList::filter_within`], and in the same pass over the entries
    /// a per-row sum over the close pairs: for each of the last
    /// `visited.len()` rows (the fluid's, in the solver's order), in this
    /// list's order, `visit(&mut visited[..], i, j, x_j - x_i, r2)` for every
    /// entry j with `r2 < near^2 (1 + 1e-9)` (and every entry whose `r2` is
    /// NaN), as a loop that skips the others by
    /// [`clearly_beyond`](crate::kernel::clearly_beyond) would. The solver's
    /// collision guard rides on the filter at the predicted positions this
    /// way (issue 7: one walk of the full list instead of two).
    #[allow(clippy::too_many_arguments)]
    pub fn filter_within_visiting<const D: usize, T: Send>(
        &self,
        pos: &[SVector<f64, D>],
        radius: f64,
        scratch: &mut Vec<Vec<u64>>,
        out: &mut NeighborList,
        near: f64,
        visited: &mut [T],
        visit: impl Fn(&mut T, usize, usize, SVector<f64, D>, f64) + Sync,
    ) {
        let rows = self.rows();
        let first_visited = rows.saturating_sub(visited.len());
        let lim = radius * radius * (1.0 + 1e-9);
        let n_chunks = rows.div_ceil(par::CHUNK);
        if scratch.len() < n_chunks {
            scratch.resize_with(n_chunks, Vec::new);
        }
        out.first = self.first;
        out.cutoff = radius;
        out.offsets.clear();
        out.offsets.resize(rows + 1, 0);
        // pass 1, per chunk: bit k of the mask keeps the chunk's entry k, and
        // each row's count goes to offsets[r + 1]
        // row i's bits from bit `row` on, and its kept count; with `acc`, its
        // close pairs visited on the way
        let mark_row = |i: usize, bits: &mut [u64], row: usize, mut acc: Option<&mut T>| -> u32 {
            let xi = pos[i];
            let mut kept = 0;
            for (m, &j) in self.of(i).iter().enumerate() {
                let d = pos[j as usize] - xi;
                let r2 = d.norm_squared();
                // branch-free: the test is true for about a third, unpredictably
                let keep = u64::from(r2 < lim);
                let b = row + m;
                bits[b / 64] |= keep << (b % 64);
                kept += keep as u32;
                if let Some(acc) = acc.as_deref_mut() {
                    if !crate::kernel::clearly_beyond(r2, near) {
                        visit(acc, i, j as usize, d, r2);
                    }
                }
            }
            kept
        };
        let mark = |ch: usize, bits: &mut Vec<u64>, counts: &mut [u32], acc: &mut [T]| {
            let lo = ch * par::CHUNK;
            let e0 = self.offsets[lo] as usize;
            let e1 = self.offsets[lo + counts.len()] as usize;
            bits.clear();
            bits.resize((e1 - e0).div_ceil(64), 0);
            // `acc` holds the chunk's visited rows, from `acc_lo` on
            let acc_lo = lo.max(first_visited);
            for (k, c) in counts.iter_mut().enumerate() {
                let r = lo + k;
                let i = self.first + r;
                let row = self.offsets[r] as usize - e0;
                let visited = (r >= first_visited).then(|| &mut acc[r - acc_lo]);
                *c = mark_row(i, bits, row, visited);
            }
        };
        // each chunk of rows gets its span of `visited` (empty before the
        // visited rows start)
        let mut acc_spans: Vec<&mut [T]> = Vec::with_capacity(n_chunks);
        let mut rest = visited;
        for ch in 0..n_chunks {
            let lo = (ch * par::CHUNK).max(first_visited);
            let hi = ((ch + 1) * par::CHUNK).min(rows).max(first_visited);
            let (span, tail) = std::mem::take(&mut rest).split_at_mut(hi - lo);
            acc_spans.push(span);
            rest = tail;
        }
        let counts = &mut out.offsets[1..];
        if rows < par::SERIAL_BELOW {
            for (ch, ((bits, c), acc)) in scratch[..n_chunks]
                .iter_mut()
                .zip(counts.chunks_mut(par::CHUNK))
                .zip(acc_spans)
                .enumerate()
            {
                mark(ch, bits, c, acc);
            }
        } else {
            scratch[..n_chunks]
                .par_iter_mut()
                .zip(counts.par_chunks_mut(par::CHUNK))
                .zip(acc_spans)
                .enumerate()
                .for_each(|(ch, ((bits, c), acc))| mark(ch, bits, c, acc));
        }
        for r in 0..rows {
            out.offsets[r + 1] += out.offsets[r];
        }
        // pass 2: the kept entries of each chunk into its own span of `out`
        let total = out.offsets[rows] as usize;
        out.index.clear();
        reserve_with_slack(&mut out.index, total);
        out.index.resize(total, 0);
        let copy = |ch: usize, dst: &mut [u32]| {
            let lo = ch * par::CHUNK;
            let hi = (lo + par::CHUNK).min(rows);
            let e0 = self.offsets[lo] as usize;
            let src = &self.index[e0..self.offsets[hi] as usize];
            // walk the set bits of each word (no branch per entry: about a
            // third are kept, in no predictable pattern)
            let mut kept = dst.iter_mut();
            for (word, &mask) in scratch[ch].iter().enumerate() {
                let mut m = mask;
                while m != 0 {
                    let b = word * 64 + m.trailing_zeros() as usize;
                    if let Some(d) = kept.next() {
                        *d = src[b];
                    }
                    m &= m - 1;
                }
            }
        };
        let mut spans: Vec<&mut [u32]> = Vec::with_capacity(n_chunks);
        let mut rest = &mut out.index[..];
        for ch in 0..n_chunks {
            let lo = ch * par::CHUNK;
            let hi = (lo + par::CHUNK).min(rows);
            let len = (out.offsets[hi] - out.offsets[lo]) as usize;
            let (span, tail) = rest.split_at_mut(len);
            spans.push(span);
            rest = tail;
        }
        if rows < par::SERIAL_BELOW {
            for (ch, dst) in spans.into_iter().enumerate() {
                copy(ch, dst);
            }
        } else {
            spans
                .into_par_iter()
                .enumerate()
                .for_each(|(ch, dst)| copy(ch, dst));
        }
    }

    /// Number of rows (particles `first..first + rows()`).
    pub fn rows(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }
}

/// Make room for `total` entries in the empty `v`: exactly that plus 1/32
/// when it must grow (the list sizes drift from step to step; a doubling
/// `Vec` would hold up to twice the entries, issue 7).
fn reserve_with_slack(v: &mut Vec<u32>, total: usize) {
    if v.capacity() < total {
        v.reserve_exact(total + total / 32);
    }
}

/// Appends to `idx` every `j` in `run` other than `i` with `|pos[j] - xi|^2 <
/// c2`, in ascending order. Branch-free: each candidate is written and the
/// end moves on by the test's outcome, because about a third of the
/// candidates pass, in no pattern a branch predictor learns (issue 7: the
/// mispredicted branch of the pushing loop was most of the list build's
/// time, which `perf` put at 15 % of a 1e4 dam break's step).
#[inline]
fn push_within<const D: usize>(
    idx: &mut Vec<u32>,
    run: std::ops::Range<usize>,
    i: usize,
    pos: &[SVector<f64, D>],
    xi: &SVector<f64, D>,
    c2: f64,
) {
    let start = idx.len();
    idx.resize(start + run.len(), 0);
    let out = &mut idx[start..];
    let mut kept = 0;
    for (j, x) in run.clone().zip(&pos[run]) {
        out[kept] = j as u32;
        kept += usize::from(((x - xi).norm_squared() < c2) & (j != i));
    }
    idx.truncate(start + kept);
}

/// The three groups' cell ranges.
#[derive(Debug, Clone, Default)]
pub struct GroupCells {
    pub dummy: CellRanges,
    pub wall: CellRanges,
    pub fluid: CellRanges,
}

/// Build the neighbour list of every fluid particle and of every wall particle that
/// has fluid in an adjacent cell, with the given cutoff, at positions `pos`.
pub fn build_list<const D: usize>(
    grid: &Grid<D>,
    cells: &GroupCells,
    p: &Particles<D>,
    pos: &[SVector<f64, D>],
    cutoff: f64,
) -> NeighborList {
    let mut list = NeighborList::default();
    build_list_into(grid, cells, p, pos, cutoff, &mut list);
    list
}

/// [`build_list`] into the buffers of `out` (its old entries are dropped
/// first, so the old list, the per-chunk parts and the new list are never all
/// alive at once).
pub fn build_list_into<const D: usize>(
    grid: &Grid<D>,
    cells: &GroupCells,
    p: &Particles<D>,
    pos: &[SVector<f64, D>],
    cutoff: f64,
    out: &mut NeighborList,
) {
    out.offsets.clear();
    out.index.clear();
    let first = p.n_dummy;
    let rows = p.len() - first;
    let fs = p.fluid_start();
    let c2 = cutoff * cutoff;
    let chunk_rows = par::CHUNK;
    let n_chunks = rows.div_ceil(chunk_rows);
    let build_chunk = |ch: usize| -> (Vec<u32>, Vec<u32>) {
        let lo = first + ch * chunk_rows;
        let hi = (lo + chunk_rows).min(p.len());
        let mut counts = Vec::with_capacity(hi - lo);
        let mut idx = Vec::with_capacity((hi - lo) * 32);
        for i in lo..hi {
            let before = idx.len();
            let xi = pos[i];
            if let Some(c) = grid.coords(&xi) {
                let mut wanted = true;
                if i < fs {
                    // A wall row is only needed when fluid is near.
                    let mut any = false;
                    grid.for_each_adjacent(&c, |cc| {
                        if !cells.fluid.range(cc).is_empty() {
                            any = true;
                        }
                    });
                    wanted = any;
                }
                if wanted {
                    // Groups outermost, cells in ascending order within each:
                    // the groups are consecutive index ranges and each is
                    // sorted by cell, so every row comes out in ascending
                    // index order and the matrices built from it need no sort
                    // (issue 7: the per-row sort was 3.9 % of a 1e4 step).
                    // The adjacent cells as runs along the first axis (one
                    // index range per run and group, `Grid::for_each_adjacent_row`).
                    let mut rows_of_cells = [(0usize, 0usize); 9];
                    let mut n_rows = 0;
                    grid.for_each_adjacent_row(&c, |first, last| {
                        rows_of_cells[n_rows] = (first, last);
                        n_rows += 1;
                    });
                    for group in [&cells.dummy, &cells.wall, &cells.fluid] {
                        for &(first, last) in &rows_of_cells[..n_rows] {
                            let run = group.range(first).start..group.range(last).end;
                            push_within(&mut idx, run, i, pos, &xi, c2);
                        }
                    }
                }
            }
            counts.push((idx.len() - before) as u32);
        }
        (counts, idx)
    };
    let parts: Vec<(Vec<u32>, Vec<u32>)> = if rows < par::SERIAL_BELOW {
        (0..n_chunks).map(build_chunk).collect()
    } else {
        (0..n_chunks).into_par_iter().map(build_chunk).collect()
    };
    let total: usize = parts.iter().map(|(_, i)| i.len()).sum();
    let NeighborList {
        offsets,
        index,
        first: out_first,
        cutoff: out_cutoff,
    } = out;
    *out_first = first;
    *out_cutoff = cutoff;
    offsets.reserve_exact(rows + 1);
    reserve_with_slack(index, total);
    offsets.push(0u32);
    for (counts, idx) in parts {
        for c in counts {
            let last = *offsets.last().unwrap_or(&0);
            offsets.push(last + c);
        }
        index.extend_from_slice(&idx);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// The visiting filter gives the plain filter's list, and visits, for the
    /// last rows only, every entry closer than `near` (padded as
    /// `clearly_beyond`) in the list's order: the sums it feeds are those of
    /// a loop over the full list that skips the others.
    #[test]
    fn the_visiting_filter_visits_the_close_pairs_of_the_last_rows_in_order() {
        let (p, list) = random_cloud(5000, 4242, 0.04);
        let (mut plain, mut visiting) = (NeighborList::default(), NeighborList::default());
        let (mut s1, mut s2) = (Vec::new(), Vec::new());
        list.filter_within(&p.pos, 0.025, &mut s1, &mut plain);
        // the last 3777 rows: not a multiple of the chunk, so a chunk holds
        // both visited and unvisited rows
        let visited_rows = 3777;
        let near = 0.01;
        let mut seen: Vec<Vec<u32>> = vec![Vec::new(); visited_rows];
        let mut sums = vec![0.0f64; visited_rows];
        let mut both: Vec<(Vec<u32>, f64)> = vec![(Vec::new(), 0.0); visited_rows];
        list.filter_within_visiting(
            &p.pos,
            0.025,
            &mut s2,
            &mut visiting,
            near,
            &mut both,
            |acc, i, j, d, r2| {
                assert_eq!((p.pos[j] - p.pos[i]).norm_squared(), r2);
                assert_eq!(d.norm_squared(), r2);
                acc.0.push(j as u32);
                acc.1 += r2.sqrt();
            },
        );
        assert_eq!(visiting.offsets, plain.offsets);
        assert_eq!(visiting.index, plain.index);
        let first_visited = p.len() - visited_rows;
        for i in first_visited..p.len() {
            let r = i - first_visited;
            for &j in list.of(i) {
                let r2 = (p.pos[j as usize] - p.pos[i]).norm_squared();
                if !crate::kernel::clearly_beyond(r2, near) {
                    seen[r].push(j);
                    sums[r] += r2.sqrt();
                }
            }
            assert_eq!(both[r].0, seen[r], "row {i}");
            assert_eq!(both[r].1.to_bits(), sums[r].to_bits(), "row {i}");
        }
        assert!(
            seen.iter().map(Vec::len).sum::<usize>() > 1000,
            "the test visits pairs"
        );
    }

    /// `n` fluid particles at pseudo-random places in the unit square (seed
    /// `seed`), sorted by the cells of size `h`, and their neighbour list within `h`.
    fn random_cloud(n: usize, seed: u64, h: f64) -> (Particles<2>, NeighborList) {
        let mut p = Particles::<2>::empty();
        let mut s = seed;
        let mut rnd = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..n {
            p.push_fluid(Vector2::new(rnd(), rnd()), Vector2::zeros());
        }
        let grid = Grid::new(Vector2::new(0.0, 0.0), Vector2::new(1.0, 1.0), h);
        let (perm, fluid) = sort_by_cell(&grid, &p.pos, 0);
        p.permute_fluid(&perm);
        let empty = CellRanges {
            base: 0,
            start: vec![0; grid.n_cells + 1],
        };
        let cells = GroupCells {
            dummy: empty.clone(),
            wall: empty,
            fluid,
        };
        let list = build_list(&grid, &cells, &p, &p.pos, h);
        (p, list)
    }

    /// The rows of adjacent cells cover the cells of `for_each_adjacent`, in
    /// the same order, inside the grid, at its faces and corners, in 2D and 3D
    /// (the list build walks the rows; its order is the matrices' order).
    #[test]
    fn adjacent_rows_are_the_adjacent_cells_in_order() {
        fn check<const D: usize>(grid: &Grid<D>, c: [usize; D]) {
            let mut cells = Vec::new();
            grid.for_each_adjacent(&c, |cc| cells.push(cc));
            let mut from_rows = Vec::new();
            grid.for_each_adjacent_row(&c, |first, last| from_rows.extend(first..=last));
            assert_eq!(from_rows, cells, "cell {c:?} of a grid {:?}", grid.dims);
        }
        let g2 = Grid::<2>::new(Vector2::zeros(), Vector2::new(5.0, 4.0), 1.0);
        for x in 0..5 {
            for y in 0..4 {
                check(&g2, [x, y]);
            }
        }
        // one cell wide along the first axis: rows of a single cell
        let thin = Grid::<2>::new(Vector2::zeros(), Vector2::new(1.0, 3.0), 1.0);
        check(&thin, [0, 1]);
        let g3 = Grid::<3>::new(
            nalgebra::Vector3::zeros(),
            nalgebra::Vector3::new(4.0, 3.0, 3.0),
            1.0,
        );
        for c in [[0, 0, 0], [1, 1, 1], [3, 2, 2], [2, 0, 1]] {
            check(&g3, c);
        }
    }

    #[test]
    fn list_matches_brute_force() {
        let (p, list) = random_cloud(500, 12345, 0.1);
        for i in 0..p.len() {
            let got: Vec<u32> = list.of(i).to_vec();
            // rows come out ascending (the matrices built from them skip the sort)
            assert!(got.windows(2).all(|w| w[0] < w[1]), "particle {i}: {got:?}");
            let want: Vec<u32> = (0..p.len())
                .filter(|&j| j != i && (p.pos[j] - p.pos[i]).norm() < 0.1)
                .map(|j| j as u32)
                .collect();
            assert_eq!(got, want, "particle {i}");
        }
    }

    /// The filtered list holds exactly the entries within the radius (padded as
    /// `weight_sq`), in the order of the full list.
    #[test]
    fn filter_within_keeps_order_and_close_pairs() {
        let (p, list) = random_cloud(5000, 777, 0.04);
        let mut short = NeighborList::default();
        let mut scratch = Vec::new();
        for _ in 0..2 {
            list.filter_within(&p.pos, 0.025, &mut scratch, &mut short);
            for i in 0..p.len() {
                let want: Vec<u32> = list
                    .of(i)
                    .iter()
                    .copied()
                    .filter(|&j| {
                        (p.pos[j as usize] - p.pos[i]).norm_squared() < 0.025 * 0.025 * (1.0 + 1e-9)
                    })
                    .collect();
                assert_eq!(short.of(i), &want[..], "particle {i}");
            }
        }
    }
}
