//! Snapshots: the state a restore needs (the rest is derived from the scene),
//! serialized with bincode, and its restore into a solver built from the same scene.

use bincode::Options;
use serde::{Deserialize, Serialize};

use super::Solver;
use crate::energy::EnergyBudget;
use crate::error::SimError;
use crate::inlet::Inlet;
use crate::observe::{Observables, Observer};
use crate::particles::Particles;
use crate::rheology::Rheology;
use crate::scene::Material;

/// Everything that a snapshot must hold (the rest is derived from the scene).
#[derive(Serialize, Deserialize)]
struct State<const D: usize> {
    particles: Particles<D>,
    time: f64,
    steps: u64,
    dt: f64,
    gate_open: Vec<bool>,
    inlet: Option<Inlet<D>>,
    observer: Observer,
    escaped: usize,
    blocked: u64,
    material: Material,
    obs: Observables,
    budget: Option<EnergyBudget>,
}

/// Borrowing twin of `State` for serialization without copies.
#[derive(Serialize)]
struct StateRef<'a, const D: usize> {
    particles: &'a Particles<D>,
    time: f64,
    steps: u64,
    dt: f64,
    gate_open: &'a Vec<bool>,
    inlet: &'a Option<Inlet<D>>,
    observer: &'a Observer,
    escaped: usize,
    blocked: u64,
    material: &'a Material,
    obs: &'a Observables,
    budget: &'a Option<EnergyBudget>,
}

impl<const D: usize> Solver<D> {
    pub fn state_bytes(&self) -> Vec<u8> {
        // the restored run builds a fresh list at its next step: so does this one
        self.rebuild_neighbors_next_step();
        let st = StateRef {
            particles: &self.p,
            time: self.time,
            steps: self.steps,
            dt: self.dt,
            gate_open: &self.gate_open,
            inlet: &self.inlet,
            observer: &self.observer,
            escaped: self.escaped,
            blocked: self.blocked,
            material: &self.material,
            obs: &self.obs,
            budget: &self.budget,
        };
        bincode::serialize(&st).unwrap_or_default()
    }

    pub fn restore_state_bytes(&mut self, bytes: &[u8]) -> Result<Material, SimError> {
        let st: State<D> = bincode::DefaultOptions::new()
            .with_fixint_encoding()
            .allow_trailing_bytes()
            .with_limit(1 << 34)
            .deserialize(bytes)
            .map_err(|e| SimError::Snapshot(format!("payload does not decode: {e}")))?;
        if st.gate_open.len() != self.gate_times.len()
            || st.particles.pos.len() != st.particles.vel.len()
        {
            return Err(SimError::Snapshot(
                "payload does not match this scene".into(),
            ));
        }
        self.p = st.particles;
        self.time = st.time;
        self.steps = st.steps;
        self.dt = st.dt;
        self.gate_open = st.gate_open;
        self.inlet = st.inlet;
        self.observer = st.observer;
        self.escaped = st.escaped;
        self.blocked = st.blocked;
        self.rheology = Rheology::of(&st.material);
        self.material = st.material.clone();
        self.obs = st.obs;
        // the scene fingerprint includes `observe.energy_budget`: a snapshot
        // restored here keeps a budget exactly when this scene does
        self.budget = st.budget;
        self.walls_sorted = false;
        self.prepare_neighbors(0.0, None);
        self.rheology_inputs();
        Ok(st.material)
    }
}
