//! Sleeping particles (issue 7, `solver.sleep_speed`, `concrete_mps::sleep`):
//!
//! 1. off (the default) changes no bit: a scene with the fields absent and the
//!    same scene with `sleep_speed = 0` (and another `sleep_steps`) give the
//!    same state, and the scene's TOML does not mention them;
//! 2. a settled layer falls asleep and stays at rest (the bounds of
//!    hard_cases.rs `settled_concrete_layer_stays_at_rest`);
//! 3. a block dropped onto the sleeping layer wakes it, and the result matches
//!    the run without sleep within the tolerances stated at the test;
//! 4. the invariants of the hard cases (finite, nothing escaped, count
//!    conserved, inside the walls, no energy gain) hold with sleep on.

mod common;

use common::{all_bits, Checker};
use concrete_mps::{Scene, Simulation};

fn hard_scene(name: &str) -> Scene {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/scenes/hard")
        .join(format!("{name}.toml"));
    Scene::load(p.to_str().unwrap()).unwrap()
}

fn with_sleep(mut s: Scene, speed: f64) -> Scene {
    s.solver.sleep_speed = speed;
    s.validate().unwrap();
    s
}

/// Case 1: sleep off is the default and changes nothing: the scene with the fields
/// absent, with `sleep_speed = 0` and another `sleep_steps`, same bits after
/// the L-flow gate opening and 0.6 s of flow; the default scene's TOML (whose
/// hash keys the snapshots) does not name the fields.
#[test]
fn sleep_off_is_bit_identical_to_the_field_absent() {
    let text = concrete_mps::scene::builtin_text("lflow").unwrap();
    assert!(!text.contains("sleep"));
    let absent = Scene::from_toml_str(text).unwrap();
    assert_eq!(absent.solver.sleep_speed, 0.0);
    assert!(!absent.to_toml().contains("sleep"), "{}", absent.to_toml());
    let explicit = Scene::from_toml_str(&format!(
        "{text}\n[solver]\nsleep_speed = 0.0\nsleep_steps = 7\n"
    ))
    .or_else(|_| {
        // the built-in may have its own [solver] table: set the fields on it
        let mut s = absent.clone();
        s.solver.sleep_speed = 0.0;
        s.solver.sleep_steps = 7;
        s.validate().map(|_| s)
    })
    .unwrap();
    assert_eq!(explicit.solver.sleep_steps, 7);
    let mut runs = Vec::new();
    for mut s in [absent, explicit] {
        s.particle_spacing = 0.0125;
        s.time.stop_rule = false;
        let mut sim = Simulation::from_scene(&s).unwrap();
        sim.advance_to(0.6).unwrap();
        assert_eq!(sim.observables().sleeping_particles, 0);
        runs.push(all_bits(&sim));
    }
    assert!(runs[0] == runs[1], "sleep_speed = 0 changed the result");
}

/// Cases 2 and 4: the settled layer of hard_cases.rs (rest-layer.toml, 4 s) with
/// `sleep_speed = 1 mm/s`: all particles asleep from about 0.5 s, positions
/// then frozen bit for bit, the speed bounds of the sleep-off test (end < 1
/// mm/s, peak < 2 mm/s), no energy gain (1e-3 E0), the invariants hold.
#[test]
fn settled_layer_falls_asleep_and_stays_at_rest() {
    let s = with_sleep(hard_scene("rest-layer"), 1e-3);
    let mut sim = Simulation::from_scene(&s).unwrap();
    let mut inv = Checker::new("rest layer, sleep on", &sim);
    inv.tol = 1e-3;
    let n = sim.observables().particle_count;
    let mut peak: f64 = 0.0;
    let mut frozen: Option<Vec<u64>> = None;
    let mut t = 0.0;
    while t < 4.0 - 1e-9 {
        t += 0.5;
        sim.advance_to(t).unwrap();
        inv.check(&sim, 0.0);
        let o = sim.observables();
        peak = peak.max(o.max_speed_m_s);
        eprintln!(
            "t {t}: sleeping {} of {n}, vmax {:.2e}",
            o.sleeping_particles, o.max_speed_m_s
        );
        if t >= 1.0 {
            assert!(
                o.sleeping_particles * 10 >= n * 9,
                "t = {t}: only {} of {n} asleep",
                o.sleeping_particles
            );
        }
        let mut ps = sim.fluid_particles();
        ps.sort_by_key(|p| p.id);
        if o.sleeping_particles == n {
            let bits: Vec<u64> = ps
                .iter()
                .flat_map(|p| p.position.map(f64::to_bits))
                .collect();
            if let Some(f) = &frozen {
                assert!(*f == bits, "t = {t}: a sleeping layer moved");
            }
            frozen = Some(bits);
        }
    }
    assert!(frozen.is_some(), "the layer never slept as a whole");
    let o = sim.observables();
    assert!(
        o.max_speed_m_s < 1e-3,
        "layer moves at {} m/s",
        o.max_speed_m_s
    );
    assert!(peak < 2e-3, "layer reached {peak} m/s");
}

/// A 0.25 m x 0.075 m layer (rest-layer.toml) in a box 0.6 m high, and a
/// 0.1 m x 0.075 m block of the same concrete on a shelf (a gate across the
/// whole box) 0.3 m above it; the shelf is removed at `drop_time`. The block
/// slumps on the shelf (its weight is above yield), so the shelf spans the box:
/// with a narrower one, concrete dripped off its edges onto the layer before
/// the drop (with particle shifting, by 0.9 s) and kept it awake.
fn drop_scene(speed: f64, drop_time: f64) -> Scene {
    let text = format!(
        r#"
name = "block-drop"
dimension = 2
particle_spacing = 0.0125
out_of_plane_width = 0.2
gravity = [0.0, -9.81]

[material]
density = 2300.0
yield_stress = 125.0
plastic_viscosity = 50.0

[[walls]]
shape = "box"
min = [-0.1, -0.1]
max = [0.0, 0.6]

[[walls]]
shape = "box"
min = [-0.1, -0.1]
max = [0.35, 0.0]

[[walls]]
shape = "box"
min = [0.25, -0.1]
max = [0.35, 0.6]

[[gates]]
min = [0.0, 0.325]
max = [0.25, 0.375]
open_time = {drop_time}

[[fluid]]
min = [0.0, 0.0]
max = [0.25, 0.075]

[[fluid]]
min = [0.075, 0.375]
max = [0.175, 0.45]

[time]
end_time = 4.0
courant = 0.2
max_dt = 2e-3

[solver]
sleep_speed = {speed:e}
"#
    );
    Scene::from_toml_str(&text).unwrap()
}

/// Centroid (x, y) of the particles that start above `y0` (the block).
fn centroid_of(sim: &Simulation, ids: &[u32]) -> [f64; 2] {
    let ps = sim.fluid_particles();
    let mut c = [0.0; 2];
    let mut n = 0.0;
    for p in ps.iter().filter(|p| ids.binary_search(&p.id).is_ok()) {
        c[0] += p.position[0];
        c[1] += p.position[1];
        n += 1.0;
    }
    [c[0] / n, c[1] / n]
}

/// Cases 3 and 4: the block falls onto the sleeping layer (1 mm/s): the impact
/// wakes it (fewer than half the particles asleep just after), part of it falls
/// asleep again while the deposit still creeps at about 2 mm/s (bi-viscous
/// creep, above `sleep_speed`), and the deposit matches the run without sleep:
/// the block's centroid within 1 mm, the surface heights every 2.5 cm within
/// l0/5 = 2.5 mm (5 mm beside the walls, below), the peak speed within 2 %
/// (measured: 0.04 mm, 2.1 mm and 0.0 %; with the kept neighbour list 0.02 mm,
/// 2.8 mm beside the wall and 0.0 %). Invariants checked by hard_cases.rs's checker (tests/common).
#[test]
fn a_block_dropped_onto_the_sleeping_layer_wakes_it() {
    let drop = 1.0;
    let times = [0.9, 1.3, 1.4, 1.5, 2.0, 3.0];
    let mut results = Vec::new();
    for speed in [0.0, 1e-3] {
        let s = drop_scene(speed, drop);
        let mut sim = Simulation::from_scene(&s).unwrap();
        let n = sim.observables().particle_count;
        let mut block: Vec<u32> = sim
            .fluid_particles()
            .iter()
            .filter(|p| p.position[1] > 0.3)
            .map(|p| p.id)
            .collect();
        block.sort_unstable();
        assert_eq!(block.len(), 48);
        // the shelf releases potential energy: no more than it holds
        let mut inv = Checker::new(&format!("block drop, sleep {speed}"), &sim);
        inv.tol = 1e-3;
        let mut sleeping = Vec::new();
        let mut peak: f64 = 0.0;
        let mut t: f64 = 0.0;
        for &t_obs in &times {
            while t < t_obs - 1e-9 {
                t = (t + 0.05).min(t_obs);
                sim.advance_to(t).unwrap();
                peak = peak.max(sim.observables().max_speed_m_s);
            }
            inv.check(&sim, 0.0);
            sleeping.push(sim.observables().sleeping_particles);
        }
        let probes: Vec<f64> = (0..10).map(|k| 0.0125 + 0.025 * k as f64).collect();
        eprintln!(
            "sleep {speed}: sleeping at {times:?}: {sleeping:?} of {n}; centroid {:?}; peak {peak:.3} m/s; heights {:?}",
            centroid_of(&sim, &block),
            sim.heights_at(&probes)
        );
        results.push((
            sleeping,
            centroid_of(&sim, &block),
            sim.heights_at(&probes),
            peak,
            n,
        ));
    }
    let (off, on) = (&results[0], &results[1]);
    let n = on.4;
    let layer = n - 48;
    // before the drop the layer sleeps (the block on its shelf need not)
    assert!(on.0[0] * 10 >= layer * 9, "before the drop: {:?}", on.0);
    // the impact (about 0.25 s after the drop) wakes most of it
    let woken = on.0[1..4].iter().min().unwrap();
    assert!(*woken * 2 < n, "impact did not wake the layer: {:?}", on.0);
    // and part of it sleeps again
    assert!(on.0[5] * 10 >= n, "none asleep again at 3 s: {:?}", on.0);
    for k in 0..2 {
        assert!(
            (on.1[k] - off.1[k]).abs() < 1e-3,
            "centroid of the block: {:?} (sleep) vs {:?}",
            on.1,
            off.1
        );
    }
    // The two probes beside the walls (x = 0.0125 and 0.2375 m) sit on the
    // bump the deposit keeps at a wall (0.215 m against 0.10 m inside); its
    // height moves by 2.1 mm between two summation orders of the same run
    // without sleep (a neighbour list rebuilt every step or kept over steps),
    // so it is held to 5 mm (0.4 l0), the inner probes to 2.5 mm.
    for (k, (a, b)) in on.2.iter().zip(&off.2).enumerate() {
        let tol = if k == 0 || k + 1 == on.2.len() {
            5e-3
        } else {
            2.5e-3
        };
        assert!((a - b).abs() <= tol, "heights {:?} vs {:?}", on.2, off.2);
    }
    assert!(
        (on.3 - off.3).abs() < 0.02 * off.3,
        "peak speed {} vs {}",
        on.3,
        off.3
    );
}

/// Validation: a negative or non-finite sleep speed and a sleep_steps of 0 or
/// beyond the counter are refused, naming the field.
#[test]
fn bad_sleep_settings_are_refused_by_name() {
    for (field, value) in [
        ("sleep_speed", "-1e-3"),
        ("sleep_speed", "nan"),
        ("sleep_speed", "inf"),
        ("sleep_steps", "0"),
        ("sleep_steps", "40000"),
    ] {
        let text = format!(
            "{}\n[solver]\n{field} = {value}\n",
            std::fs::read_to_string(
                std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
                    .join("../examples/scenes/hard/rest-layer.toml")
            )
            .unwrap()
        );
        let err = Scene::from_toml_str(&text).expect_err(&format!("{field} = {value}"));
        assert!(
            err.to_string().contains(&format!("solver.{field}")),
            "{field} = {value}: {err}"
        );
    }
}

/// The sleep state is part of a snapshot: restoring in the middle of the
/// block drop (layer asleep, block falling) replays the same bits.
#[test]
fn restore_with_sleepers_replays_the_same_bits() {
    let s = drop_scene(1e-3, 1.0);
    let mut sim = Simulation::from_scene(&s).unwrap();
    sim.advance_to(1.15).unwrap();
    assert!(sim.observables().sleeping_particles >= 100);
    let snap = sim.snapshot();
    sim.advance_to(1.6).unwrap();
    let a = all_bits(&sim);
    let asleep_a = sim.observables().sleeping_particles;
    sim.restore(&snap).unwrap();
    sim.advance_to(1.6).unwrap();
    assert!(a == all_bits(&sim), "replay after restore differs");
    assert_eq!(asleep_a, sim.observables().sleeping_particles);
}

/// 3D: a concrete layer 0.1 x 0.1 x 0.05 m at rest in a closed box (l0 = 12.5
/// mm, 256 particles) falls asleep with sleep on, as the 2D layer does, and
/// keeps the invariants.
#[test]
fn three_d_layer_falls_asleep() {
    let text = r#"
name = "rest-layer-3d"
dimension = 3
particle_spacing = 0.0125
gravity = [0.0, 0.0, -9.81]
[material]
density = 2300.0
yield_stress = 125.0
plastic_viscosity = 50.0
[[walls]]
shape = "box"
min = [-0.1, -0.1, -0.1]
max = [0.2, 0.2, 0.0]
[[walls]]
shape = "box"
min = [-0.1, -0.1, -0.1]
max = [0.0, 0.2, 0.1]
[[walls]]
shape = "box"
min = [0.1, -0.1, -0.1]
max = [0.2, 0.2, 0.1]
[[walls]]
shape = "box"
min = [-0.1, -0.1, -0.1]
max = [0.2, 0.0, 0.1]
[[walls]]
shape = "box"
min = [-0.1, 0.1, -0.1]
max = [0.2, 0.2, 0.1]
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [0.1, 0.1, 0.05]
[time]
end_time = 0.5
[solver]
sleep_speed = 1e-3
"#;
    let s = Scene::from_toml_str(text).unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    let n = sim.observables().particle_count;
    assert_eq!(n, 256);
    sim.advance_to(0.5).unwrap();
    let o = sim.observables();
    eprintln!(
        "3D layer: {} of {n} asleep, vmax {:.2e}",
        o.sleeping_particles, o.max_speed_m_s
    );
    assert_eq!(o.escaped_particles, 0);
    assert_eq!(o.particle_count, n);
    assert!(sim.fluid_particles().iter().all(|p| p
        .position
        .iter()
        .chain(&p.velocity)
        .all(|v| v.is_finite())));
    assert!(
        o.sleeping_particles * 10 >= n * 9,
        "{} of {n} asleep",
        o.sleeping_particles
    );
    assert!(o.max_speed_m_s < 1e-3, "vmax {}", o.max_speed_m_s);
}
