//! Result fingerprint (issue 7): runs built-in scenes for a fixed simulated time
//! and prints a hash of the final state, so an optimisation can be checked to
//! leave every bit of the results unchanged (on any `RAYON_NUM_THREADS`).
//!
//! `cargo run --release --example fingerprint` (three scenes and a 1e4-particle
//! dam break, which takes the parallel and multigrid paths), or
//! `cargo run --release --example fingerprint -- lflow:1.0 dam-break@10000:40`
//! (`name:end_time`, or `dam-break@particles:steps` for a sized dam break).
use concrete_mps::{Scene, Simulation};

/// FNV-1a over 64-bit words.
struct Fnv(u64);

impl Fnv {
    fn word(&mut self, w: u64) {
        for b in w.to_le_bytes() {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
}

/// Runs `name` until `t_end` and prints steps, iteration totals and the hash of
/// the fluid's ids, positions, velocities and pressures sorted by id.
/// (`max_steps` bounds the step count.)
fn run(name: &str, t_end: f64, max_steps: u64) {
    let mut sim = if let Some(n) = name.strip_prefix("dam-break@") {
        let n: usize = n.parse().expect("size");
        concrete_mps::cli::bench::sized_dam_break(n)
            .expect("scene")
            .1
    } else {
        Simulation::from_scene(&Scene::load(name).expect("scene")).expect("sim")
    };
    let (mut steps, mut ppe_it, mut visc_it) = (0u64, 0u64, 0u64);
    let mut h_it = Fnv(0xcbf2_9ce4_8422_2325);
    while sim.time() < t_end && steps < max_steps {
        sim.step().expect("step");
        let o = sim.observables();
        steps += 1;
        ppe_it += o.ppe_iterations as u64;
        visc_it += o.viscosity_iterations as u64;
        h_it.word(o.ppe_iterations as u64);
        h_it.word(o.viscosity_iterations as u64);
    }
    let mut ps = sim.fluid_particles();
    ps.sort_by_key(|p| p.id);
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    h.word(sim.time().to_bits());
    for p in &ps {
        h.word(p.id as u64);
        for v in p.position.iter().chain(&p.velocity) {
            h.word(v.to_bits());
        }
        h.word(p.pressure.to_bits());
    }
    println!(
        "{name} t={:.6} steps={steps} n={} ppe_it={ppe_it} visc_it={visc_it} it_hash={:016x} state_hash={:016x}",
        sim.time(),
        ps.len(),
        h_it.0,
        h.0
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let cases: Vec<(String, f64, u64)> = if args.is_empty() {
        vec![
            ("lflow".into(), 1.0, u64::MAX),
            ("dam-break".into(), 0.3, u64::MAX),
            ("channel-pour".into(), 0.5, u64::MAX),
            ("dam-break@10000".into(), f64::INFINITY, 40),
        ]
    } else {
        args.iter()
            .map(|a| {
                let (n, v) = a.split_once(':').expect("name:time or name:steps");
                if n.contains('@') {
                    (n.to_string(), f64::INFINITY, v.parse().expect("steps"))
                } else {
                    (n.to_string(), v.parse().expect("time"), u64::MAX)
                }
            })
            .collect()
    };
    for (name, t, steps) in cases {
        run(&name, t, steps);
    }
}
