//! Helpers shared by the unit tests of several modules.

use nalgebra::SVector;

/// Largest `|a_i - b_i|` (0 for empty slices).
pub fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f64::max)
}

/// Largest `|a_i - b_i|` of vectors (0 for empty slices).
pub fn max_norm_diff<const D: usize>(a: &[SVector<f64, D>], b: &[SVector<f64, D>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max)
}
