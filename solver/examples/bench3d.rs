//! Time per step of a 3D dam break (Martin & Moyce column a x a x 2a in a
//! 4a x a channel, side walls, water) sized to about N particles (fluid + wall
//! + dummy), on a fixed number of threads:
//!
//! `cargo run --release -p concrete-mps --example bench3d -- THREADS N [N ...]`
//!
//! Each size: 2 warm-up steps, then steps until 20 s or 30 steps; prints the
//! particle count, the mean wall time per step and particle-steps per second.
//! `concrete-mps bench` sizes the 2D dam break only, hence this example.
use std::time::Instant;

use concrete_mps::{Scene, Simulation};

fn scene(l0: f64) -> Scene {
    let a = 0.146;
    let text = format!(
        r#"
name = "dam-break-3d"
dimension = 3
particle_spacing = {l0}
gravity = [0.0, 0.0, -9.81]
[material]
model = "newtonian"
density = 1000.0
plastic_viscosity = 1.0e-3
[[walls]]
shape = "box"
min = [-0.1, -0.1, -0.1]
max = [0.0, {wp}, {h}]
[[walls]]
shape = "box"
min = [-0.1, -0.1, -0.1]
max = [{lp}, {wp}, 0.0]
[[walls]]
shape = "box"
min = [{l}, -0.1, -0.1]
max = [{lp}, {wp}, {h}]
[[walls]]
shape = "box"
min = [-0.1, -0.1, -0.1]
max = [{lp}, 0.0, {h}]
[[walls]]
shape = "box"
min = [-0.1, {a}, -0.1]
max = [{lp}, {wp}, {h}]
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [{a}, {a}, {a2}]
[time]
end_time = 1.0
max_dt = 1e-3
"#,
        a2 = 2.0 * a,
        l = 4.0 * a,
        lp = 4.0 * a + 0.1,
        wp = a + 0.1,
        h = 2.5 * a,
    );
    Scene::from_toml_str(&text).expect("bench scene")
}

fn total(sim: &Simulation) -> usize {
    sim.observables().particle_count + sim.wall_particle_count()
}

/// A simulation with close to `target` particles (spacing corrected twice).
fn sized(target: usize) -> Simulation {
    // Fluid 2 a^3 / l0^3 plus roughly as many wall and dummy particles at this size.
    let mut l0 = (4.0 * 0.146f64.powi(3) / target as f64).cbrt();
    let mut sim = Simulation::from_scene(&scene(l0)).expect("build");
    for _ in 0..2 {
        let n = total(&sim) as f64;
        if (n / target as f64 - 1.0).abs() < 0.05 {
            break;
        }
        l0 *= (n / target as f64).cbrt();
        sim = Simulation::from_scene(&scene(l0)).expect("build");
    }
    sim
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let threads: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(2);
    let sizes: Vec<usize> = args[1.min(args.len())..]
        .iter()
        .filter_map(|s| s.parse::<f64>().ok().map(|v| v as usize))
        .collect();
    let pool = concrete_mps::thread_pool(threads).expect("thread pool");
    println!("threads,target,particles,fluid,l0_m,steps,s_per_step,particle_steps_per_s,neighbors_s,viscosity_s,ppe_s,rest_s");
    for target in sizes {
        pool.install(|| {
            let t_build = Instant::now();
            let mut sim = sized(target);
            eprintln!(
                "built {} particles in {:.1} s",
                total(&sim),
                t_build.elapsed().as_secs_f64()
            );
            for _ in 0..2 {
                sim.step().expect("warm-up step");
            }
            let n = total(&sim);
            let t0 = Instant::now();
            let mut steps = 0;
            let mut ph = [0.0; 4];
            while steps < 30 && (steps < 3 || t0.elapsed().as_secs_f64() < 20.0) {
                sim.step().expect("step");
                let p = sim.phase_times();
                ph[0] += p.neighbors;
                ph[1] += p.viscosity;
                ph[2] += p.ppe_assembly_and_solve;
                ph[3] += p.rest;
                steps += 1;
            }
            let per = t0.elapsed().as_secs_f64() / steps as f64;
            println!(
                "{threads},{target},{n},{},{:.5},{steps},{per:.4},{:.3e},{:.4},{:.4},{:.4},{:.4}",
                sim.observables().particle_count,
                sim.scene().particle_spacing,
                n as f64 / per,
                ph[0] / steps as f64,
                ph[1] / steps as f64,
                ph[2] / steps as f64,
                ph[3] / steps as f64
            );
        });
    }
}
