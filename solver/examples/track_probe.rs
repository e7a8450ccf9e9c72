//! Diagnostic: follow one particle. `track_probe SCENE FROM TO ID` steps SCENE
//! (a built-in name or a TOML path) to step FROM, then prints per step the
//! particle's position, velocity and pressure and the largest fluid speed.
//! The hydrostatic noise of the issue 2 note:
//! `cargo run --release -p concrete-mps --example track_probe -- hyd12.toml 1250 1420 1714`
//! (hydrostatic.toml at `particle_spacing = 0.012`): a surface particle rises
//! 0.6 l0 and falls back to the row below within 0.2 s at up to 0.23 m/s.
use concrete_mps::{Scene, Simulation};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 5 {
        eprintln!("usage: track_probe SCENE FROM TO ID");
        std::process::exit(2);
    }
    let scene = Scene::load(&a[1]).unwrap();
    let from: u64 = a[2].parse().unwrap();
    let to: u64 = a[3].parse().unwrap();
    let id: u32 = a[4].parse().unwrap();
    let mut sim = Simulation::from_scene(&scene).unwrap();
    while sim.observables().steps < from {
        sim.step().unwrap();
    }
    while sim.observables().steps < to {
        sim.step().unwrap();
        let ps = sim.fluid_particles();
        let p = ps.iter().find(|p| p.id == id).unwrap();
        let vmax = ps
            .iter()
            .map(|p| (p.velocity[0].powi(2) + p.velocity[1].powi(2)).sqrt())
            .fold(0.0, f64::max);
        println!(
            "{} t {:.4} y {:.5} x {:.5} vx {:.4} vy {:.4} p {:.1} | vmax {:.3}",
            sim.observables().steps,
            sim.time(),
            p.position[1],
            p.position[0],
            p.velocity[0],
            p.velocity[1],
            p.pressure,
            vmax
        );
    }
}
