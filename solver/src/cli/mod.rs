//! The `concrete-mps` command line: run, sweep, validate, bench, scenes.

pub mod bench;
pub mod output;
pub mod plots;
pub mod run;
pub mod sweep;
pub mod validate;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "concrete-mps",
    version,
    about = "MPS simulation of fresh concrete (Bingham) flow: the L-type flow test and more"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

/// The material options of `run` and `sweep`: each replaces the scene's own
/// value (for `sweep`, in every case).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct MaterialOptions {
    /// Material model: bingham (the seed's bi-viscosity law), newtonian,
    /// papanastasiou, herschel-bulkley
    #[arg(long, value_name = "MODEL", value_parser = parse_model)]
    pub model: Option<crate::rheology::RheologyModel>,
    /// Plastic viscosity eta (Pa s)
    #[arg(long, value_name = "PA_S")]
    pub plastic_viscosity: Option<f64>,
    /// Density (kg/m3)
    #[arg(long, value_name = "KG_M3")]
    pub density: Option<f64>,
    /// Bi-viscosity factor beta (seed: 0.02)
    #[arg(long)]
    pub beta: Option<f64>,
    /// Papanastasiou exponent m (s; scene default 100), for --model papanastasiou
    #[arg(long, value_name = "S")]
    pub papanastasiou_m: Option<f64>,
    /// Herschel-Bulkley flow index n (scene default 1), for --model herschel-bulkley
    #[arg(long, value_name = "N")]
    pub flow_index: Option<f64>,
}

/// Material and resolution overrides of `run` (and of each case of `sweep`).
#[derive(clap::Args, Debug, Clone, Default)]
pub struct Overrides {
    /// Yield stress tau_y (Pa)
    #[arg(long, value_name = "PA")]
    pub yield_stress: Option<f64>,
    #[command(flatten)]
    pub material: MaterialOptions,
    /// Particle spacing l0 (m)
    #[arg(long, value_name = "M")]
    pub spacing: Option<f64>,
    /// End time (s)
    #[arg(long, value_name = "S")]
    pub end_time: Option<f64>,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run a scene (built-in name or TOML file) and write summary, series, particles and plots.
    Run(run::RunArgs),
    /// Run the L-flow test for several yield values (the seed's Fig. 8).
    Sweep(sweep::SweepArgs),
    /// Run the known-answer cases at several resolutions: validation.json, VALIDATION.md, work-precision plot.
    Validate(validate::ValidateArgs),
    /// Time per step, particle-steps per second, phases, memory and real-time factor.
    Bench(bench::BenchArgs),
    /// List the built-in scenes; with a name, print its TOML.
    Scenes {
        /// Print this scene's TOML text
        name: Option<String>,
    },
}

/// A model's name as a scene file and `--model` spell it (its serde name).
pub(crate) fn model_name(m: crate::rheology::RheologyModel) -> String {
    serde_json::to_value(m)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

/// A `--model` value, read by the scene file's own (serde) names.
fn parse_model(s: &str) -> Result<crate::rheology::RheologyModel, String> {
    use serde::de::value::{Error, StrDeserializer};
    use serde::Deserialize;
    crate::rheology::RheologyModel::deserialize(StrDeserializer::<Error>::new(s))
        .map_err(|e| e.to_string())
}

/// Apply overrides to a scene and re-validate it (errors name the option).
/// A material parameter the law does not read is refused, since the run would
/// silently ignore it: a yield stress or beta for a Newtonian material (`run
/// dam-break --yield-stress 100` was plain water), `--papanastasiou-m` or
/// `--flow-index` unless the law reads them (`Rheology::papanastasiou_exponent`,
/// `Rheology::herschel_bulkley_index`: their model, with a yield stress).
pub fn apply(scene: &mut crate::Scene, o: &Overrides) -> Result<(), String> {
    use crate::rheology::{Rheology, RheologyModel as M};
    let mat = &o.material;
    if let Some(m) = mat.model {
        scene.material.model = m;
    }
    let assign = [
        (o.yield_stress, &mut scene.material.yield_stress),
        (mat.plastic_viscosity, &mut scene.material.plastic_viscosity),
        (mat.density, &mut scene.material.density),
        (mat.beta, &mut scene.material.beta),
        (mat.papanastasiou_m, &mut scene.material.papanastasiou_m),
        (mat.flow_index, &mut scene.material.flow_index),
        (o.spacing, &mut scene.particle_spacing),
        (o.end_time, &mut scene.time.end_time),
    ];
    for (value, field) in assign {
        if let Some(v) = value {
            *field = v;
        }
    }
    let law = Rheology::of(&scene.material);
    let newtonian = law.model == M::Newtonian;
    let unread = [
        (
            "--yield-stress",
            o.yield_stress.is_some_and(|v| v != 0.0) && newtonian,
            M::Bingham,
        ),
        ("--beta", mat.beta.is_some() && newtonian, M::Bingham),
        (
            "--papanastasiou-m",
            mat.papanastasiou_m.is_some() && law.papanastasiou_exponent().is_none(),
            M::Papanastasiou,
        ),
        (
            "--flow-index",
            mat.flow_index.is_some() && law.herschel_bulkley_index().is_none(),
            M::HerschelBulkley,
        ),
    ];
    if let Some((flag, _, wanted)) = unread.iter().find(|(_, refused, _)| *refused) {
        let (what, hint) = if law.model == *wanted {
            (" without a yield stress", "--yield-stress PA".to_string())
        } else {
            ("", format!("--model {}", model_name(*wanted)))
        };
        return Err(format!(
            "{flag} has no effect: scene `{}`'s material is {}{what} (add {hint})",
            scene.name,
            model_name(law.model)
        ));
    }
    scene
        .validate()
        .map_err(|e| format!("{e} (after the command-line overrides)"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rheology::RheologyModel;

    /// Overrides of the material options alone.
    fn material(m: MaterialOptions) -> Overrides {
        Overrides {
            material: m,
            ..Default::default()
        }
    }

    /// `--papanastasiou-m` and `--flow-index` reach the scene only where the
    /// law reads them (their model, with a yield stress); elsewhere they are
    /// refused by name, and a bad value is refused by the scene's own check
    /// of the field.
    #[test]
    fn a_model_parameter_is_refused_for_a_model_that_ignores_it() {
        let lflow = crate::Scene::builtin("lflow").unwrap();
        let m = material(MaterialOptions {
            papanastasiou_m: Some(1000.0),
            ..Default::default()
        });
        let e = apply(&mut lflow.clone(), &m).unwrap_err();
        assert_eq!(
            e,
            "--papanastasiou-m has no effect: scene `lflow`'s material is bingham \
             (add --model papanastasiou)"
        );
        let n = material(MaterialOptions {
            flow_index: Some(0.5),
            ..Default::default()
        });
        let e = apply(&mut lflow.clone(), &n).unwrap_err();
        assert!(
            e.starts_with("--flow-index has no effect") && e.ends_with("herschel-bulkley)"),
            "{e}"
        );
        let mut pap = lflow.clone();
        let mut with_model = m.clone();
        with_model.material.model = Some(RheologyModel::Papanastasiou);
        assert_eq!(apply(&mut pap, &with_model), Ok(()));
        assert_eq!(pap.material.papanastasiou_m, 1000.0);
        let mut hb = lflow.clone();
        let mut with_model = n;
        with_model.material.model = Some(RheologyModel::HerschelBulkley);
        assert_eq!(apply(&mut hb, &with_model), Ok(()));
        assert_eq!(hb.material.flow_index, 0.5);
        let bad = material(MaterialOptions {
            model: Some(RheologyModel::Papanastasiou),
            papanastasiou_m: Some(-1.0),
            ..Default::default()
        });
        let e = apply(&mut lflow.clone(), &bad).unwrap_err();
        assert!(e.contains("papanastasiou_m"), "{e}");
        // the right model without a yield stress does not read its parameter either
        let water = crate::Scene::builtin("dam-break").unwrap();
        let mut plain = material(MaterialOptions {
            model: Some(RheologyModel::HerschelBulkley),
            flow_index: Some(0.5),
            ..Default::default()
        });
        let e = apply(&mut water.clone(), &plain).unwrap_err();
        assert_eq!(
            e,
            "--flow-index has no effect: scene `dam-break`'s material is herschel-bulkley \
             without a yield stress (add --yield-stress PA)"
        );
        plain.yield_stress = Some(10.0);
        let mut yielding = water.clone();
        assert_eq!(apply(&mut yielding, &plain), Ok(()));
        assert_eq!(yielding.material.flow_index, 0.5);
    }

    #[test]
    fn a_yield_stress_for_a_newtonian_scene_is_refused_unless_the_model_changes() {
        let mut water = crate::Scene::builtin("dam-break").unwrap();
        let o = Overrides {
            yield_stress: Some(100.0),
            ..Default::default()
        };
        let e = apply(&mut water.clone(), &o).unwrap_err();
        assert!(
            e.starts_with("--yield-stress has no effect") && e.contains("dam-break"),
            "{e}"
        );
        let beta = material(MaterialOptions {
            beta: Some(0.01),
            ..Default::default()
        });
        assert!(apply(&mut water.clone(), &beta)
            .unwrap_err()
            .starts_with("--beta"));
        // a zero yield stress agrees with the law; a model switch makes it count
        let zero = Overrides {
            yield_stress: Some(0.0),
            ..Default::default()
        };
        assert_eq!(apply(&mut water.clone(), &zero), Ok(()));
        let mut bingham = o;
        bingham.material.model = Some(RheologyModel::Bingham);
        assert_eq!(apply(&mut water, &bingham), Ok(()));
        assert_eq!(water.material.model, RheologyModel::Bingham);
        assert_eq!(water.material.yield_stress, 100.0);
    }

    #[test]
    fn model_names_parse_as_in_a_scene_file() {
        assert_eq!(
            parse_model("herschel-bulkley"),
            Ok(RheologyModel::HerschelBulkley)
        );
        assert_eq!(parse_model("newtonian"), Ok(RheologyModel::Newtonian));
        // model_name is parse_model's inverse
        for m in [
            RheologyModel::Newtonian,
            RheologyModel::Bingham,
            RheologyModel::Papanastasiou,
            RheologyModel::HerschelBulkley,
        ] {
            assert_eq!(parse_model(&model_name(m)), Ok(m));
        }
        let e = parse_model("Bingham").unwrap_err();
        assert!(
            e.contains("unknown variant `Bingham`") && e.contains("`bingham`"),
            "{e}"
        );
    }
}
