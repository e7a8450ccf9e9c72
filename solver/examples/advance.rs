//! Advance a scene in fixed communication steps (as the FMU and the node do) and
//! print the observables: `cargo run --release -p concrete-mps --example advance -- SCENE T_END DT_COMM`.
use concrete_mps::{Scene, Simulation};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let scene = Scene::load(a.get(1).map(|s| s.as_str()).unwrap_or("hydrostatic")).unwrap();
    let t_end: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let h: f64 = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.05);
    let mut sim = Simulation::from_scene(&scene).unwrap();
    let mut k = 0;
    while sim.time() < t_end - 1e-12 {
        k += 1;
        sim.advance_to(k as f64 * h).unwrap();
        let o = sim.observables();
        if k % ((0.5 / h).round().max(1.0) as usize) == 0 {
            println!(
                "t={:.3} n={} esc={} vmax={:.3} flow={:.3}",
                o.time_s, o.particle_count, o.escaped_particles, o.max_speed_m_s, o.flow_distance_m
            );
        }
    }
}
