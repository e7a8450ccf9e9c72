//! Files a run writes: summary.json, series.csv, particles.csv, tracers.csv.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use crate::{EnergyBudget, Observables, ParticleState, RheologyModel, Simulation};

/// One row of series.csv: the observables, and the energy budget when the
/// scene keeps one (`observe.energy_budget`).
#[derive(Debug, Clone, Copy)]
pub struct SeriesRow(pub Observables, pub Option<EnergyBudget>);

pub const SERIES_HEADER: &str = "time_s,flow_distance_m,front_position_m,front_velocity_m_s,unyielded_fraction,kinetic_energy_j,max_speed_m_s,dt_s,ppe_iterations,viscosity_iterations,particle_count,escaped_particles,poured_volume_m3,sleeping_particles,blocked_wall_crossings,inlet_blocked";

impl SeriesRow {
    /// The row of `sim` now.
    pub fn of(sim: &Simulation) -> Self {
        SeriesRow(sim.observables(), sim.energy_budget())
    }

    /// The header of series.csv: [`SERIES_HEADER`], then the budget's
    /// columns when `with_budget`.
    pub fn header(with_budget: bool) -> String {
        let mut h = String::from(SERIES_HEADER);
        if with_budget {
            h.push(',');
            h.push_str(&EnergyBudget::csv_header());
        }
        h
    }

    pub fn csv(&self) -> String {
        let mut row = self.observables_csv();
        if let Some(b) = &self.1 {
            row.push(',');
            row.push_str(&b.csv());
        }
        row
    }

    fn observables_csv(&self) -> String {
        let o = &self.0;
        format!(
            "{:.6},{:.6},{:.6},{:.6},{:.6},{:.6e},{:.6},{:.3e},{},{},{},{},{:.6e},{},{},{}",
            o.time_s,
            o.flow_distance_m,
            o.front_position_m,
            o.front_velocity_m_s,
            o.unyielded_fraction,
            o.kinetic_energy_j,
            o.max_speed_m_s,
            o.dt_s,
            o.ppe_iterations,
            o.viscosity_iterations,
            o.particle_count,
            o.escaped_particles,
            o.poured_volume_m3,
            o.sleeping_particles,
            o.blocked_wall_crossings,
            u8::from(o.inlet_blocked)
        )
    }
}

/// summary.json
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scene: String,
    pub dimension: usize,
    pub particles: usize,
    pub wall_particles: usize,
    pub particle_spacing_m: f64,
    /// The rheology (`bingham` is the seed's bi-viscosity law, `newtonian`,
    /// `papanastasiou`, `herschel-bulkley`), as the scene's `material.model`.
    pub model: RheologyModel,
    pub density_kg_m3: f64,
    pub yield_stress_pa: f64,
    pub plastic_viscosity_pa_s: f64,
    pub beta: f64,
    /// Papanastasiou's exponent m (s); present where the law reads it (that
    /// model with a yield stress, `Rheology::papanastasiou_exponent`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub papanastasiou_m_s: Option<f64>,
    /// Herschel-Bulkley's flow index n; present where the law reads it (that
    /// model with a yield stress, `Rheology::herschel_bulkley_index`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub flow_index: Option<f64>,
    pub steps: u64,
    pub simulated_time_s: f64,
    pub stop_time_s: Option<f64>,
    pub stopped_by_rule: bool,
    pub flow_distance_m: f64,
    pub unyielded_fraction: f64,
    pub max_speed_m_s: f64,
    pub kinetic_energy_j: f64,
    pub escaped_particles: usize,
    /// Fluid steps into a wall or a closed gate that the solver turned back
    /// (`solid_cells`); 0 where the wall particles held the fluid on their own.
    pub blocked_wall_crossings: u64,
    pub initial_particles: usize,
    pub poured_volume_m3: f64,
    /// Particles asleep at the end (`solver.sleep_speed`; 0 when off).
    pub sleeping_particles: usize,
    /// The formwork is full at the nozzle at the end: the inlet's last try to
    /// place a row found every site covered, so the pour waits (false without an inlet).
    pub inlet_blocked: bool,
    /// When the inlet first found every site covered (s; null if never).
    pub inlet_first_blocked_s: Option<f64>,
    pub wall_time_s: f64,
    pub particle_steps_per_s: f64,
    /// Arrival times at `observe.arrival_distances`, keyed `t<cm>_s` (t20_s, t40_s for lflow).
    #[serde(flatten)]
    pub arrivals: serde_json::Map<String, serde_json::Value>,
    /// Final heights at `observe.height_probes`, keyed `h<k+1>_m` (H1, H2 of the L-box).
    #[serde(flatten)]
    pub heights: serde_json::Map<String, serde_json::Value>,
    /// Flow distance at 1, 2, 4, 6 s where reached (the seed reports the front at 6 s).
    pub flow_distance_at_s: serde_json::Map<String, serde_json::Value>,
    /// Scenes with `observe.spread_center` (slump flow): `spread_diameter_m` (final),
    /// `max_spread_diameter_m`, and `t<mm>_s` per `observe.spread_arrival_diameters`
    /// (t500_s = T500), measured as in `concrete_mps::spread`.
    #[serde(flatten)]
    pub spread: serde_json::Map<String, serde_json::Value>,
    pub nan_detected: bool,
    /// The energy budget at the end (`observe.energy_budget`; absent when off).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub energy_budget: Option<EnergyBudget>,
}

/// The spread entries of summary.json (empty for a scene without a spread centre).
pub fn spread_map(
    sim: &Simulation,
    arrivals: &crate::spread::SpreadArrivals,
) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    let Some(d) = sim.spread_diameter() else {
        return m;
    };
    m.insert("spread_diameter_m".into(), d.into());
    m.insert(
        "max_spread_diameter_m".into(),
        arrivals.max_diameter.max(d).into(),
    );
    for (target, t) in arrivals.diameters.iter().zip(&arrivals.times) {
        let key = format!("t{}_s", (target * 1000.0).round() as i64);
        m.insert(
            key,
            t.map(serde_json::Value::from)
                .unwrap_or(serde_json::Value::Null),
        );
    }
    m
}

pub fn arrival_map(sim: &Simulation) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    for (d, t) in sim.arrival_times() {
        let key = format!("t{}_s", (d * 100.0).round() as i64);
        m.insert(
            key,
            t.map(serde_json::Value::from)
                .unwrap_or(serde_json::Value::Null),
        );
    }
    m
}

pub fn height_map(sim: &Simulation) -> serde_json::Map<String, serde_json::Value> {
    let probes = sim.scene().observe.height_probes.clone();
    let mut m = serde_json::Map::new();
    for (k, h) in sim.heights_at(&probes).into_iter().enumerate() {
        m.insert(format!("h{}_m", k + 1), serde_json::Value::from(h));
    }
    m
}

pub fn write_particles(path: &Path, ps: &[ParticleState]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        f,
        "id,x_m,y_m,z_m,vx_m_s,vy_m_s,vz_m_s,pressure_pa,unyielded,shear_rate_1_s"
    )?;
    for p in ps {
        writeln!(
            f,
            "{},{:.6},{:.6},{:.6},{:.6e},{:.6e},{:.6e},{:.3},{},{:.4e}",
            p.id,
            p.position[0],
            p.position[1],
            p.position[2],
            p.velocity[0],
            p.velocity[1],
            p.velocity[2],
            p.pressure,
            p.unyielded as u8,
            p.shear_rate
        )?;
    }
    f.flush()
}

pub fn write_tracers(path: &Path, paths: &[(f64, Vec<[f64; 3]>)]) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(f, "time_s")?;
    let n = paths.first().map(|(_, p)| p.len()).unwrap_or(0);
    for k in 0..n {
        write!(f, ",tracer{k}_x_m,tracer{k}_y_m,tracer{k}_z_m")?;
    }
    writeln!(f)?;
    for (t, ps) in paths {
        write!(f, "{t:.4}")?;
        for p in ps {
            write!(f, ",{:.6},{:.6},{:.6}", p[0], p[1], p[2])?;
        }
        writeln!(f)?;
    }
    f.flush()
}
