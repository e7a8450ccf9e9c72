//! Deterministic parallel helpers: reductions over fixed chunks, so a sum has the
//! same bits whatever the thread count (rayon's own reduce tree depends on scheduling).

use rayon::prelude::*;

/// Chunk length of every parallel loop and reduction.
pub const CHUNK: usize = 2048;

/// Below this many items, loops run on the calling thread (no rayon overhead).
pub const SERIAL_BELOW: usize = 4096;

/// Sum of `f(i)` over `0..n` in fixed chunks, combined in order: bit-identical for any thread count.
pub fn sum<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync,
{
    if n < SERIAL_BELOW {
        return (0..n).map(f).sum();
    }
    let chunks = n.div_ceil(CHUNK);
    let partial: Vec<f64> = (0..chunks)
        .into_par_iter()
        .map(|c| {
            let lo = c * CHUNK;
            let hi = (lo + CHUNK).min(n);
            (lo..hi).map(&f).sum::<f64>()
        })
        .collect();
    partial.iter().sum()
}

/// Maximum of `f(i)` over `0..n` (0 for n = 0); order-independent, so exact.
pub fn max<F>(n: usize, f: F) -> f64
where
    F: Fn(usize) -> f64 + Sync,
{
    if n < SERIAL_BELOW {
        return (0..n).map(f).fold(0.0, f64::max);
    }
    (0..n).into_par_iter().map(&f).reduce(|| 0.0, f64::max)
}

/// Maxima of the two values `f(i)` over `0..n` in one pass (each 0 for n = 0);
/// each has the bits of [`max`] over its own values.
pub fn max2<F>(n: usize, f: F) -> (f64, f64)
where
    F: Fn(usize) -> (f64, f64) + Sync,
{
    let pair_max = |a: (f64, f64), b: (f64, f64)| (a.0.max(b.0), a.1.max(b.1));
    if n < SERIAL_BELOW {
        return (0..n).map(f).fold((0.0, 0.0), pair_max);
    }
    (0..n)
        .into_par_iter()
        .map(&f)
        .reduce(|| (0.0, 0.0), pair_max)
}

/// `out[i] = f(i)` for every i, in parallel when large.
pub fn fill<T, F>(out: &mut [T], f: F)
where
    T: Send,
    F: Fn(usize) -> T + Sync,
{
    if out.len() < SERIAL_BELOW {
        for (i, o) in out.iter_mut().enumerate() {
            *o = f(i);
        }
    } else {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    *o = f(c * CHUNK + k);
                }
            });
    }
}

/// `out[i] = f(i).0` for every i, in parallel when large; returns the maximum
/// of the `f(i).1` (0 when empty; order-independent, so exact).
pub fn fill_max<T, F>(out: &mut [T], f: F) -> f64
where
    T: Send,
    F: Fn(usize) -> (T, f64) + Sync,
{
    let fill_chunk = |lo: usize, chunk: &mut [T]| {
        let mut m = 0.0f64;
        for (k, o) in chunk.iter_mut().enumerate() {
            let (v, x) = f(lo + k);
            *o = v;
            m = m.max(x);
        }
        m
    };
    if out.len() < SERIAL_BELOW {
        fill_chunk(0, out)
    } else {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .map(|(c, chunk)| fill_chunk(c * CHUNK, chunk))
            .reduce(|| 0.0, f64::max)
    }
}

/// `f(i, &mut out[i])` for every i, in parallel when large.
pub fn update<T, F>(out: &mut [T], f: F)
where
    T: Send,
    F: Fn(usize, &mut T) + Sync,
{
    if out.len() < SERIAL_BELOW {
        for (i, o) in out.iter_mut().enumerate() {
            f(i, o);
        }
    } else {
        out.par_chunks_mut(CHUNK)
            .enumerate()
            .for_each(|(c, chunk)| {
                for (k, o) in chunk.iter_mut().enumerate() {
                    f(c * CHUNK + k, o);
                }
            });
    }
}

/// `f(i, &mut out)` for every i in `lo..hi`, each CHUNK of indices into a
/// list of its own (in parallel when large); the lists in index order, so
/// reading them in turn visits what `f` pushed as a serial loop would.
pub fn collect_chunks<T, F>(lo: usize, hi: usize, f: F) -> Vec<Vec<T>>
where
    T: Send,
    F: Fn(usize, &mut Vec<T>) + Sync,
{
    let n = hi.saturating_sub(lo);
    let chunk = |c: usize| {
        let mut out = Vec::new();
        for i in lo + c * CHUNK..(lo + (c + 1) * CHUNK).min(hi) {
            f(i, &mut out);
        }
        out
    };
    let chunks = n.div_ceil(CHUNK);
    if n < SERIAL_BELOW {
        (0..chunks).map(chunk).collect()
    } else {
        (0..chunks).into_par_iter().map(chunk).collect()
    }
}

/// A rayon pool of `n` threads (`pool.install(f)` runs `f` on it): what the
/// bench, the examples and the tests use to compare thread counts.
pub fn pool(n: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| format!("thread pool of {n}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sum_is_independent_of_thread_count() {
        let n = 100_003;
        let f = |i: usize| ((i as f64) * 0.37).sin() * 1e-3 + 1.0 / (1.0 + i as f64);
        let one = pool(1).unwrap();
        let two = pool(2).unwrap();
        let a = one.install(|| sum(n, f));
        let b = two.install(|| sum(n, f));
        assert_eq!(a.to_bits(), b.to_bits());
        let serial: f64 = (0..n).map(f).sum();
        assert!((a - serial).abs() < 1e-9 * serial.abs());
    }

    /// The lists, read in turn, hold what a serial loop over `lo..hi` pushes,
    /// in its order, on any thread count (the main-body detection unites its
    /// links in that order, so its forest must not depend on scheduling).
    #[test]
    fn collect_chunks_keeps_the_serial_order() {
        // some indices push nothing, some two items: chunks of unequal length
        let f = |i: usize, out: &mut Vec<(usize, u8)>| {
            if !i.is_multiple_of(3) {
                out.push((i, 0));
            }
            if i.is_multiple_of(7) {
                out.push((i, 1));
            }
        };
        for (lo, hi) in [(5, 5), (17, 1000), (100, 100 + 5 * CHUNK + 3)] {
            let mut serial = Vec::new();
            for i in lo..hi {
                f(i, &mut serial);
            }
            for threads in [1, 2] {
                let lists = pool(threads).unwrap().install(|| collect_chunks(lo, hi, f));
                assert_eq!(lists.len(), (hi - lo).div_ceil(CHUNK));
                let flat: Vec<_> = lists.into_iter().flatten().collect();
                assert_eq!(flat, serial, "lo {lo}, hi {hi}, {threads} thread(s)");
            }
        }
    }
}
