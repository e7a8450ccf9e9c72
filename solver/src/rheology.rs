//! Constitutive laws: effective viscosity `eta_eff(gdot)` and the unyielded test.
//!
//! The seed (JCI L-flow paper, eqs. 12-14) models fresh concrete as a Bingham
//! fluid regularised by a bi-viscosity law: below the critical shear rate
//! `pi_c = beta tau_y / eta` the material is "unyielded" and takes the large
//! viscosity `eta_0 = eta + tau_y / pi_c = eta (1 + 1/beta)`, so the stress is
//! continuous at `pi_c`.

use serde::{Deserialize, Serialize};

use crate::scene::Material;

/// Which regularisation of the yield stress.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RheologyModel {
    /// eta_eff = eta (tau_y ignored).
    Newtonian,
    /// The seed's bi-viscosity Bingham model (default).
    #[default]
    Bingham,
    /// Papanastasiou (1987): eta + tau_y (1 - exp(-m gdot)) / gdot.
    Papanastasiou,
    /// Herschel-Bulkley tau = tau_y + K gdot^n, bi-viscosity regularised below pi_c.
    HerschelBulkley,
}

/// A material law with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Rheology {
    pub model: RheologyModel,
    /// Yield stress tau_y (Pa).
    pub yield_stress: f64,
    /// Plastic viscosity eta (Pa s); the consistency K for Herschel-Bulkley.
    pub plastic_viscosity: f64,
    /// Bi-viscosity factor beta (seed: 0.02).
    pub beta: f64,
    /// Papanastasiou exponent m (s).
    pub papanastasiou_m: f64,
    /// Herschel-Bulkley flow index n.
    pub flow_index: f64,
}

impl Rheology {
    /// The law of a scene's material (the solver's and [`crate::Simulation`]'s one way in).
    pub fn of(m: &Material) -> Self {
        Rheology {
            model: m.model,
            yield_stress: m.yield_stress,
            plastic_viscosity: m.plastic_viscosity,
            beta: m.beta,
            papanastasiou_m: m.papanastasiou_m,
            flow_index: m.flow_index,
        }
        .without_underflowing_yield_stress()
    }

    /// The seed's Bingham bi-viscosity law.
    pub fn bingham(yield_stress: f64, plastic_viscosity: f64, beta: f64) -> Self {
        Rheology {
            model: RheologyModel::Bingham,
            yield_stress,
            plastic_viscosity,
            beta,
            papanastasiou_m: 100.0,
            flow_index: 1.0,
        }
        .without_underflowing_yield_stress()
    }

    /// A yield stress so small that pi_c = beta tau_y / eta underflows to 0
    /// (5e-324 Pa at eta = 50 Pa s) is set to 0: the plug viscosity
    /// eta + tau_y / pi_c would be infinite. Done once here, so the per-particle
    /// [`Rheology::has_yield_stress`] stays a comparison; every normal value is
    /// left as it is.
    fn without_underflowing_yield_stress(mut self) -> Self {
        if self.yield_stress > 0.0 && self.beta * self.yield_stress / self.plastic_viscosity == 0.0
        {
            self.yield_stress = 0.0;
        }
        self
    }

    pub fn newtonian(viscosity: f64) -> Self {
        Rheology {
            model: RheologyModel::Newtonian,
            yield_stress: 0.0,
            ..Rheology::bingham(0.0, viscosity, 0.02)
        }
    }

    /// Whether the law has a yield stress at all (the constructors have set one
    /// whose pi_c underflows to 0).
    pub fn has_yield_stress(&self) -> bool {
        self.model != RheologyModel::Newtonian && self.yield_stress > 0.0
    }

    /// Whether the effective viscosity or the unyielded test depends on the
    /// shear rate: only with a yield stress ([`Rheology::effective_viscosity`]
    /// is the plastic viscosity without one, and nothing is unyielded). The
    /// solver measures the shear rates every step only then.
    #[inline]
    pub fn needs_shear_rate(&self) -> bool {
        self.has_yield_stress()
    }

    /// Papanastasiou's exponent m (s) where the law reads it: that model with
    /// a yield stress (without one, [`Rheology::effective_viscosity`] is the
    /// plain plastic viscosity).
    pub fn papanastasiou_exponent(&self) -> Option<f64> {
        (self.model == RheologyModel::Papanastasiou && self.has_yield_stress())
            .then_some(self.papanastasiou_m)
    }

    /// Herschel-Bulkley's flow index n where the law reads it: that model with
    /// a yield stress (without one the law is the plain plastic viscosity, a
    /// Newtonian fluid: a power law is not modelled).
    pub fn herschel_bulkley_index(&self) -> Option<f64> {
        (self.model == RheologyModel::HerschelBulkley && self.has_yield_stress())
            .then_some(self.flow_index)
    }

    /// Critical shear rate pi_c = beta tau_y / eta (seed eq. 13); 0 without yield stress.
    pub fn critical_shear_rate(&self) -> f64 {
        if !self.has_yield_stress() {
            return 0.0;
        }
        self.beta * self.yield_stress / self.plastic_viscosity
    }

    /// Viscosity of the unyielded (plug) state, eta_0 = eta (1 + 1/beta) for Bingham.
    pub fn plug_viscosity(&self) -> f64 {
        self.effective_viscosity(0.0)
    }

    /// Unyielded test of the seed: gdot < pi_c.
    #[inline]
    pub fn is_unyielded(&self, gdot: f64) -> bool {
        self.has_yield_stress() && gdot < self.critical_shear_rate()
    }

    /// Effective viscosity eta_eff(gdot) (Pa s); finite for every gdot >= 0.
    #[inline]
    pub fn effective_viscosity(&self, gdot: f64) -> f64 {
        let eta = self.plastic_viscosity;
        if !self.has_yield_stress() {
            return eta;
        }
        let tau = self.yield_stress;
        let pc = self.critical_shear_rate();
        match self.model {
            RheologyModel::Newtonian => eta,
            RheologyModel::Bingham => {
                if gdot >= pc {
                    eta + tau / gdot
                } else {
                    eta + tau / pc
                }
            }
            RheologyModel::Papanastasiou => {
                let m = self.papanastasiou_m;
                let x = m * gdot;
                // (1 - exp(-x)) / gdot -> m as gdot -> 0; use expm1 for accuracy.
                let yield_part = if x < 1e-8 { m } else { -(-x).exp_m1() / gdot };
                eta + tau * yield_part
            }
            RheologyModel::HerschelBulkley => {
                let n = self.flow_index;
                let g = gdot.max(pc);
                tau / g + eta * g.powf(n - 1.0)
            }
        }
    }

    /// Shear stress tau(gdot) = eta_eff gdot (Pa).
    pub fn stress(&self, gdot: f64) -> f64 {
        self.effective_viscosity(gdot) * gdot
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bingham_biviscosity_matches_seed() {
        let r = Rheology::bingham(125.0, 50.0, 0.02);
        let pc = r.critical_shear_rate();
        assert!((pc - 0.05).abs() < 1e-15);
        // eta_0 = eta (1 + 1/beta) = 51 eta
        assert!((r.plug_viscosity() - 51.0 * 50.0).abs() < 1e-9);
        // stress continuous at pi_c
        let below = r.stress(pc * (1.0 - 1e-9));
        let above = r.stress(pc * (1.0 + 1e-9));
        assert!((below - above).abs() < 1e-6 * above);
        // flowing: tau = tau_y + eta gdot
        assert!((r.stress(2.0) - (125.0 + 100.0)).abs() < 1e-9);
        assert!(r.is_unyielded(0.049));
        assert!(!r.is_unyielded(0.051));
    }

    #[test]
    fn a_yield_stress_whose_critical_rate_underflows_counts_as_none() {
        let r = Rheology::bingham(5e-324, 50.0, 0.02);
        assert!(!r.has_yield_stress());
        assert_eq!(r.yield_stress, 0.0);
        assert_eq!(r.effective_viscosity(0.0), 50.0);
        assert!(!r.is_unyielded(0.0));
        // a tiny one that does not underflow gives a finite plug
        let r = Rheology::bingham(1e-300, 50.0, 0.02);
        assert!(r.has_yield_stress());
        assert!(r.plug_viscosity().is_finite());
    }

    #[test]
    fn newtonian_has_no_plug() {
        let r = Rheology::newtonian(1e-3);
        assert_eq!(r.effective_viscosity(0.0), 1e-3);
        assert!(!r.is_unyielded(0.0));
        let b0 = Rheology::bingham(0.0, 2.0, 0.02);
        assert_eq!(b0.effective_viscosity(0.0), 2.0);
        assert!(!b0.is_unyielded(0.0));
    }

    #[test]
    fn papanastasiou_limits() {
        let mut r = Rheology::bingham(100.0, 10.0, 0.02);
        r.model = RheologyModel::Papanastasiou;
        r.papanastasiou_m = 50.0;
        // gdot -> 0: eta + tau m
        assert!((r.effective_viscosity(0.0) - (10.0 + 100.0 * 50.0)).abs() < 1e-9);
        // large gdot: approaches Bingham
        let g = 10.0;
        let bingham = 10.0 + 100.0 / g;
        assert!((r.effective_viscosity(g) - bingham).abs() < 1e-9 * bingham + 1e-12);
    }

    /// The model parameters are reported (and accepted from the command line)
    /// exactly where the law reads them: a Herschel-Bulkley index without a
    /// yield stress would be silently Newtonian.
    #[test]
    fn a_model_parameter_is_read_only_by_its_law_with_a_yield_stress() {
        let mut r = Rheology::bingham(50.0, 20.0, 0.02);
        (r.papanastasiou_m, r.flow_index) = (300.0, 0.5);
        assert_eq!(
            (r.papanastasiou_exponent(), r.herschel_bulkley_index()),
            (None, None)
        );
        r.model = RheologyModel::Papanastasiou;
        assert_eq!(r.papanastasiou_exponent(), Some(300.0));
        assert_eq!(r.herschel_bulkley_index(), None);
        r.model = RheologyModel::HerschelBulkley;
        assert_eq!(r.herschel_bulkley_index(), Some(0.5));
        assert_eq!(r.papanastasiou_exponent(), None);
        // without a yield stress neither law reads its parameter
        for model in [RheologyModel::Papanastasiou, RheologyModel::HerschelBulkley] {
            let plain = Rheology {
                model,
                yield_stress: 0.0,
                ..r
            };
            assert_eq!(plain.effective_viscosity(4.0), 20.0);
            assert_eq!(plain.papanastasiou_exponent(), None);
            assert_eq!(plain.herschel_bulkley_index(), None);
        }
    }

    #[test]
    fn herschel_bulkley_shear_thinning() {
        let mut r = Rheology::bingham(50.0, 20.0, 0.02);
        r.model = RheologyModel::HerschelBulkley;
        r.flow_index = 0.5;
        let g = 4.0;
        assert!((r.stress(g) - (50.0 + 20.0 * 2.0)).abs() < 1e-9);
    }
}
