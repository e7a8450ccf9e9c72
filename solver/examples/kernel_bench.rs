//! The PPE's sparse kernels alone (issue 7): block IC(0) factor, one IC(0)
//! apply (forward and backward solve) and one matrix-vector product, in ns
//! per row, on an MPS Laplacian of a jittered square lattice (weight
//! `re/r - 1`, re = 3.1 l0: 28 off-diagonals per row, as the PPE's), its rows
//! ordered by cells of size re as the solver orders its particles, every 97th
//! row with a Dirichlet-like diagonal shift so the matrix is definite.
//!
//! `kernel_bench [SIDE] [REPS] [THREADS]` (defaults 100, 300, 1): SIDE^2 rows.
//! Prints the fastest of five rounds of REPS calls each, so a drifting host
//! shows its quiet moments. Figures before and after the IC(0) reciprocals:
//! docs/BENCH.md, seventeenth session.
use std::time::Instant;

use concrete_mps::kernel::weight;
use concrete_mps::linalg::{BlockIc, Csr};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let arg = |k: usize, d: usize| {
        args.get(k)
            .and_then(|s| s.parse::<usize>().ok())
            .unwrap_or(d)
    };
    let (side, reps, threads) = (arg(1, 100).max(4), arg(2, 300).max(1), arg(3, 1).max(1));
    let pool = match concrete_mps::thread_pool(threads) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("kernel_bench: {e}");
            std::process::exit(1);
        }
    };
    pool.install(|| run(side, reps, threads));
}

/// Lattice points with a deterministic jitter of up to 0.05 l0 (l0 = 1),
/// sorted by cells of size `re`.
fn points(side: usize, re: f64) -> Vec<[f64; 2]> {
    let mut pts: Vec<[f64; 2]> = (0..side * side)
        .map(|k| {
            let (i, j) = (k / side, k % side);
            let jit = |s: usize| 0.05 * ((s.wrapping_mul(2654435761) % 1000) as f64 / 1000.0 - 0.5);
            [i as f64 + jit(k), j as f64 + jit(k + 7)]
        })
        .collect();
    pts.sort_by_key(|p| ((p[0] / re) as usize, (p[1] / re) as usize));
    pts
}

fn laplacian(pts: &[[f64; 2]], re: f64) -> Csr {
    let cells = |p: &[f64; 2]| ((p[0] / re).floor() as i64, (p[1] / re).floor() as i64);
    let mut grid: std::collections::HashMap<(i64, i64), Vec<u32>> = Default::default();
    for (k, p) in pts.iter().enumerate() {
        grid.entry(cells(p)).or_default().push(k as u32);
    }
    Csr::assemble(pts.len(), |i, entries| {
        let (cx, cy) = cells(&pts[i]);
        let mut sum = 0.0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for &j in grid.get(&(cx + dx, cy + dy)).into_iter().flatten() {
                    let q = &pts[j as usize];
                    let r = ((q[0] - pts[i][0]).powi(2) + (q[1] - pts[i][1]).powi(2)).sqrt();
                    let w = weight(r, re);
                    if j as usize != i && w > 0.0 {
                        entries.push((j, -w));
                        sum += w;
                    }
                }
            }
        }
        entries.sort_unstable_by_key(|e| e.0);
        sum * (1.0 + 1e-4) + if i % 97 == 0 { sum } else { 0.0 }
    })
}

fn run(side: usize, reps: usize, threads: usize) {
    let re = 3.1;
    let a = laplacian(&points(side, re), re);
    let n = a.rows();
    println!(
        "{n} rows, {:.1} off-diagonals per row, {threads} thread(s), {reps} calls per round",
        a.off_diagonal_len() as f64 / n as f64
    );
    let r: Vec<f64> = (0..n).map(|i| ((i * 31) % 17) as f64 - 8.0).collect();
    let (mut z, mut y) = (vec![0.0; n], vec![0.0; n]);
    let mut ic = BlockIc::factor(&a);
    let per_row = |secs: f64| secs / reps as f64 / n as f64 * 1e9;
    let mut best = [f64::MAX; 3];
    for _ in 0..5 {
        let t = Instant::now();
        for _ in 0..reps {
            ic.refactor(&a);
        }
        best[0] = best[0].min(per_row(t.elapsed().as_secs_f64()));
        let t = Instant::now();
        for _ in 0..reps {
            ic.apply(&a, &r, &mut z);
        }
        best[1] = best[1].min(per_row(t.elapsed().as_secs_f64()));
        let t = Instant::now();
        for _ in 0..reps {
            a.mul(&r, &mut y);
        }
        best[2] = best[2].min(per_row(t.elapsed().as_secs_f64()));
    }
    // the results are used, so no call is optimised away
    let check: f64 = z.iter().zip(&y).map(|(p, q)| p + q).sum();
    println!(
        "ns per row (fastest round): IC(0) factor {:.1}, IC(0) apply {:.1}, product {:.1} (checksum {check:.6e})",
        best[0], best[1], best[2]
    );
}
