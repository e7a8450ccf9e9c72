//! The pour inlet: a nozzle that emits rows of particles at a volumetric rate.
//!
//! The nozzle holds `sites` lattice positions across its width (a slot in 2D, a
//! square in 3D). The pour advances a virtual slab at the inflow speed
//! `u_in = Q / A_nozzle`; each time the slab has advanced one spacing a row of
//! particles is placed at the nozzle with velocity `u_in` along the pour direction.
//! A site where a particle already lies closer than 0.9 l0 is blocked: when every
//! site is blocked the formwork is full at the nozzle and the pour waits.

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::scene::InletSpec;

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Inlet<const D: usize> {
    pub center: SVector<f64, D>,
    pub direction: SVector<f64, D>,
    pub sites: Vec<SVector<f64, D>>,
    /// Volume of one particle (m3).
    pub particle_volume: f64,
    /// Scene rate and schedule (m3/s), until overridden through the API.
    pub base_rate: f64,
    pub schedule: Vec<[f64; 2]>,
    pub override_rate: Option<f64>,
    /// Slab advanced since the last row (m).
    pub progress: f64,
    pub emitted: u64,
    pub blocked: bool,
}

fn perpendiculars<const D: usize>(dir: &SVector<f64, D>) -> Vec<SVector<f64, D>> {
    if D == 2 {
        let mut t = SVector::<f64, D>::zeros();
        t[0] = -dir[1];
        t[1] = dir[0];
        return vec![t];
    }
    // 3D: two unit vectors orthogonal to dir (Gram-Schmidt on the axis least aligned).
    let mut axis = 0;
    for k in 0..D {
        if dir[k].abs() < dir[axis].abs() {
            axis = k;
        }
    }
    let mut e = SVector::<f64, D>::zeros();
    e[axis] = 1.0;
    let a = (e - dir * dir.dot(&e)).normalize();
    // b = dir x a
    let mut b = SVector::<f64, D>::zeros();
    b[0] = dir[1] * a[2] - dir[2] * a[1];
    b[1] = dir[2] * a[0] - dir[0] * a[2];
    b[2] = dir[0] * a[1] - dir[1] * a[0];
    vec![a, b]
}

impl<const D: usize> Inlet<D> {
    pub fn new(spec: &InletSpec, l0: f64, particle_volume: f64) -> Self {
        let center = SVector::<f64, D>::from_fn(|k, _| spec.position[k]);
        let direction = SVector::<f64, D>::from_fn(|k, _| spec.direction[k]).normalize();
        let m = spec.sites_across(l0);
        let offs: Vec<f64> = (0..m)
            .map(|k| (k as f64 - (m as f64 - 1.0) / 2.0) * l0)
            .collect();
        let perp = perpendiculars(&direction);
        let mut sites = Vec::new();
        if D == 2 {
            for o in &offs {
                sites.push(center + perp[0] * *o);
            }
        } else {
            for a in &offs {
                for b in &offs {
                    sites.push(center + perp[0] * *a + perp[1] * *b);
                }
            }
        }
        Inlet {
            center,
            direction,
            sites,
            particle_volume,
            base_rate: spec.rate,
            schedule: spec.schedule.clone(),
            override_rate: None,
            progress: 0.0,
            emitted: 0,
            blocked: false,
        }
    }

    /// Pour rate in force at time t (m3/s).
    pub fn rate(&self, t: f64) -> f64 {
        if let Some(q) = self.override_rate {
            return q;
        }
        let mut q = self.base_rate;
        for [ts, qs] in &self.schedule {
            if *ts <= t {
                q = *qs;
            }
        }
        q
    }

    /// Inflow speed for rate q (m/s): q over the nozzle's cross-section.
    pub fn inflow_speed(&self, q: f64, l0: f64) -> f64 {
        let row_volume = self.sites.len() as f64 * self.particle_volume;
        q * l0 / row_volume
    }

    /// Volume that has passed the inlet (m3): emitted particles plus the slab in the nozzle.
    pub fn poured_volume(&self, l0: f64) -> f64 {
        let row_volume = self.sites.len() as f64 * self.particle_volume;
        self.emitted as f64 * self.particle_volume + (self.progress / l0) * row_volume
    }

    /// Advance by dt at time t; returns the (position, velocity) of new particles.
    /// `occupied(x)` tells whether a site is too close to an existing particle.
    pub fn advance(
        &mut self,
        t: f64,
        dt: f64,
        l0: f64,
        occupied: impl Fn(&SVector<f64, D>) -> bool,
    ) -> Vec<(SVector<f64, D>, SVector<f64, D>)> {
        let q = self.rate(t);
        let u_in = self.inflow_speed(q, l0);
        let mut out = Vec::new();
        if q <= 0.0 {
            self.blocked = false;
            return out;
        }
        self.progress += u_in * dt;
        // Bounded: at most a few rows per step whatever the rate.
        let mut rows = 0;
        while self.progress >= l0 && rows < 8 {
            let shift = self.direction * (self.progress - l0);
            let free: Vec<SVector<f64, D>> = self
                .sites
                .iter()
                .map(|s| s + shift)
                .filter(|x| {
                    !occupied(x)
                        && out
                            .iter()
                            .all(|(y, _): &(SVector<f64, D>, _)| (y - x).norm() > 0.9 * l0)
                })
                .collect();
            if free.is_empty() {
                self.blocked = true;
                self.progress = l0;
                return out;
            }
            self.blocked = false;
            let v = self.direction * u_in;
            // A partly blocked row places what fits; the rest stays in the slab.
            let placed = free.len();
            for x in free {
                out.push((x, v));
            }
            self.emitted += placed as u64;
            self.progress -= l0 * placed as f64 / self.sites.len() as f64;
            rows += 1;
        }
        out
    }
}
