//! The energy budget (`observe.energy_budget`, `concrete_mps::energy`):
//! its phases add up, step by step, to the fluid's change of mechanical
//! energy measured from outside; each scene kind books the phases it has
//! (water, concrete, a pour); a free fall books gravity's work as
//! symplectic Euler does it; a snapshot carries the sums on.

mod common;

use concrete_mps::{PhaseEnergies, Scene, Simulation};

/// The fluid's mechanical energy `sum m (|u|^2/2 - g.x)` (J), from the
/// particles as a user reads them (the invariant checker's potential energy).
fn mechanical_energy(sim: &Simulation) -> f64 {
    let s = sim.scene();
    let m = s.material.density * s.particle_volume();
    let ps = sim.fluid_particles();
    let kinetic: f64 = ps
        .iter()
        .map(|p| 0.5 * m * p.velocity.iter().map(|v| v * v).sum::<f64>())
        .sum();
    kinetic + common::potential_energy(sim, &ps)
}

/// Runs `steps` steps of `scene` with the budget on, checks every step's
/// closure, and returns the sums since the start.
fn closed_budget(mut scene: Scene, steps: usize) -> PhaseEnergies {
    scene.observe.energy_budget = true;
    let name = scene.name.clone();
    let mut sim = Simulation::from_scene(&scene).unwrap();
    let e_start = mechanical_energy(&sim);
    let mut e_prev = e_start;
    for k in 0..steps {
        sim.step().unwrap();
        let b = sim.energy_budget().expect("the budget is on");
        let e_now = mechanical_energy(&sim);
        // round-off of sums of a few thousand terms of the size of the energy
        let tol = 1e-10 * e_now.abs().max(1e-3);
        let kinetic = sim.observables().kinetic_energy_j;
        assert!(
            (kinetic + b.potential_energy_j - e_now).abs() <= tol,
            "{name} step {k}: kinetic {kinetic} + budget's potential {} against {e_now}",
            b.potential_energy_j
        );
        assert!(
            (b.last_step.total() - (e_now - e_prev)).abs() <= tol,
            "{name} step {k}: phases sum to {} but the energy changed by {}: {:?}",
            b.last_step.total(),
            e_now - e_prev,
            b.last_step
        );
        assert!(
            (b.since_start.total() - (e_now - e_start)).abs() <= tol * (k + 1) as f64,
            "{name} step {k}: sums since the start {} against {}",
            b.since_start.total(),
            e_now - e_start
        );
        e_prev = e_now;
    }
    sim.energy_budget().unwrap().since_start
}

#[test]
fn the_phases_add_up_to_the_change_of_energy_for_water_concrete_and_a_pour() {
    // water: gravity's work, the pressure, the guards and the shift all act
    let water = closed_budget(Scene::builtin("dam-break").unwrap(), 60);
    assert!(
        water.prediction_j < 0.0 && water.correction_j != 0.0,
        "{water:?}"
    );
    assert!(water.shift_j != 0.0, "the dam break shifts: {water:?}");
    assert_eq!(water.inlet_j, 0.0);
    // concrete: the implicit viscous step in the prediction
    let concrete = closed_budget(Scene::builtin("lflow").unwrap(), 80);
    assert!(concrete.prediction_j != 0.0 && concrete.correction_j != 0.0);
    // a pour: new particles bring their energy in through the inlet
    let pour = closed_budget(Scene::builtin("channel-pour").unwrap(), 200);
    assert!(
        pour.inlet_j > 0.0,
        "the nozzle adds particles above the floor: {pour:?}"
    );
}

/// Four particles falling freely (a 2 x 2 block far from the walls: every one
/// a free-surface particle at p = 0, no viscous force between equal
/// velocities). Symplectic Euler, `u += g dt` then `x += u dt`, changes
/// `|u|^2/2 - g.x` by `-g^2 dt^2 / 2` per particle and step, whatever the
/// velocity: the prediction books exactly that and no other phase acts.
#[test]
fn a_free_fall_books_gravity_as_symplectic_euler() {
    let toml = r#"
name = "free-fall"
dimension = 2
particle_spacing = 0.01
out_of_plane_width = 1.0
gravity = [0.0, -9.81]

[material]
model = "newtonian"
density = 1000.0
yield_stress = 0.0
plastic_viscosity = 1.0e-3

[[walls]]
shape = "box"
min = [-0.1, -0.1]
max = [0.3, 0.0]

[[walls]]
shape = "box"
min = [-0.1, -0.1]
max = [0.0, 1.0]

[[walls]]
shape = "box"
min = [0.2, -0.1]
max = [0.3, 1.0]

[[fluid]]
min = [0.09, 0.8]
max = [0.11, 0.82]

[time]
end_time = 1.0

[observe]
energy_budget = true
"#;
    let scene = Scene::from_toml_str(toml).unwrap();
    let m = scene.material.density * scene.particle_volume();
    let g: f64 = 9.81;
    let mut sim = Simulation::from_scene(&scene).unwrap();
    assert_eq!(sim.observables().particle_count, 4);
    let mut v_last = 0.0;
    for k in 0..40 {
        sim.step().unwrap();
        let dt = sim.observables().dt_s;
        let b = sim.energy_budget().unwrap();
        let s = b.last_step;
        let expected = -0.5 * 4.0 * m * g * g * dt * dt;
        assert!(
            (s.prediction_j - expected).abs() <= 1e-6 * expected.abs(),
            "step {k}: prediction {} against {expected}",
            s.prediction_j
        );
        for (name, v) in [
            ("correction", s.correction_j),
            ("first guard", s.first_guard_j),
            ("second guard", s.second_guard_j),
            ("shift", s.shift_j),
            ("wall guard", s.wall_guard_j),
            ("escaped", s.escaped_j),
            ("inlet", s.inlet_j),
        ] {
            assert!(
                v.abs() <= 1e-6 * expected.abs(),
                "step {k}: {name} booked {v}"
            );
        }
        v_last = sim.fluid_particles()[0].velocity[1];
    }
    // it did fall: about g t after 40 steps
    assert!(v_last < -0.05, "fall speed {v_last}");
}

#[test]
fn the_budget_is_off_by_default_and_a_snapshot_carries_it_on() {
    let mut plain = Simulation::from_scene(&Scene::builtin("dam-break").unwrap()).unwrap();
    assert!(plain.energy_budget().is_none());

    let mut scene = Scene::builtin("dam-break").unwrap();
    scene.observe.energy_budget = true;
    let mut a = Simulation::from_scene(&scene).unwrap();
    for _ in 0..15 {
        a.step().unwrap();
    }
    let snap = a.snapshot();
    // the budget is part of the scene's fingerprint: a run without one
    // refuses the snapshot rather than book from the middle
    assert!(plain.restore(&snap).is_err());
    let mut b = Simulation::from_scene(&scene).unwrap();
    b.restore(&snap).unwrap();
    for _ in 0..15 {
        a.step().unwrap();
        b.step().unwrap();
    }
    let (ba, bb) = (a.energy_budget().unwrap(), b.energy_budget().unwrap());
    assert_eq!(ba, bb, "the restored run books what the original books");
    assert!(ba.since_start.total() != ba.last_step.total());
}
