use concrete_mps::{Scene, Simulation};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = Scene::load(&args[1]).unwrap();
    let t: f64 = args[2].parse().unwrap();
    let mut sim = Simulation::from_scene(&scene).unwrap();
    sim.advance_to(t).unwrap();
    let mut ps = sim.fluid_particles();
    let sp =
        |p: &concrete_mps::ParticleState| (p.velocity[0].powi(2) + p.velocity[1].powi(2)).sqrt();
    ps.sort_by(|a, b| sp(b).total_cmp(&sp(a)));
    for p in ps.iter().take(15) {
        println!(
            "x={:.4} y={:.4} |v|={:.4} v=({:.4},{:.4}) p={:.1}",
            p.position[0] / scene.particle_spacing,
            p.position[1] / scene.particle_spacing,
            sp(p),
            p.velocity[0],
            p.velocity[1],
            p.pressure
        );
    }
}
