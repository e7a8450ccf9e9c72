//! The regular lattice that a scene is built on (physics.md 5: fluid and walls
//! start on one lattice): points `(i + 1/2) l0`, each owning the cell
//! `[i l0, (i + 1) l0)^D` around it, numbered with the first axis fastest.
//! [`crate::setup`] classifies its points; [`crate::solid_cells`] keeps the
//! solid ones for the run.

use nalgebra::SVector;

/// A regular lattice of points `(i + 0.5) l0` covering a box.
#[derive(Debug, Clone)]
pub struct Lattice<const D: usize> {
    pub l0: f64,
    inv_l0: f64,
    /// Lattice index of the first point along each axis.
    pub lo_index: [i64; D],
    pub dims: [usize; D],
    pub len: usize,
}

impl<const D: usize> Lattice<D> {
    /// The points of spacing `l0` whose cells cover the box `[lo, hi]`.
    pub fn new(lo: &[f64], hi: &[f64], l0: f64) -> Self {
        let mut lo_index = [0i64; D];
        let mut dims = [0usize; D];
        let mut len = 1usize;
        for k in 0..D {
            let a = (lo[k] / l0 - 0.5).floor() as i64;
            let b = (hi[k] / l0 - 0.5).ceil() as i64;
            lo_index[k] = a;
            dims[k] = (b - a + 1).max(1) as usize;
            len = len.saturating_mul(dims[k]);
        }
        Lattice {
            l0,
            inv_l0: 1.0 / l0,
            lo_index,
            dims,
            len,
        }
    }

    /// Coordinates (per axis, from 0) of point `flat`.
    pub fn coords(&self, mut flat: usize) -> [usize; D] {
        let mut c = [0usize; D];
        for k in 0..D {
            c[k] = flat % self.dims[k];
            flat /= self.dims[k];
        }
        c
    }

    /// The point at coordinates `c`, if it lies on the lattice.
    pub fn flat(&self, c: &[i64; D]) -> Option<usize> {
        let mut idx = 0usize;
        for k in (0..D).rev() {
            if c[k] < 0 || c[k] >= self.dims[k] as i64 {
                return None;
            }
            idx = idx * self.dims[k] + c[k] as usize;
        }
        Some(idx)
    }

    /// Position of the point at coordinates `c`.
    pub fn point(&self, c: &[usize; D]) -> SVector<f64, D> {
        SVector::<f64, D>::from_fn(|k, _| ((self.lo_index[k] + c[k] as i64) as f64 + 0.5) * self.l0)
    }

    /// The point nearest to `x`, if it lies on the lattice.
    pub fn nearest(&self, x: &SVector<f64, D>) -> Option<usize> {
        let mut c = [0i64; D];
        for k in 0..D {
            c[k] = (x[k] / self.l0 - 0.5).round() as i64 - self.lo_index[k];
        }
        self.flat(&c)
    }

    /// The point whose cell holds `x`, if it lies on the lattice (the same
    /// point as [`Lattice::nearest`] but on the cells' faces; a multiply per
    /// axis, as it runs for every fluid particle and step).
    pub fn cell_of(&self, x: &SVector<f64, D>) -> Option<usize> {
        let mut c = [0i64; D];
        for k in 0..D {
            c[k] = (x[k] * self.inv_l0).floor() as i64 - self.lo_index[k];
        }
        self.flat(&c)
    }

    /// All offsets with Chebyshev norm <= r (excluding zero).
    pub fn offsets(r: i64) -> Vec<[i64; D]> {
        let side = (2 * r + 1) as usize;
        let total = side.pow(D as u32);
        let mut out = Vec::with_capacity(total);
        for m in 0..total {
            let mut rem = m;
            let mut o = [0i64; D];
            for k in 0..D {
                o[k] = (rem % side) as i64 - r;
                rem /= side;
            }
            if o.iter().any(|v| *v != 0) {
                out.push(o);
            }
        }
        out
    }
}
