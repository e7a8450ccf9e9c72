//! `concrete-mps sweep`: the L-flow test for several yield values (seed Fig. 8).

use std::path::PathBuf;

use clap::Args;
use rayon::prelude::*;

use super::run::{run, RunArgs};
use super::{plots, MaterialOptions, Overrides};

#[derive(Args, Debug, Clone)]
pub struct SweepArgs {
    /// Scene to sweep (built-in name or TOML file)
    #[arg(default_value = "lflow")]
    pub scene: String,
    /// Comma-separated yield values (Pa)
    #[arg(long, value_delimiter = ',', default_value = "50,75,100,125")]
    pub yield_stress: Vec<f64>,
    #[command(flatten)]
    pub material: MaterialOptions,
    /// Particle spacing (m)
    #[arg(long)]
    pub spacing: Option<f64>,
    /// End time (s)
    #[arg(long)]
    pub end_time: Option<f64>,
    /// Output folder (default runs/sweep-<scene>)
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn sweep(a: &SweepArgs) -> Result<(), String> {
    if a.yield_stress.is_empty() {
        return Err("--yield-stress needs at least one value".into());
    }
    let base = a.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("sweep-{}", a.scene.replace(['/', '.'], "_")))
    });
    std::fs::create_dir_all(&base).map_err(|e| format!("cannot create {}: {e}", base.display()))?;
    let results: Vec<Result<_, String>> = a
        .yield_stress
        .par_iter()
        .map(|tau| {
            let args = RunArgs {
                scene: a.scene.clone(),
                overrides: Overrides {
                    yield_stress: Some(*tau),
                    material: a.material.clone(),
                    spacing: a.spacing,
                    end_time: a.end_time,
                },
                out: Some(base.join(format!("tau-{tau}"))),
                quiet: true,
                no_plots: false,
                mcap: None,
                mcap_rate: 20.0,
                energy_budget: false,
            };
            run(&args).map_err(|e| format!("yield stress {tau} Pa: {e}"))
        })
        .collect();
    let mut rows = Vec::new();
    for r in results {
        rows.push(r?);
    }
    let times = [1.0, 2.0, 4.0, 6.0];
    let mut csv = String::from("yield_stress_pa,flow_1s_m,flow_2s_m,flow_4s_m,flow_6s_m,flow_final_m,t20_s,t40_s,stop_time_s,simulated_time_s,particles,escaped_particles,wall_time_s\n");
    let mut json = Vec::new();
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.4}")).unwrap_or_default();
    for o in &rows {
        let s = &o.summary;
        let at = |t: f64| {
            s.flow_distance_at_s
                .get(&format!("{t}"))
                .and_then(|v| v.as_f64())
        };
        let arr = |k: &str| s.arrivals.get(k).and_then(|v| v.as_f64());
        csv.push_str(&format!(
            "{},{},{},{},{},{:.4},{},{},{},{:.3},{},{},{:.2}\n",
            s.yield_stress_pa,
            opt(at(1.0)),
            opt(at(2.0)),
            opt(at(4.0)),
            opt(at(6.0)),
            s.flow_distance_m,
            opt(arr("t20_s")),
            opt(arr("t40_s")),
            opt(s.stop_time_s),
            s.simulated_time_s,
            s.particles,
            s.escaped_particles,
            s.wall_time_s
        ));
        json.push(serde_json::to_value(s).map_err(|e| e.to_string())?);
    }
    std::fs::write(base.join("sweep.csv"), &csv).map_err(|e| e.to_string())?;
    std::fs::write(
        base.join("sweep.json"),
        serde_json::to_string_pretty(&json).map_err(|e| e.to_string())? + "\n",
    )
    .map_err(|e| e.to_string())?;
    let mut series = Vec::new();
    for t in times {
        let pts: Vec<(f64, f64)> = rows
            .iter()
            .filter_map(|o| {
                o.summary
                    .flow_distance_at_s
                    .get(&format!("{t}"))
                    .and_then(|v| v.as_f64())
                    .map(|d| (o.summary.yield_stress_pa, d))
            })
            .collect();
        series.push((format!("t = {t} s"), pts));
    }
    series.push((
        "final".to_string(),
        rows.iter()
            .map(|o| (o.summary.yield_stress_pa, o.summary.flow_distance_m))
            .collect(),
    ));
    plots::lines(
        &base.join("lflow_vs_yield.png"),
        "L-flow value against yield value",
        "yield stress (Pa)",
        "L-flow (m)",
        &series,
    )?;
    let curves: Vec<(String, Vec<(f64, f64)>)> = rows
        .iter()
        .map(|o| {
            (
                format!("{} Pa", o.summary.yield_stress_pa),
                o.series
                    .iter()
                    .map(|r| (r.0.time_s, r.0.flow_distance_m))
                    .collect(),
            )
        })
        .collect();
    plots::lines(
        &base.join("flow_distance.png"),
        "Flow distance against time",
        "time (s)",
        "flow distance (m)",
        &curves,
    )?;
    print!("{csv}");
    println!("written to {}", base.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rheology::RheologyModel;

    fn args(dir: &std::path::Path) -> SweepArgs {
        SweepArgs {
            scene: "lflow".into(),
            yield_stress: vec![50.0, 125.0],
            material: MaterialOptions {
                model: Some(RheologyModel::Papanastasiou),
                papanastasiou_m: Some(300.0),
                ..Default::default()
            },
            spacing: Some(0.025),
            end_time: Some(0.02),
            out: Some(dir.to_path_buf()),
        }
    }

    /// The material options reach every case: sweep.json's rows are the
    /// cases' summaries, so each names the model and its exponent; an option
    /// the model does not read is refused before anything runs long.
    #[test]
    fn a_sweep_carries_the_model_to_every_case() {
        let dir = std::env::temp_dir().join(format!("cmps-sweep-{}", std::process::id()));
        sweep(&args(&dir)).unwrap();
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("sweep.json")).unwrap())
                .unwrap();
        let rows = json.as_array().unwrap();
        assert_eq!(rows.len(), 2);
        for (row, tau) in rows.iter().zip([50.0, 125.0]) {
            assert_eq!(row["model"], "papanastasiou");
            assert_eq!(row["papanastasiou_m_s"], 300.0);
            assert_eq!(row["yield_stress_pa"], tau);
            assert_eq!(row["particle_spacing_m"], 0.025);
        }
        let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
        assert_eq!(csv.lines().count(), 3, "{csv}");
        let mut wrong = args(&dir);
        wrong.material.model = None;
        let e = sweep(&wrong).unwrap_err();
        assert!(
            e.contains("--papanastasiou-m has no effect") && e.contains("bingham"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
