//! Where a Bingham run is still yielded (issues 2 and 7: `lflow`'s stop rule,
//! at least 90 % of the particles unyielded, fires at 27-31 s against the
//! seed's about 6 s). Runs a scene on the threads of `RAYON_NUM_THREADS` and at
//! each of TIMES prints, for the yielded particles (the flag the stop rule
//! counts): how many lie before and after the scene's observation origin (for
//! `lflow` the gate: the column and the trough), how far they lie from the
//! nearest wall particle (in rows of l0) and whether they are in the free
//! surface (fewer than 3/4 of the neighbours of a lattice within 1.5 l0), and
//! their shear rates against the critical rate `pi_c = beta tau_y / eta`
//! (the bi-viscous law's switch, physics.md 1). Also the speeds, and the
//! same shear-rate bins for the unyielded particles.
//!
//! `yield_map SCENE TIMES`, e.g. `yield_map lflow 2,6,10,20,30`. The table of
//! docs/BENCH.md's twelfth session comes from this driver. Exit 1 with the
//! reason on a scene or step error, 2 on bad usage.
use concrete_mps::{ParticleState, Scene, Simulation};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let times: Option<Vec<f64>> = args
        .get(2)
        .map(|s| s.split(',').map(|t| t.trim().parse::<f64>().ok()).collect())
        .and_then(|v: Vec<Option<f64>>| v.into_iter().collect());
    let (Some(name), Some(times)) = (args.get(1), times) else {
        eprintln!("usage: yield_map SCENE TIMES (comma-separated seconds)");
        std::process::exit(2);
    };
    if let Err(e) = run(name, &times) {
        eprintln!("yield_map: {e}");
        std::process::exit(1);
    }
}

/// Shear-rate bins in units of pi_c: below 0.5, 0.5-1, 1-2, 2-5, above 5.
const BINS: [f64; 4] = [0.5, 1.0, 2.0, 5.0];

fn bin_of(ratio: f64) -> usize {
    BINS.iter().position(|&b| ratio < b).unwrap_or(BINS.len())
}

fn run(name: &str, times: &[f64]) -> Result<(), String> {
    let mut scene = Scene::load(name).map_err(|e| e.to_string())?;
    let end = times.iter().copied().fold(0.0, f64::max);
    scene.time.end_time = scene.time.end_time.max(end);
    let l0 = scene.particle_spacing;
    let m = &scene.material;
    let pi_c = m.beta * m.yield_stress / m.plastic_viscosity;
    if pi_c.is_nan() || pi_c <= 0.0 {
        return Err("the material has no critical shear rate (a yield stress is needed)".into());
    }
    let axis = scene.observe.axis;
    let origin = scene.observe.origin;
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let walls = sim.wall_positions();
    println!(
        "{name}: l0 {:.4} m, pi_c {pi_c:.4} 1/s, split at x[{axis}] = {origin} m; \
         rows = distance to the nearest wall particle / l0, rounded",
        l0
    );
    for &t in times {
        sim.advance_to(t).map_err(|e| e.to_string())?;
        if sim.observables().stopped {
            println!("(the stop rule fired at {:.3} s)", sim.time());
        }
        report(
            &sim.fluid_particles(),
            &walls,
            l0,
            pi_c,
            axis,
            origin,
            sim.time(),
        );
        if sim.observables().stopped {
            break;
        }
    }
    Ok(())
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn report(
    fluid: &[ParticleState],
    walls: &[[f64; 3]],
    l0: f64,
    pi_c: f64,
    axis: usize,
    origin: f64,
    t: f64,
) {
    let n = fluid.len();
    // neighbours of a square lattice within 1.5 l0: 8
    let surface: Vec<bool> = fluid
        .iter()
        .map(|p| {
            let c = fluid
                .iter()
                .filter(|q| q.id != p.id && dist(&q.position, &p.position) < 1.5 * l0)
                .count();
            let w = walls
                .iter()
                .filter(|q| dist(q, &p.position) < 1.5 * l0)
                .count();
            c + w < 6
        })
        .collect();
    let rows: Vec<usize> = fluid
        .iter()
        .map(|p| {
            let d = walls
                .iter()
                .map(|q| dist(q, &p.position))
                .fold(f64::INFINITY, f64::min);
            (d / l0).round().clamp(0.0, 9.0) as usize
        })
        .collect();
    let yielded: Vec<usize> = (0..n).filter(|&i| !fluid[i].unyielded).collect();
    let before = yielded
        .iter()
        .filter(|&&i| fluid[i].position[axis] < origin)
        .count();
    let on_surface = yielded.iter().filter(|&&i| surface[i]).count();
    let mut by_row = [0usize; 10];
    for &i in &yielded {
        by_row[rows[i]] += 1;
    }
    let mut all_row = [0usize; 10];
    for &r in &rows {
        all_row[r] += 1;
    }
    let bins = |sel: &mut dyn Iterator<Item = usize>| {
        let mut b = [0usize; BINS.len() + 1];
        for i in sel {
            b[bin_of(fluid[i].shear_rate / pi_c)] += 1;
        }
        b
    };
    let yb = bins(&mut yielded.iter().copied());
    let ub = bins(&mut (0..n).filter(|&i| fluid[i].unyielded));
    let speed = |i: usize| {
        let v = fluid[i].velocity;
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    };
    let (mut vsum, mut vmax) = (0.0, 0.0f64);
    for &i in &yielded {
        vsum += speed(i);
        vmax = vmax.max(speed(i));
    }
    let vall = (0..n).map(speed).fold(0.0f64, f64::max);
    println!(
        "t {t:.2} s: {n} fluid, yielded {} ({:.1} %): before the split {before}, after {}; \
         in the free surface {on_surface}",
        yielded.len(),
        100.0 * yielded.len() as f64 / n.max(1) as f64,
        yielded.len() - before
    );
    let row_text: Vec<String> = (0..10)
        .filter(|&r| all_row[r] > 0)
        .map(|r| format!("{r}: {}/{}", by_row[r], all_row[r]))
        .collect();
    println!("  yielded/all by wall row: {}", row_text.join(", "));
    println!("  shear rate / pi_c in <0.5, 0.5-1, 1-2, 2-5, >5: yielded {yb:?}, unyielded {ub:?}");
    println!(
        "  speed: yielded mean {:.2e} max {vmax:.2e} m/s; all particles max {vall:.2e} m/s",
        if yielded.is_empty() {
            0.0
        } else {
            vsum / yielded.len() as f64
        }
    );
}
