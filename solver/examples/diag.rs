use concrete_mps::{Scene, Simulation};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let scene = Scene::load(&args[1]).unwrap();
    let t_end: f64 = args[2].parse().unwrap();
    let mut sim = Simulation::from_scene(&scene).unwrap();
    for k in 1..=10 {
        sim.advance_to(t_end * k as f64 / 10.0).unwrap();
        let ps = sim.fluid_particles();
        let l0 = scene.particle_spacing;
        let mut bins = vec![(0.0, 0usize); 60];
        let mut worst = ps[0];
        for p in &ps {
            let b = (p.position[1] / l0) as usize;
            if b < 60 {
                bins[b].0 += p.pressure;
                bins[b].1 += 1;
            }
            let s = (p.velocity[0].powi(2) + p.velocity[1].powi(2)).sqrt();
            let sw = (worst.velocity[0].powi(2) + worst.velocity[1].powi(2)).sqrt();
            if s > sw {
                worst = *p;
            }
        }
        print!("t={:.2} p(y): ", sim.time());
        for b in (0..60).step_by(5) {
            if bins[b].1 > 0 {
                print!("{:.0} ", bins[b].0 / bins[b].1 as f64);
            }
        }
        let walls = sim.wall_positions();
        let mut dmin = f64::INFINITY;
        for p in &ps {
            for w in &walls {
                let d = ((p.position[0] - w[0]).powi(2) + (p.position[1] - w[1]).powi(2)).sqrt();
                if d < dmin {
                    dmin = d;
                }
            }
        }
        println!("\n  min fluid-wall distance / l0 = {:.3}", dmin / l0);
        println!(
            "  worst at {:?} v={:?} p={:.0}",
            worst.position, worst.velocity, worst.pressure
        );
    }
}
