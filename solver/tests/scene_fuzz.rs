//! Bad input for the scene parser (issue 6): random mutations of the built-in
//! scenes (truncations, deleted / duplicated lines, values replaced by wrong types,
//! huge, tiny and non-finite numbers, garbage) must never panic; every refusal
//! names a field (`SceneError::Invalid`) or a parse position (`SceneError::Parse`
//! with line and column). Scenes that still validate are built with a capped
//! particle count and stepped once: an error is fine, a panic is not. Absurd sizes
//! are refused quickly, before anything is allocated.

use std::time::{Duration, Instant};

use concrete_mps::scene::BUILTINS;
use concrete_mps::{Scene, SceneError, Simulation};
use proptest::prelude::*;

/// Top-level keys of a scene: the first segment of every field an error may name.
const TOP_LEVEL: &[&str] = &[
    "name",
    "description",
    "dimension",
    "particle_spacing",
    "out_of_plane_width",
    "material",
    "gravity",
    "walls",
    "gates",
    "fluid",
    "fluid_shapes",
    "inlet",
    "time",
    "observe",
    "solver",
];

/// Values that replace a `key = value` right-hand side.
const NASTY: &[&str] = &[
    "0",
    "-0.0",
    "-1",
    "1e308",
    "-1e308",
    "1.7976931348623157e308",
    "5e-324",
    "1e-300",
    "1e400",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "+inf",
    "18446744073709551615",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "0x7fffffff",
    "\"text\"",
    "''",
    "true",
    "[]",
    "[0.0]",
    "[1.0, 2.0, 3.0, 4.0]",
    "[nan, nan]",
    "[1e308, -1e308]",
    "[[1.0, 2.0], [3.0]]",
    "{}",
    "{ a = 1 }",
    "1979-05-27T07:32:00Z",
    "\"newtonian\"",
    "\"herschel-bulkley\"",
    "\"papanastasiou\"",
    "\"box\"",
    "\"polyline\"",
    "\"cylinder\"",
    "1e-7",
    "1e-12",
    "3",
    "2",
    "1",
];

fn base_texts() -> Vec<&'static str> {
    BUILTINS.iter().map(|(_, t)| *t).collect()
}

/// The check every result must pass. `Ok` scenes are built (particle count capped)
/// and stepped once.
fn check_result(text: &str, r: Result<Scene, SceneError>) -> Result<(), TestCaseError> {
    match r {
        Ok(mut scene) => {
            // A scene that validates must survive a build and a step (errors allowed).
            scene.solver.max_particles = scene.solver.max_particles.min(20_000);
            if scene.validate().is_ok() {
                let t0 = Instant::now();
                if let Ok(mut sim) = Simulation::from_scene(&scene) {
                    let _ = sim.step();
                    let o = sim.observables();
                    prop_assert!(
                        o.particle_count == sim.fluid_particles().len(),
                        "count mismatch"
                    );
                }
                prop_assert!(
                    t0.elapsed() < Duration::from_secs(20),
                    "build + one step took {:?}",
                    t0.elapsed()
                );
            }
        }
        Err(SceneError::Invalid { field, reason }) => {
            let head = field.split(['.', '[']).next().unwrap_or("");
            prop_assert!(
                TOP_LEVEL.contains(&head),
                "Invalid names no scene field: {field:?} ({reason})\n--- text:\n{text}"
            );
            prop_assert!(!reason.trim().is_empty(), "empty reason for {field}");
        }
        Err(SceneError::Parse(msg)) => {
            // The TOML parser gives "TOML parse error at line L, column C" and what is wrong.
            prop_assert!(
                msg.contains("line") && msg.contains("column"),
                "parse error without a position: {msg}\n--- text:\n{text}"
            );
        }
        Err(e @ SceneError::Unknown(..)) => {
            prop_assert!(false, "from_toml_str returned Unknown: {e}");
        }
    }
    Ok(())
}

fn run_timed(text: &str) -> Result<Result<Scene, SceneError>, TestCaseError> {
    let t0 = Instant::now();
    let r = Scene::from_toml_str(text);
    prop_assert!(
        t0.elapsed() < Duration::from_secs(1),
        "parse + validate took {:?}",
        t0.elapsed()
    );
    Ok(r)
}

/// Lines of the form `key = value` (not table headers, not comments).
fn assignment_lines(text: &str) -> Vec<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| {
            let t = l.trim_start();
            !t.starts_with('#') && !t.starts_with('[') && t.contains(" = ")
        })
        .map(|(i, _)| i)
        .collect()
}

fn replace_value(text: &str, line: usize, value: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i == line {
                let k = l.find(" = ").unwrap_or(l.len());
                format!("{} = {value}", &l[..k])
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn cut_at(text: &str, frac: f64) -> &str {
    let mut k = ((text.len() as f64) * frac) as usize;
    while k > 0 && !text.is_char_boundary(k) {
        k -= 1;
    }
    &text[..k.min(text.len())]
}

#[derive(Debug, Clone)]
enum Mutation {
    Truncate(f64),
    Replace(usize, usize),
    ScaleNumber(usize, i32),
    Delete(usize),
    Duplicate(usize),
    Insert(f64, String),
    Swap(usize, usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (0.0f64..1.0).prop_map(Mutation::Truncate),
        (any::<usize>(), 0..NASTY.len()).prop_map(|(l, v)| Mutation::Replace(l, v)),
        (any::<usize>(), -40i32..40).prop_map(|(l, e)| Mutation::ScaleNumber(l, e)),
        any::<usize>().prop_map(Mutation::Delete),
        any::<usize>().prop_map(Mutation::Duplicate),
        (0.0f64..1.0, prop::collection::vec(any::<char>(), 1..12))
            .prop_map(|(f, c)| Mutation::Insert(f, c.into_iter().collect())),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::Swap(a, b)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let assigns = assignment_lines(text);
    let needs_assign = matches!(m, Mutation::Replace(..) | Mutation::ScaleNumber(..));
    if lines.is_empty() || (needs_assign && assigns.is_empty()) {
        return text.to_string();
    }
    match m {
        Mutation::Truncate(f) => cut_at(text, *f).to_string(),
        Mutation::Replace(l, v) => {
            let line = assigns[l % assigns.len()];
            replace_value(text, line, NASTY[*v])
        }
        Mutation::ScaleNumber(l, e) => {
            let line = assigns[l % assigns.len()];
            let rhs = lines[line].split(" = ").nth(1).unwrap_or("").trim();
            match rhs.split('#').next().unwrap_or("").trim().parse::<f64>() {
                Ok(x) => replace_value(text, line, &format!("{:e}", x * 10f64.powi(*e))),
                Err(_) => text.to_string(),
            }
        }
        Mutation::Delete(l) => {
            let k = l % lines.len();
            let mut v = lines.clone();
            v.remove(k);
            v.join("\n")
        }
        Mutation::Duplicate(l) => {
            let k = l % lines.len();
            let mut v = lines.clone();
            v.insert(k, lines[k]);
            v.join("\n")
        }
        Mutation::Insert(f, s) => {
            let head = cut_at(text, *f);
            format!("{head}{s}{}", &text[head.len()..])
        }
        Mutation::Swap(a, b) => {
            let (a, b) = (a % lines.len(), b % lines.len());
            let mut v = lines.clone();
            v.swap(a, b);
            v.join("\n")
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 1000,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    /// One to three random mutations of a built-in scene.
    #[test]
    fn mutated_builtin_scenes_never_panic(
        base in 0..BUILTINS.len(),
        muts in prop::collection::vec(mutation(), 1..4),
    ) {
        let mut text = base_texts()[base].to_string();
        for m in &muts {
            text = apply(&text, m);
        }
        let r = run_timed(&text)?;
        check_result(&text, r)?;
    }

    /// Arbitrary text (mostly not TOML at all).
    #[test]
    fn arbitrary_text_never_panics(text in ".{0,200}") {
        let r = run_timed(&text)?;
        check_result(&text, r)?;
    }

    /// Every numeric field of lflow set to a random finite or non-finite value:
    /// the scene validates, or the error names exactly that field's path.
    #[test]
    fn any_numeric_value_in_any_field(line in any::<usize>(), bits in any::<u64>()) {
        let base = base_texts()[0];
        let assigns = assignment_lines(base);
        let line = assigns[line % assigns.len()];
        let x = f64::from_bits(bits);
        let lit = if x.is_nan() { "nan".to_string() } else if x.is_infinite() {
            if x > 0.0 { "inf".to_string() } else { "-inf".to_string() }
        } else { format!("{x:e}") };
        let text = replace_value(base, line, &lit);
        let r = run_timed(&text)?;
        check_result(&text, r)?;
    }
}

// ---------------------------------------------------------------- absurd sizes

fn refused_quickly(text: &str, field: &str) {
    let t0 = Instant::now();
    let r = Scene::from_toml_str(text);
    let dt = t0.elapsed();
    assert!(dt < Duration::from_secs(1), "took {dt:?}");
    match r {
        Err(SceneError::Invalid { field: f, reason }) => {
            assert_eq!(f, field, "{reason}");
        }
        other => panic!("expected Invalid({field}), got {other:?}"),
    }
}

/// lflow at l0 = 1e-7 m would need ~5e13 lattice points: refused in < 1 s, naming
/// `particle_spacing`, without allocating (the count is checked in f64 first).
#[test]
fn spacing_for_1e12_particles_is_refused_quickly() {
    let lflow = Scene::load("lflow").unwrap();
    let text = lflow.to_toml().replace(
        "particle_spacing = 0.008333333333333333",
        "particle_spacing = 1e-7",
    );
    assert!(text.contains("particle_spacing = 1e-7"));
    refused_quickly(&text, "particle_spacing");
    // the same through the API: a spacing changed on a parsed scene
    let mut s = lflow.clone();
    s.particle_spacing = 1e-7;
    let t0 = Instant::now();
    assert!(Simulation::from_scene(&s).is_err());
    assert!(t0.elapsed() < Duration::from_secs(1));
}

/// 3D: a 100 m cube at 1 mm (1e15 points), a fluid block 1e6 m long at 1 cm,
/// an extent of 1e300 m: all refused quickly.
#[test]
fn absurd_extents_are_refused_quickly() {
    let cube = r#"
name = "cube"
dimension = 3
particle_spacing = 0.001
gravity = [0.0, 0.0, -9.81]
[material]
density = 2300.0
plastic_viscosity = 50.0
[[walls]]
shape = "box"
min = [-1.0, -1.0, -1.0]
max = [100.0, 100.0, 0.0]
[[fluid]]
min = [0.0, 0.0, 0.0]
max = [100.0, 100.0, 100.0]
[time]
end_time = 1.0
"#;
    refused_quickly(cube, "particle_spacing");
    let long = cube
        .replace("dimension = 3", "dimension = 2")
        .replace("particle_spacing = 0.001", "particle_spacing = 0.01")
        .replace("[0.0, 0.0, -9.81]", "[0.0, -9.81]")
        .replace("[-1.0, -1.0, -1.0]", "[-1.0, -1.0]")
        .replace("[100.0, 100.0, 0.0]", "[1e6, 0.0]")
        .replace("min = [0.0, 0.0, 0.0]", "min = [0.0, 0.0]")
        .replace("[100.0, 100.0, 100.0]", "[1e6, 1.0]");
    refused_quickly(&long, "particle_spacing");
    let huge = long
        .replace("[1e6, 0.0]", "[1e300, 0.0]")
        .replace("[1e6, 1.0]", "[1e300, 1.0]");
    refused_quickly(&huge, "particle_spacing");
    let inf = long
        .replace("[1e6, 0.0]", "[1e308, 0.0]")
        .replace("min = [-1.0, -1.0]", "min = [-1e308, -1.0]");
    let t0 = Instant::now();
    assert!(Scene::from_toml_str(&inf).is_err());
    assert!(t0.elapsed() < Duration::from_secs(1));
}

/// `solver.max_particles` is the scene's own ceiling, but raising it to u64::MAX
/// must not let a 1e12-particle lattice through to the allocation in setup::build.
#[test]
fn raised_max_particles_does_not_disable_the_size_guard() {
    let lflow = Scene::load("lflow").unwrap();
    let mut s = lflow.clone();
    s.particle_spacing = 1e-7;
    s.solver.max_particles = u64::MAX;
    let t0 = Instant::now();
    // Only validation is called: from_scene would try to allocate terabytes.
    let r = s.validate();
    assert!(t0.elapsed() < Duration::from_secs(1));
    assert!(
        matches!(&r, Err(SceneError::Invalid { field, .. }) if field.starts_with("solver.max_particles") || field == "particle_spacing"),
        "a scene asking for ~5e13 lattice points validates: {r:?}"
    );
}

/// Deeply nested arrays, a very long array and a very long string: an error, no
/// stack overflow, in well under a second.
#[test]
fn deep_nesting_and_long_values() {
    let base = Scene::load("lflow").unwrap().to_toml();
    for depth in [64usize, 1000, 20_000] {
        let nested = format!("{}1.0{}", "[".repeat(depth), "]".repeat(depth));
        let text = base.replacen("gravity = [", &format!("gravity = [{nested}, "), 1);
        let t0 = Instant::now();
        let r = Scene::from_toml_str(&text);
        assert!(r.is_err(), "depth {depth} accepted");
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "depth {depth}: {:?}",
            t0.elapsed()
        );
    }
    let long: Vec<String> = (0..200_000).map(|k| format!("{k}.0")).collect();
    let text = base.replacen(
        "gravity = [",
        &format!("gravity = [{}, ", long.join(", ")),
        1,
    );
    let t0 = Instant::now();
    match Scene::from_toml_str(&text) {
        Err(SceneError::Invalid { field, .. }) => assert_eq!(field, "gravity"),
        other => panic!("200000-component gravity: {other:?}"),
    }
    assert!(t0.elapsed() < Duration::from_secs(1));
    let name = "x".repeat(5_000_000);
    let text = base.replacen("name = \"lflow\"", &format!("name = \"{name}\""), 1);
    assert!(text.len() > 5_000_000);
    let t0 = Instant::now();
    let _ = Scene::from_toml_str(&text);
    assert!(t0.elapsed() < Duration::from_secs(2));
}

/// Wrong types and missing sections name the field (with the parser's position).
#[test]
fn wrong_types_name_the_field_and_position() {
    let base = Scene::load("lflow").unwrap().to_toml();
    let cases = [
        (
            "particle_spacing = 0.008333333333333333",
            "particle_spacing = \"fine\"",
            "particle_spacing",
        ),
        ("dimension = 2", "dimension = 2.5", "dimension"),
        ("dimension = 2", "dimension = -2", "dimension"),
        (
            "yield_stress = 125.0",
            "yield_stress = [125.0]",
            "yield_stress",
        ),
        ("stop_rule = true", "stop_rule = 1", "stop_rule"),
        ("wall_layers = 2", "wall_layers = 4294967296", "wall_layers"),
    ];
    for (from, to, field) in cases {
        assert!(base.contains(from), "{from} not in the scene text");
        let text = base.replacen(from, to, 1);
        match Scene::from_toml_str(&text) {
            Err(SceneError::Parse(msg)) => {
                assert!(
                    msg.contains(field),
                    "{to}: message does not name {field}: {msg}"
                );
                assert!(msg.contains("line"), "{to}: no position: {msg}");
            }
            other => panic!("{to}: expected a parse error, got {other:?}"),
        }
    }
    // an unknown key is refused by name
    let text = base.replacen("[material]", "[material]\nyield_stres = 3.0", 1);
    match Scene::from_toml_str(&text) {
        Err(SceneError::Parse(msg)) => assert!(msg.contains("yield_stres"), "{msg}"),
        other => panic!("unknown key: {other:?}"),
    }
}

/// `Scene::load` of things that are not scene files.
#[test]
fn load_refuses_non_files() {
    for p in ["", "/", "/nonexistent/scene.toml", "/proc/self/mem"] {
        let t0 = Instant::now();
        assert!(Scene::load(p).is_err(), "{p:?} loaded");
        assert!(t0.elapsed() < Duration::from_secs(1));
    }
}

/// A scene path that never ends (a character device, a FIFO fed forever) must be
/// refused after a bounded read, not read into memory until it runs out.
#[test]
fn load_of_an_endless_file_is_bounded() {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(Scene::load("/dev/zero").is_err());
    });
    match rx.recv_timeout(Duration::from_millis(500)) {
        Ok(is_err) => assert!(is_err, "/dev/zero loaded as a scene"),
        Err(_) => {
            // The reader keeps allocating: end the process before it takes the machine.
            eprintln!("Scene::load(\"/dev/zero\") still reading after 0.5 s: unbounded read");
            std::process::exit(101);
        }
    }
}
