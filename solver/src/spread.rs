//! Axisymmetric spread of a sample on a plate: the slump-flow diameter of
//! JIS A 1150 / EN 12350-8, and its arrival times (T500).
//!
//! The standards read the largest diameter of the spread and the one
//! perpendicular to it and report their mean. Particles give a ragged edge, so
//! the measure here averages over directions instead:
//!
//! - the main body is the largest cluster of fluid particles linked closer
//!   than 1.5 l0 (as for the flow front of [`crate::observe`]): splashed or
//!   fallen-off particles do not count;
//! - around the vertical axis through `center` the plane is cut into
//!   [`SECTORS`] equal sectors; in each, the spread radius is the largest
//!   horizontal distance of a main-body particle from the axis plus l0/2 (the
//!   particle's half width), 0 for an empty sector;
//! - the spread diameter is twice the mean of the sector radii.
//!
//! For a circular spread this is its diameter; for an elongated one it is close
//! to the mean of the largest and the perpendicular diameter.

use std::collections::HashMap;

use crate::observe::Clusters;

/// Azimuthal sectors of the spread measure.
pub const SECTORS: usize = 16;

/// Spread diameter (m) of the main body of `points` about the vertical axis
/// through `center`; `up` is the vertical axis index (only 3D spreads have a
/// plane to spread in: a 2D call measures twice the mean of the two half-widths).
/// None when there are no points.
pub fn spread_diameter(points: &[[f64; 3]], center: &[f64], up: usize, l0: f64) -> Option<f64> {
    if points.is_empty() || l0 <= 0.0 {
        return None;
    }
    let body = main_body(points, l0);
    let horiz: Vec<usize> = (0..3).filter(|k| *k != up).collect();
    let c = |k: usize| center.get(k).copied().unwrap_or(0.0);
    let mut radius = [0.0f64; SECTORS];
    let planar = center.len() == 3;
    for &i in &body {
        let p = &points[i];
        let dx = p[horiz[0]] - c(horiz[0]);
        let dy = if planar {
            p[horiz[1]] - c(horiz[1])
        } else {
            0.0
        };
        let r = (dx * dx + dy * dy).sqrt() + 0.5 * l0;
        let s = if planar {
            let a = dy.atan2(dx).rem_euclid(std::f64::consts::TAU);
            ((a / std::f64::consts::TAU * SECTORS as f64) as usize).min(SECTORS - 1)
        } else if dx >= 0.0 {
            0
        } else {
            1
        };
        radius[s] = radius[s].max(r);
    }
    let n = if planar { SECTORS } else { 2 };
    Some(2.0 * radius[..n].iter().sum::<f64>() / n as f64)
}

/// Indices of the largest cluster of points linked closer than 1.5 l0.
fn main_body(points: &[[f64; 3]], l0: f64) -> Vec<usize> {
    let link = 1.5 * l0;
    let cell = |p: &[f64; 3]| {
        [
            (p[0] / link).floor() as i64,
            (p[1] / link).floor() as i64,
            (p[2] / link).floor() as i64,
        ]
    };
    let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
    for (i, p) in points.iter().enumerate() {
        if p.iter().all(|v| v.is_finite()) {
            grid.entry(cell(p)).or_default().push(i as u32);
        }
    }
    let mut cl = Clusters::new(points.len());
    let link2 = link * link;
    for (c, members) in &grid {
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(other) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) else {
                        continue;
                    };
                    for &i in members {
                        for &j in other {
                            if j > i {
                                let (a, b) = (&points[i as usize], &points[j as usize]);
                                let d2: f64 = (0..3).map(|k| (a[k] - b[k]) * (a[k] - b[k])).sum();
                                if d2 < link2 {
                                    cl.union(i, j);
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    match cl.largest() {
        Some(root) => (0..points.len())
            .filter(|&i| points[i].iter().all(|v| v.is_finite()) && cl.find(i as u32) == root)
            .collect(),
        None => Vec::new(),
    }
}

/// Arrival times of spread diameters, folded in over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SpreadArrivals {
    pub diameters: Vec<f64>,
    pub times: Vec<Option<f64>>,
    /// Largest spread diameter seen (m).
    pub max_diameter: f64,
}

impl SpreadArrivals {
    pub fn new(diameters: &[f64]) -> Self {
        SpreadArrivals {
            diameters: diameters.to_vec(),
            times: vec![None; diameters.len()],
            max_diameter: 0.0,
        }
    }

    /// Fold in the spread diameter `d` measured at time `t`.
    pub fn update(&mut self, t: f64, d: f64) {
        self.max_diameter = self.max_diameter.max(d);
        for (k, target) in self.diameters.iter().enumerate() {
            if self.times[k].is_none() && d >= *target {
                self.times[k] = Some(t);
            }
        }
    }

    /// Name of an arrival time: `T500` for 0.5 m (the diameter in mm).
    pub fn label(diameter: f64) -> String {
        format!("T{}", (diameter * 1000.0).round() as i64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc of particles of radius R on a lattice measures close to 2R; a
    /// splashed particle far outside does not count.
    #[test]
    fn disc_measures_its_diameter_and_ignores_splash() {
        let l0 = 0.01;
        let r = 0.25;
        let mut pts = Vec::new();
        let n = (r / l0) as i64 + 1;
        for i in -n..=n {
            for j in -n..=n {
                let (x, y) = ((i as f64 + 0.5) * l0, (j as f64 + 0.5) * l0);
                if (x * x + y * y).sqrt() < r {
                    pts.push([x + 1.0, 0.005, y + 2.0]);
                }
            }
        }
        pts.push([1.0 + 0.6, 0.005, 2.0]);
        let d = spread_diameter(&pts, &[1.0, 0.0, 2.0], 1, l0).unwrap();
        assert!((d - 2.0 * r).abs() < 1.5 * l0, "{d}");
    }

    #[test]
    fn arrivals_record_the_first_time() {
        let mut a = SpreadArrivals::new(&[0.5]);
        a.update(0.1, 0.3);
        a.update(0.2, 0.52);
        a.update(0.3, 0.49);
        assert_eq!(a.times, vec![Some(0.2)]);
        assert_eq!(SpreadArrivals::label(0.5), "T500");
        assert!((a.max_diameter - 0.52).abs() < 1e-12);
    }
}
