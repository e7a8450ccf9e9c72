//! Heap bytes per particle of every solver buffer (issue 7: memory per
//! particle), after building a sized 2D dam break and a few steps, with the
//! VmRSS growth over the same span for comparison.
//!
//! `cargo run --release --example memory -- 100000 5` (particles, steps), or
//! a scene instead of the particle count (a built-in name or a TOML path,
//! e.g. `examples/scenes/lflow-3d.toml 5`: the 3D buffers).
use concrete_mps::cli::bench::{proc_status_bytes, sized_dam_break};
use concrete_mps::{Scene, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let what = args.first().map_or("20000", |a| a.as_str());
    let steps: usize = args.get(1).map_or(5, |a| a.parse().expect("steps"));
    let rss0 = proc_status_bytes("VmRSS").unwrap_or(0);
    let mut sim = match what.parse::<usize>() {
        Ok(n) => sized_dam_break(n).expect("scene").1,
        Err(_) => Simulation::from_scene(&Scene::load(what).expect("scene")).expect("simulation"),
    };
    for _ in 0..steps {
        sim.step().expect("step");
    }
    let rss1 = proc_status_bytes("VmRSS").unwrap_or(0);
    let total = sim.observables().particle_count + sim.wall_particle_count();
    let per = |b: usize| b as f64 / total as f64;
    let rows = sim.memory_breakdown();
    let mut sum = 0;
    for (name, b) in &rows {
        if !name.contains("(of the above)") {
            sum += b;
        }
        println!("{name:40} {:9.1} B/particle", per(*b));
    }
    println!(
        "{:40} {:9.1} B/particle",
        "sum (heap, by capacity)",
        per(sum)
    );
    println!(
        "{:40} {:9.1} B/particle  ({total} particles, {steps} steps)",
        "VmRSS growth",
        per((rss1.saturating_sub(rss0)) as usize)
    );
}
