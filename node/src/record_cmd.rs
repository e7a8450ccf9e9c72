//! `concrete-mps-node record`: simulate and write an MCAP file with
//! [`concrete_mps::record::Recorder`] directly, without DDS (the same calls the
//! CLI and the FMU make).

use std::path::PathBuf;
use std::sync::atomic::Ordering;

use concrete_mps::record::Recorder;
use concrete_mps::{Scene, Simulation};

use crate::ros::stop_flag;

pub fn record(
    scene: &str,
    mcap: PathBuf,
    duration: f64,
    frame_dt: f64,
    frame_id: &str,
) -> Result<(), String> {
    if !(duration.is_finite() && duration >= 0.0) {
        return Err(format!(
            "--duration must be a finite number >= 0, got {duration}"
        ));
    }
    if !(frame_dt.is_finite() && frame_dt > 0.0) {
        return Err(format!(
            "--frame-dt must be a finite number > 0, got {frame_dt}"
        ));
    }
    let scene = Scene::load(scene).map_err(|e| e.to_string())?;
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let mut rec = Recorder::create(&mcap, frame_id).map_err(|e| e.to_string())?;
    let stop = stop_flag();
    rec.write_walls(&sim).map_err(|e| e.to_string())?;
    let mut k = 0u64;
    rec.write_frame(&sim).map_err(|e| e.to_string())?;
    while sim.time() < duration - 1e-12 && !stop.load(Ordering::Relaxed) {
        k += 1;
        let t = (k as f64 * frame_dt).min(duration);
        sim.advance_to(t).map_err(|e| e.to_string())?;
        rec.write_frame(&sim).map_err(|e| e.to_string())?;
    }
    let s = rec.finish().map_err(|e| e.to_string())?;
    println!(
        "{{\"frames\":{},\"messages\":{},\"chunks\":{},\"particles\":{}}}",
        k + 1,
        s.message_count,
        s.chunk_count,
        sim.observables().particle_count
    );
    Ok(())
}
