//! A scene with an error is refused with a message that names the field.

use concrete_mps::scene::{builtin_names, builtin_text};
use concrete_mps::{Scene, SceneError, Simulation};

fn lflow_with(from: &str, to: &str) -> Result<Scene, SceneError> {
    let text = builtin_text("lflow").unwrap();
    assert!(
        text.contains(from),
        "fixture text `{from}` not in lflow.toml"
    );
    Scene::from_toml_str(&text.replacen(from, to, 1))
}

fn field_of(e: SceneError) -> String {
    match e {
        SceneError::Invalid { field, .. } => field,
        other => panic!("expected an Invalid error, got {other}"),
    }
}

#[test]
fn every_builtin_parses_and_builds() {
    for name in builtin_names() {
        let scene =
            Scene::builtin(name).unwrap_or_else(|| panic!("built-in {name} does not parse"));
        assert_eq!(scene.name, name);
        let sim = Simulation::from_scene(&scene).unwrap_or_else(|e| panic!("{name}: {e}"));
        let o = sim.observables();
        assert!(
            o.particle_count > 0 || scene.inlet.is_some(),
            "{name} has no fluid"
        );
        assert!(sim.wall_particle_count() > 0, "{name} has no walls");
    }
}

#[test]
fn physically_impossible_values_name_their_field() {
    let cases = [
        (
            "plastic_viscosity = 50.0",
            "plastic_viscosity = -1.0",
            "material.plastic_viscosity",
        ),
        ("density = 2300.0", "density = 0.0", "material.density"),
        (
            "yield_stress = 125.0",
            "yield_stress = -5.0",
            "material.yield_stress",
        ),
        ("beta = 0.02", "beta = 0.0", "material.beta"),
        // finite, positive, and past what the solver keeps finite (limits.rs):
        // 1e300 kg/m3 lost 286 of 432 particles through the walls in 0.3 s
        ("density = 2300.0", "density = 1e300", "material.density"),
        (
            "plastic_viscosity = 50.0",
            "plastic_viscosity = 1e300",
            "material.plastic_viscosity",
        ),
        (
            "yield_stress = 125.0",
            "yield_stress = 1e7",
            "material.yield_stress",
        ),
        ("beta = 0.02", "beta = 1e-12", "material.beta"),
        (
            "particle_spacing = 0.008333333333333333",
            "particle_spacing = 0.0",
            "particle_spacing",
        ),
        ("dimension = 2", "dimension = 4", "dimension"),
        ("gravity = [0.0, -9.81]", "gravity = [0.0]", "gravity"),
        // 1e5 m/s2 lost particles through the walls (limits::MAX_GRAVITY)
        ("gravity = [0.0, -9.81]", "gravity = [0.0, -1e5]", "gravity"),
        ("end_time = 180.0", "end_time = -1.0", "time.end_time"),
        ("courant = 0.2", "courant = 5.0", "time.courant"),
        // Beyond the walls across the flow (above them is open: see scene::walls_box).
        ("max = [0.1, 0.3]", "max = [1.5, 0.3]", "fluid[0]"),
        ("origin = 0.1 ", "origin = nan ", "observe.origin"),
        ("min = [0.1, 0.15]", "min = [0.2, 0.15]", "walls[3].max"),
    ];
    for (from, to, field) in cases {
        let err = lflow_with(from, to).expect_err(to);
        let msg = err.to_string();
        assert_eq!(field_of(err), field, "for `{to}`: {msg}");
        assert!(msg.contains(field), "message must name the field: {msg}");
    }
}

/// A Herschel-Bulkley index without a yield stress would be ignored (the law
/// is then the plain plastic viscosity): refused, naming the index; with a
/// yield stress, or at n = 1, the same material passes.
#[test]
fn a_flow_index_without_a_yield_stress_is_refused() {
    let hb = |tau: &str, n: &str| {
        lflow_with(
            "model = \"bingham\"\n",
            &format!("model = \"herschel-bulkley\"\nflow_index = {n}\n"),
        )
        .and_then(|s| {
            let mut s = s;
            s.material.yield_stress = tau.parse().unwrap();
            s.validate().map(|()| s)
        })
    };
    let err = hb("0.0", "0.5").unwrap_err();
    let msg = err.to_string();
    assert_eq!(field_of(err), "material.flow_index", "{msg}");
    assert!(
        msg.contains("flow_index = 0.5") && msg.contains("yield_stress"),
        "{msg}"
    );
    assert!(hb("125.0", "0.5").is_ok());
    assert!(hb("0.0", "1.0").is_ok());
}

#[test]
fn syntax_and_type_errors_give_line_and_field() {
    // wrong type
    let err = lflow_with("yield_stress = 125.0", "yield_stress = \"a lot\"").unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, SceneError::Parse(_)));
    assert!(
        msg.contains("yield_stress") && msg.contains("line"),
        "{msg}"
    );
    // unknown field (a typo)
    let msg = lflow_with("beta = 0.02", "betta = 0.02")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("betta"), "{msg}");
    // truncated file
    let text = builtin_text("lflow").unwrap();
    for cut in [10, 200, text.len() / 2, text.len() - 30] {
        let r = Scene::from_toml_str(&text[..cut]);
        assert!(r.is_err(), "truncated at {cut} bytes must be refused");
    }
}

fn slump_flow_with(from: &str, to: &str) -> Result<Scene, SceneError> {
    let text = builtin_text("slump-flow").unwrap();
    assert!(
        text.contains(from),
        "fixture text `{from}` not in slump-flow.toml"
    );
    Scene::from_toml_str(&text.replacen(from, to, 1))
}

/// The 3D fields: fluid frustums, the spread measure, cylinders.
#[test]
fn three_d_fields_name_their_field() {
    let cases = [
        (
            "radius_a = 0.1",
            "radius_a = -0.1",
            "fluid_shapes[0].radius_a",
        ),
        (
            "radius_a = 0.1\nradius_b = 0.05",
            "radius_a = 0.0\nradius_b = 0.0",
            "fluid_shapes[0].radius_b",
        ),
        (
            "radius_b = 0.05",
            "radius_b = nan",
            "fluid_shapes[0].radius_b",
        ),
        (
            "b = [0.0, 0.0, 0.3]",
            "b = [0.0, 0.0, 0.0]",
            "fluid_shapes[0].b",
        ),
        ("b = [0.0, 0.0, 0.3]", "b = [0.0, 0.3]", "fluid_shapes[0].b"),
        (
            "radius_a = 0.1\nradius_b = 0.05",
            "radius_a = 0.004\nradius_b = 0.004",
            "fluid_shapes[0]",
        ),
        (
            "b = [0.0, 0.0, 0.3]",
            "b = [0.9, 0.0, 0.3]",
            "fluid_shapes[0]",
        ),
        (
            "spread_center = [0.0, 0.0, 0.0]",
            "spread_center = [0.0, 0.0]",
            "observe.spread_center",
        ),
        (
            "spread_arrival_diameters = [0.5]",
            "spread_arrival_diameters = [-0.5]",
            "observe.spread_arrival_diameters[0]",
        ),
        (
            "spread_center = [0.0, 0.0, 0.0]",
            "",
            "observe.spread_arrival_diameters",
        ),
        ("dimension = 3", "dimension = 2", "gravity"),
    ];
    for (from, to, field) in cases {
        let err = slump_flow_with(from, to).expect_err(to);
        let msg = err.to_string();
        assert_eq!(field_of(err), field, "for `{to}`: {msg}");
        assert!(msg.contains(field), "message must name the field: {msg}");
    }
    // An unknown shape or a misspelt key is a parse error naming it.
    let msg = slump_flow_with("shape = \"frustum\"", "shape = \"cone\"")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("cone"), "{msg}");
    let msg = slump_flow_with("radius_b = 0.05", "radius_top = 0.05")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("radius_top"), "{msg}");
    // A cylinder bar of zero length, and a cylinder wall in 2D.
    let text = builtin_text("formwork-pour").unwrap().replacen(
        "b = [0.31, 0.11, 0.6]",
        "b = [0.31, 0.11, 0.0]",
        1,
    );
    let err = Scene::from_toml_str(&text).unwrap_err();
    assert_eq!(field_of(err), "walls[5].b");
}

#[test]
fn absurd_size_is_refused_before_allocating() {
    let t0 = std::time::Instant::now();
    let err = lflow_with(
        "particle_spacing = 0.008333333333333333",
        "particle_spacing = 1e-7",
    )
    .unwrap_err();
    assert_eq!(field_of(err), "particle_spacing");
    assert!(t0.elapsed().as_secs_f64() < 1.0);
}

#[test]
fn unknown_scene_is_named() {
    let msg = Scene::load("no-such-scene").unwrap_err().to_string();
    assert!(msg.contains("no-such-scene"), "{msg}");
}

#[test]
fn bad_api_values_are_refused_and_state_kept() {
    let mut sim = Simulation::from_scene(&Scene::builtin("lflow").unwrap()).unwrap();
    let before = sim.snapshot();
    for (tau, eta, name) in [
        (f64::NAN, 50.0, "yield_stress"),
        (-1.0, 50.0, "yield_stress"),
        (125.0, 0.0, "plastic_viscosity"),
        (125.0, f64::INFINITY, "plastic_viscosity"),
        (1e7, 50.0, "yield_stress"),
        (125.0, 1e300, "plastic_viscosity"),
    ] {
        let msg = sim.set_rheology(tau, eta).unwrap_err().to_string();
        assert!(msg.contains(name), "{msg}");
    }
    assert!(sim
        .set_density(-3.0)
        .unwrap_err()
        .to_string()
        .contains("density"));
    let msg = sim.set_density(1e300).unwrap_err().to_string();
    assert!(
        msg.contains("density") && msg.contains("[0.01, 1e5] kg/m3"),
        "{msg}"
    );
    assert!(sim.set_beta(0.0).unwrap_err().to_string().contains("beta"));
    assert!(sim
        .set_beta(1e-12)
        .unwrap_err()
        .to_string()
        .contains("beta"));
    // lflow has no inlet: a positive pour rate is refused, 0 is fine
    assert!(sim
        .set_pour_rate(1e-3)
        .unwrap_err()
        .to_string()
        .contains("pour_rate"));
    assert!(sim
        .set_pour_rate(-1.0)
        .unwrap_err()
        .to_string()
        .contains("pour_rate"));
    assert!(sim.set_pour_rate(0.0).is_ok());
    assert!(sim.advance_to(f64::NAN).is_err());
    assert_eq!(
        sim.snapshot(),
        before,
        "refused values must leave the state unchanged"
    );
}

/// A pour faster than 10 m/s through the nozzle is refused in the scene file and
/// through the API (channel-pour's nozzle: 6 sites x 1 cm x 0.2 m, 0.12 m3/s).
/// At 20 m/s the pour lost 46 particles through the walls in 0.3 s; at 100 m3/s
/// the step shrank so far that 3 ms took a minute.
#[test]
fn a_pour_past_the_nozzles_limit_is_refused() {
    let text = builtin_text("channel-pour").unwrap();
    let scene = Scene::from_toml_str(text).unwrap();
    let max = scene.max_pour_rate().unwrap();
    assert!((max - 0.12).abs() < 1e-12, "{max}");
    assert_eq!(Scene::builtin("lflow").unwrap().max_pour_rate(), None);
    for (from, to, field) in [
        ("rate = 2.0e-3", "rate = 1.0", "inlet.rate"),
        (
            "rate = 2.0e-3",
            "rate = 2.0e-3\nschedule = [[0.0, 0.01], [5.0, 0.5]]",
            "inlet.schedule[1][1]",
        ),
    ] {
        assert!(text.contains(from));
        let err = Scene::from_toml_str(&text.replacen(from, to, 1)).expect_err(to);
        let msg = err.to_string();
        assert_eq!(field_of(err), field, "{msg}");
        assert!(msg.contains("at most 0.12 m3/s"), "{msg}");
    }
    let mut sim = Simulation::from_scene(&scene).unwrap();
    let before = sim.snapshot();
    let msg = sim.set_pour_rate(1.0).unwrap_err().to_string();
    assert!(msg.contains("pour_rate") && msg.contains("10 m/s"), "{msg}");
    assert_eq!(sim.snapshot(), before);
    assert!(sim.set_pour_rate(max).is_ok());
}

#[test]
fn particle_shifting_out_of_range_names_its_field() {
    let with = |value: &str| {
        let text = format!(
            "{}\n[solver]\nparticle_shifting = {value}\n",
            builtin_text("lflow").unwrap()
        );
        Scene::from_toml_str(&text)
    };
    for bad in ["-0.1", "nan", "inf", "20.0"] {
        let err = with(bad).expect_err(bad);
        let msg = err.to_string();
        assert_eq!(field_of(err), "solver.particle_shifting", "{bad}: {msg}");
    }
    assert_eq!(with("0.0").unwrap().solver.particle_shifting, 0.0);
    // the default when the field is absent
    let default = Scene::from_toml_str(builtin_text("lflow").unwrap()).unwrap();
    assert_eq!(
        default.solver.particle_shifting,
        concrete_mps::scene::DEFAULT_PARTICLE_SHIFTING
    );
}

#[test]
fn surface_ramp_outside_its_range_names_its_field() {
    let with = |solver: &str| {
        let text = format!("{}\n[solver]\n{solver}\n", builtin_text("lflow").unwrap());
        Scene::from_toml_str(&text)
    };
    // at or below the threshold in force (0.97 in 2D, or the scene's), above 1, not finite
    for bad in [
        "surface_ramp = 0.97",
        "surface_ramp = 0.5",
        "surface_ramp = 1.01",
        "surface_ramp = nan",
        "surface_threshold = 0.95\nsurface_ramp = 0.94",
    ] {
        let err = with(bad).expect_err(bad);
        let msg = err.to_string();
        assert_eq!(field_of(err), "solver.surface_ramp", "{bad}: {msg}");
    }
    let ok = with("surface_threshold = 0.95\nsurface_ramp = 0.96").unwrap();
    assert_eq!(ok.solver.surface_ramp, Some(0.96));
    // off unless asked for, and left out of a written scene when off
    let default = Scene::from_toml_str(builtin_text("lflow").unwrap()).unwrap();
    assert_eq!(default.solver.surface_ramp, None);
    assert!(!default.to_toml().contains("surface_ramp"));
}
