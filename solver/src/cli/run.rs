//! `concrete-mps run`: one scene to its end time or the seed's stop rule.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};

use super::output::{self, SeriesRow, Summary};
use super::{apply, plots, Overrides};
use crate::{ParticleState, Rheology, RheologyModel, Scene, Simulation};

#[derive(Args, Debug, Clone)]
pub struct RunArgs {
    /// Built-in scene name (see `concrete-mps scenes`) or a TOML scene file
    #[arg(default_value = "lflow")]
    pub scene: String,
    #[command(flatten)]
    pub overrides: Overrides,
    /// Output folder (default runs/<scene>)
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// No progress bar and no report on stdout
    #[arg(long)]
    pub quiet: bool,
    /// Skip the PNG plots
    #[arg(long)]
    pub no_plots: bool,
    /// Record the run to this MCAP file (ROS 2 profile, the node's topics)
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Frames per simulated second in the MCAP file
    #[arg(long, value_name = "HZ", default_value_t = 20.0)]
    pub mcap_rate: f64,
    /// Book the fluid's mechanical energy by phase of the step (the scene's
    /// `observe.energy_budget`): columns in series.csv, sums in summary.json
    #[arg(long)]
    pub energy_budget: bool,
}

/// Interval of simulated time between rows of series.csv (s).
const SERIES_DT: f64 = 0.01;

pub struct RunOutcome {
    pub summary: Summary,
    pub series: Vec<SeriesRow>,
    pub out_dir: PathBuf,
}

fn build_scene(args: &RunArgs) -> Result<Scene, String> {
    let mut scene = Scene::load(&args.scene).map_err(|e| e.to_string())?;
    apply(&mut scene, &args.overrides)?;
    if args.energy_budget {
        scene.observe.energy_budget = true;
    }
    Ok(scene)
}

/// Run and write every output; Err carries a message for the user.
pub fn run(args: &RunArgs) -> Result<RunOutcome, String> {
    let scene = build_scene(args)?;
    let out_dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(&scene.name));
    std::fs::create_dir_all(&out_dir)
        .map_err(|e| format!("cannot create output folder {}: {e}", out_dir.display()))?;
    std::fs::write(out_dir.join("scene.toml"), scene.to_toml())
        .map_err(|e| format!("cannot write into {}: {e}", out_dir.display()))?;

    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    if !(args.mcap_rate.is_finite() && args.mcap_rate > 0.0) {
        return Err(format!("--mcap-rate must be > 0, got {}", args.mcap_rate));
    }
    // Opened before the run, so an unwritable path is an error at once.
    let mut recorder = match &args.mcap {
        Some(path) => {
            Some(crate::record::Recorder::create(path, "concrete").map_err(|e| e.to_string())?)
        }
        None => None,
    };
    let mcap_dt = 1.0 / args.mcap_rate;
    let mut next_mcap = 0.0;
    let mut record =
        |sim: &Simulation, rec: &mut Option<crate::record::Recorder>| -> Result<(), String> {
            if let Some(r) = rec {
                if sim.time() >= next_mcap - 1e-12 {
                    r.write_frame(sim).map_err(|e| format!("MCAP: {e}"))?;
                    next_mcap += mcap_dt;
                }
            }
            Ok(())
        };
    // Ctrl-C / SIGTERM end the run early: outputs are written, the MCAP is finished.
    let interrupted = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        let _ = signal_hook::flag::register(sig, std::sync::Arc::clone(&interrupted));
    }
    record(&sim, &mut recorder)?;
    let initial = sim.observables().particle_count;
    let end = scene.time.end_time;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(1000);
        b.set_style(
            ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:40} t = {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        b
    };
    let frame_times = [0.1 * end, 0.3 * end];
    let mut frames: Vec<(f64, Vec<ParticleState>)> = vec![(0.0, sim.fluid_particles())];
    let mut next_frame = 0;
    let mut series = vec![SeriesRow::of(&sim)];
    let mut next_row = SERIES_DT;
    let mut at_s: serde_json::Map<String, serde_json::Value> = serde_json::Map::new();
    let checkpoints = [1.0, 2.0, 4.0, 6.0];
    let mut next_cp = 0;
    let t0 = Instant::now();
    let mut failure = None;
    let mut particle_steps = 0.0;
    let mut spread = crate::spread::SpreadArrivals::new(&scene.observe.spread_arrival_diameters);
    while sim.time() < end - 1e-12 {
        let n_all = (sim.observables().particle_count + sim.wall_particle_count()) as f64;
        if let Err(e) = sim.step() {
            failure = Some(e.to_string());
            break;
        }
        particle_steps += n_all;
        if let Err(e) = record(&sim, &mut recorder) {
            failure = Some(e);
            break;
        }
        let o = sim.observables();
        if o.time_s >= next_row - 1e-12 {
            series.push(SeriesRow::of(&sim));
            next_row += SERIES_DT;
            if let Some(d) = sim.spread_diameter() {
                spread.update(o.time_s, d);
            }
            bar.set_position(((o.time_s / end) * 1000.0) as u64);
            bar.set_message(format!(
                "{:.2} s  flow {:.3} m  unyielded {:.0} %",
                o.time_s,
                o.flow_distance_m,
                100.0 * o.unyielded_fraction
            ));
        }
        while next_cp < checkpoints.len() && o.time_s >= checkpoints[next_cp] - 1e-12 {
            at_s.insert(
                format!("{}", checkpoints[next_cp]),
                o.flow_distance_m.into(),
            );
            next_cp += 1;
        }
        if next_frame < frame_times.len() && o.time_s >= frame_times[next_frame] {
            frames.push((o.time_s, sim.fluid_particles()));
            next_frame += 1;
        }
        if scene.time.stop_rule && o.stopped {
            break;
        }
        if interrupted.load(std::sync::atomic::Ordering::Relaxed) {
            failure = Some("interrupted by a signal".into());
            break;
        }
    }
    if let Some(rec) = recorder.take() {
        if let Err(e) = rec.finish() {
            failure.get_or_insert(format!("MCAP file not finished: {e}"));
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let last = sim.observables();
    if series.last().map(|r| r.0.time_s) != Some(last.time_s) {
        series.push(SeriesRow::of(&sim));
    }
    frames.push((last.time_s, sim.fluid_particles()));
    let ps = sim.fluid_particles();
    let nan = ps.iter().any(|p| {
        !p.position
            .iter()
            .chain(p.velocity.iter())
            .all(|v| v.is_finite())
    });
    let law = Rheology::of(&scene.material);
    let summary = Summary {
        scene: scene.name.clone(),
        dimension: scene.dimension,
        particles: last.particle_count,
        wall_particles: sim.wall_particle_count(),
        particle_spacing_m: scene.particle_spacing,
        model: scene.material.model,
        density_kg_m3: scene.material.density,
        yield_stress_pa: scene.material.yield_stress,
        plastic_viscosity_pa_s: scene.material.plastic_viscosity,
        beta: scene.material.beta,
        papanastasiou_m_s: law.papanastasiou_exponent(),
        flow_index: law.herschel_bulkley_index(),
        steps: last.steps,
        simulated_time_s: last.time_s,
        stop_time_s: last.stop_time_s,
        stopped_by_rule: scene.time.stop_rule && last.stopped,
        flow_distance_m: last.flow_distance_m,
        unyielded_fraction: last.unyielded_fraction,
        max_speed_m_s: last.max_speed_m_s,
        kinetic_energy_j: last.kinetic_energy_j,
        escaped_particles: last.escaped_particles,
        blocked_wall_crossings: last.blocked_wall_crossings,
        initial_particles: initial,
        poured_volume_m3: last.poured_volume_m3,
        sleeping_particles: last.sleeping_particles,
        inlet_blocked: last.inlet_blocked,
        inlet_first_blocked_s: last.inlet_first_blocked_s,
        wall_time_s: wall,
        particle_steps_per_s: if wall > 0.0 {
            particle_steps / wall
        } else {
            0.0
        },
        arrivals: output::arrival_map(&sim),
        heights: output::height_map(&sim),
        flow_distance_at_s: at_s,
        spread: output::spread_map(&sim, &spread),
        nan_detected: nan,
        energy_budget: sim.energy_budget(),
    };
    write_outputs(
        &out_dir,
        &sim,
        &summary,
        &series,
        &frames,
        &ps,
        args.no_plots,
    )?;
    if let Some(reason) = failure {
        return Err(format!(
            "run stopped at t = {:.4} s: {reason}; outputs up to then are in {}",
            last.time_s,
            out_dir.display()
        ));
    }
    Ok(RunOutcome {
        summary,
        series,
        out_dir,
    })
}

fn write_outputs(
    dir: &Path,
    sim: &Simulation,
    summary: &Summary,
    series: &[SeriesRow],
    frames: &[(f64, Vec<ParticleState>)],
    ps: &[ParticleState],
    no_plots: bool,
) -> Result<(), String> {
    let io = |e: std::io::Error| format!("cannot write into {}: {e}", dir.display());
    let json = serde_json::to_string_pretty(summary).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("summary.json"), json + "\n").map_err(io)?;
    let mut csv = SeriesRow::header(sim.energy_budget().is_some());
    csv.push('\n');
    for r in series {
        csv.push_str(&r.csv());
        csv.push('\n');
    }
    std::fs::write(dir.join("series.csv"), csv).map_err(io)?;
    output::write_particles(&dir.join("particles.csv"), ps).map_err(io)?;
    if !sim.tracer_paths().is_empty() {
        output::write_tracers(&dir.join("tracers.csv"), sim.tracer_paths()).map_err(io)?;
    }
    if no_plots {
        return Ok(());
    }
    let name = &summary.scene;
    // Plots are planar: a 3D run is drawn as its side view (flow axis, up axis).
    let view = side_view(sim);
    let walls: Vec<[f64; 3]> = sim.wall_positions().iter().map(&view).collect();
    let frames: Vec<(f64, Vec<ParticleState>)> = frames
        .iter()
        .map(|(t, ps)| {
            let ps = ps
                .iter()
                .map(|p| ParticleState {
                    position: view(&p.position),
                    ..*p
                })
                .collect();
            (*t, ps)
        })
        .collect();
    let frames = &frames[..];
    let flow: Vec<(f64, f64)> = series
        .iter()
        .map(|r| (r.0.time_s, r.0.flow_distance_m))
        .collect();
    plots::lines(
        &dir.join("flow_distance.png"),
        &format!(
            "{name}: flow distance (tau_y = {} Pa, eta = {} Pa s)",
            summary.yield_stress_pa, summary.plastic_viscosity_pa_s
        ),
        "time (s)",
        "flow distance (m)",
        &[(String::new(), flow)],
    )?;
    plots::snapshots(
        &dir.join("snapshots.png"),
        &format!("{name}: particles (red = unyielded)"),
        &walls,
        frames,
    )?;
    if !sim.tracer_paths().is_empty() {
        plots::pathlines(
            &dir.join("pathlines.png"),
            &format!("{name}: tracer pathlines"),
            &walls,
            sim.tracer_paths(),
        )?;
    }
    Ok(())
}

/// Projection of a position onto the plane of the plots: (x, y) in 2D; in 3D
/// (flow axis, up axis), the side view.
fn side_view(sim: &Simulation) -> impl Fn(&[f64; 3]) -> [f64; 3] {
    let scene = sim.scene();
    let (d, a, up) = (scene.dimension, scene.observe.axis, scene.up_axis());
    move |p: &[f64; 3]| {
        if d == 3 && a != up {
            [p[a], p[up], 0.0]
        } else {
            *p
        }
    }
}

/// Print the short report of a finished run.
pub fn report(o: &RunOutcome) {
    let s = &o.summary;
    println!("scene            {}", s.scene);
    println!(
        "particles        {} fluid + {} wall/dummy (l0 = {} m)",
        s.particles, s.wall_particles, s.particle_spacing_m
    );
    println!("material         {}", material_line(s));
    println!(
        "simulated        {:.3} s in {} steps, {:.2} s wall ({:.3e} particle-steps/s)",
        s.simulated_time_s, s.steps, s.wall_time_s, s.particle_steps_per_s
    );
    match s.stop_time_s {
        Some(t) => println!("stop rule        fired at {t:.3} s"),
        None => println!(
            "stop rule        did not fire (unyielded {:.1} % at the end)",
            100.0 * s.unyielded_fraction
        ),
    }
    println!("flow distance    {:.4} m", s.flow_distance_m);
    for (k, v) in s
        .arrivals
        .iter()
        .chain(s.heights.iter())
        .chain(s.spread.iter())
    {
        println!("{k:<16} {v}");
    }
    println!("escaped          {}", s.escaped_particles);
    println!("blocked at walls {}", s.blocked_wall_crossings);
    if let Some(t) = s.inlet_first_blocked_s {
        let now = if s.inlet_blocked {
            "still"
        } else {
            "no longer"
        };
        println!(
            "inlet            formwork full at the nozzle from {t:.3} s ({now} blocked at the end)"
        );
    }
    println!("outputs          {}", o.out_dir.display());
}

/// The report's material line: the model and the parameters its law reads
/// (a Papanastasiou or Herschel-Bulkley material without a yield stress is
/// the plain plastic viscosity, so its exponent or index is not shown).
fn material_line(s: &Summary) -> String {
    let rho = format!("rho = {} kg/m3", s.density_kg_m3);
    let (tau, eta) = (s.yield_stress_pa, s.plastic_viscosity_pa_s);
    let yield_part = format!("tau_y = {tau} Pa, eta = {eta} Pa s, {rho}");
    match (s.model, s.papanastasiou_m_s, s.flow_index) {
        (RheologyModel::Newtonian, _, _) => format!("newtonian, eta = {eta} Pa s, {rho}"),
        (RheologyModel::Bingham, _, _) => {
            format!("bingham (bi-viscosity), {yield_part}, beta = {}", s.beta)
        }
        (RheologyModel::Papanastasiou, Some(m), _) => format!(
            "papanastasiou (m = {m} s), {yield_part}, unyielded below beta tau_y / eta with \
             beta = {}",
            s.beta
        ),
        (RheologyModel::HerschelBulkley, _, Some(n)) => format!(
            "herschel-bulkley (n = {n}), tau_y = {tau} Pa, K = {eta} Pa s^n, {rho}, beta = {}",
            s.beta
        ),
        (model, _, _) => format!(
            "{} without a yield stress: the plain viscosity eta = {eta} Pa s, {rho}",
            super::model_name(model)
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short_run(dir: &Path, energy_budget: bool) -> RunOutcome {
        let overrides = Overrides {
            end_time: Some(0.03),
            ..Default::default()
        };
        run_scene(dir, "dam-break", overrides, energy_budget)
    }

    fn run_scene(dir: &Path, scene: &str, overrides: Overrides, energy_budget: bool) -> RunOutcome {
        let args = RunArgs {
            scene: scene.into(),
            overrides,
            out: Some(dir.to_path_buf()),
            quiet: true,
            no_plots: true,
            mcap: None,
            mcap_rate: 20.0,
            energy_budget,
        };
        run(&args).unwrap()
    }

    /// `--energy-budget` adds the budget's columns to every row of
    /// series.csv and its sums to summary.json; without it the files are as
    /// before.
    #[test]
    fn energy_budget_columns_and_summary() {
        let base = std::env::temp_dir().join(format!("cmps-budget-{}", std::process::id()));
        for on in [false, true] {
            let dir = base.join(if on { "on" } else { "off" });
            let outcome = short_run(&dir, on);
            let csv = std::fs::read_to_string(dir.join("series.csv")).unwrap();
            let mut lines = csv.lines();
            let header: Vec<&str> = lines.next().unwrap().split(',').collect();
            let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
            assert!(rows.len() > 2);
            assert!(rows.iter().all(|r| r.len() == header.len()), "ragged rows");
            let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
            let json: serde_json::Value = serde_json::from_str(&summary).unwrap();
            if on {
                let k = header
                    .iter()
                    .position(|h| *h == "budget_prediction_j")
                    .unwrap();
                assert_eq!(header[k - 2], "potential_energy_j");
                assert_eq!(*header.last().unwrap(), "budget_inlet_j");
                // gravity's work is booked from the first step on: the sum falls
                let last: f64 = rows.last().unwrap()[k].parse().unwrap();
                assert!(last < 0.0, "prediction sum {last}");
                let b = &json["energy_budget"];
                assert!(b["since_start"]["prediction_j"].as_f64().unwrap() < 0.0);
                assert!(outcome.summary.energy_budget.is_some());
            } else {
                assert_eq!(header.join(","), output::SERIES_HEADER);
                assert!(json.get("energy_budget").is_none());
            }
        }
        let _ = std::fs::remove_dir_all(&base);
    }

    /// summary.json and the report name the rheology a run used, with its own
    /// parameter: `--model papanastasiou` on `lflow` is not the seed's law,
    /// and a reader of the summary alone must be able to tell.
    #[test]
    fn the_summary_names_the_model_and_its_parameter() {
        let base = std::env::temp_dir().join(format!("cmps-model-{}", std::process::id()));
        let cases = [
            (None, "bingham", None),
            (
                Some(RheologyModel::Papanastasiou),
                "papanastasiou",
                Some(100.0),
            ),
            (
                Some(RheologyModel::HerschelBulkley),
                "herschel-bulkley",
                None,
            ),
        ];
        for (model, name, m) in cases {
            let dir = base.join(name);
            let overrides = Overrides {
                material: crate::cli::MaterialOptions {
                    model,
                    ..Default::default()
                },
                end_time: Some(0.005),
                ..Default::default()
            };
            let outcome = run_scene(&dir, "lflow", overrides, false);
            let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
            let json: serde_json::Value = serde_json::from_str(&summary).unwrap();
            assert_eq!(json["model"], name, "{summary}");
            assert_eq!(json.get("papanastasiou_m_s").and_then(|v| v.as_f64()), m);
            let hb = name == "herschel-bulkley";
            assert_eq!(json.get("flow_index").is_some(), hb, "{summary}");
            let line = material_line(&outcome.summary);
            assert!(line.starts_with(name), "{line}");
            if m.is_some() {
                assert!(line.contains("m = 100 s"), "{line}");
            }
        }
        let dir = base.join("water");
        let water = short_run(&dir, false);
        let summary = std::fs::read_to_string(dir.join("summary.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&summary).unwrap();
        assert_eq!(json["model"], "newtonian");
        assert!(material_line(&water.summary).starts_with("newtonian, eta = 0.001 Pa s"));
        // Papanastasiou without a yield stress reads no exponent: none is shown
        let plain = Summary {
            model: RheologyModel::Papanastasiou,
            papanastasiou_m_s: None,
            ..water.summary
        };
        let line = material_line(&plain);
        assert!(
            line.starts_with("papanastasiou without a yield stress") && !line.contains("NaN"),
            "{line}"
        );
        let _ = std::fs::remove_dir_all(&base);
    }

    /// A pour into a full formwork says so: series.csv's `inlet_blocked` turns
    /// to 1 once the nozzle is covered and the particle count stops growing,
    /// and summary.json gives the time it first blocked.
    #[test]
    fn a_full_formwork_is_reported_in_series_and_summary() {
        let dir = std::env::temp_dir().join(format!("cmps-full-{}", std::process::id()));
        let scene = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../examples/scenes/hard/pour-until-full.toml"
        );
        let overrides = Overrides {
            end_time: Some(0.6),
            spacing: Some(0.03),
            ..Default::default()
        };
        let outcome = run_scene(&dir, scene, overrides, false);
        let csv = std::fs::read_to_string(dir.join("series.csv")).unwrap();
        let mut lines = csv.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
        let (kt, kb, kn) = (col("time_s"), col("inlet_blocked"), col("particle_count"));
        let rows: Vec<(f64, u8, usize)> = lines
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (
                    f[kt].parse().unwrap(),
                    f[kb].parse().unwrap(),
                    f[kn].parse().unwrap(),
                )
            })
            .collect();
        assert_eq!(rows[0].1, 0);
        let first = rows
            .iter()
            .position(|r| r.1 == 1)
            .expect("the inlet never blocked");
        // 0.15 m x 0.15 m x 0.2 m at 0.02 m3/s: full after about 0.2 s
        assert!(
            (0.1..0.5).contains(&rows[first].0),
            "blocked at {} s",
            rows[first].0
        );
        // while the fill settles a row may still fit; 0.15 s on, the nozzle stays covered
        let settled: Vec<_> = rows
            .iter()
            .filter(|r| r.0 >= rows[first].0 + 0.15)
            .collect();
        assert!(settled.len() > 20);
        assert!(
            settled.iter().all(|r| r.1 == 1),
            "the full formwork unblocked"
        );
        let n_full = rows.last().unwrap().2;
        assert!(
            settled.iter().all(|r| r.2 == n_full),
            "particles placed into a full formwork"
        );
        let s = &outcome.summary;
        assert!(s.inlet_blocked);
        let t = s.inlet_first_blocked_s.expect("no first block time");
        assert!(
            (t - rows[first].0).abs() < 0.011,
            "first block {t} s, first row {}",
            rows[first].0
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(json["inlet_blocked"], serde_json::Value::Bool(true));
        assert_eq!(json["inlet_first_blocked_s"].as_f64(), Some(t));
        // without an inlet: never blocked
        let other = short_run(&dir.join("dam"), false);
        assert!(!other.summary.inlet_blocked && other.summary.inlet_first_blocked_s.is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
