//! Side by side, in one run: concrete-mps (MPS, semi-implicit) and salva2d (DFSPH)
//! on the same 2D Martin & Moyce dam break (a = 0.146 m column, height 2a, tank
//! 0.584 m), the same fluid particle count and the same simulated time (0.3 s).
//! Reports wall time of the stepping (setup excluded, front measurement excluded)
//! and the mean relative error of the front Z = z/a against Martin & Moyce at
//! T = t sqrt(2 g / a) in [1, 2.5].
//!
//! Usage: peer-salva [--sizes 800,10000] [--threads 1] [--salva-viscosity 0.5]
//! [--courant C] [--json FILE]
//!
//! `--salva-viscosity`: alpha of salva's `ArtificialViscosity` (0.5 as in its own
//! examples); `--courant`: our Courant number (the scene's 0.2 by default).
//! Build: cd benches/peer-salva && cargo run --release -- --sizes 800,10000

use std::time::Instant;

use concrete_mps::{Scene, Simulation};
use nalgebra::Vector2;
use salva2d::kernel::CubicSplineKernel;
use salva2d::object::interaction_groups::InteractionGroups;
use salva2d::object::{Boundary, Fluid};
use salva2d::solver::{ArtificialViscosity, DFSPHSolver};
use salva2d::LiquidWorld;
use serde_json::{json, Value};

const A: f64 = 0.146;
const TANK: f64 = 0.584;
const TANK_H: f64 = 0.5;
const G: f64 = 9.81;
const END: f64 = 0.3;
/// Martin & Moyce (1952), 2D column, as in the issue: (T, Z).
const MM: [(f64, f64); 8] = [
    (1.19, 1.44),
    (1.43, 1.67),
    (1.63, 1.89),
    (1.82, 2.11),
    (1.97, 2.33),
    (2.20, 2.56),
    (2.32, 2.78),
    (2.50, 3.00),
];

/// The table's points before T = 1 (outside the error's range): where the
/// experiment's gate opening slows its front (physics.md 5).
const MM_EARLY: [(f64, f64); 2] = [(0.41, 1.11), (0.84, 1.23)];

fn t_scale() -> f64 {
    (2.0 * G / A).sqrt()
}

/// Linear interpolation of Z at T in a (T, Z) series sorted by T.
fn interp(series: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = series.iter().position(|p| p.0 >= t)?;
    if k == 0 {
        return Some(series[0].1);
    }
    let (t0, z0) = series[k - 1];
    let (t1, z1) = series[k];
    let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 0.0 };
    Some(z0 + w * (z1 - z0))
}

/// Mean relative front error over the table and the per-point values.
fn front_error(series: &[(f64, f64)]) -> (f64, Vec<Value>) {
    let mut sum = 0.0;
    let mut n = 0;
    let mut rows = Vec::new();
    for (t, z) in MM {
        if let Some(zs) = interp(series, t) {
            sum += (zs - z).abs() / z;
            n += 1;
            rows.push(json!({"T": t, "Z_exp": z, "Z_sim": zs}));
        }
    }
    (if n > 0 { sum / n as f64 } else { f64::NAN }, rows)
}

fn spacing_for(fluid_particles: usize) -> f64 {
    (A * 2.0 * A / fluid_particles as f64).sqrt()
}

struct Outcome {
    fluid: usize,
    boundary: usize,
    spacing: f64,
    wall_s: f64,
    steps: u64,
    substeps: u64,
    series: Vec<(f64, f64)>,
    /// Our front measured by salva's front rule (`salva_front`).
    peer_measure: Option<Vec<(f64, f64)>>,
}

fn run_ours(spacing: f64, courant: Option<f64>) -> Result<Outcome, String> {
    let mut scene = Scene::builtin("dam-break").ok_or("no dam-break scene")?;
    scene.particle_spacing = spacing;
    if let Some(c) = courant {
        scene.time.courant = c;
    }
    scene.time.end_time = END;
    scene.validate().map_err(|e| e.to_string())?;
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let ts = t_scale();
    let mut series = vec![(0.0, sim.observables().flow_distance_m / A)];
    let mut wall = 0.0;
    let mut steps = 0;
    // our particles measured by the front rule used for salva (outside the timing)
    let mut peer_measure = vec![(0.0, 1.0)];
    let (mut particles, mut pos) = (Vec::new(), Vec::new());
    while sim.time() < END - 1e-12 {
        let t0 = Instant::now();
        sim.step().map_err(|e| e.to_string())?;
        wall += t0.elapsed().as_secs_f64();
        steps += 1;
        let o = sim.observables();
        series.push((o.time_s * ts, o.flow_distance_m / A));
        // positions only: water's shear rates would be measured for nothing
        sim.fill_fluid_particles_without_shear_rates(&mut particles);
        pos.clear();
        pos.extend(
            particles
                .iter()
                .map(|p| Vector2::new(p.position[0] as f32, p.position[1] as f32)),
        );
        // the flow distance never falls; neither does this
        let last = peer_measure.last().map_or(1.0, |s| s.1);
        let z = salva_front(&pos, spacing) / A;
        peer_measure.push((o.time_s * ts, z.max(last)));
    }
    Ok(Outcome {
        fluid: sim.observables().particle_count,
        boundary: sim.wall_particle_count(),
        spacing,
        wall_s: wall,
        steps,
        substeps: steps,
        series,
        peer_measure: Some(peer_measure),
    })
}

/// Front of the main body: the largest x of a fluid particle with at least 3
/// others within 1.5 l (isolated splashes excluded), plus half a spacing.
fn salva_front(pos: &[Vector2<f32>], l: f64) -> f64 {
    if pos.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
        return f64::NAN;
    }
    let r2 = (1.5 * l) as f32 * (1.5 * l) as f32;
    let mut idx: Vec<usize> = (0..pos.len()).collect();
    idx.sort_by(|&a, &b| pos[b].x.total_cmp(&pos[a].x));
    for &i in &idx {
        let p = pos[i];
        let near = pos
            .iter()
            .filter(|q| (p - **q).norm_squared() <= r2)
            .count()
            .saturating_sub(1);
        if near >= 3 {
            return p.x as f64 + 0.5 * l;
        }
    }
    0.0
}

fn run_salva(spacing: f64, viscosity: f32) -> Outcome {
    let l = spacing as f32;
    let r = l / 2.0;
    // salva's own examples: DFSPH, smoothing factor 2 (kernel radius 4 r = 2 l),
    // artificial viscosity (0.5 in its examples) on the fluid.
    let mut world = LiquidWorld::new(
        DFSPHSolver::<CubicSplineKernel, CubicSplineKernel>::new(),
        r,
        2.0,
        1.0,
    );
    let nx = (A / spacing).round() as usize;
    let ny = (2.0 * A / spacing).round() as usize;
    let mut pts = Vec::with_capacity(nx * ny);
    for i in 0..nx {
        for j in 0..ny {
            pts.push(Vector2::new((i as f32 + 0.5) * l, (j as f32 + 0.5) * l));
        }
    }
    let mut fluid = Fluid::new(pts, r, 1000.0, InteractionGroups::default());
    fluid
        .nonpressure_forces
        .push(Box::new(ArtificialViscosity::new(viscosity, 0.0)));
    let fluid = world.add_fluid(fluid);
    // three layers of boundary particles outside the tank (floor, left and right walls)
    let layers = 3;
    let mut b = Vec::new();
    let nxt = (TANK / spacing).round() as i64;
    let nyt = (TANK_H / spacing).round() as i64;
    for k in 0..layers {
        let off = (k as f32 + 0.5) * l;
        for i in -(layers as i64)..nxt + layers as i64 {
            b.push(Vector2::new((i as f32 + 0.5) * l, -off));
        }
        for j in 0..nyt {
            let y = (j as f32 + 0.5) * l;
            b.push(Vector2::new(-off, y));
            b.push(Vector2::new(TANK as f32 + off, y));
        }
    }
    let nb = b.len();
    let _ = world.add_boundary(Boundary::new(b, InteractionGroups::default()));
    let gravity = Vector2::new(0.0f32, -G as f32);
    // salva's adaptive CFL sub-stepping is not active in 0.11 (one sub-step per
    // call was observed), so the frame is the step: 1 ms at the default spacing,
    // scaled with the spacing (same Courant number; 1 ms at l = 0.002 blows up).
    let frame = (1e-3 * spacing / 0.0073).min(1e-3) as f32;
    let ts = t_scale();
    // Z = z / a = 1 at T = 0: the front starts at the column face
    let mut series = vec![(0.0, 1.0)];
    let mut t = 0.0f64;
    let mut wall = 0.0;
    let mut steps = 0;
    let mut substeps = 0u64;
    while t < END - 1e-9 {
        let t0 = Instant::now();
        world.step(frame, &gravity);
        wall += t0.elapsed().as_secs_f64();
        steps += 1;
        substeps += world.counters.nsubsteps as u64;
        t += frame as f64;
        let f = &world.fluids()[fluid];
        series.push((t * ts, salva_front(&f.positions, spacing) / A));
    }
    Outcome {
        fluid: nx * ny,
        boundary: nb,
        spacing,
        wall_s: wall,
        steps,
        substeps,
        series,
        peer_measure: None,
    }
}

fn loadavg() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(f64::NAN)
}

fn describe(o: &Outcome, load: (f64, f64), steps_name: &str) -> Value {
    let (err, rows) = front_error(&o.series);
    let peer_err = o.peer_measure.as_ref().map(|s| front_error(s).0);
    let early: Vec<Value> = MM_EARLY
        .iter()
        .map(|&(t, z)| json!({"T": t, "Z_exp": z, "Z_sim": interp(&o.series, t)}))
        .collect();
    json!({
        "front_before_t_1": early,
        "front_mean_relative_error_by_salva_front_rule": peer_err,
        "spacing_m": o.spacing,
        "fluid_particles": o.fluid,
        "boundary_particles": o.boundary,
        "simulated_s": END,
        "wall_s": o.wall_s,
        steps_name: o.steps,
        "solver_steps": o.substeps,
        "wall_per_solver_step_s": o.wall_s / o.substeps.max(1) as f64,
        "front_mean_relative_error": err,
        "front": rows,
        "loadavg_before": load.0,
        "loadavg_after": load.1,
    })
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
    };
    let sizes: Vec<usize> = get("--sizes")
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_else(|| vec![800, 10_000]);
    let threads: usize = get("--threads").and_then(|s| s.parse().ok()).unwrap_or(1);
    let salva_viscosity: f32 = match get("--salva-viscosity") {
        Some(s) => s
            .parse()
            .map_err(|_| format!("--salva-viscosity: not a number: {s}"))?,
        None => 0.5,
    };
    let courant: Option<f64> = match get("--courant") {
        Some(s) => Some(
            s.parse()
                .map_err(|_| format!("--courant: not a number: {s}"))?,
        ),
        None => None,
    };
    let pool = rayon_pool(threads)?;
    let mut out = Vec::new();
    println!("| fluid particles | solver | boundary particles | solver steps | wall (s) | wall/step (ms) | front error | load 1 min |");
    println!("|---|---|---|---|---|---|---|---|");
    for n in sizes {
        let l = spacing_for(n);
        let la = loadavg();
        let ours = pool.install(|| run_ours(l, courant))?;
        let lb = loadavg();
        let salva = run_salva(l, salva_viscosity);
        let lc = loadavg();
        let o = describe(&ours, (la, lb), "steps");
        let s = describe(&salva, (lb, lc), "frames");
        for (name, v, oc) in [("concrete-mps", &o, &ours), ("salva2d DFSPH", &s, &salva)] {
            println!(
                "| {} | {} | {} | {} | {:.3} | {:.3} | {:.1} % | {:.2} → {:.2} |",
                oc.fluid,
                name,
                oc.boundary,
                oc.substeps,
                oc.wall_s,
                1e3 * oc.wall_s / oc.substeps.max(1) as f64,
                100.0 * v["front_mean_relative_error"].as_f64().unwrap_or(f64::NAN),
                v["loadavg_before"].as_f64().unwrap_or(f64::NAN),
                v["loadavg_after"].as_f64().unwrap_or(f64::NAN),
            );
        }
        out.push(json!({
            "target_fluid_particles": n,
            "concrete_mps": o,
            "salva2d": s,
            "wall_ratio_salva_over_ours": salva.wall_s / ours.wall_s,
        }));
    }
    let report = json!({
        "case": "Martin & Moyce dam break, a = 0.146 m, column a x 2a, tank 0.584 m, 0.3 s",
        "concrete_mps_threads": threads,
        "salva2d_artificial_viscosity": salva_viscosity,
        "concrete_mps_courant": courant,
        "salva2d": "0.11, DFSPH (default kernels), smoothing factor 2, ArtificialViscosity(alpha, 0), 3 layers of boundary particles, one step per call (its CFL sub-stepping is disabled in 0.11: TimestepManager::compute_substep returns the whole step) of 1 ms x spacing / 0.0073 m, single-threaded (no `parallel` feature), f32",
        "front_salva": "max x of fluid particles with >= 3 others within 1.5 l, + l/2",
        "front_ours": "observables().flow_distance_m",
        "runs": out,
    });
    if let Some(p) = get("--json") {
        std::fs::write(
            p,
            serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?,
        )
        .map_err(|e| format!("cannot write {p}: {e}"))?;
    }
    Ok(())
}

fn rayon_pool(n: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map_err(|e| e.to_string())
}
