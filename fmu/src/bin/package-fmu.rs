//! Builds the FMU's shared library (release) and writes
//! `target/fmu/ConcreteMPS.fmu`:
//! `modelDescription.xml`, `binaries/linux64/ConcreteMPS.so`, `resources/`
//! (the built-in scenes as TOML and a readme).
//!
//! Run: `cargo run --release -p concrete-mps-fmu --bin package-fmu`

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use concrete_mps_fmu::model::MODEL_IDENTIFIER;

const README: &str = "ConcreteMPS FMU (FMI 2.0 Co-Simulation) - concrete-mps\n\
\n\
Fresh-concrete flow with the MPS particle method and a Bingham material.\n\
Inputs: pour_rate (m3/s), yield_stress (Pa), plastic_viscosity (Pa.s).\n\
Parameters: scene (a built-in name or a scene TOML path), particle_spacing (m,\n\
0 = the scene's own), density (kg/m3), beta, mcap_path.\n\
Outputs: flow_distance (m), poured_volume (m3), unyielded_fraction,\n\
front_velocity (m/s), particle_count, stopped.\n\
\n\
The *.toml files here are the built-in scenes (they are compiled into the\n\
binary too); copy one, edit it, and give its path as `scene`. A relative\n\
`scene` path is looked up in this folder first.\n\
\n\
The start values of yield_stress, plastic_viscosity, density and beta\n\
(those of the default scene, channel-pour) replace the scene's material.\n\
A scene without an inlet (lflow, dam-break, hydrostatic, slump) needs\n\
pour_rate = 0.\n\
\n\
Build: cargo run --release -p concrete-mps-fmu --bin package-fmu\n";

fn fail(msg: String) -> ExitCode {
    eprintln!("package-fmu: {msg}");
    ExitCode::FAILURE
}

fn main() -> ExitCode {
    let manifest_dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let workspace = manifest_dir
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or(manifest_dir.clone());
    let target_dir = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .map(|p| {
            if p.is_relative() {
                workspace.join(p)
            } else {
                p
            }
        })
        .unwrap_or_else(|| workspace.join("target"));

    if !(cfg!(target_os = "linux") && cfg!(target_arch = "x86_64")) {
        return fail("only linux64 (x86_64 Linux) binaries are packaged".into());
    }

    // Build (or confirm up to date) the cdylib.
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    eprintln!("package-fmu: cargo build --release -p concrete-mps-fmu --lib");
    let status = Command::new(&cargo)
        .args(["build", "--release", "-p", "concrete-mps-fmu", "--lib"])
        .current_dir(&workspace)
        .status();
    match status {
        Ok(s) if s.success() => {}
        Ok(s) => {
            return fail(format!(
                "building the library failed ({s}); run `cargo build --release -p concrete-mps-fmu` and retry"
            ))
        }
        Err(e) => {
            return fail(format!(
                "cannot run cargo ({e}); run `cargo build --release -p concrete-mps-fmu` and retry"
            ))
        }
    }
    let so = target_dir.join("release").join("libconcrete_mps_fmu.so");
    let binary = match std::fs::read(&so) {
        Ok(b) => b,
        Err(e) => {
            return fail(format!(
                "cannot read {} ({e}); run `cargo build --release -p concrete-mps-fmu` first",
                so.display()
            ))
        }
    };

    let xml = concrete_mps_fmu::model_description();
    let out_dir = target_dir.join("fmu");
    if let Err(e) = std::fs::create_dir_all(&out_dir) {
        return fail(format!("cannot create {}: {e}", out_dir.display()));
    }
    let fmu_path = out_dir.join(format!("{MODEL_IDENTIFIER}.fmu"));
    match write_fmu(&fmu_path, &xml, &binary) {
        Ok(()) => {
            let _ = std::fs::write(out_dir.join("modelDescription.xml"), &xml);
            println!("{}", fmu_path.display());
            ExitCode::SUCCESS
        }
        Err(e) => fail(format!("cannot write {}: {e}", fmu_path.display())),
    }
}

fn write_fmu(path: &Path, xml: &str, binary: &[u8]) -> Result<(), Box<dyn std::error::Error>> {
    use zip::write::SimpleFileOptions;
    let tmp = path.with_extension("fmu.tmp");
    let file = std::fs::File::create(&tmp)?;
    let mut z = zip::ZipWriter::new(file);
    let opts = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    z.start_file("modelDescription.xml", opts)?;
    z.write_all(xml.as_bytes())?;
    z.add_directory("binaries/", opts)?;
    z.add_directory("binaries/linux64/", opts)?;
    z.start_file(
        format!("binaries/linux64/{MODEL_IDENTIFIER}.so"),
        opts.unix_permissions(0o755),
    )?;
    z.write_all(binary)?;
    z.add_directory("resources/", opts)?;
    z.start_file("resources/README.txt", opts)?;
    z.write_all(README.as_bytes())?;
    for (name, text) in concrete_mps::scene::BUILTINS {
        z.start_file(format!("resources/{name}.toml"), opts)?;
        z.write_all(text.as_bytes())?;
    }
    z.finish()?;
    std::fs::rename(&tmp, path)?;
    Ok(())
}
