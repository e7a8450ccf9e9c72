//! `concrete-mps validate --quick`, in-process: every case that runs passes its
//! quick threshold, and `validation.json` has the keys of issue 5.

use concrete_mps::cli::validate::{validate, ValidateArgs};

#[test]
fn validate_quick_passes_and_writes_the_report() {
    let out = std::env::temp_dir().join(format!("concrete-mps-validate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let rows = validate(&ValidateArgs {
        quick: true,
        out: Some(out.clone()),
        quiet: true,
        ..Default::default()
    })
    .unwrap();

    for case in concrete_mps::validate::CASES {
        assert!(rows.iter().any(|r| r.case == *case), "no row for {case}");
    }
    for r in &rows {
        println!("{}", concrete_mps::validate::report::row_line(r));
    }
    for r in &rows {
        assert!(
            r.particles > 0 && r.steps > 0 && r.wall_time_s > 0.0,
            "{r:?}"
        );
        assert_ne!(
            r.passed,
            Some(false),
            "{} failed its quick threshold: {r:?}",
            r.case
        );
    }
    // Every running case has at least one judged row.
    for case in [
        "hydrostatic",
        "dam-break",
        "bingham-poiseuille",
        "slump-arrest",
        "lflow-convergence",
        "lflow-timestep",
    ] {
        assert!(
            rows.iter()
                .any(|r| r.case == case && r.passed == Some(true)),
            "{case} has no passing judged row"
        );
    }

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("validation.json")).unwrap())
            .unwrap();
    let list = json.as_array().expect("validation.json is a list");
    assert_eq!(list.len(), rows.len());
    for obj in list {
        for key in [
            "case",
            "spacing_m",
            "particles",
            "steps",
            "wall_time_s",
            "error",
            "threshold",
            "passed",
            "ppe_iterations_mean",
        ] {
            assert!(obj.get(key).is_some(), "key {key} missing in {obj}");
        }
    }
    assert!(list.iter().any(|o| o["case"] == "slump-arrest"
        && o.get("beta").is_some()
        && o.get("model").is_some()));
    // The shallow-layer model handed each slump's deposit at 2 s ends near the
    // run at 4 s (measured 1.5 / 1.1 % at 20 mm, beta 0.02 / 0.001; 0.3 / 0.6 % while
    // unyielded particles still shifted); a model that did not move
    // would sit at the 2 s front, about 8 % behind.
    for o in list.iter().filter(|o| o["case"] == "slump-arrest") {
        let e = o["error_vs_lubrication"]
            .as_f64()
            .expect("error_vs_lubrication");
        assert!(
            e < 0.03,
            "slump run-out {e} away from the shallow-layer model: {o}"
        );
    }
    let md = std::fs::read_to_string(out.join("VALIDATION.md")).unwrap();
    assert!(md.contains("| case |") && md.contains("bingham-poiseuille"));
    assert!(out.join("validation-work-precision.png").exists());
    let _ = std::fs::remove_dir_all(&out);
}
