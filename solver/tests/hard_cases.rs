//! Hard cases of issue 6, in a reduced size, each checked against the invariants:
//!
//! - no NaN or infinity in any particle or observable;
//! - no particle escaped (`escaped_particles == 0`), none outside the bounding box
//!   of the wall particles (sideways and below; the top is open up to `domain()`),
//!   none deeper than half a spacing inside a box wall of the scene;
//! - the particle count changes only by the inlet (constant without one; with one,
//!   it grows by what `poured_volume` says, within one nozzle row);
//! - mechanical energy (kinetic + potential) does not grow without a source;
//! - one thread: the same input gives the same bits; two threads: the same bits too
//!   (the reductions work in fixed chunks, `solver/src/par.rs`), checked on a scene
//!   large enough (> 4096 fluid particles) to take the parallel paths.
//!
//! Sizes are coarse (l0 of 12-25 mm) and simulated times short, so the whole file
//! runs in a few tens of seconds in `cargo test --release`.

mod common;

use common::{all_bits, potential_energy, run_checked, Checker};
use concrete_mps::{Scene, SimError, Simulation};

fn lflow(l0: f64) -> Scene {
    let mut s = Scene::load("lflow").unwrap();
    s.particle_spacing = l0;
    // the gate and the front wall are one l0 thick in the built-in (1/60 m);
    // keep them as they are: a thin wall is part of the hard case.
    s.time.stop_rule = false;
    s.observe.tracers.clear();
    s.validate().unwrap();
    s
}

fn pool(n: usize) -> rayon::ThreadPool {
    concrete_mps::thread_pool(n).expect("thread pool")
}

// ------------------------------------------------------------------ hard cases

/// 1000 Pa on the L-flow column (l0 = 1/60 m): it slumps a little and creeps; far
/// less than at the seed's 125 Pa, and nothing explodes.
#[test]
fn very_high_yield_stress_lflow_barely_moves() {
    let t_end = 1.0;
    let mut flows = Vec::new();
    for tau in [125.0, 1000.0] {
        let mut s = lflow(1.0 / 60.0);
        s.material.yield_stress = tau;
        let mut sim = Simulation::from_scene(&s).unwrap();
        let mut c = Checker::new(&format!("lflow tau_y = {tau}"), &sim);
        run_checked(&mut sim, &mut c, t_end, 50);
        let o = sim.observables();
        eprintln!(
            "lflow tau_y = {tau} Pa: flow {:.3} m, vmax {:.3} m/s, unyielded {:.2}, \
             energy growth {:.2e} m g H, {} steps",
            o.flow_distance_m,
            o.max_speed_m_s,
            o.unyielded_fraction,
            c.energy_growth(),
            o.steps
        );
        flows.push((o.flow_distance_m, o.max_speed_m_s));
    }
    let (f125, _) = flows[0];
    let (f1000, v1000) = flows[1];
    assert!(
        f125 > 0.15,
        "125 Pa should run out well past the gate in 1 s: {f125}"
    );
    assert!(
        f1000 < 0.5 * f125,
        "1000 Pa flows {f1000} m, not much less than 125 Pa ({f125} m)"
    );
    // Lubrication arrest for 1000 Pa lies ~0.18 m past the gate: it must not overshoot it.
    assert!(f1000 < 0.2, "1000 Pa ran {f1000} m in 1 s");
    assert!(v1000 < 0.5, "1000 Pa still moves at {v1000} m/s after 1 s");
}

/// The opt-in surface ramp (`solver.surface_ramp`) on the L-flow column: the
/// invariants hold with it, and it reaches the PPE (the run differs from the
/// switch's; a ramp that were parsed but not passed on would give the same
/// bits). Whether it removes the late kicks takes 20 s of simulated time to
/// see (docs/BENCH.md, twelfth session: 70 kicks without, 0 with, in 10-30 s),
/// too long for a test.
#[test]
fn surface_ramp_keeps_the_invariants_and_reaches_the_ppe() {
    let mut bits = Vec::new();
    for ramp in [None, Some(0.99)] {
        let mut s = lflow(1.0 / 60.0);
        s.solver.surface_ramp = ramp;
        s.validate().unwrap();
        let mut sim = Simulation::from_scene(&s).unwrap();
        let mut c = Checker::new(&format!("lflow surface_ramp {ramp:?}"), &sim);
        run_checked(&mut sim, &mut c, 0.5, 25);
        bits.push(all_bits(&sim));
    }
    assert_ne!(bits[0], bits[1], "the ramp changed nothing");
}

/// The built-in dam break with its side walls raised from 0.5 m to 1.2 m.
fn raised_dam_break() -> Scene {
    let mut s = Scene::load("dam-break").unwrap();
    for w in [0, 2] {
        match &mut s.walls[w] {
            concrete_mps::scene::Solid::Box { max, .. } => max[1] = 1.2,
            other => panic!("dam-break wall {w} is not a box: {other:?}"),
        }
    }
    s
}

/// The built-in dam break at l0 = a/8 with water viscosity and `density`, its
/// side walls raised from 0.5 m to 1.2 m. The built-in tank is open at
/// 0.5 m: a droplet thrown back from the run-up at the far wall (about
/// (-1.2, 2.9) m/s at 0.4 s, apex 0.87 m) can fly over the back wall and
/// leave the domain, a real splash that `escaped_particles` counts. In the
/// raised tank an escaped particle can only be a leak.
fn water_dam_break(density: f64) -> Scene {
    let mut s = raised_dam_break();
    s.particle_spacing = 0.146 / 8.0;
    s.material.model = concrete_mps::RheologyModel::Bingham;
    s.material.yield_stress = 0.0;
    s.material.plastic_viscosity = 1e-3;
    s.material.density = density;
    s.validate().unwrap();
    s
}

/// The built-in dam break (l0 = 7.3 mm) in the raised tank with its far wall
/// `thickness` thick from 0.584 m: one lattice layer at 0.0075 m, two at
/// 0.0146 m. With one layer and nothing behind it the wall's particles miss
/// most of their neighbours, read as free surface (p = 0) and let water
/// through: before `setup` refused it, that wall lost 3 particles by 0.95 s
/// and 7 by 2.5 s (`concrete-mps run` of the TOML, tank walls at 1.2 m);
/// two layers lost none.
///
/// A lid closes the tank at 1.2 m, so that a particle outside the walls can
/// only have gone through one. Without it a droplet thrown back from the
/// run-up at the far wall can clear the raised back wall: after the IC(0)
/// factor changed its rounding (seventeenth session), one left the far wall
/// at about 0.27 s with about 4.9 m/s upward, topped out near 1.29 m at 0.77 s
/// and crossed the back wall's outer face at 0.72 s, 1.28 m up
/// (`examples/escape_probe` on this scene: a ballistic flight at -1.34 m/s
/// sideways, no step turned back at a wall).
fn dam_break_with_far_wall(thickness: f64) -> Scene {
    let mut s = raised_dam_break();
    let concrete_mps::scene::Solid::Box { min, max } = &mut s.walls[2] else {
        panic!("dam-break's far wall is not a box: {:?}", s.walls[2]);
    };
    max[0] = min[0] + thickness;
    let far_outer = max[0];
    s.walls.push(concrete_mps::scene::Solid::Box {
        min: vec![-0.1, 1.2],
        max: vec![far_outer, 1.3],
    });
    s.validate().unwrap();
    s
}

#[test]
fn a_far_wall_one_layer_thick_is_refused() {
    let Err(e) = Simulation::from_scene(&dam_break_with_far_wall(0.0075)) else {
        panic!("a far wall one lattice layer thick was accepted");
    };
    let e = e.to_string();
    assert!(
        e.contains("walls[2]") && e.contains("one particle layer thick"),
        "{e}"
    );
}

/// The thinnest far wall `setup` accepts (two layers) holds the impact, the
/// run-up and the wave falling back (the one-layer wall leaked from 0.9 s).
#[test]
fn a_far_wall_two_layers_thick_holds_the_dam_break() {
    let s = dam_break_with_far_wall(2.0 * 0.0073);
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("dam break, far wall two layers thick", &sim);
    c.tol = 0.02;
    run_checked(&mut sim, &mut c, 1.2, 10);
    assert_eq!(sim.observables().escaped_particles, 0);
}

/// tau_y = 0 and water viscosity (1e-3 Pa s), concrete density: the dam break
/// (a = 0.146 m, l0 = a/8) hits the far wall at 0.584 m and runs up it.
/// Energy: the collapse gains up to ~4 % of E0 (1 % of m g H) on main with the
/// corrected pressure gradient (the standard one loses energy monotonically), so
/// this case allows 2 % of m g H.
#[test]
fn water_dam_break_hits_the_far_wall() {
    let s = water_dam_break(2300.0);
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("dam break, tau_y = 0, 1e-3 Pa s", &sim);
    c.tol = 0.02;
    let l0 = s.particle_spacing;
    // Martin & Moyce: Z = 4 (the far wall) near T = 3.1, t = T / sqrt(2 g / a) = 0.27 s.
    run_checked(&mut sim, &mut c, 0.3, 10);
    let o = sim.observables();
    assert!(
        o.flow_distance_m >= 0.584 - 1.5 * l0,
        "front at {} m after 0.3 s: has not reached the far wall",
        o.flow_distance_m
    );
    let mut up: f64 = 0.0;
    while sim.time() < 0.45 {
        let next = sim.time() + 0.01;
        run_checked(&mut sim, &mut c, next, 10);
        // run-up: the highest particle near the far wall
        up = sim
            .fluid_particles()
            .iter()
            .filter(|p| p.position[0] > 0.584 - 0.1)
            .map(|p| p.position[1])
            .fold(up, f64::max);
    }
    let o = sim.observables();
    eprintln!(
        "dam break water: run-up {up:.3} m at the far wall, vmax {:.2} m/s, \
         energy growth {:.2e} m g H = {:.2e} E0, {} steps",
        o.max_speed_m_s,
        c.energy_growth(),
        (c.e_max - c.e0) / c.e0,
        o.steps
    );
    assert!(
        up > 0.2,
        "no run-up at the far wall: highest particle there at {up} m"
    );
}

/// The same dam break after the run-up: the wave falls back and overturns. On
/// main it blows up between 0.6 and 0.8 s (a pair of particles closes to 0.41 l0
/// within one step at Courant 0.2, the PPE gives 1e5-1e8 Pa, particles leave at
/// 100-400 m/s; at the built-in l0 = 7.3 mm 740 of 800 particles escape by 1 s).
#[test]
fn water_dam_break_overturning_wave_stays_finite() {
    for density in [1000.0, 2300.0] {
        let s = water_dam_break(density);
        let mut sim = Simulation::from_scene(&s).unwrap();
        let mut c = Checker::new(&format!("dam break to 1.2 s, rho = {density}"), &sim);
        c.tol = 0.02;
        let mut vmax: f64 = 0.0;
        while sim.time() < 1.2 {
            sim.step().unwrap();
            vmax = vmax.max(sim.observables().max_speed_m_s);
        }
        // Free fall from the highest run-up (< 1 m) gives sqrt(2 g 1 m) = 4.4 m/s;
        // single particles at an impact get more for a step: 7.76 m/s (a surface
        // particle near the floor at 1.17 s, rho 2300) and 5.26 m/s (at 0.72 s, next
        // to a 196 kPa spike) under two summation orders of the same step. A blow-up
        // gives 100-400 m/s (above), so 10 m/s separates the two.
        assert!(vmax < 10.0, "rho = {density}: max speed {vmax} m/s");
        c.check(&sim, 0.0);
    }
}

/// The mirrored slump column (0.20 x 0.50 m, no back wall, symmetry plane at
/// x = 0) at l0 = 5 mm. Without particle shifting (`solver.particle_shifting
/// = 0`) it blows up at t = 0.131 s: the two halves move apart while the
/// column falls, the lattice near the bottom of the centre line is stretched
/// sideways (columns about 1.5 l0 apart) and squeezed vertically, a whole
/// block there reads `n* < 0.97 n0`, is set to p = 0 inside the fluid next to
/// 8 kPa, and the pressure jump throws the particles together (1e3 m/s, 3371
/// of 4000 escaped by 1 s). Not the viscous split, not the step, not the PPE
/// preconditioner (each checked). With the default shifting (C = 0.3) the
/// lattice stays isotropic and the run goes on (to 20 s in
/// `validate slump-arrest`). `cargo run --release --example blowup_probe --
/// mirrored-slump:0.005:0 212 227` prints the failing steps.
#[test]
fn mirrored_slump_at_5_mm_stays_finite() {
    let mut s = concrete_mps::validate::slump::symmetric_slump().unwrap();
    s.particle_spacing = 0.005;
    s.validate().unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("mirrored slump, l0 = 5 mm", &sim);
    c.tol = 0.02;
    let mut vmax: f64 = 0.0;
    while sim.time() < 0.3 {
        sim.step().unwrap();
        vmax = vmax.max(sim.observables().max_speed_m_s);
    }
    // free fall from the column's top (0.5 m) bounds every speed: 3.1 m/s
    assert!(vmax < 3.5, "max speed {vmax} m/s");
    c.check(&sim, 0.0);
}

/// Stiff plugs: beta = 1e-4 (plug viscosity 1e4 x eta) and eta = 1000 Pa s, at the
/// Courant-limited (adaptive) step. Everything stays finite and the plug crawls.
#[test]
fn stiff_plugs_beta_1e_4_and_eta_1000() {
    for (beta, eta) in [(1e-4, 50.0), (0.02, 1000.0), (1e-4, 1000.0)] {
        let mut s = lflow(1.0 / 60.0);
        s.material.beta = beta;
        s.material.plastic_viscosity = eta;
        let mut sim = Simulation::from_scene(&s).unwrap();
        let label = format!("lflow beta = {beta}, eta = {eta}");
        let mut c = Checker::new(&label, &sim);
        run_checked(&mut sim, &mut c, 0.5, 25);
        let o = sim.observables();
        eprintln!(
            "{label}: flow {:.3} m, vmax {:.3} m/s, unyielded {:.2}, ppe converged {}, \
             visc iters {}, {} steps",
            o.flow_distance_m,
            o.max_speed_m_s,
            o.unyielded_fraction,
            o.ppe_converged,
            o.viscosity_iterations,
            o.steps
        );
        assert!(o.ppe_converged, "{label}: last PPE solve did not converge");
        // Speed bound: free fall from the column height, sqrt(2 g 0.3) = 2.4 m/s.
        assert!(o.max_speed_m_s < 2.5, "{label}: {} m/s", o.max_speed_m_s);
        if eta >= 1000.0 {
            // 1000 Pa s: a viscous column, far slower than the seed's 50 Pa s
            assert!(
                o.flow_distance_m < 0.1,
                "{label}: flow {}",
                o.flow_distance_m
            );
        }
    }
}

/// The corners of the material ranges (`concrete_mps::limits`) on the L-flow
/// column: the stiffest plug the ranges allow (tau_y, eta at their maxima, beta
/// at its minimum: eta_0 = 1e18 Pa s) does not move, and the lightest and the
/// heaviest density keep the invariants (before the ranges, density 1e10 lost
/// particles through the walls and eta 1e300 flowed like water).
#[test]
fn material_range_corners_keep_the_invariants() {
    use concrete_mps::limits::{BETA, DENSITY, PLASTIC_VISCOSITY, YIELD_STRESS};
    // (label, tau_y, eta, beta, rho, whether the column stands)
    let cases = [
        (
            "stiffest plug",
            YIELD_STRESS.max,
            PLASTIC_VISCOSITY.max,
            BETA.min,
            2300.0,
            true,
        ),
        ("lightest", 125.0, 50.0, 0.02, DENSITY.min, true),
        ("heaviest", 125.0, 50.0, 0.02, DENSITY.max, false),
        ("thinnest", 0.0, PLASTIC_VISCOSITY.min, 0.02, 1000.0, false),
    ];
    for (label, tau, eta, beta, rho, stands) in cases {
        let mut s = lflow(1.0 / 60.0);
        s.material.yield_stress = tau;
        s.material.plastic_viscosity = eta;
        s.material.beta = beta;
        s.material.density = rho;
        s.validate().unwrap_or_else(|e| panic!("{label}: {e}"));
        let mut sim = Simulation::from_scene(&s).unwrap();
        let mut c = Checker::new(label, &sim);
        run_checked(&mut sim, &mut c, 0.3, 25);
        let o = sim.observables();
        assert!(o.ppe_converged, "{label}: last PPE solve did not converge");
        assert!(o.max_speed_m_s < 2.5, "{label}: {} m/s", o.max_speed_m_s);
        if stands {
            // eta_0 = 1e18 Pa s, or nu = 5000 m2/s: the column stands
            assert!(o.max_speed_m_s < 1e-3, "{label}: {} m/s", o.max_speed_m_s);
            assert!(o.flow_distance_m < 1e-3, "{label}: {} m", o.flow_distance_m);
        } else {
            // nu = 5e-4 m2/s or water without viscosity: the column runs out
            assert!(o.flow_distance_m > 0.05, "{label}: {} m", o.flow_distance_m);
        }
    }
}

/// The folder of the heavier hard-case scenes (not built-ins; loaded by path).
fn hard_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/scenes/hard")
}

fn hard_scene(name: &str) -> Scene {
    let p = hard_dir().join(format!("{name}.toml"));
    Scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn rest_layer() -> Scene {
    hard_scene("rest-layer")
}

/// Every scene of examples/scenes/hard parses, is not a built-in, builds, and
/// keeps the invariants over a few steps at its own spacing.
#[test]
fn hard_scene_files_parse_build_and_step() {
    let mut n = 0;
    for entry in std::fs::read_dir(hard_dir()).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        n += 1;
        let s = Scene::load(p.to_str().unwrap()).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        assert!(
            concrete_mps::scene::builtin_text(&s.name).is_none(),
            "{} is named like a built-in",
            p.display()
        );
        let stem = p.file_stem().unwrap().to_str().unwrap();
        assert_eq!(s.name, stem, "scene name and file name differ");
        let mut sim = Simulation::from_scene(&s).unwrap();
        let mut c = Checker::new(stem, &sim);
        for _ in 0..5 {
            sim.step().unwrap();
        }
        let u = s.inlet.as_ref().map(|_| 5.0).unwrap_or(0.0);
        c.check(&sim, inlet_energy(&sim, u));
    }
    assert!(n >= 5, "only {n} hard scenes");
}

/// Run the settled layer to `t_end`; returns (max speed at the end, peak max speed,
/// relative drift of the mechanical energy).
fn run_rest_layer(t_end: f64) -> (f64, f64, f64) {
    let s = rest_layer();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("settled layer", &sim);
    let mut peak: f64 = 0.0;
    let mut t = 0.0;
    while t < t_end - 1e-9 {
        t += 0.5;
        sim.advance_to(t).unwrap();
        c.check(&sim, 0.0);
        peak = peak.max(sim.observables().max_speed_m_s);
    }
    let o = sim.observables();
    let e = o.kinetic_energy_j + potential_energy(&sim, &sim.fluid_particles());
    let drift = (e - c.e0) / c.e0;
    eprintln!(
        "settled layer after {t} s: vmax {:.2e} m/s (peak {peak:.2e}), ke {:.2e} J, \
         mechanical energy {drift:+.2e} x E0, {} steps",
        o.max_speed_m_s, o.kinetic_energy_j, o.steps
    );
    (o.max_speed_m_s, peak, drift)
}

/// A long rest (reduced to 4 s; the 60 s run is `concrete-mps run
/// examples/scenes/hard/rest-layer.toml`): a settled concrete layer filling a box
/// from wall to wall stays at rest, below the issue's 1 mm/s. Measured on main:
/// vmax 0.09 mm/s at 4 s with the incremental viscous split (0.73 mm/s with
/// `dt g` added after the solve), no energy gain. With `dt g` inside the
/// implicit viscous solve it circulated at 1.7-3.4 mm/s.
#[test]
fn settled_concrete_layer_stays_at_rest() {
    let (v_end, peak, drift) = run_rest_layer(4.0);
    assert!(v_end < 1e-3, "layer moves at {v_end} m/s after 4 s");
    assert!(peak < 2e-3, "layer reached {peak} m/s at some point");
    assert!(
        drift < 1e-3,
        "mechanical energy of a layer at rest grew by {drift} x E0"
    );
}

/// Water at rest (hydrostatic tank, l0 = 24 mm): the known free-surface noise
/// stays bounded over 3 s. Measured on main: vmax 0.2-0.5 m/s, KE ~1e-3 x E0.
#[test]
fn water_at_rest_noise_is_bounded() {
    let mut s = Scene::load("hydrostatic").unwrap();
    s.particle_spacing = 0.024;
    s.validate().unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("hydrostatic, l0 = 24 mm", &sim);
    let mut vmax: f64 = 0.0;
    let mut t = 0.0;
    while t < 3.0 - 1e-9 {
        t += 0.25;
        sim.advance_to(t).unwrap();
        c.check(&sim, 0.0);
        vmax = vmax.max(sim.observables().max_speed_m_s);
    }
    eprintln!(
        "hydrostatic l0 = 24 mm: vmax over 3 s {vmax:.3} m/s, largest KE {:.3e} J = {:.2e} x E0, \
         energy growth {:.2e} x E0",
        c.ke_max,
        c.ke_max / c.e0,
        (c.e_max - c.e0) / c.e0
    );
    assert!(vmax < 1.0, "water at rest reached {vmax} m/s");
    assert!(c.ke_max < 3e-3 * c.e0, "KE at rest {} J", c.ke_max);
    assert!(c.e_max - c.e0 < 0.01 * c.e0, "energy of water at rest grew");
}

/// A short formwork channel for the pour cases: 0.4 m long, 0.15 m high, 0.2 m wide.
fn pour_scene(l0: f64, closed_length: f64, rate: f64) -> Scene {
    let text = format!(
        r#"
name = "short-pour"
dimension = 2
particle_spacing = {l0}
out_of_plane_width = 0.2
gravity = [0.0, -9.81]
[material]
density = 2300.0
yield_stress = 125.0
plastic_viscosity = 50.0
[[walls]]
shape = "box"
min = [-0.1, -0.1]
max = [0.0, 0.2]
[[walls]]
shape = "box"
min = [-0.1, -0.1]
max = [{x1}, 0.0]
[[walls]]
shape = "box"
min = [{closed_length}, -0.1]
max = [{x1}, 0.2]
[inlet]
position = [0.05, 0.15]
direction = [0.0, -1.0]
width = 0.06
rate = {rate}
[time]
end_time = 30.0
"#,
        x1 = closed_length + 0.1
    );
    Scene::from_toml_str(&text).unwrap()
}

/// Energy the inlet may have brought in: poured mass x (g x nozzle height + u_in^2 / 2).
fn inlet_energy(sim: &Simulation, u_in: f64) -> f64 {
    let s = sim.scene();
    let g = s.gravity.iter().map(|g| g * g).sum::<f64>().sqrt();
    let h = s.inlet.as_ref().map(|i| i.position[1]).unwrap_or(0.0) + s.particle_spacing;
    s.material.density * sim.observables().poured_volume_m3 * (g * h + 0.5 * u_in * u_in)
}

fn inflow_speed(s: &Scene, q: f64) -> f64 {
    let i = s.inlet.as_ref().unwrap();
    let sites = (i.width / s.particle_spacing).floor();
    q / (sites * s.particle_spacing * s.out_of_plane_width)
}

/// A high rate (a 2.4 m/s jet) into the empty corner of the channel: the pour
/// delivers the rate until the heap under the nozzle blocks it, never more.
#[test]
fn pour_high_rate_into_empty_corner() {
    let q = 0.024; // m3/s over the nozzle's 4 sites x 12.5 mm x 0.2 m: 2.4 m/s
    let s = pour_scene(0.0125, 0.4, q);
    let u = inflow_speed(&s, q);
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("high-rate pour", &sim);
    let mut first_block = None;
    let mut steps = 0;
    while sim.time() < 0.4 {
        sim.step().unwrap();
        steps += 1;
        let o = sim.observables();
        if o.inlet_blocked && first_block.is_none() {
            first_block = Some((o.time_s, o.poured_volume_m3));
        }
        if first_block.is_none() {
            // until the first block, the pour keeps up with the rate (within one row)
            let want = q * o.time_s;
            assert!(
                (o.poured_volume_m3 - want).abs() <= c.row_volume + 1e-12,
                "t = {}: poured {} m3, asked {want} m3",
                o.time_s,
                o.poured_volume_m3
            );
        }
        assert!(
            o.poured_volume_m3 <= q * o.time_s + 1e-12,
            "poured more than asked"
        );
        if steps % 10 == 0 {
            c.check(&sim, inlet_energy(&sim, u));
        }
    }
    c.check(&sim, inlet_energy(&sim, u));
    let o = sim.observables();
    eprintln!(
        "high-rate pour ({u:.2} m/s jet): {} particles, poured {:.2e} of {:.2e} m3, first \
         blocked at {first_block:?} (t, m3), vmax {:.2} m/s, {} steps",
        o.particle_count,
        o.poured_volume_m3,
        q * o.time_s,
        o.max_speed_m_s,
        o.steps
    );
    assert!(o.particle_count > 100);
    // speeds stay near the jet plus the fall (sqrt(u^2 + 2 g h))
    let vcap = (u * u + 2.0 * 9.81 * 0.16).sqrt() * 1.5;
    assert!(
        o.max_speed_m_s < vcap,
        "vmax {} m/s (cap {vcap})",
        o.max_speed_m_s
    );
}

/// The rate jumps 0 -> maximum -> 0: no particle while 0, a jump on, a clean stop.
#[test]
fn pour_rate_jumps_zero_max_zero() {
    let s = pour_scene(0.0125, 0.4, 0.0);
    let q = 0.024;
    let u = inflow_speed(&s, q);
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("rate 0 -> max -> 0", &sim);
    sim.advance_to(0.1).unwrap();
    c.check(&sim, 0.0);
    assert_eq!(sim.observables().particle_count, 0);
    assert_eq!(sim.observables().poured_volume_m3, 0.0);
    sim.set_pour_rate(q).unwrap();
    let mut t = 0.1;
    while t < 0.3 - 1e-9 {
        t += 0.02;
        sim.advance_to(t).unwrap();
        c.check(&sim, inlet_energy(&sim, u));
    }
    let on = sim.observables();
    assert!(on.particle_count > 0, "nothing poured at {q} m3/s");
    let expected = q * 0.2;
    assert!(
        (on.poured_volume_m3 - expected).abs() < 0.05 * expected,
        "poured {} m3 in 0.2 s, asked {expected}",
        on.poured_volume_m3
    );
    sim.set_pour_rate(0.0).unwrap();
    let n_off = sim.observables().particle_count;
    let v_off = sim.observables().poured_volume_m3;
    while t < 0.6 - 1e-9 {
        t += 0.05;
        sim.advance_to(t).unwrap();
        c.check(&sim, inlet_energy(&sim, u));
        let o = sim.observables();
        assert_eq!(o.particle_count, n_off, "particles appear at rate 0");
        assert_eq!(o.poured_volume_m3, v_off, "poured volume grows at rate 0");
    }
    eprintln!(
        "rate jump: {} particles, poured {:.3e} m3, vmax at the end {:.3} m/s",
        n_off,
        v_off,
        sim.observables().max_speed_m_s
    );
}

/// Pour into a small closed formwork (0.15 m x 0.15 m) until it is full at the
/// nozzle: `inlet_blocked` turns on, the count stops growing, nothing goes through
/// the walls or overflows out of the domain.
#[test]
fn pour_until_full_blocks_the_inlet() {
    let s = pour_scene(0.0125, 0.15, 0.02);
    let u = inflow_speed(&s, 0.02);
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("pour until full", &sim);
    let mut t = 0.0;
    let mut blocked_at = None;
    while t < 3.0 - 1e-9 {
        t += 0.05;
        sim.advance_to(t).unwrap();
        c.check(&sim, inlet_energy(&sim, u));
        if sim.observables().inlet_blocked && blocked_at.is_none() {
            blocked_at = Some(t);
            break;
        }
    }
    let t_block = blocked_at.expect("inlet never reported blocked within 3 s");
    let n_block = sim.observables().particle_count;
    // keep pouring for a while against the full formwork
    let mut max_growth = 0;
    let mut blocked_steps = 0;
    let mut samples = 0;
    while t < t_block + 1.0 - 1e-9 {
        t += 0.05;
        sim.advance_to(t).unwrap();
        c.check(&sim, inlet_energy(&sim, u));
        let o = sim.observables();
        max_growth = max_growth.max(o.particle_count - n_block);
        samples += 1;
        if o.inlet_blocked {
            blocked_steps += 1;
        }
    }
    let o = sim.observables();
    eprintln!(
        "pour until full: blocked at {t_block:.2} s with {n_block} particles; one second later \
         {} particles, blocked in {blocked_steps}/{samples} samples, vmax {:.3} m/s",
        o.particle_count, o.max_speed_m_s
    );
    // the formwork holds 0.15 x 0.15 m / l0^2 = 144 particles up to the nozzle
    assert!(n_block as f64 > 0.5 * 144.0, "blocked early with {n_block}");
    assert!(
        (o.particle_count as f64) < 1.3 * 144.0 + 24.0,
        "{} particles in a formwork that holds ~144 below the nozzle",
        o.particle_count
    );
    assert!(
        blocked_steps * 2 >= samples,
        "blocked only in {blocked_steps} of {samples} samples after filling"
    );
}

/// A fixed step too long for the motion is refused with a reason, not taken: at
/// `time.dt` = 0.02 s `lflow` used to lose 211 of its 432 particles through the
/// walls in 2 s without a word. The refused step leaves the state as it was.
#[test]
fn a_fixed_step_too_long_for_the_motion_is_refused() {
    let mut s = Scene::load("lflow").unwrap();
    s.time.dt = Some(0.02);
    s.validate().unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut refused = None;
    for _ in 0..100 {
        let before = sim.snapshot();
        match sim.advance_to(sim.time() + 0.02) {
            Ok(_) => continue,
            Err(e) => {
                assert_eq!(sim.snapshot(), before, "a refused step changes nothing");
                refused = Some(e);
                break;
            }
        }
    }
    let e = refused.expect("dt = 0.02 s on lflow must be refused once the column runs");
    let msg = e.to_string();
    assert!(
        matches!(&e, SimError::InvalidValue { name, .. } if name == "time.dt"),
        "{msg}"
    );
    assert!(msg.contains("u_max dt / l0 <= 1"), "{msg}");
    let o = sim.observables();
    assert_eq!(o.escaped_particles, 0, "nothing lost before the refusal");
    assert!(o.time_s < 0.5, "refused early, at {} s", o.time_s);
    // a fixed 1 ms step (the seed used 0.1 ms) runs
    s.time.dt = Some(1e-3);
    let mut sim = Simulation::from_scene(&s).unwrap();
    sim.advance_to(0.2).unwrap();
}

/// A master asking for one huge step (60 s) on a tiny scene: it lands exactly on
/// t = 60 in sub-steps, finite and at rest; then a run of tiny steps (1e-6 s).
#[test]
fn master_huge_step_and_tiny_steps() {
    let text = r#"
name = "tiny"
dimension = 2
particle_spacing = 0.02
gravity = [0.0, -9.81]
[material]
density = 2300.0
yield_stress = 125.0
plastic_viscosity = 50.0
[[walls]]
shape = "box"
min = [-0.08, -0.08]
max = [0.0, 0.12]
[[walls]]
shape = "box"
min = [-0.08, -0.08]
max = [0.18, 0.0]
[[walls]]
shape = "box"
min = [0.1, -0.08]
max = [0.18, 0.12]
[[fluid]]
min = [0.0, 0.0]
max = [0.06, 0.06]
[time]
end_time = 100.0
max_dt = 0.01
"#;
    let s = Scene::from_toml_str(text).unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("huge step", &sim);
    let wall = std::time::Instant::now();
    let n = sim.advance_by(60.0).unwrap();
    let secs = wall.elapsed().as_secs_f64();
    c.check(&sim, 0.0);
    let o = sim.observables();
    eprintln!(
        "advance_by(60) on {} particles: {n} sub-steps in {secs:.2} s wall, vmax {:.2e} m/s",
        o.particle_count, o.max_speed_m_s
    );
    assert_eq!(sim.time(), 60.0, "advance_by(60) did not land on 60 s");
    assert_eq!(o.time_s, 60.0);
    assert!(n >= 6000, "{n} sub-steps for 60 s at max_dt = 0.01");
    // Nine particles have no interior (all are free-surface, p = 0): they jitter
    // on the floor at 2-7 cm/s (measured), far below the 1.1 m/s of a fall from
    // the box's top that a blow-up would show.
    assert!(
        o.max_speed_m_s < 0.2,
        "still moving at {} m/s",
        o.max_speed_m_s
    );

    // tiny steps: 200 x 1e-6 s, each landing exactly, state nearly unchanged
    let before = sim.fluid_particles();
    let t0 = sim.time();
    for k in 1..=200 {
        let n = sim.advance_by(1e-6).unwrap();
        assert_eq!(n, 1, "a 1e-6 s step took {n} sub-steps");
        let want = t0 + k as f64 * 1e-6;
        assert!(
            (sim.time() - want).abs() < 1e-9,
            "time {} after {k} tiny steps (want {want})",
            sim.time()
        );
    }
    c.check(&sim, 0.0);
    let after = sim.fluid_particles();
    let moved = before
        .iter()
        .zip(&after)
        .map(|(a, b)| {
            (0..2)
                .map(|k| (a.position[k] - b.position[k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    let pmax = after.iter().map(|p| p.pressure).fold(0.0, f64::max);
    eprintln!("200 steps of 1e-6 s: largest displacement {moved:.2e} m, max pressure {pmax:.0} Pa");
    // in 2e-4 s a particle may move by about v t + g t^2 / 2 (2 um at 1 cm/s)
    let bound = 2.0 * (o.max_speed_m_s * 2e-4 + 0.5 * 9.81 * 4e-8) + 1e-7;
    assert!(
        moved < bound,
        "particles jumped {moved} m in 2e-4 s (bound {bound} m)"
    );
    // hydrostatic pressure of a 6 cm layer is ~1.4 kPa: tiny steps must not blow it up
    assert!(
        pmax < 20.0 * 2300.0 * 9.81 * 0.06,
        "pressure {pmax} Pa after tiny steps"
    );
    // zero and negative steps
    assert_eq!(sim.advance_by(0.0).unwrap(), 0);
    assert!(matches!(
        sim.advance_by(-1.0),
        Err(SimError::InvalidValue { .. })
    ));
    assert!(matches!(
        sim.advance_by(f64::NAN),
        Err(SimError::InvalidValue { .. })
    ));
    assert!(sim.advance_to(f64::INFINITY).is_err());
    c.check(&sim, 0.0);
}

/// Thin layers and sharp corners: a concrete block (tau_y = 50 Pa) runs off a
/// 5 cm step in the floor and spreads in a layer a few particles thick.
#[test]
fn step_in_the_floor_and_thin_layer() {
    let s = hard_scene("floor-step");
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("floor step", &sim);
    run_checked(&mut sim, &mut c, 1.5, 25);
    let ps = sim.fluid_particles();
    let o = sim.observables();
    let beyond = ps.iter().filter(|p| p.position[0] > 0.15).count();
    // fluid that ran off the step lies on the lower floor, not inside the step
    let in_step = ps
        .iter()
        .filter(|p| p.position[0] < 0.15 - 0.5 * s.particle_spacing && p.position[1] < 0.05)
        .count();
    eprintln!(
        "floor step: {beyond}/{} particles beyond the step, flow {:.3} m, vmax {:.3} m/s",
        ps.len(),
        o.flow_distance_m,
        o.max_speed_m_s
    );
    assert!(
        beyond > ps.len() / 10,
        "only {beyond} particles ran off the step"
    );
    assert_eq!(in_step, 0, "particles inside the step");
}

/// The L's gate corner and its one-spacing-thin front wall under a fast, thin
/// flow (tau_y = 10 Pa, 5 Pa s): nothing through the thin wall.
#[test]
fn thin_wall_and_corner_of_the_lflow() {
    let mut s = lflow(1.0 / 60.0);
    s.material.yield_stress = 10.0;
    s.material.plastic_viscosity = 5.0;
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("lflow, runny", &sim);
    run_checked(&mut sim, &mut c, 1.5, 20);
    let o = sim.observables();
    eprintln!(
        "lflow 10 Pa / 5 Pa s: flow {:.3} m, vmax {:.2} m/s, energy growth {:.2e} m g H",
        o.flow_distance_m,
        o.max_speed_m_s,
        c.energy_growth()
    );
    // it reaches the end wall (0.7 m from the gate) and stays behind it
    assert!(o.flow_distance_m > 0.5, "flow {} m", o.flow_distance_m);
}

/// Water (1e-3 Pa s) in the L's column with the gate closed until 3 s, at
/// l0 = 20 mm: the gate and the front wall are one lattice layer with the
/// trough's open space behind them. Their particles miss the solid behind
/// them and used to read as free surface (p = 0): the water pressed into
/// them, rattled up to 5.5 m/s with up to 7.2 J of kinetic energy in its
/// first second (0.024 J with a two-layer wall), and one particle went
/// through the closed gate at 0.76 s. Such thin walls now keep their
/// pressure where fluid touches them (`pressure::solve`), and the wall
/// guard (`solid_cells`) stands behind them: the water stays behind the
/// gate and as quiet as beside a thick wall.
#[test]
fn water_stays_behind_a_closed_one_layer_gate() {
    let mut s = lflow(0.02);
    s.gates[0].open_time = 3.0;
    s.material.yield_stress = 0.0;
    s.material.plastic_viscosity = 1e-3;
    s.material.density = 1000.0;
    s.validate().unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut c = Checker::new("water behind the closed gate", &sim);
    let gate_far_face = 0.1 + 1.0 / 60.0;
    let (mut steps, mut ke_max) = (0, 0.0f64);
    while sim.time() < 1.5 {
        sim.step().unwrap();
        steps += 1;
        if steps % 5 == 0 {
            c.check(&sim, 0.0);
        }
        ke_max = ke_max.max(sim.observables().kinetic_energy_j);
        for p in sim.fluid_particles() {
            assert!(
                p.position[0] < gate_far_face,
                "t = {:.4} s: particle {} at ({:.4}, {:.4}) m went through the closed gate",
                sim.time(),
                p.id,
                p.position[0],
                p.position[1]
            );
        }
    }
    c.check(&sim, 0.0);
    let o = sim.observables();
    eprintln!(
        "water behind the gate: kinetic energy at most {ke_max:.4} J, {} steps turned back, \
         energy growth {:.4} m g H",
        o.blocked_wall_crossings,
        c.energy_growth()
    );
    assert_eq!(o.escaped_particles, 0);
    // 8.8 J of potential energy above the floor; 0.0139 J measured (7.2 J within the
    // first second before thin walls kept their pressure)
    assert!(ke_max < 0.1, "kinetic energy reached {ke_max} J");
}

// ------------------------------------------------------------------ determinism

/// One thread: the same scene run twice gives the same bits (lflow and a pour).
#[test]
fn same_input_same_bits_on_one_thread() {
    let p = pool(1);
    let runs: Vec<(Vec<u64>, Vec<u64>)> = (0..2)
        .map(|_| {
            p.install(|| {
                let mut sim = Simulation::from_scene(&lflow(0.025)).unwrap();
                sim.advance_to(0.3).unwrap();
                let a = all_bits(&sim);
                let mut pour = Simulation::from_scene(&pour_scene(0.0125, 0.4, 0.01)).unwrap();
                pour.advance_to(0.1).unwrap();
                pour.set_pour_rate(0.02).unwrap();
                pour.advance_to(0.25).unwrap();
                (a, all_bits(&pour))
            })
        })
        .collect();
    assert!(runs[0].0.len() > 100);
    assert!(
        runs[0].0 == runs[1].0,
        "lflow: two runs on one thread differ"
    );
    assert!(
        runs[0].1 == runs[1].1,
        "pour: two runs on one thread differ"
    );
}

/// One thread against two on a scene above the serial threshold (4096 fluid
/// particles: hydrostatic at l0 = 5 mm, 6912 particles), a few steps: the same bits.
#[test]
fn one_and_two_threads_give_the_same_bits() {
    let mut s = Scene::load("hydrostatic").unwrap();
    s.particle_spacing = 0.005;
    s.validate().unwrap();
    let run = |threads: usize| {
        pool(threads).install(|| {
            let mut sim = Simulation::from_scene(&s).unwrap();
            assert!(sim.observables().particle_count > 4096);
            for _ in 0..3 {
                sim.step().unwrap();
            }
            all_bits(&sim)
        })
    };
    let one = run(1);
    let two = run(2);
    let differ = one.iter().zip(&two).filter(|(a, b)| a != b).count();
    assert_eq!(one.len(), two.len());
    assert_eq!(
        differ,
        0,
        "{differ} of {} values differ between 1 and 2 threads",
        one.len()
    );
}

/// Snapshot / restore in the middle of a hard case replays the same bits.
#[test]
fn restore_replays_the_same_bits() {
    let mut sim = Simulation::from_scene(&pour_scene(0.0125, 0.4, 0.02)).unwrap();
    sim.advance_to(0.15).unwrap();
    let snap = sim.snapshot();
    sim.advance_to(0.3).unwrap();
    let a = all_bits(&sim);
    sim.restore(&snap).unwrap();
    sim.advance_to(0.3).unwrap();
    assert!(a == all_bits(&sim), "replay after restore differs");
}
