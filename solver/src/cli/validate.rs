//! `concrete-mps validate`: the known-answer cases at several resolutions,
//! written as `validation.json`, `VALIDATION.md` and a work-precision plot.

use std::path::{Path, PathBuf};

use clap::Args;
use plotters::prelude::*;

use super::plots::{fonts, COLORS};
use crate::validate::{self, report, Row};

#[derive(Args, Debug, Clone, Default)]
pub struct ValidateArgs {
    /// Cases to run (default: all): hydrostatic, dam-break, bingham-poiseuille,
    /// slump-arrest, lflow-convergence, lflow-timestep
    pub cases: Vec<String>,
    /// Coarse resolutions only, with the thresholds of that resolution (what the tests run)
    #[arg(long)]
    pub quick: bool,
    /// Output folder (default runs/validation)
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also copy VALIDATION.md, validation.json and the plot into this folder (e.g. docs)
    #[arg(long)]
    pub docs: Option<PathBuf>,
    /// No progress lines
    #[arg(long)]
    pub quiet: bool,
    /// Full run: leave lflow-convergence's 3 mm reference out (6 mm becomes the
    /// reference; the 3 mm run takes about 5 minutes on one core)
    #[arg(long)]
    pub skip_lflow_3mm: bool,
    /// Run nothing: re-render VALIDATION.md and the plot from this validation.json
    /// (date, machine and command come from the validation-run.json beside it)
    #[arg(long, value_name = "FILE")]
    pub from_json: Option<PathBuf>,
}

/// Run the cases and write the files; returns the rows.
pub fn validate(a: &ValidateArgs) -> Result<Vec<Row>, String> {
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join("validation"));
    std::fs::create_dir_all(&out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    if let Some(src) = &a.from_json {
        return rerender(src, &out, a);
    }
    let rows = validate::run(&validate::Options {
        quick: a.quick,
        cases: a.cases.clone(),
        progress: !a.quiet,
        lflow_3mm: !a.skip_lflow_3mm,
    })?;
    let mut command = String::from("concrete-mps validate");
    for c in &a.cases {
        command.push(' ');
        command.push_str(c);
    }
    if a.quick {
        command.push_str(" --quick");
    }
    if a.skip_lflow_3mm {
        command.push_str(" --skip-lflow-3mm");
    }
    if let Some(d) = &a.docs {
        command.push_str(&format!(" --docs {}", d.display()));
    }
    let ctx = report::Context {
        date: utc_now(),
        machine: machine(),
        command,
        quick: a.quick,
    };
    emit(&rows, &ctx, &out, a)?;
    Ok(rows)
}

/// Write JSON, Markdown, plot and the run's context (and copies into --docs).
fn emit(rows: &[Row], ctx: &report::Context, out: &Path, a: &ValidateArgs) -> Result<(), String> {
    let plot_name = "validation-work-precision.png";
    let plotted = work_precision(&out.join(plot_name), rows, ctx.quick).is_ok();
    let json = report::json(rows)?;
    let md = report::markdown(rows, ctx, plotted.then_some(plot_name));
    let run = serde_json::json!({
        "date": ctx.date,
        "machine": ctx.machine,
        "command": ctx.command,
        "quick": ctx.quick,
    })
    .to_string();
    write(&out.join("validation.json"), &json)?;
    write(&out.join("VALIDATION.md"), &md)?;
    write(&out.join("validation-run.json"), &run)?;
    if let Some(d) = &a.docs {
        std::fs::create_dir_all(d).map_err(|e| format!("cannot create {}: {e}", d.display()))?;
        write(&d.join("validation.json"), &json)?;
        write(&d.join("VALIDATION.md"), &md)?;
        write(&d.join("validation-run.json"), &run)?;
        if plotted {
            std::fs::copy(out.join(plot_name), d.join(plot_name))
                .map_err(|e| format!("cannot copy the plot: {e}"))?;
        }
    }
    if !a.quiet {
        eprintln!("wrote {}", out.display());
    }
    Ok(())
}

/// `--from-json`: the report of an earlier run, re-rendered.
fn rerender(src: &Path, out: &Path, a: &ValidateArgs) -> Result<Vec<Row>, String> {
    let text =
        std::fs::read_to_string(src).map_err(|e| format!("cannot read {}: {e}", src.display()))?;
    let rows: Vec<Row> =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", src.display()))?;
    let side = src.with_file_name("validation-run.json");
    let run: serde_json::Value = std::fs::read_to_string(&side)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let s = |k: &str| run.get(k).and_then(|v| v.as_str()).map(str::to_string);
    let ctx = report::Context {
        date: s("date").unwrap_or_else(|| "unknown (no validation-run.json)".into()),
        machine: s("machine").unwrap_or_else(|| "unknown".into()),
        command: s("command").unwrap_or_else(|| "unknown".into()),
        quick: run
            .get("quick")
            .and_then(|v| v.as_bool())
            .unwrap_or(a.quick),
    };
    emit(&rows, &ctx, out, a)?;
    Ok(rows)
}

fn write(p: &Path, text: &str) -> Result<(), String> {
    std::fs::write(p, text).map_err(|e| format!("cannot write {}: {e}", p.display()))
}

/// The CPU's model name (the first `model name` of /proc/cpuinfo; None where
/// unreadable). Wall times are comparable only on the same model: the same
/// binary ran `concrete-mps bench` 1.6x slower on an AMD EPYC host than on the
/// Intel Xeon host of earlier sessions (docs/BENCH.md, twelfth session).
pub fn cpu_model() -> Option<String> {
    std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| {
        t.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split(':').nth(1))
            .map(|s| s.trim().to_string())
    })
}

/// CPU model, core count and load average (Linux; what is unknown is left out).
pub fn machine() -> String {
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(0);
    let model = cpu_model().unwrap_or_else(|| "unknown CPU".into());
    let load = std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|t| t.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|| "unknown".into());
    format!("{model}, {cores} cores available (nproc), load average {load} (1, 5, 15 min) when the report was written; the cores are shared, so wall times are indicative")
}

/// Current UTC time as `YYYY-MM-DD HH:MM UTC`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60
    )
}

/// Error against wall time, log-log, one line per case and method option.
pub fn work_precision(path: &Path, rows: &[Row], quick: bool) -> Result<(), String> {
    fonts();
    let err = |e: &dyn std::fmt::Display| e.to_string();
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for r in rows {
        let (Some(e), true) = (r.error, r.wall_time_s > 0.0) else {
            continue;
        };
        if !(e > 0.0 && e.is_finite()) {
            continue;
        }
        let label = match (&r.model, r.beta) {
            (Some(m), Some(b)) if !r.case.starts_with("lflow") => {
                format!("{} ({m}, beta {b})", r.case)
            }
            (Some(m), None) => format!("{} ({m})", r.case),
            _ => r.case.clone(),
        };
        match series.iter_mut().find(|s| s.0 == label) {
            Some(s) => s.1.push((r.wall_time_s, e)),
            None => series.push((label, vec![(r.wall_time_s, e)])),
        }
    }
    if series.is_empty() {
        return Err("nothing to plot".into());
    }
    let xs = series.iter().flat_map(|s| s.1.iter().map(|p| p.0));
    let ys = series.iter().flat_map(|s| s.1.iter().map(|p| p.1));
    let (x0, x1) = xs.fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    let (y0, y1) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
    let root = BitMapBackend::new(path, (1000, 680)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            if quick {
                "Work-precision (quick run): relative error against wall time"
            } else {
                "Work-precision: relative error against wall time"
            },
            ("sans-serif", 22),
        )
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(70)
        .build_cartesian_2d(
            ((x0 / 1.5)..(x1 * 1.5)).log_scale(),
            // headroom above the data for the legend (about 14 px per
            // series on a log axis of a few decades), so it hides no point
            ((y0 / 1.5)..(y1 * 1.5 * 10f64.powf(0.12 * series.len() as f64))).log_scale(),
        )
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("wall time (s)")
        .y_desc("relative error")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|e| err(&e))?;
    for (k, (label, pts)) in series.iter().enumerate() {
        // colours repeat after COLORS.len() series: the marker tells them apart
        let c = COLORS[k % COLORS.len()];
        let triangles = (k / COLORS.len()) % 2 == 1;
        let ann = chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(|e| err(&e))?
            .label(label.clone());
        let line = move |(x, y): (i32, i32)| {
            EmptyElement::at((x, y)) + PathElement::new(vec![(0, 0), (20, 0)], c.stroke_width(2))
        };
        if triangles {
            ann.legend(move |p| line(p) + TriangleMarker::new((10, 0), 5, c.filled()));
            chart
                .draw_series(pts.iter().map(|p| TriangleMarker::new(*p, 6, c.filled())))
                .map_err(|e| err(&e))?;
        } else {
            ann.legend(move |p| line(p) + Circle::new((10, 0), 4, c.filled()));
            chart
                .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
                .map_err(|e| err(&e))?;
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}
