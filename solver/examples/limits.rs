//! Limits of the solver on hard inputs (issue 6): sweeps of the bi-viscosity
//! factor beta, the plastic viscosity and a fixed time step on reduced scenes,
//! one line per run with what came out.
//!
//! ```text
//! cargo run --release -p concrete-mps --example limits            # all sweeps
//! cargo run --release -p concrete-mps --example limits -- beta    # one sweep: beta | eta | dt | courant
//! ```
//!
//! A run "works" when it reaches its end time without an error, every particle
//! and observable is finite, nothing escaped, the last PPE solve converged, the
//! viscous solve stayed under its 2000-iteration cap, and the largest speed stays
//! below a physical bound (free fall from the scene's height, times 2 or 3).

use std::time::Instant;

use concrete_mps::{Scene, Simulation};

struct Outcome {
    ok: bool,
    why: String,
    flow: f64,
    vmax_peak: f64,
    visc_iter_peak: usize,
    ppe_iter_peak: usize,
    steps: u64,
    wall: f64,
}

fn run(scene: &Scene, t_end: f64, v_bound: f64) -> Outcome {
    let t0 = Instant::now();
    let mut out = Outcome {
        ok: true,
        why: String::new(),
        flow: 0.0,
        vmax_peak: 0.0,
        visc_iter_peak: 0,
        ppe_iter_peak: 0,
        steps: 0,
        wall: 0.0,
    };
    let mut first_escape = None;
    let mut sim = match Simulation::from_scene(scene) {
        Ok(s) => s,
        Err(e) => {
            out.ok = false;
            out.why = format!("refused: {e}");
            return out;
        }
    };
    while sim.time() < t_end {
        if let Err(e) = sim.step() {
            out.ok = false;
            out.why = format!("error at t = {:.4}: {e}", sim.time());
            break;
        }
        let o = sim.observables();
        out.vmax_peak = out.vmax_peak.max(o.max_speed_m_s);
        out.visc_iter_peak = out.visc_iter_peak.max(o.viscosity_iterations);
        out.ppe_iter_peak = out.ppe_iter_peak.max(o.ppe_iterations);
        if !o.ppe_converged {
            out.ok = false;
            out.why = format!("PPE not converged at t = {:.4}", o.time_s);
            break;
        }
        if o.viscosity_iterations >= 2000 {
            out.ok = false;
            out.why = format!("viscous solve hit its cap at t = {:.4}", o.time_s);
            break;
        }
        if o.escaped_particles > 0 && first_escape.is_none() {
            first_escape = Some(o.time_s);
        }
        if o.max_speed_m_s.is_nan() || o.max_speed_m_s >= v_bound {
            out.ok = false;
            out.why = format!(
                "speed {:.3e} m/s > bound {v_bound:.2} at t = {:.4}",
                o.max_speed_m_s, o.time_s
            );
            break;
        }
        if t0.elapsed().as_secs_f64() > 60.0 {
            out.ok = false;
            out.why = format!("wall-clock cap (60 s) at t = {:.4}", o.time_s);
            break;
        }
    }
    let finite = sim.fluid_particles().iter().all(|p| {
        p.position
            .iter()
            .chain(p.velocity.iter())
            .chain(std::iter::once(&p.pressure))
            .all(|v| v.is_finite())
    });
    if !finite && out.ok {
        out.ok = false;
        out.why = "non-finite particle".into();
    }
    let o = sim.observables();
    if let Some(t) = first_escape {
        if out.ok {
            out.ok = false;
            out.why = format!("{} escaped (first at t = {t:.4})", o.escaped_particles);
        } else {
            out.why += &format!("; {} escaped (first at t = {t:.4})", o.escaped_particles);
        }
    }
    out.flow = o.flow_distance_m;
    out.steps = o.steps;
    out.wall = t0.elapsed().as_secs_f64();
    out
}

fn print(label: &str, o: &Outcome) {
    println!(
        "{label:<34} {:<5} flow {:>6.3} m  vmax {:>9.3e} m/s  visc it {:>4}  ppe it {:>4}  {:>6} steps {:>6.2} s  {}",
        if o.ok { "ok" } else { "FAIL" },
        o.flow,
        o.vmax_peak,
        o.visc_iter_peak,
        o.ppe_iter_peak,
        o.steps,
        o.wall,
        o.why
    );
}

fn lflow(l0: f64) -> Scene {
    let mut s = Scene::load("lflow").expect("lflow");
    s.particle_spacing = l0;
    s.time.stop_rule = false;
    s.observe.tracers.clear();
    s
}

fn water_dam_break(l0: f64) -> Scene {
    let mut s = Scene::load("dam-break").expect("dam-break");
    s.particle_spacing = l0;
    s
}

fn rest_layer() -> Scene {
    Scene::load(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../examples/scenes/hard/rest-layer.toml"
    ))
    .expect("rest-layer.toml")
}

/// Bound on speeds: free fall from the scene's height (lflow column 0.3 m, dam 0.292 m),
/// x 2 for the L-flow, x 3 for the dam break (the jet at the far wall runs faster).
const V_LFLOW: f64 = 2.0 * 2.43;
const V_DAM: f64 = 3.0 * 2.39;

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "all".into());
    let l0 = 1.0 / 60.0;
    println!("lflow at l0 = 1/60 m (108 fluid particles) for 1 s unless stated; adaptive step, Courant 0.2, max_dt 2e-3");
    if which == "all" || which == "beta" {
        println!("-- beta (plug viscosity = eta (1 + 1/beta)), eta = 50 Pa s, tau_y = 125 Pa");
        for beta in [2e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9] {
            let mut s = lflow(l0);
            s.material.beta = beta;
            print(
                &format!("beta {beta:.0e} (ratio {:.0e})", 1.0 + 1.0 / beta),
                &run(&s, 1.0, V_LFLOW),
            );
        }
        println!("-- beta on a layer at rest (examples/scenes/hard/rest-layer.toml, ~75 % unyielded), 2 s");
        for beta in [2e-2, 1e-4, 1e-6, 1e-9] {
            let mut s = rest_layer();
            s.material.beta = beta;
            print(&format!("rest layer beta {beta:.0e}"), &run(&s, 2.0, 0.1));
        }
    }
    if which == "all" || which == "eta" {
        println!("-- plastic viscosity, beta = 0.02, tau_y = 125 Pa");
        for eta in [50.0, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8] {
            let mut s = lflow(l0);
            s.material.plastic_viscosity = eta;
            print(&format!("eta {eta:.0e} Pa s"), &run(&s, 1.0, V_LFLOW));
        }
        println!("-- plastic viscosity with beta = 1e-4 (plug 1e4 x eta)");
        for eta in [1e3, 1e4, 1e5] {
            let mut s = lflow(l0);
            s.material.plastic_viscosity = eta;
            s.material.beta = 1e-4;
            print(
                &format!("eta {eta:.0e} Pa s, beta 1e-4"),
                &run(&s, 1.0, V_LFLOW),
            );
        }
    }
    if which == "all" || which == "dt" {
        println!("-- fixed time step, lflow (125 Pa, 50 Pa s), 1 s");
        for dt in [1e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2, 2e-2] {
            let mut s = lflow(l0);
            s.time.dt = Some(dt);
            print(&format!("lflow dt {dt:.0e} s"), &run(&s, 1.0, V_LFLOW));
        }
        println!("-- fixed time step, water dam break at l0 = a/8 = 18.25 mm, 0.4 s");
        for dt in [1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3] {
            let mut s = water_dam_break(0.146 / 8.0);
            s.time.dt = Some(dt);
            print(&format!("dam break dt {dt:.0e} s"), &run(&s, 0.4, V_DAM));
        }
    }
    if which == "all" || which == "courant" {
        println!("-- Courant number (adaptive step), water dam break at l0 = a/8, 1.2 s (past the run-up)");
        for c in [0.05, 0.1, 0.2, 0.3, 0.5, 1.0] {
            let mut s = water_dam_break(0.146 / 8.0);
            s.time.courant = c;
            print(&format!("dam break courant {c}"), &run(&s, 1.2, V_DAM));
        }
    }
}
