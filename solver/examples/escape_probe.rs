//! Where escaped particles went (issue 6: a splash over a wall, or a leak
//! through it): runs a scene and prints, for every fluid particle that leaves
//! the domain, its last positions and velocities, with the count of steps the
//! wall guard turned back so far (`solid_cells`).
//!
//! `cargo run --release --example escape_probe -- SCENE END_TIME [HISTORY]`
use std::collections::HashMap;

use concrete_mps::{Scene, Simulation};

/// Time, position and velocity of one particle after a step.
type Sample = (f64, [f64; 3], [f64; 3]);

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(name), Some(end)) = (args.get(1), args.get(2).and_then(|s| s.parse::<f64>().ok()))
    else {
        eprintln!("usage: escape_probe SCENE END_TIME [HISTORY]");
        std::process::exit(2);
    };
    let keep: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(8);
    let scene = match Scene::load(name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let mut sim = match Simulation::from_scene(&scene) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let mut history: HashMap<u32, Vec<Sample>> = HashMap::new();
    let mut escaped = sim.observables().escaped_particles;
    while sim.time() < end {
        if let Err(e) = sim.step() {
            eprintln!("t = {}: {e}", sim.time());
            std::process::exit(1);
        }
        let now = sim.fluid_particles();
        let o = sim.observables();
        if o.escaped_particles > escaped {
            let alive: std::collections::HashSet<u32> = now.iter().map(|p| p.id).collect();
            let mut lost: Vec<u32> = history
                .keys()
                .copied()
                .filter(|id| !alive.contains(id))
                .collect();
            lost.sort_unstable();
            for id in lost {
                println!(
                    "t = {:.4} s: particle {id} left the domain ({} steps turned back at walls so far)",
                    sim.time(),
                    o.blocked_wall_crossings
                );
                for (t, x, v) in history.remove(&id).unwrap_or_default() {
                    println!(
                        "    t = {t:.4} s  x = ({:.4}, {:.4}, {:.4}) m  v = ({:.3}, {:.3}, {:.3}) m/s",
                        x[0], x[1], x[2], v[0], v[1], v[2]
                    );
                }
            }
        }
        escaped = o.escaped_particles;
        for p in &now {
            let h = history.entry(p.id).or_default();
            if h.len() == keep {
                h.remove(0);
            }
            h.push((sim.time(), p.position, p.velocity));
        }
    }
    let o = sim.observables();
    println!(
        "end t = {:.4} s: {} escaped, {} steps turned back at walls",
        sim.time(),
        o.escaped_particles,
        o.blocked_wall_crossings
    );
}
