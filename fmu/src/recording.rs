//! The `mcap_path` parameter: checking the output path, and the one hook
//! through which a run is recorded.
//!
//! `concrete_mps::record` (the MCAP recorder shared with the CLI and the
//! node, issue 4) has no recorder yet, so [`open_recorder`] logs a warning and
//! records nothing. Connecting the real recorder means changing that one
//! function to wrap `concrete_mps::record::Recorder` in a [`RunRecorder`].

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};

use concrete_mps::{Scene, Simulation};

use crate::fmi2::Logger;

/// What the FMU needs from a recorder.
pub trait RunRecorder {
    /// Called after every communication step with the simulation at its new time.
    fn record(&mut self, sim: &Simulation) -> Result<(), String>;
    /// Called at fmi2Terminate / fmi2Reset / fmi2FreeInstance.
    fn finish(&mut self) -> Result<(), String>;
}

/// `mcap_path` must name a file (not a directory) in an existing, writable
/// directory. Checked at fmi2ExitInitializationMode.
pub fn check_output_path(path: &str) -> Result<PathBuf, String> {
    let p = PathBuf::from(path);
    if p.is_dir() {
        return Err(format!(
            "`mcap_path` = {path:?} is a directory; give a file name"
        ));
    }
    let parent = match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(format!(
            "`mcap_path` = {path:?}: the directory {} does not exist",
            parent.display()
        ));
    }
    // Prove the directory writable with a probe file (removed at once).
    let probe = parent.join(format!(
        ".concrete-mps-fmu-probe-{}-{:p}",
        std::process::id(),
        &p
    ));
    match OpenOptions::new().write(true).create_new(true).open(&probe) {
        Ok(f) => {
            drop(f);
            let _ = std::fs::remove_file(&probe);
            Ok(p)
        }
        Err(e) => Err(format!(
            "`mcap_path` = {path:?}: cannot write in the directory {}: {e}",
            parent.display()
        )),
    }
}

/// The single place where recording is connected (see the module docs).
pub fn open_recorder(
    path: &Path,
    _scene: &Scene,
    log: &Logger,
) -> Result<Option<Box<dyn RunRecorder>>, String> {
    log.warning(&format!(
        "MCAP recording not available in this build (concrete_mps::record has no recorder yet): {} is not written",
        path.display()
    ));
    Ok(None)
}
