//! What a run reports: flow distance (the seed's L-flow value), unyielded fraction,
//! energy, speeds, counts, arrival times, heights, tracers, and the seed's stop rule.

use serde::{Deserialize, Serialize};

/// The outputs the CLI, the FMU and the node all report.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Observables {
    /// Simulated time (s).
    pub time_s: f64,
    pub steps: u64,
    /// Last time step (s).
    pub dt_s: f64,
    /// Flow distance (m): furthest position the front of the main body has reached,
    /// measured from the scene's origin (the gate plane / the inlet wall). The front
    /// of concrete does not retreat, so this never decreases.
    pub flow_distance_m: f64,
    /// Front of the main body now (m from the origin); may dip as particles rearrange.
    pub front_position_m: f64,
    /// Rate of advance of the flow distance over the last ~0.1 s (m/s).
    pub front_velocity_m_s: f64,
    /// Fraction of concrete particles with gdot < pi_c.
    pub unyielded_fraction: f64,
    /// Kinetic energy of the fluid (J; per out-of-plane width in 2D times that width).
    pub kinetic_energy_j: f64,
    pub max_speed_m_s: f64,
    /// Concrete (fluid) particles in the domain.
    pub particle_count: usize,
    /// Fluid particles that left the domain (removed).
    pub escaped_particles: usize,
    /// Fluid steps that would have ended inside a wall or a closed gate and
    /// were turned back (`solid_cells`), counted over the run; 0 where the
    /// walls' particles held the fluid on their own.
    pub blocked_wall_crossings: u64,
    /// Volume that has passed the inlet (m3).
    pub poured_volume_m3: f64,
    /// Volume of the fluid particles (m3).
    pub fluid_volume_m3: f64,
    /// The seed's stop rule has fired (>= stop_fraction unyielded, after the flow started).
    pub stopped: bool,
    pub stop_time_s: Option<f64>,
    /// The inlet could not place new particles (the formwork is full at the nozzle).
    pub inlet_blocked: bool,
    /// When the inlet was first blocked (s; None if never): a fill may free a
    /// row and block again, this keeps the first time.
    pub inlet_first_blocked_s: Option<f64>,
    pub ppe_iterations: usize,
    pub viscosity_iterations: usize,
    /// Whether the last PPE solve met its tolerance.
    pub ppe_converged: bool,
    /// Fluid particles asleep (`solver.sleep_speed`; 0 when sleeping is off).
    pub sleeping_particles: usize,
}

/// Stateful measurement across steps (part of a snapshot).
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
pub struct Observer {
    pub max_flow: f64,
    /// (time, flow distance) samples at least `SAMPLE_DT` apart, the last few.
    samples: Vec<(f64, f64)>,
    /// Arrival time per requested distance.
    pub arrivals: Vec<Option<f64>>,
    /// The unyielded fraction has been below the stop threshold (the flow started).
    pub flow_started: bool,
    pub stop_time: Option<f64>,
    /// First time the inlet was blocked (the formwork full at the nozzle).
    pub inlet_first_blocked: Option<f64>,
    pub tracer_paths: Vec<(f64, Vec<[f64; 3]>)>,
    last_tracer_time: f64,
}

const SAMPLE_DT: f64 = 0.02;
const VELOCITY_WINDOW: f64 = 0.1;
/// Tracer positions are recorded at this interval of simulated time (s).
pub const TRACER_DT: f64 = 0.05;

impl Observer {
    pub fn new(n_arrivals: usize) -> Self {
        Observer {
            arrivals: vec![None; n_arrivals],
            last_tracer_time: f64::NEG_INFINITY,
            ..Default::default()
        }
    }

    /// Fold in the front position at time t; returns (flow distance, front velocity).
    pub fn update_front(&mut self, t: f64, front: f64, distances: &[f64]) -> (f64, f64) {
        if front > self.max_flow {
            self.max_flow = front;
        }
        for (k, d) in distances.iter().enumerate() {
            if self.arrivals[k].is_none() && self.max_flow >= *d {
                self.arrivals[k] = Some(t);
            }
        }
        if self
            .samples
            .last()
            .is_none_or(|(ts, _)| t - ts >= SAMPLE_DT)
        {
            self.samples.push((t, self.max_flow));
            let keep_from = self
                .samples
                .iter()
                .position(|(ts, _)| t - ts <= 2.0 * VELOCITY_WINDOW)
                .unwrap_or(0);
            self.samples.drain(..keep_from);
        }
        let vel = self
            .samples
            .iter()
            .find(|(ts, _)| t - ts <= VELOCITY_WINDOW)
            .filter(|(ts, _)| t - ts > 1e-9)
            .map(|(ts, d)| (self.max_flow - d) / (t - ts))
            .unwrap_or(0.0);
        (self.max_flow, vel)
    }

    /// The seed's stop rule: at least `fraction` unyielded, after the flow started.
    pub fn update_stop(
        &mut self,
        t: f64,
        unyielded_fraction: f64,
        fraction: f64,
        min_time: f64,
    ) -> bool {
        if unyielded_fraction < fraction {
            self.flow_started = true;
        }
        if self.stop_time.is_none()
            && self.flow_started
            && t >= min_time
            && unyielded_fraction >= fraction
        {
            self.stop_time = Some(t);
        }
        self.stop_time.is_some()
    }

    /// Folds in the inlet's state at time t; returns when it first blocked.
    pub fn update_inlet(&mut self, t: f64, blocked: bool) -> Option<f64> {
        if blocked && self.inlet_first_blocked.is_none() {
            self.inlet_first_blocked = Some(t);
        }
        self.inlet_first_blocked
    }

    /// Whether tracer positions are due at time t.
    pub fn tracer_due(&self, t: f64) -> bool {
        t - self.last_tracer_time >= TRACER_DT - 1e-12
    }

    pub fn push_tracers(&mut self, t: f64, pos: Vec<[f64; 3]>) {
        self.last_tracer_time = t;
        self.tracer_paths.push((t, pos));
    }
}

/// Union-find over particle indices (main-body detection). Its buffers are
/// kept by [`Clusters::reset`], so a solver that finds its main body every
/// step allocates nothing for it once they have grown.
#[derive(Debug, Clone, Default)]
pub struct Clusters {
    parent: Vec<u32>,
    /// Scratch of [`Clusters::largest`]: members per root.
    size: Vec<u32>,
}

impl Clusters {
    pub fn new(n: usize) -> Self {
        let mut c = Clusters::default();
        c.reset(n);
        c
    }

    /// Heap bytes held (capacities).
    pub fn heap_bytes(&self) -> usize {
        4 * (self.parent.capacity() + self.size.capacity())
    }

    /// `n` singletons, in the buffers already held.
    pub fn reset(&mut self, n: usize) {
        self.parent.clear();
        self.parent.extend(0..n as u32);
    }

    pub fn find(&mut self, mut a: u32) -> u32 {
        while self.parent[a as usize] != a {
            let g = self.parent[self.parent[a as usize] as usize];
            self.parent[a as usize] = g;
            a = g;
        }
        a
    }

    pub fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra != rb {
            let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
            self.parent[hi as usize] = lo;
        }
    }

    /// Root of the largest cluster (ties: the smallest root).
    pub fn largest(&mut self) -> Option<u32> {
        let n = self.parent.len();
        let mut size = std::mem::take(&mut self.size);
        size.clear();
        size.resize(n, 0);
        for i in 0..n as u32 {
            let r = self.find(i);
            size[r as usize] += 1;
        }
        let root = (0..n)
            .max_by_key(|&r| (size[r], std::cmp::Reverse(r)))
            .map(|r| r as u32);
        self.size = size;
        root
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flow_distance_never_decreases_and_arrivals_are_recorded() {
        let mut o = Observer::new(2);
        let d = [0.2, 0.4];
        let (a, _) = o.update_front(0.1, 0.1, &d);
        let (b, _) = o.update_front(0.2, 0.25, &d);
        let (c, _) = o.update_front(0.3, 0.22, &d);
        assert_eq!((a, b, c), (0.1, 0.25, 0.25));
        assert_eq!(o.arrivals, vec![Some(0.2), None]);
    }

    #[test]
    fn stop_rule_waits_for_the_flow_to_start() {
        let mut o = Observer::new(0);
        // At rest before release: all unyielded, must not stop.
        assert!(!o.update_stop(0.6, 1.0, 0.9, 0.5));
        assert!(!o.update_stop(1.0, 0.3, 0.9, 0.5));
        assert!(o.update_stop(2.0, 0.95, 0.9, 0.5));
        assert_eq!(o.stop_time, Some(2.0));
    }

    #[test]
    fn the_first_block_of_the_inlet_is_kept() {
        let mut o = Observer::new(0);
        assert_eq!(o.update_inlet(0.1, false), None);
        assert_eq!(o.update_inlet(0.2, true), Some(0.2));
        // a settling fill frees a row, then blocks again
        assert_eq!(o.update_inlet(0.3, false), Some(0.2));
        assert_eq!(o.update_inlet(0.4, true), Some(0.2));
    }

    #[test]
    fn largest_cluster() {
        let mut c = Clusters::new(6);
        c.union(0, 1);
        c.union(3, 4);
        c.union(4, 5);
        let r = c.largest().unwrap();
        assert_eq!(c.find(5), r);
        assert_ne!(c.find(0), r);
    }
}
