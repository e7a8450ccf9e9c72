//! # concrete-mps
//!
//! Fresh-concrete flow with the MPS (Moving Particle Semi-implicit) method of
//! Koshizuka & Oka (1996, Nucl. Sci. Eng. 123) and a Bingham material in the
//! bi-viscosity form of the JCI L-type flow paper (the "seed", eqs. 12-14).
//!
//! Data flows one way:
//! `scene` (TOML) -> `setup` (particles + walls) -> `solver` step loop -> `observe`.
//! The FMU (`concrete-mps-fmu`) and the ROS 2 node (`concrete-mps-node`) are thin
//! adapters over [`Simulation`]; nothing here knows about FMI or ROS.
//!
//! ```no_run
//! use concrete_mps::{Scene, Simulation};
//! let scene = Scene::builtin("lflow").unwrap();
//! let mut sim = Simulation::from_scene(&scene).unwrap();
//! sim.advance_to(2.0).unwrap();
//! println!("L-flow after 2 s: {:.3} m", sim.observables().flow_distance_m);
//! ```

// Numeric kernels index several parallel arrays by one particle index; the
// iterator form clippy suggests would obscure that.
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "cli")]
pub mod cli;
pub mod energy;
pub mod error;
pub mod gauss_seidel;
pub mod inlet;
pub mod kernel;
pub mod lattice;
pub mod limits;
pub mod linalg;
pub mod mem;
pub mod multigrid;
pub mod neighbors;
pub mod observe;
mod par;
pub mod particles;
pub mod pressure;
pub mod record;
pub mod rheology;
pub mod scene;
pub mod setup;
pub mod shifting;
pub mod simulation;
pub mod sleep;
pub mod solid_cells;
pub mod solver;
pub mod spread;
#[cfg(test)]
mod test_util;
pub mod validate;
pub mod viscosity;

pub use energy::{EnergyBudget, PhaseEnergies};
pub use error::{SceneError, SimError};
pub use observe::Observables;
pub use par::pool as thread_pool;
pub use rheology::{Rheology, RheologyModel};
pub use scene::Scene;
pub use simulation::{ParticleState, Simulation, Snapshot};
