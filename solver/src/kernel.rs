//! MPS operators' building blocks (Koshizuka & Oka 1996): the weight function and
//! the reference constants `n0` and `lambda` of a perfect lattice.

/// Weight `w(r) = re/r - 1` for `0 < r < re`, else 0 (Koshizuka & Oka 1996, eq. 2).
#[inline]
pub fn weight(r: f64, re: f64) -> f64 {
    if r > 0.0 && r < re {
        re / r - 1.0
    } else {
        0.0
    }
}

/// Whether a squared distance `r2` lies clearly beyond the radius `r`: if
/// `r2 >= r^2 (1 + 1e-9)` then the rounded `sqrt(r2)` exceeds `r`, so an exact
/// test on the distance would reject the pair too. A prefilter that saves the
/// square root of most listed pairs and keeps every bit (issue 7).
#[inline]
pub fn clearly_beyond(r2: f64, r: f64) -> bool {
    r2 >= r * r * (1.0 + 1e-9)
}

/// `weight(r2.sqrt(), re)` for a squared distance, without the square root for a
/// point clearly outside the support ([`clearly_beyond`]): same bits as
/// `weight`. Most listed neighbours lie outside `re_n`, so this saves most of
/// the square roots of the re_n operators (issue 7).
#[inline]
pub fn weight_sq(r2: f64, re: f64) -> f64 {
    if clearly_beyond(r2, re) {
        0.0
    } else {
        weight(r2.sqrt(), re)
    }
}

/// Reference number density `n0 = sum w` and Laplacian constant
/// `lambda = sum r^2 w / sum w` around one interior particle of a square (2D)
/// or cubic (3D) lattice of spacing `l0`; `re` is given in metres.
pub fn lattice_constants(dim: usize, l0: f64, re: f64) -> (f64, f64) {
    let reach = (re / l0).ceil() as i64 + 1;
    let mut n0 = 0.0;
    let mut r2w = 0.0;
    let kz = if dim == 3 { reach } else { 0 };
    for i in -reach..=reach {
        for j in -reach..=reach {
            for k in -kz..=kz {
                if i == 0 && j == 0 && k == 0 {
                    continue;
                }
                let r2 = ((i * i + j * j + k * k) as f64) * l0 * l0;
                let w = weight(r2.sqrt(), re);
                n0 += w;
                r2w += r2 * w;
            }
        }
    }
    (n0, if n0 > 0.0 { r2w / n0 } else { 0.0 })
}

/// The constants of one run, in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kernel {
    pub dim: usize,
    pub l0: f64,
    /// Effective radius of number density and gradient (m).
    pub re_n: f64,
    /// Effective radius of the Laplacian (m).
    pub re_l: f64,
    /// n0 for `re_n`.
    pub n0_n: f64,
    /// n0 for `re_l`.
    pub n0_l: f64,
    /// lambda for `re_l` (m2).
    pub lambda_l: f64,
}

impl Kernel {
    pub fn new(dim: usize, l0: f64, re_n_l0: f64, re_l_l0: f64) -> Self {
        let re_n = re_n_l0 * l0;
        let re_l = re_l_l0 * l0;
        let (n0_n, _) = lattice_constants(dim, l0, re_n);
        let (n0_l, lambda_l) = lattice_constants(dim, l0, re_l);
        Kernel {
            dim,
            l0,
            re_n,
            re_l,
            n0_n,
            n0_l,
            lambda_l,
        }
    }

    /// Coefficient of the Laplacian `2d / (lambda n0)` (Koshizuka & Oka 1996, eq. 6).
    pub fn laplacian_coefficient(&self) -> f64 {
        2.0 * self.dim as f64 / (self.lambda_l * self.n0_l)
    }

    /// Coefficient of the gradient `d / n0` (Koshizuka & Oka 1996, eq. 4).
    pub fn gradient_coefficient(&self) -> f64 {
        self.dim as f64 / self.n0_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The lattice constants of physics.md 1 (l0 = 1).
    #[test]
    fn lattice_constants_match_reference_table() {
        let table = [
            (2, 2.1, 6.5397, 1.3884),
            (2, 3.1, 18.9764, 2.4485),
            (2, 4.0, 35.6092, 3.7071),
            (3, 2.1, 14.4186, 1.7017),
            (3, 3.1, 54.3212, 3.2434),
        ];
        for (d, re, n0, lambda) in table {
            let (a, b) = lattice_constants(d, 1.0, re);
            assert!((a - n0).abs() < 5e-4, "n0 d={d} re={re}: {a} vs {n0}");
            assert!(
                (b - lambda).abs() < 5e-4,
                "lambda d={d} re={re}: {b} vs {lambda}"
            );
        }
    }

    #[test]
    fn constants_scale_with_spacing() {
        let (n_a, l_a) = lattice_constants(2, 1.0, 3.1);
        let (n_b, l_b) = lattice_constants(2, 0.01, 0.031);
        assert!((n_a - n_b).abs() < 1e-9);
        assert!((l_a * 1e-4 - l_b).abs() < 1e-12);
    }

    #[test]
    fn weight_sq_matches_weight() {
        let re = 2.1 * 0.0083;
        for k in 0..20000 {
            let r = re * (k as f64 / 10000.0);
            for r in [r, re, re * (1.0 - 1e-16), re * (1.0 + 1e-16)] {
                let r2 = r * r;
                assert_eq!(weight_sq(r2, re).to_bits(), weight(r2.sqrt(), re).to_bits());
            }
        }
    }

    #[test]
    fn weight_is_zero_outside() {
        assert_eq!(weight(0.0, 2.0), 0.0);
        assert_eq!(weight(2.0, 2.0), 0.0);
        assert_eq!(weight(3.0, 2.0), 0.0);
        assert!((weight(1.0, 2.0) - 1.0).abs() < 1e-15);
    }
}
