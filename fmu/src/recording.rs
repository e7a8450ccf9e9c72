//! The `mcap_path` parameter: checking the output path, and the one hook
//! through which a run is recorded.
//!
//! [`open_recorder`] wraps `concrete_mps::record::Recorder` (the MCAP recorder
//! shared with the CLI and the node) in a [`RunRecorder`].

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

/// Frames are recorded at most this often in simulated time (s): a master
/// stepping at 1e-4 s must not write 10,000 frames per second.
pub const RECORD_INTERVAL_S: f64 = 0.05;

/// [`concrete_mps::record::Recorder`] behind the FMU's [`RunRecorder`] hook.
struct McapRecorder {
    inner: Option<concrete_mps::record::Recorder>,
    last_time: f64,
}

impl RunRecorder for McapRecorder {
    fn record(&mut self, sim: &Simulation) -> Result<(), String> {
        let t = sim.time();
        if t - self.last_time < RECORD_INTERVAL_S - 1e-12 {
            return Ok(());
        }
        let rec = self
            .inner
            .as_mut()
            .ok_or("the MCAP file is already finished")?;
        rec.write_frame(sim).map_err(|e| e.to_string())?;
        self.last_time = t;
        Ok(())
    }

    fn finish(&mut self) -> Result<(), String> {
        match self.inner.take() {
            Some(rec) => rec.finish().map(|_| ()).map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }
}

/// The single place where recording is connected: the run is recorded as the
/// node records it (same topics, schemas and encoding), frames every
/// [`RECORD_INTERVAL_S`] of simulated time.
pub fn open_recorder(
    path: &Path,
    _scene: &Scene,
    log: &Logger,
) -> Result<Option<Box<dyn RunRecorder>>, String> {
    let rec = concrete_mps::record::Recorder::create(path, "concrete")
        .map_err(|e| format!("`mcap_path`: {e}"))?;
    log.event(&format!("recording the run to {}", path.display()));
    Ok(Some(Box::new(McapRecorder {
        inner: Some(rec),
        last_time: f64::NEG_INFINITY,
    })))
}
