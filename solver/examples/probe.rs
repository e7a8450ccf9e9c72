use concrete_mps::{Scene, Simulation};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map(|s| s.as_str()).unwrap_or("lflow");
    let t_end: f64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2.0);
    let scene = Scene::load(name).unwrap();
    let mut sim = Simulation::from_scene(&scene).unwrap();
    let t0 = std::time::Instant::now();
    let mut next = 0.0;
    while sim.time() < t_end {
        if let Err(e) = sim.step() {
            println!("ERR {e}");
            break;
        }
        let o = sim.observables();
        if o.time_s >= next {
            next += std::env::var("PSTEP")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(t_end / 20.0);
            println!("t={:.3} steps={} dt={:.2e} flow={:.4} front={:.4} unyielded={:.3} vmax={:.3} ke={:.3e} n={} esc={} ppe={} conv={} visc={} poured={:.5}", o.time_s, o.steps, o.dt_s, o.flow_distance_m, o.front_position_m, o.unyielded_fraction, o.max_speed_m_s, o.kinetic_energy_j, o.particle_count, o.escaped_particles, o.ppe_iterations, o.ppe_converged, o.viscosity_iterations, o.poured_volume_m3);
        }
        if scene.time.stop_rule && o.stopped {
            println!("STOP at {:?}", o.stop_time_s);
            break;
        }
    }
    println!(
        "wall {:.3}s walls={} phases(last)={:?}",
        t0.elapsed().as_secs_f64(),
        sim.wall_particle_count(),
        sim.phase_times()
    );
}
