//! Diagnostic: step a scene to a given step count, then print per step the
//! fastest particle, the largest pressure, the closest pair near it and the
//! solver statistics.
//!
//! `blowup_probe SCENE FROM TO`, SCENE a built-in name, a TOML path, or
//! `mirrored-slump:L0[:C]` (the `validate slump-arrest` column at spacing L0,
//! particle shifting C):
//! `cargo run --release -p concrete-mps --example blowup_probe -- mirrored-slump:0.005:0 212 227`
//! shows the blow-up that `hard_cases::mirrored_slump_at_5_mm_stays_finite`
//! guards against (shifting off).
//!
//! `blowup_probe SCENE FROM TO ID` follows particle ID instead: per step its
//! position, velocity and pressure and the largest fluid speed. The
//! hydrostatic surface hop of the issue 2 note:
//! `blowup_probe hyd12.toml 1250 1420 1714` (hydrostatic.toml at
//! `particle_spacing = 0.012`): a top-row particle rises 0.6 l0 and falls back
//! to the row below within 0.2 s at up to 0.23 m/s.
use concrete_mps::{Scene, Simulation};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: blowup_probe SCENE FROM TO [ID]");
        std::process::exit(2);
    }
    let scene = match args[1].strip_prefix("mirrored-slump:") {
        Some(rest) => {
            let mut s = concrete_mps::validate::slump::symmetric_slump().unwrap();
            let mut parts = rest.split(':');
            s.particle_spacing = parts.next().unwrap().parse().expect("spacing in m");
            if let Some(c) = parts.next() {
                s.solver.particle_shifting = c.parse().expect("shifting coefficient");
            }
            s
        }
        None => Scene::load(&args[1]).unwrap(),
    };
    let from: u64 = args[2].parse().unwrap();
    let to: u64 = args[3].parse().unwrap();
    let mut sim = Simulation::from_scene(&scene).unwrap();
    while sim.observables().steps < from {
        sim.step().unwrap();
    }
    if let Some(id) = args.get(4) {
        track(&mut sim, to, id.parse().expect("particle id"));
        return;
    }
    while sim.observables().steps < to {
        sim.step().unwrap();
        let o = sim.observables();
        let ps = sim.fluid_particles();
        let fast = ps
            .iter()
            .max_by(|a, b| {
                let sa: f64 = a.velocity.iter().map(|v| v * v).sum();
                let sb: f64 = b.velocity.iter().map(|v| v * v).sum();
                sa.partial_cmp(&sb).unwrap()
            })
            .unwrap();
        let pmax = ps.iter().map(|p| p.pressure).fold(0.0, f64::max);
        let ppos = ps
            .iter()
            .max_by(|a, b| a.pressure.partial_cmp(&b.pressure).unwrap())
            .unwrap();
        // closest fluid pair near the pressure peak
        let near: Vec<_> = ps
            .iter()
            .filter(|p| {
                (p.position[0] - ppos.position[0]).abs() < 0.03
                    && (p.position[1] - ppos.position[1]).abs() < 0.03
            })
            .collect();
        let mut dmin = f64::INFINITY;
        let mut pair = None;
        for a in &near {
            for b in &near {
                if a.id < b.id {
                    let d = ((a.position[0] - b.position[0]).powi(2)
                        + (a.position[1] - b.position[1]).powi(2))
                    .sqrt();
                    if d < dmin {
                        dmin = d;
                        pair = Some((*a, *b));
                    }
                }
            }
        }
        if let Some((a, b)) = pair {
            println!(
                "  pair {} ({:.4},{:.4}) v ({:.3},{:.3}) p {:.0} gdot {:.2} | {} ({:.4},{:.4}) v ({:.3},{:.3}) p {:.0} gdot {:.2}",
                a.id, a.position[0], a.position[1], a.velocity[0], a.velocity[1], a.pressure, a.shear_rate,
                b.id, b.position[0], b.position[1], b.velocity[0], b.velocity[1], b.pressure, b.shear_rate
            );
        }
        let l0 = scene.particle_spacing;
        println!(
            "  closest pair near the peak {:.3} l0; peak particle vel ({:.3},{:.3})",
            dmin / l0,
            ppos.velocity[0],
            ppos.velocity[1]
        );
        println!(
            "step {} t {:.5} dt {:.2e} vmax {:.3} at ({:.4},{:.4}) id {} | pmax {:.0} at ({:.4},{:.4}) | ppe {} conv {} visc {}",
            o.steps, o.time_s, o.dt_s, o.max_speed_m_s, fast.position[0], fast.position[1], fast.id,
            pmax, ppos.position[0], ppos.position[1], o.ppe_iterations, o.ppe_converged, o.viscosity_iterations
        );
    }
}

/// Per step until step `to`: particle `id` and the largest fluid speed.
fn track(sim: &mut Simulation, to: u64, id: u32) {
    while sim.observables().steps < to {
        sim.step().unwrap();
        let ps = sim.fluid_particles();
        let Some(p) = ps.iter().find(|p| p.id == id) else {
            eprintln!("no fluid particle {id}");
            return;
        };
        let vmax = ps
            .iter()
            .map(|p| p.velocity.iter().map(|v| v * v).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        println!(
            "{} t {:.4} y {:.5} x {:.5} vx {:.4} vy {:.4} p {:.1} | vmax {:.3}",
            sim.observables().steps,
            sim.time(),
            p.position[1],
            p.position[0],
            p.velocity[0],
            p.velocity[1],
            p.pressure,
            vmax
        );
    }
}
