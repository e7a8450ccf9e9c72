//! Single-step kicks in a run that should be settling (issues 2 and 7: what
//! re-yields `lflow`'s deposit late in the run). Runs a scene with its stop
//! rule off on the threads of `RAYON_NUM_THREADS`; after FROM s, every step
//! whose kinetic energy is more than three times the step before's is a kick.
//! Prints the first KICKS of them (default 12) with the four particles whose
//! velocity changed most in that step: position, velocity change, pressure
//! before and after, how many fluid particles within re_n have p = 0 (the
//! free-surface rows of the PPE, and clipped ones) before and after, and the
//! unyielded flag before and after. Ends with the number of kicks and of
//! steps after FROM.
//!
//! `kick_probe SCENE FROM END [KICKS]`, e.g. `kick_probe lflow 20 27`. The
//! figures of docs/BENCH.md's twelfth session come from this driver. Exit 1
//! with the reason on a scene or step error, 2 on bad usage.
use concrete_mps::{ParticleState, Scene, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let num = |k: usize| args.get(k).and_then(|s| s.parse::<f64>().ok());
    let (Some(name), Some(from), Some(end)) = (args.get(1), num(2), num(3)) else {
        eprintln!("usage: kick_probe SCENE FROM END [KICKS]");
        std::process::exit(2);
    };
    let shown = num(4).map_or(12, |k| k.max(0.0) as usize);
    if let Err(e) = run(name, from, end, shown) {
        eprintln!("kick_probe: {e}");
        std::process::exit(1);
    }
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Fluid particles within `re` of `p` (itself excluded) with zero pressure.
fn zero_pressure_near(all: &[ParticleState], p: &ParticleState, re: f64) -> usize {
    all.iter()
        .filter(|q| q.id != p.id && q.pressure == 0.0 && dist(&q.position, &p.position) < re)
        .count()
}

fn run(name: &str, from: f64, end: f64, shown: usize) -> Result<(), String> {
    let mut scene = Scene::load(name).map_err(|e| e.to_string())?;
    scene.time.end_time = end;
    scene.time.stop_rule = false;
    let re_n = scene.solver.re_number_density * scene.particle_spacing;
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let mut before = sim.fluid_particles();
    let mut ke_before = sim.observables().kinetic_energy_j;
    let (mut kicks, mut steps) = (0usize, 0usize);
    while sim.time() < end {
        sim.step().map_err(|e| e.to_string())?;
        let o = sim.observables();
        let now = sim.fluid_particles();
        if sim.time() > from {
            steps += 1;
            if o.kinetic_energy_j > 3.0 * ke_before {
                kicks += 1;
                if kicks <= shown {
                    print_kick(
                        sim.time(),
                        ke_before,
                        o.kinetic_energy_j,
                        &before,
                        &now,
                        re_n,
                    );
                }
            }
        }
        ke_before = o.kinetic_energy_j;
        before = now;
    }
    println!("{kicks} kicks in {steps} steps after t = {from} s (kinetic energy more than 3x the step before)");
    Ok(())
}

fn print_kick(
    t: f64,
    ke_before: f64,
    ke: f64,
    before: &[ParticleState],
    now: &[ParticleState],
    re_n: f64,
) {
    println!("kick at t {t:.4} s: kinetic energy {ke_before:.3e} -> {ke:.3e} J");
    // the inlet may have added particles: pair them by id
    let mut moved: Vec<(f64, &ParticleState, &ParticleState)> = now
        .iter()
        .filter_map(|p| {
            let q = before.iter().find(|q| q.id == p.id)?;
            Some((dist(&p.velocity, &q.velocity), q, p))
        })
        .collect();
    moved.sort_by(|a, b| b.0.total_cmp(&a.0));
    for (dv, q, p) in moved.iter().take(4) {
        println!(
            "  id {} at ({:.4}, {:.4}) m: |dv| {dv:.3e} m/s, dv ({:+.3e}, {:+.3e}), p {:.1} -> {:.1} Pa, \
             p = 0 within re_n {} -> {}, unyielded {} -> {}",
            p.id,
            p.position[0],
            p.position[1],
            p.velocity[0] - q.velocity[0],
            p.velocity[1] - q.velocity[1],
            q.pressure,
            p.pressure,
            zero_pressure_near(before, q, re_n),
            zero_pressure_near(now, p, re_n),
            q.unyielded,
            p.unyielded
        );
    }
}
