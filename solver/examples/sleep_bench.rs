//! Sleeping particles (issue 7): one scene with `solver.sleep_speed` off and on,
//! one thread, time per step and what the result is (docs/BENCH.md).
//!
//! `cargo run --release --example sleep_bench -- SCENE T_END SPEED[,SPEED...] [STEPS] [POUR_STOP]`
//! e.g. `sleep_bench channel-pour 25 0,1e-3` or
//! `sleep_bench examples/scenes/hard/rest-layer.toml 10 0,1e-3`. SPEED 0 is off;
//! STEPS (`solver.sleep_steps`) 0 keeps the scene's; POUR_STOP (s) ends the
//! scene's pour at that time (the inlet rate drops to 0).
//! Prints a line every simulated second and a summary per speed: steps, CPU
//! and wall time per step, phases, flow distance, front, particle count,
//! sleeping particles, max speed, and the fluid height every 0.25 m along x.
use concrete_mps::{Scene, Simulation};

fn cpu_seconds() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let t = |k: usize| f.get(k).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (t(11) + t(12)) / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(|s| s.as_str()).unwrap_or("channel-pour");
    let t_end: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(10.0);
    let speeds: Vec<f64> = args
        .get(3)
        .map(|s| s.split(',').map(|v| v.parse().expect("speed")).collect())
        .unwrap_or_else(|| vec![0.0, 1e-3]);
    let steps: Option<u32> = args.get(4).and_then(|s| s.parse().ok()).filter(|n| *n > 0);
    let pour_stop: Option<f64> = args.get(5).and_then(|s| s.parse().ok());
    let pool = concrete_mps::thread_pool(1).expect("thread pool");
    pool.install(|| {
        for &speed in &speeds {
            let mut scene = Scene::load(name).expect("scene");
            scene.solver.sleep_speed = speed;
            if let Some(n) = steps {
                scene.solver.sleep_steps = n;
            }
            if let (Some(t), Some(inlet)) = (pour_stop, scene.inlet.as_mut()) {
                inlet.schedule = vec![[0.0, inlet.rate], [t, 0.0]];
            }
            scene.validate().expect("scene");
            let mut sim = Simulation::from_scene(&scene).expect("sim");
            let (mut nb, mut vi, mut pp, mut re) = (0.0, 0.0, 0.0, 0.0);
            let (mut n_steps, mut visc_it, mut asleep_steps) = (0u64, 0u64, 0u64);
            let c0 = cpu_seconds();
            let w0 = std::time::Instant::now();
            let mut next_print = 1.0;
            while sim.time() < t_end - 1e-12 {
                sim.step().expect("step");
                n_steps += 1;
                let p = sim.phase_times();
                nb += p.neighbors;
                vi += p.viscosity;
                pp += p.ppe_assembly_and_solve;
                re += p.rest;
                let o = sim.observables();
                visc_it += o.viscosity_iterations as u64;
                asleep_steps += o.sleeping_particles as u64;
                if sim.time() >= next_print - 1e-12 {
                    next_print += 1.0;
                    println!(
                        "  speed {speed:e} t={:.2} steps={} n={} sleeping={} vmax={:.2e} flow={:.4} cpu={:.1}",
                        o.time_s,
                        o.steps,
                        o.particle_count,
                        o.sleeping_particles,
                        o.max_speed_m_s,
                        o.flow_distance_m,
                        cpu_seconds() - c0
                    );
                }
            }
            let cpu = cpu_seconds() - c0;
            let wall = w0.elapsed().as_secs_f64();
            let o = sim.observables();
            let s = n_steps as f64;
            let probes: Vec<f64> = (1..12).map(|k| 0.25 * k as f64).collect();
            let h: Vec<String> = sim
                .heights_at(&probes)
                .iter()
                .map(|h| format!("{h:.4}"))
                .collect();
            println!(
                "{name} sleep_speed={speed:e} steps={n_steps} cpu={cpu:.2}s ({:.3} ms/step) wall={wall:.2}s \
                 phases ms/step: neighbours {:.3} viscosity {:.3} ppe {:.3} rest {:.3}; visc it/step {:.2}; \
                 mean sleeping {:.1}",
                cpu / s * 1e3,
                nb / s * 1e3,
                vi / s * 1e3,
                pp / s * 1e3,
                re / s * 1e3,
                visc_it as f64 / s,
                asleep_steps as f64 / s
            );
            // FNV-1a over ids, positions, velocities, pressures sorted by id
            let mut ps = sim.fluid_particles();
            ps.sort_by_key(|p| p.id);
            let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
            for p in &ps {
                let words = [p.id as u64, p.pressure.to_bits()];
                let xs = p.position.iter().chain(&p.velocity).map(|v| v.to_bits());
                for w in words.into_iter().chain(xs) {
                    for b in w.to_le_bytes() {
                        hash = (hash ^ b as u64).wrapping_mul(0x100_0000_01b3);
                    }
                }
            }
            println!("  state_hash={hash:016x}");
            println!(
                "  end t={:.3} n={} sleeping={} flow={:.4} front={:.4} vmax={:.3e} ke={:.3e} escaped={} poured={:.5e} heights(0.25..2.75 m)=[{}]",
                o.time_s,
                o.particle_count,
                o.sleeping_particles,
                o.flow_distance_m,
                o.front_position_m,
                o.max_speed_m_s,
                o.kinetic_energy_j,
                o.escaped_particles,
                o.poured_volume_m3,
                h.join(" ")
            );
        }
    });
}
