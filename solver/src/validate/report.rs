//! `validation.json` and the Markdown table of `docs/VALIDATION.md`.

use super::{observed_order, Row};

/// Where and when the figures were taken.
#[derive(Debug, Clone, Default)]
pub struct Context {
    pub date: String,
    pub machine: String,
    pub command: String,
    pub quick: bool,
}

/// The JSON list, one object per case and resolution.
pub fn json(rows: &[Row]) -> Result<String, String> {
    serde_json::to_string_pretty(rows).map_err(|e| e.to_string())
}

fn pct(v: Option<f64>) -> String {
    match v {
        Some(v) if v.is_finite() => format!("{:.2} %", 100.0 * v),
        Some(_) => "NaN".into(),
        None => "-".into(),
    }
}

fn verdict(p: Option<bool>) -> &'static str {
    match p {
        Some(true) => "pass",
        Some(false) => "**FAIL**",
        None => "-",
    }
}

fn variant(r: &Row) -> String {
    match (&r.model, r.beta) {
        (Some(m), Some(b)) => format!("{m}, beta {b}"),
        (Some(m), None) => match r.get("papanastasiou_m_s") {
            Some(mm) => format!("{m}, m {mm} s"),
            None => m.clone(),
        },
        (None, _) => "newtonian".into(),
    }
}

/// The measures worth a column of their own, per case.
fn extras(r: &Row) -> String {
    let f = |k: &str| r.get(k);
    let mut out = Vec::new();
    match r.case.as_str() {
        "hydrostatic" => {
            out.push(format!("vs physical H {}", pct(f("error_vs_physical_h"))));
            if let (Some(b), Some(e)) = (f("bottom_pressure_pa"), f("bottom_pressure_exact_pa")) {
                out.push(format!("bottom {b:.0} / {e:.0} Pa"));
            }
            if let Some(v) = f("max_speed_late_m_s") {
                out.push(format!("max speed {v:.3} m/s"));
            }
            if let Some(v) = f("rms_speed_late_m_s") {
                out.push(format!("rms {v:.4} m/s"));
            }
        }
        "dam-break" => {
            out.push(format!("signed {}", pct(f("mean_signed_error"))));
            out.push(format!("worst {}", pct(f("worst_error"))));
            if let Some(h) = f("back_wall_height_over_a_at_t2_5") {
                out.push(format!("wall h/a {h:.3} at T 2.5"));
            }
        }
        "slump-arrest" => {
            if let (Some(x), Some(t)) = (f("run_out_m"), f("run_out_theory_m")) {
                out.push(format!("run-out {x:.3} / {t:.3} m"));
            }
            out.push(format!("profile {}", pct(f("profile_error"))));
            if let (Some(x), Some(e)) = (f("run_out_lubrication_m"), f("error_vs_lubrication")) {
                out.push(format!(
                    "shallow-layer model at the end time {x:.3} m (off by {})",
                    pct(Some(e))
                ));
            }
            if let Some(h) = f("max_height_m") {
                out.push(format!("height at the centre {h:.3} m"));
            }
            if let Some(v) = f("front_velocity_end_m_s") {
                out.push(format!("front speed {:.1} mm/s at end", 1000.0 * v));
            }
            match f("stop_time_s") {
                Some(t) => out.push(format!("stop rule {t:.2} s")),
                None => out.push("stop rule did not fire".into()),
            }
        }
        "bingham-poiseuille" => {
            if let (Some(u), Some(t)) = (f("plug_speed_m_s"), f("plug_speed_theory_m_s")) {
                out.push(format!("plug speed {u:.4} / {t:.4} m/s"));
            }
            if let (Some(y), Some(t)) = (f("plug_thickness_m"), f("plug_thickness_theory_m")) {
                out.push(format!("plug {:.1} / {:.1} mm", 1000.0 * y, 1000.0 * t));
            }
            if let Some(r) = f("plug_resolution_ratio") {
                out.push(format!("l0 / (beta y0) {r:.1}"));
            }
            if let (Some(h), Some(e)) =
                (f("layer_thickness_m"), f("profile_error_initial_thickness"))
            {
                out.push(format!(
                    "layer {:.2} mm thick (error against the initial {:.0} mm: {})",
                    1000.0 * h,
                    1000.0 * super::poiseuille::HALF_WIDTH,
                    pct(Some(e))
                ));
            }
            if let (Some(v), Some(c)) = (f("peak_speed_m_s"), f("creep_bound_m_s")) {
                out.push(format!(
                    "at rest: peak {:.1} mm/s, bi-viscous creep bound {:.1} mm/s",
                    1000.0 * v,
                    1000.0 * c
                ));
            }
        }
        "lflow-timestep" => {
            if let Some(d) = f("max_dt_s") {
                out.push(format!("max_dt {d:.0e} s"));
            }
            match (f("l_flow_m"), f("l_flow_spread_m")) {
                (Some(l), Some(s)) => out.push(format!(
                    "L-flow {l:.4} m (mean of {:.0}, spread {:.4} m)",
                    f("ensemble_members").unwrap_or(1.0),
                    s
                )),
                (Some(l), None) => out.push(format!("L-flow {l:.3} m")),
                _ => {}
            }
            if let Some(e) = f("difference_noise") {
                out.push(format!("noise (2 SE) {}", pct(Some(e))));
            }
            if let Some(p) = f("richardson_order") {
                out.push(format!("Richardson order {p:.2}"));
            }
        }
        "lflow-convergence" => {
            if let Some(l) = f("l_flow_m") {
                out.push(format!("L-flow {l:.3} m"));
            }
            match f("stop_time_s") {
                Some(t) => out.push(format!("stop {t:.2} s")),
                None => out.push("stop rule did not fire".into()),
            }
            if let Some(e) = f("stop_time_error") {
                out.push(format!("stop-time error {}", pct(Some(e))));
            }
        }
        _ => {}
    }
    if let Some(e) = f("escaped_particles") {
        if e > 0.0 {
            out.push(format!("{e:.0} escaped"));
        }
    }
    if let Some(b) = f("blocked_wall_crossings") {
        if b > 0.0 {
            out.push(format!("{b:.0} steps into a wall turned back"));
        }
    }
    out.join("; ")
}

/// One line per row (progress output).
pub fn row_line(r: &Row) -> String {
    format!(
        "{:<18} l0 {:>6.2} mm {:<24} {:>5} particles {:>6} steps {:>7.1} s  error {:>9}  threshold {:>8}  {}",
        r.case,
        1000.0 * r.spacing_m,
        variant(r),
        r.particles,
        r.steps,
        r.wall_time_s,
        pct(r.error),
        pct(r.threshold),
        verdict(r.passed)
    )
}

/// Observed order of each resolution series (case + variant with >= 2 spacings
/// and an error at each).
pub fn orders(rows: &[Row]) -> Vec<(String, Option<f64>, usize)> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for r in rows {
        let k = (r.case.clone(), variant(r));
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let mut out = Vec::new();
    for (case, var) in keys {
        if case == "lflow-convergence" {
            // Ordered against its own finest run; the rows carry it.
            if let Some(r) = rows.iter().find(|r| r.case == case) {
                if let Some(p) = r.get("observed_order") {
                    out.push((format!("{case} (vs finest)"), Some(p), 0));
                }
                if let Some(p) = r.get("richardson_order") {
                    out.push((format!("{case} (Richardson)"), Some(p), 0));
                }
            }
            continue;
        }
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.case == case && variant(r) == var)
            .filter_map(|r| r.error.map(|e| (r.spacing_m, e)))
            .collect();
        if pts.len() >= 2 {
            out.push((format!("{case} ({var})"), observed_order(&pts), pts.len()));
        }
    }
    out
}

/// The Markdown report.
pub fn markdown(rows: &[Row], ctx: &Context, plot: Option<&str>) -> String {
    let mut s = String::new();
    s.push_str("# Validation: speed against error\n\n");
    s.push_str(
        "Generated by `concrete-mps validate` (do not edit by hand). Each row is one case at one \
         resolution: what it cost (wall time, steps, particles, mean PPE iterations per step) \
         next to its relative error against the known answer of physics.md 3. \
         The raw figures are in `validation.json`.\n\n",
    );
    s.push_str(&format!("- Command: `{}`\n", ctx.command));
    s.push_str(&format!("- Date: {}\n", ctx.date));
    s.push_str(&format!("- Machine: {}\n", ctx.machine));
    s.push_str(&format!(
        "- Mode: {}\n\n",
        if ctx.quick {
            "quick (coarse resolutions, quick thresholds)"
        } else {
            "full (thresholds of issue 5 at the finest resolution)"
        }
    ));
    if let Some(p) = plot {
        s.push_str(&format!("![work-precision plot]({p})\n\n"));
    }
    s.push_str(
        "| case | l0 (mm) | variant | particles (fluid + wall) | steps | wall time (s) | PPE it/step | error | threshold | verdict | details |\n",
    );
    s.push_str("|---|---:|---|---:|---:|---:|---:|---:|---:|---|---|\n");
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.1} | {} | {} | {} | {} | {} |\n",
            r.case,
            if r.spacing_m > 0.0 {
                format!("{:.2}", 1000.0 * r.spacing_m)
            } else {
                "-".into()
            },
            variant(r),
            if r.particles > 0 {
                format!("{} + {}", r.particles, r.wall_particles)
            } else {
                "-".into()
            },
            r.steps,
            r.wall_time_s,
            r.ppe_iterations_mean
                .map(|v| format!("{v:.1}"))
                .unwrap_or_else(|| "-".into()),
            pct(r.error),
            pct(r.threshold),
            verdict(r.passed),
            if r.note.is_empty() {
                extras(r)
            } else {
                let e = extras(r);
                if e.is_empty() {
                    r.note.clone()
                } else {
                    format!("{e}. _{}_", r.note)
                }
            }
        ));
    }
    s.push_str("\n## Verdicts\n\n");
    for r in rows
        .iter()
        .filter(|r| r.passed.is_some() || r.spacing_m == 0.0)
    {
        s.push_str(&format!(
            "- {} ({}{}): {}{}\n",
            r.case,
            if r.spacing_m > 0.0 {
                format!("l0 {:.2} mm, ", 1000.0 * r.spacing_m)
            } else {
                String::new()
            },
            variant(r),
            match r.passed {
                Some(true) => "pass".to_string(),
                Some(false) => "**FAIL**".to_string(),
                None => r.note.clone(),
            },
            match (r.error, r.threshold, r.passed) {
                (Some(e), Some(t), _) =>
                    format!(" (error {} against {})", pct(Some(e)), pct(Some(t))),
                (Some(e), None, _) => format!(" (error {})", pct(Some(e))),
                _ => String::new(),
            }
        ));
    }
    let ord = orders(rows);
    if !ord.is_empty() {
        s.push_str("\n## Observed order of convergence\n\n");
        s.push_str("Least-squares slope of log(error) against log(l0); negative or near zero means the error does not fall with resolution.\n\n");
        for (name, p, n) in ord {
            s.push_str(&format!(
                "- {name}: {}{}\n",
                p.map(|p| format!("{p:.2}")).unwrap_or_else(|| "n/a".into()),
                if n > 0 {
                    format!(" ({n} resolutions)")
                } else {
                    String::new()
                }
            ));
        }
    }
    s
}
