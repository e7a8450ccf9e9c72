//! Profiling driver (issue 7): run a scene for a number of steps on one thread,
//! print accumulated phase times, CPU time and a checksum of the final state
//! (to compare results before/after an optimisation).
//!
//! `cargo run --release --example profile_step -- lflow 500`
//! `cargo run --release --example profile_step -- dam-break:10000 30`
use concrete_mps::{Scene, Simulation};

fn cpu_seconds() -> f64 {
    // utime + stime of this process, clock ticks (100 Hz on Linux)
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let t = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(|s| s.as_str()).unwrap_or("lflow");
    let steps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(500);
    let threads: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(1);
    let pool = concrete_mps::thread_pool(threads).expect("thread pool");
    pool.install(|| {
        let mut sim = if let Some(n) = name.strip_prefix("dam-break:") {
            let n: usize = n.parse().expect("size");
            concrete_mps::cli::bench::sized_dam_break(n).expect("scene").1
        } else {
            Simulation::from_scene(&Scene::load(name).expect("scene")).expect("sim")
        };
        let np = sim.observables().particle_count + sim.wall_particle_count();
        let (mut nb, mut vi, mut pp, mut re) = (0.0, 0.0, 0.0, 0.0);
        let (mut ppe_it, mut visc_it) = (0usize, 0usize);
        let c0 = cpu_seconds();
        let t0 = std::time::Instant::now();
        for _ in 0..steps {
            if let Err(e) = sim.step() {
                println!("ERR {e}");
                break;
            }
            let p = sim.phase_times();
            nb += p.neighbors;
            vi += p.viscosity;
            pp += p.ppe_assembly_and_solve;
            re += p.rest;
            let o = sim.observables();
            ppe_it += o.ppe_iterations;
            visc_it += o.viscosity_iterations;
        }
        let wall = t0.elapsed().as_secs_f64();
        let cpu = cpu_seconds() - c0;
        let s = steps as f64;
        let o = sim.observables();
        let mut h: f64 = 0.0;
        for p in sim.fluid_particles() {
            h += p.position[0] * 1.1 + p.position[1] * 1.3 + p.velocity[0] * 0.7 + p.pressure * 1e-6;
        }
        println!(
            "{name}: {np} particles, {steps} steps, t = {:.6} s, wall {:.3} s, cpu {:.2} s, {:.3} ms/step, {:.3e} particle-steps/s",
            o.time_s,
            wall,
            cpu,
            wall / s * 1e3,
            np as f64 * s / wall
        );
        println!(
            "phases ms/step: neighbours {:.3} viscosity {:.3} ppe {:.3} rest {:.3}; ppe it/step {:.1} visc it/step {:.1}",
            nb / s * 1e3,
            vi / s * 1e3,
            pp / s * 1e3,
            re / s * 1e3,
            ppe_it as f64 / s,
            visc_it as f64 / s
        );
        println!(
            "state: flow {:.9} ke {:.9e} unyielded {:.6} checksum {:.12e}",
            o.flow_distance_m, o.kinetic_energy_j, o.unyielded_fraction, h
        );
    });
}
