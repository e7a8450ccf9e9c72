//! The `concrete-mps` command line: run, sweep, validate, bench, scenes.

pub mod bench;
pub mod output;
pub mod plots;
pub mod run;
pub mod sweep;
pub mod validate;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "concrete-mps",
    version,
    about = "MPS simulation of fresh concrete (Bingham) flow: the L-type flow test and more"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// Material and resolution overrides shared by `run` and `sweep`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct Overrides {
    /// Yield stress tau_y (Pa)
    #[arg(long, value_name = "PA")]
    pub yield_stress: Option<f64>,
    /// Plastic viscosity eta (Pa s)
    #[arg(long, value_name = "PA_S")]
    pub plastic_viscosity: Option<f64>,
    /// Density (kg/m3)
    #[arg(long, value_name = "KG_M3")]
    pub density: Option<f64>,
    /// Bi-viscosity factor beta (seed: 0.02)
    #[arg(long)]
    pub beta: Option<f64>,
    /// Particle spacing l0 (m)
    #[arg(long, value_name = "M")]
    pub spacing: Option<f64>,
    /// End time (s)
    #[arg(long, value_name = "S")]
    pub end_time: Option<f64>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scene (built-in name or TOML file) and write summary, series, particles and plots.
    Run(run::RunArgs),
    /// Run the L-flow test for several yield values (the seed's Fig. 8).
    Sweep(sweep::SweepArgs),
    /// Run the known-answer cases at several resolutions: validation.json, VALIDATION.md, work-precision plot.
    Validate(validate::ValidateArgs),
    /// Time per step, particle-steps per second, phases, memory and real-time factor.
    Bench(bench::BenchArgs),
    /// List the built-in scenes; with a name, print its TOML.
    Scenes {
        /// Print this scene's TOML text
        name: Option<String>,
    },
}

/// Apply overrides to a scene and re-validate it (errors name the option).
pub fn apply(scene: &mut crate::Scene, o: &Overrides) -> Result<(), String> {
    if let Some(v) = o.yield_stress {
        scene.material.yield_stress = v;
    }
    if let Some(v) = o.plastic_viscosity {
        scene.material.plastic_viscosity = v;
    }
    if let Some(v) = o.density {
        scene.material.density = v;
    }
    if let Some(v) = o.beta {
        scene.material.beta = v;
    }
    if let Some(v) = o.spacing {
        scene.particle_spacing = v;
    }
    if let Some(v) = o.end_time {
        scene.time.end_time = v;
    }
    scene
        .validate()
        .map_err(|e| format!("{e} (after the command-line overrides)"))
}
