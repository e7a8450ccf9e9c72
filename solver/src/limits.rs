//! The material values every entry point accepts, in one place: the scene file
//! (`scene::validate`), the [`Simulation`](crate::Simulation) setters, the FMU
//! (`check_real`, and the `min`/`max` of its `modelDescription.xml`) and the
//! ROS 2 node's parameters all check against these ranges, so a value refused
//! by one is refused by all, with the same reason.
//!
//! The bounds lie far outside fresh concrete (tau_y 0-2000 Pa, eta 10-500 Pa s,
//! rho 1800-2500 kg/m3) and water, and keep every product of the material law
//! finite: eta_0 = eta (1 + 1/beta) <= 1e18 Pa s, pi_c = beta tau_y / eta <=
//! 1e12 1/s, the Papanastasiou plug tau_y m <= 1e12 Pa s. Found on 2026-12-19
//! (`concrete-mps run lflow --end-time 0.3` with one value changed): with only
//! "finite and > 0" checked, density 1e10 or more lost particles through the
//! walls (15 at 1e10, 286 at 1e300: the pressure's squares overflow), a plastic
//! viscosity of 1e300 let the concrete run out like water (0.50 m in 0.3 s; 0 m
//! at 1e6 to 1e100: the harmonic mean's product overflows), and density 5e-324
//! diverged in the first step.

/// A closed range `[min, max]` for one material value, or `(min, max]` where
/// `min_excluded` (a value that must be strictly positive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// The value's name as the scene's `[material]` table, the FMU and the node spell it.
    pub name: &'static str,
    /// Unit, as shown in messages ("" for a pure number).
    pub unit: &'static str,
    pub min: f64,
    pub max: f64,
    /// Whether `min` itself is refused.
    pub min_excluded: bool,
}

/// Density rho (kg/m3): from below any gas at normal conditions to four times
/// the densest element (osmium, 22,590 kg/m3).
pub const DENSITY: Range = Range {
    name: "density",
    unit: "kg/m3",
    min: 1e-2,
    max: 1e5,
    min_excluded: false,
};

/// Yield stress tau_y (Pa): 0 (a Newtonian fluid) to far past any paste that flows.
pub const YIELD_STRESS: Range = Range {
    name: "yield_stress",
    unit: "Pa",
    min: 0.0,
    max: 1e6,
    min_excluded: false,
};

/// Plastic viscosity eta (Pa s; the consistency K for Herschel-Bulkley): from
/// below air (1.8e-5 Pa s) to a billion times water's.
pub const PLASTIC_VISCOSITY: Range = Range {
    name: "plastic_viscosity",
    unit: "Pa s",
    min: 1e-6,
    max: 1e9,
    min_excluded: false,
};

/// Bi-viscosity factor beta of the seed's law (eta_0 = eta (1 + 1/beta)).
pub const BETA: Range = Range {
    name: "beta",
    unit: "",
    min: 1e-9,
    max: 1.0,
    min_excluded: false,
};

/// Papanastasiou (1987) exponent m (s).
pub const PAPANASTASIOU_M: Range = Range {
    name: "papanastasiou_m",
    unit: "s",
    min: 0.0,
    max: 1e6,
    min_excluded: true,
};

/// Herschel-Bulkley flow index n.
pub const FLOW_INDEX: Range = Range {
    name: "flow_index",
    unit: "",
    min: 0.05,
    max: 5.0,
    min_excluded: false,
};

/// Fastest inflow through a pour nozzle (m/s): the pour rate a scene accepts is
/// this speed times the nozzle's cross-section ([`crate::Scene::max_pour_rate`]).
/// A concrete pump's hose delivers 1-4 m/s. Measured on `channel-pour` (6 cm
/// nozzle, l0 = 1 cm, 0.3 s; `inlet.rate` raised): 10 m/s kept every particle
/// (to 1.5 s too, 0.165 m3 poured), 20 m/s lost 46 through the walls, 40 m/s
/// 2112; 100 m3/s (8333 m/s) lost 13119 and needed 60 s of wall time for 3 ms,
/// the Courant step shrinking with the inflow speed.
pub const MAX_INFLOW_SPEED: f64 = 10.0;

/// Largest magnitude of gravity (m/s2), about 100 g: past it the pressure
/// outgrows what the wall layers hold. Measured on `lflow` (0.3 s, `gravity`
/// scaled): 1e2 and 1e3 m/s2 kept every particle, 1e5 lost 3 through the
/// walls, 1e8 lost 422 and took 120 s of wall for 0.025 s.
pub const MAX_GRAVITY: f64 = 1e3;

/// Largest Courant number u_max dt / l0 a fixed step (`time.dt`) may reach
/// before a step is refused: a particle crossing more than a spacing in one step
/// passes the collision guard and the wall layers (`lflow` at dt = 0.02 s, about
/// 2.4: 211 of 432 particles through the walls, silently, before this check).
pub const MAX_FIXED_STEP_COURANT: f64 = 1.0;

/// `Ok` for a pour rate q (m3/s) up to `max` ([`crate::Scene::max_pour_rate`]);
/// otherwise why not, without the value's name. Sign and finiteness are the
/// caller's to check first.
pub fn check_pour_rate(q: f64, max: f64) -> Result<(), String> {
    if q <= max {
        Ok(())
    } else {
        Err(format!(
            "must be at most {} m3/s ({} m/s through this scene's nozzle), got {}",
            number(max),
            number(MAX_INFLOW_SPEED),
            number(q)
        ))
    }
}

/// Every range, for adapters that look one up by name.
pub const ALL: &[Range] = &[
    DENSITY,
    YIELD_STRESS,
    PLASTIC_VISCOSITY,
    BETA,
    PAPANASTASIOU_M,
    FLOW_INDEX,
];

/// The range of the material value called `name`, if it has one.
pub fn range(name: &str) -> Option<&'static Range> {
    ALL.iter().find(|r| r.name == name)
}

impl Range {
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && v <= self.max
            && if self.min_excluded {
                v > self.min
            } else {
                v >= self.min
            }
    }

    /// `Ok` inside the range; otherwise why not, without the value's name
    /// (the caller names the field: `material.density`, `density`, ...).
    pub fn check(&self, v: f64) -> Result<(), String> {
        if !v.is_finite() {
            return Err(format!("must be a finite number, got {v}"));
        }
        if self.contains(v) {
            return Ok(());
        }
        Err(format!(
            "must lie in {}, got {}",
            self.describe(),
            number(v)
        ))
    }

    /// The range as a reader writes it: `[0.01, 1e5] kg/m3`, `(0, 1e6] s`.
    pub fn describe(&self) -> String {
        let open = if self.min_excluded { '(' } else { '[' };
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("{open}{}, {}]{unit}", number(self.min), number(self.max))
    }
}

/// A number as short as it reads: plain from 1e-4 to below 1e5, exponent
/// otherwise (`{}` prints 1e300 with 300 digits).
pub fn number(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || !v.is_finite() || (1e-4..1e5).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bounds_are_inside_and_their_neighbours_outside() {
        for r in ALL {
            assert_eq!(r.check(r.max), Ok(()), "{}", r.name);
            assert!(r.check(r.max * (1.0 + 1e-12)).is_err(), "{}", r.name);
            assert_eq!(r.check(r.min).is_ok(), !r.min_excluded, "{}", r.name);
            assert!(r.check(r.min - 1e-12 - r.min.abs() * 1e-12).is_err());
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e300, -1.0] {
                let e = r.check(bad).unwrap_err();
                assert!(e.starts_with("must"), "{e}");
            }
        }
        assert_eq!(range("density"), Some(&DENSITY));
        assert_eq!(range("pour_rate"), None);
    }

    #[test]
    fn fresh_concrete_and_water_are_inside() {
        for (r, v) in [
            (DENSITY, 2300.0),
            (DENSITY, 1000.0),
            (YIELD_STRESS, 125.0),
            (YIELD_STRESS, 0.0),
            (PLASTIC_VISCOSITY, 50.0),
            (PLASTIC_VISCOSITY, 1e-3),
            (BETA, 0.02),
            (PAPANASTASIOU_M, 100.0),
            (FLOW_INDEX, 1.0),
        ] {
            assert_eq!(r.check(v), Ok(()), "{} = {v}", r.name);
        }
    }

    #[test]
    fn messages_read_short() {
        assert_eq!(
            DENSITY.check(1e300).unwrap_err(),
            "must lie in [0.01, 1e5] kg/m3, got 1e300"
        );
        assert_eq!(PAPANASTASIOU_M.describe(), "(0, 1e6] s");
        assert_eq!(BETA.describe(), "[1e-9, 1]");
        assert_eq!(number(2300.0), "2300");
        assert_eq!(number(0.008333), "0.008333");
        assert_eq!(number(-5e-324), "-5e-324");
    }
}
