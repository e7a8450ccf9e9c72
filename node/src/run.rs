//! `concrete-mps-node run`: simulate, publish, record.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use concrete_mps::record::msgs::Float64;
use concrete_mps::record::{FrameEncoder, Recorder, RecorderOptions, Topic};
use concrete_mps::{limits, Scene, Simulation};
use ros2_client::{NodeOptions, ParameterValue};

use crate::ros::{qos, stop_flag, RosNode, TopicPublishers};

/// Settings of a run (from the command line).
#[derive(Debug, Clone)]
pub struct RunArgs {
    pub scene: String,
    pub mcap: Option<PathBuf>,
    /// Simulated seconds to run (None: until Ctrl-C / SIGTERM).
    pub duration: Option<f64>,
    /// Frames per wall-clock second.
    pub rate: f64,
    /// Simulated seconds per wall-clock second.
    pub realtime_factor: f64,
    pub frame_id: String,
    /// Seconds to wait for a subscriber on /concrete/particles before starting.
    pub wait_for_subscriber: f64,
    /// Print one JSON line of timings per frame to stderr.
    pub verbose: bool,
    /// Uncompressed KiB per MCAP chunk.
    pub mcap_chunk_kib: u64,
}

/// Longest stretch of simulated time between two looks at the stop flag. A
/// frame advances `realtime_factor / publish_rate` simulated seconds; at 0.01 Hz
/// that was 100 s in one call, and Ctrl-C waited 69 s for it (`lflow`).
const ADVANCE_PIECE_S: f64 = 0.1;

/// Advance to `target` in equal pieces of at most [`ADVANCE_PIECE_S`] (one
/// piece, the same steps as a plain `advance_to`, at the default 10 Hz and
/// realtime factor 1), checking `stop` between them. `Ok(false)`: stopped early.
fn advance_interruptibly(
    sim: &mut Simulation,
    target: f64,
    stop: &AtomicBool,
) -> Result<bool, concrete_mps::SimError> {
    let start = sim.time();
    let span = target - start;
    // (t + 0.1) - t can exceed 0.1 by a rounding: a relative slack keeps the
    // default frame one piece. A NaN span goes to advance_to, which refuses it.
    let slack = 1.0 + 1e-9;
    if span.is_nan() || span <= ADVANCE_PIECE_S * slack {
        sim.advance_to(target)?;
        return Ok(true);
    }
    let pieces = (span / (ADVANCE_PIECE_S * slack)).ceil() as u64;
    for k in 1..=pieces {
        if k > 1 && stop.load(Ordering::Relaxed) {
            return Ok(false);
        }
        let t = if k == pieces {
            target
        } else {
            start + span * (k as f64 / pieces as f64)
        };
        sim.advance_to(t)?;
    }
    Ok(true)
}

/// A parameter value as the node wants it, or the reason it is refused.
fn check_parameter(name: &str, value: &ParameterValue) -> Result<(), String> {
    let positive = |what: &str, v: f64, allow_zero: bool| -> Result<(), String> {
        if !v.is_finite() {
            Err(format!("{name} must be a finite number, got {v} ({what})"))
        } else if v < 0.0 || (!allow_zero && v == 0.0) {
            Err(format!(
                "{name} must be {} {what}, got {v}",
                if allow_zero { ">= 0" } else { "> 0" }
            ))
        } else {
            Ok(())
        }
    };
    let number = |v: &ParameterValue| -> Result<f64, String> {
        match v {
            ParameterValue::Double(d) => Ok(*d),
            ParameterValue::Integer(i) => Ok(*i as f64),
            other => Err(format!("{name} must be a double, got {other:?}")),
        }
    };
    // the solver's ranges, as the scene file and the FMU check them
    let material = |range: &limits::Range| -> Result<(), String> {
        range
            .check(number(value)?)
            .map_err(|why| format!("{name} {why}"))
    };
    match name {
        "yield_stress" => material(&limits::YIELD_STRESS),
        "plastic_viscosity" => material(&limits::PLASTIC_VISCOSITY),
        "density" => material(&limits::DENSITY),
        "publish_rate" => {
            let v = number(value)?;
            positive("Hz", v, false)?;
            if v > 1000.0 {
                return Err(format!("publish_rate must be <= 1000 Hz, got {v}"));
            }
            Ok(())
        }
        "realtime_factor" => positive("(simulated s per wall s)", number(value)?, false),
        "frame_id" => match value {
            ParameterValue::String(s) if !s.is_empty() && !s.chars().any(char::is_control) => {
                Ok(())
            }
            ParameterValue::String(_) => {
                Err("frame_id must be a non-empty string without control characters".into())
            }
            other => Err(format!("frame_id must be a string, got {other:?}")),
        },
        "scene" => match value {
            ParameterValue::String(s) => Scene::load(s)
                .map(|_| ())
                .map_err(|e| format!("scene: {e}")),
            other => Err(format!("scene must be a string, got {other:?}")),
        },
        _ => Ok(()),
    }
}

fn as_f64(v: &ParameterValue) -> Option<f64> {
    match v {
        ParameterValue::Double(d) => Some(*d),
        ParameterValue::Integer(i) => Some(*i as f64),
        _ => None,
    }
}

/// Timings of a run, printed as one JSON line at the end.
#[derive(Debug, Default)]
struct Stats {
    frames: u64,
    late_frames: u64,
    max_points: usize,
    sim_s: f64,
    encode_s: f64,
    publish_s: f64,
    publish_max_s: f64,
    record_s: f64,
}

pub fn run(args: RunArgs) -> Result<(), String> {
    let scene = Scene::load(&args.scene).map_err(|e| e.to_string())?;
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    for (name, v) in [
        ("rate", args.rate),
        ("realtime factor", args.realtime_factor),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(format!(
                "--{} must be a finite number > 0, got {v}",
                name.replace(' ', "-")
            ));
        }
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d >= 0.0) {
            return Err(format!("--duration must be a finite number >= 0, got {d}"));
        }
    }
    // Open the recording first: a bad path fails before anything starts.
    let mut recorder = match &args.mcap {
        Some(p) => {
            let opts = RecorderOptions {
                chunk_size: args.mcap_chunk_kib.clamp(1, 1 << 20) * 1024,
                ..RecorderOptions::default()
            };
            Some(
                Recorder::create_with_options(p, &args.frame_id, opts)
                    .map_err(|e| e.to_string())?,
            )
        }
        None => None,
    };

    let stop = stop_flag();
    let (tx, rx) = mpsc::channel::<(String, ParameterValue)>();
    let tx = Mutex::new(tx);
    let m = &scene.material;
    let options = NodeOptions::new()
        .enable_rosout(false)
        .declare_parameter("yield_stress", ParameterValue::Double(m.yield_stress))
        .declare_parameter(
            "plastic_viscosity",
            ParameterValue::Double(m.plastic_viscosity),
        )
        .declare_parameter("density", ParameterValue::Double(m.density))
        .declare_parameter("scene", ParameterValue::String(args.scene.clone()))
        .declare_parameter("publish_rate", ParameterValue::Double(args.rate))
        .declare_parameter("frame_id", ParameterValue::String(args.frame_id.clone()))
        .declare_parameter(
            "realtime_factor",
            ParameterValue::Double(args.realtime_factor),
        )
        .parameter_validator(Box::new(check_parameter))
        .parameter_set_action(Box::new(move |name, value| {
            // The main loop applies the change before its next step.
            if let Ok(tx) = tx.lock() {
                let _ = tx.send((name.to_string(), value.clone()));
            }
            Ok(())
        }));
    let mut ros = RosNode::new(options)?;
    let pubs = TopicPublishers::new(&mut ros)?;
    let pour = ros.subscription::<Float64>(
        "/concrete/pour_rate",
        "std_msgs/msg/Float64",
        &qos(true, false, 10),
    )?;

    let mut encoder = FrameEncoder::new(&args.frame_id);
    let mut rate = args.rate;
    let mut rtf = args.realtime_factor;
    // Simulated time published = offset + time of the current simulation (a
    // scene change restarts the simulation; the clock keeps going forward).
    let mut offset_s = 0.0f64;
    let stamp = |sim: &Simulation, offset_s: f64| secs_to_nanos(offset_s + sim.time());

    let publish_walls = |sim: &Simulation,
                         enc: &FrameEncoder,
                         rec: &mut Option<Recorder>,
                         t: u64|
     -> Result<(), String> {
        let walls = enc.encode_walls(sim, t).map_err(|e| e.to_string())?;
        pubs.publish(Topic::Walls, &walls)?;
        if let Some(r) = rec.as_mut() {
            r.write_message(Topic::Walls, t, &walls)
                .map_err(|e| e.to_string())?;
        }
        Ok(())
    };

    if args.wait_for_subscriber > 0.0 {
        let ok = ros.wait_for_subscriber(
            pubs.get(Topic::Particles),
            Duration::from_secs_f64(args.wait_for_subscriber),
            &stop,
        );
        if !ok {
            eprintln!(
                "concrete-mps-node: no subscriber on /concrete/particles after {} s; starting anyway",
                args.wait_for_subscriber
            );
        }
    }
    publish_walls(&sim, &encoder, &mut recorder, stamp(&sim, offset_s))?;
    eprintln!(
        "concrete-mps-node: node /{} running scene `{}` ({} particles, {}D), {} Hz, realtime factor {}",
        crate::ros::NODE_NAME,
        scene.name,
        sim.observables().particle_count,
        sim.dimension(),
        rate,
        rtf
    );

    let mut current: std::collections::BTreeMap<String, ParameterValue> = [
        ("yield_stress", ParameterValue::Double(m.yield_stress)),
        (
            "plastic_viscosity",
            ParameterValue::Double(m.plastic_viscosity),
        ),
        ("density", ParameterValue::Double(m.density)),
        ("scene", ParameterValue::String(args.scene.clone())),
        ("publish_rate", ParameterValue::Double(args.rate)),
        ("frame_id", ParameterValue::String(args.frame_id.clone())),
        (
            "realtime_factor",
            ParameterValue::Double(args.realtime_factor),
        ),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let mut stats = Stats::default();
    // the inlet's state at the last frame (its changes are logged)
    let mut inlet_blocked = false;
    let mut next_wall = Instant::now();
    let mut result = Ok(());
    let end = args.duration;
    loop {
        if stop.load(Ordering::Relaxed) {
            eprintln!("concrete-mps-node: stopping (signal)");
            break;
        }
        // Parameter changes (the store also reports the declared values once at start: skip unchanged ones).
        while let Ok((name, value)) = rx.try_recv() {
            if current.get(&name) == Some(&value) {
                continue;
            }
            current.insert(name.clone(), value.clone());
            match apply_parameter(&name, &value, &mut sim, &mut encoder, &mut rate, &mut rtf) {
                Ok(()) if name != "scene" => {
                    eprintln!("concrete-mps-node: parameter {name} = {value:?} applied")
                }
                Ok(()) => {}
                Err(e) => eprintln!("concrete-mps-node: parameter {name}: {e}"),
            }
            if name == "scene" {
                if let ParameterValue::String(s) = &value {
                    match load_sim(s) {
                        Ok(new_sim) => {
                            offset_s += sim.time();
                            sim = new_sim;
                            if let Err(e) =
                                publish_walls(&sim, &encoder, &mut recorder, stamp(&sim, offset_s))
                            {
                                eprintln!("concrete-mps-node: walls: {e}");
                            }
                            eprintln!("concrete-mps-node: scene `{s}` loaded");
                        }
                        Err(e) => eprintln!("concrete-mps-node: scene `{s}` refused: {e}"),
                    }
                }
            }
        }
        // Pour rate messages: the last one wins; bad ones are reported and skipped
        // (at most 256 a frame, and an unreadable one ends the round: no spinning).
        for _ in 0..256 {
            match pour.take() {
                Ok(Some((msg, _))) => {
                    if let Err(e) = sim.set_pour_rate(msg.data) {
                        eprintln!("concrete-mps-node: /concrete/pour_rate refused: {e}");
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    eprintln!("concrete-mps-node: /concrete/pour_rate: unreadable message: {e:?}");
                    break;
                }
            }
        }

        let frame_dt = rtf / rate;
        let mut target = sim.time() + frame_dt;
        let mut last = false;
        if let Some(d) = end {
            if offset_s + target >= d - 1e-12 {
                target = d - offset_s;
                last = true;
            }
        }
        let t0 = Instant::now();
        match advance_interruptibly(&mut sim, target, &stop) {
            Ok(true) => {}
            Ok(false) => {
                // publish and record the state reached, then stop
                eprintln!(
                    "concrete-mps-node: stopping (signal) inside a frame, at t = {:.4} s",
                    sim.time()
                );
                last = true;
            }
            Err(e) => {
                result = Err(format!(
                    "simulation stopped at t = {:.4} s: {e}",
                    sim.time()
                ));
                break;
            }
        }
        let blocked = sim.observables().inlet_blocked;
        if blocked != inlet_blocked {
            eprintln!(
                "concrete-mps-node: at t = {:.3} s {}",
                offset_s + sim.time(),
                if blocked {
                    "the formwork is full at the nozzle: the pour waits (/concrete/inlet_blocked true)"
                } else {
                    "the inlet places concrete again (/concrete/inlet_blocked false)"
                }
            );
            inlet_blocked = blocked;
        }
        let t1 = Instant::now();
        let frame = match encoder.encode_frame(&sim, stamp(&sim, offset_s)) {
            Ok(f) => f,
            Err(e) => {
                result = Err(e.to_string());
                break;
            }
        };
        let t2 = Instant::now();
        for (t, bytes) in frame.messages() {
            if let Err(e) = pubs.publish(t, bytes) {
                eprintln!("concrete-mps-node: publish {}: {e}", t.name());
            }
        }
        let t3 = Instant::now();
        if let Some(r) = recorder.as_mut() {
            if let Err(e) = r.write_encoded_frame(&frame) {
                result = Err(e.to_string());
                break;
            }
        }
        let t4 = Instant::now();
        stats.frames += 1;
        stats.max_points = stats.max_points.max(frame.particle_count);
        stats.sim_s += (t1 - t0).as_secs_f64();
        stats.encode_s += (t2 - t1).as_secs_f64();
        stats.publish_s += (t3 - t2).as_secs_f64();
        stats.publish_max_s = stats.publish_max_s.max((t3 - t2).as_secs_f64());
        stats.record_s += (t4 - t3).as_secs_f64();
        if args.verbose {
            eprintln!(
                "{{\"frame\":{},\"t\":{:.4},\"points\":{},\"sim_ms\":{:.3},\"encode_ms\":{:.3},\"publish_ms\":{:.3},\"record_ms\":{:.3}}}",
                stats.frames,
                offset_s + sim.time(),
                frame.particle_count,
                1e3 * (t1 - t0).as_secs_f64(),
                1e3 * (t2 - t1).as_secs_f64(),
                1e3 * (t3 - t2).as_secs_f64(),
                1e3 * (t4 - t3).as_secs_f64()
            );
        }
        if last {
            break;
        }
        // Pace to the wall clock; a frame that is late is counted, not skipped.
        next_wall += Duration::from_secs_f64(1.0 / rate);
        let now = Instant::now();
        if now > next_wall {
            stats.late_frames += 1;
            if now - next_wall > Duration::from_secs_f64(1.0 / rate) {
                next_wall = now;
            }
        } else {
            while Instant::now() < next_wall && !stop.load(Ordering::Relaxed) {
                std::thread::sleep((next_wall - Instant::now()).min(Duration::from_millis(20)));
            }
        }
    }

    if let Some(r) = recorder.take() {
        match r.finish() {
            Ok(s) => eprintln!(
                "concrete-mps-node: wrote {} ({} messages, {} chunks)",
                s.path.display(),
                s.message_count,
                s.chunk_count
            ),
            Err(e) => {
                if result.is_ok() {
                    result = Err(e.to_string());
                }
            }
        }
    }
    // Give reliable readers a moment to get the last samples before the writers go.
    std::thread::sleep(Duration::from_millis(300));
    let n = stats.frames.max(1) as f64;
    let end = sim.observables();
    println!(
        "{{\"frames\":{},\"late_frames\":{},\"sim_time_s\":{:.6},\"max_points\":{},\"flow_distance_m\":{:.6},\"escaped_particles\":{},\"blocked_at_walls\":{},\"inlet_blocked\":{},\"sim_ms_mean\":{:.3},\"encode_ms_mean\":{:.3},\"publish_ms_mean\":{:.3},\"publish_ms_max\":{:.3},\"record_ms_mean\":{:.3}}}",
        stats.frames,
        stats.late_frames,
        offset_s + sim.time(),
        stats.max_points,
        end.flow_distance_m,
        end.escaped_particles,
        end.blocked_wall_crossings,
        end.inlet_blocked,
        1e3 * stats.sim_s / n,
        1e3 * stats.encode_s / n,
        1e3 * stats.publish_s / n,
        1e3 * stats.publish_max_s,
        1e3 * stats.record_s / n
    );
    drop(pubs);
    drop(pour);
    drop(ros);
    result
}

fn load_sim(scene: &str) -> Result<Simulation, String> {
    let scene = Scene::load(scene).map_err(|e| e.to_string())?;
    Simulation::from_scene(&scene).map_err(|e| e.to_string())
}

fn secs_to_nanos(t: f64) -> u64 {
    concrete_mps::record::msgs::secs_to_nanos(t)
}

/// Apply a parameter the validator accepted (the scene is handled by the caller).
fn apply_parameter(
    name: &str,
    value: &ParameterValue,
    sim: &mut Simulation,
    encoder: &mut FrameEncoder,
    rate: &mut f64,
    rtf: &mut f64,
) -> Result<(), String> {
    let m = sim.scene().material.clone();
    let r = match name {
        "yield_stress" => as_f64(value).map(|v| sim.set_rheology(v, m.plastic_viscosity)),
        "plastic_viscosity" => as_f64(value).map(|v| sim.set_rheology(m.yield_stress, v)),
        "density" => as_f64(value).map(|v| sim.set_density(v)),
        "publish_rate" => as_f64(value).map(|v| {
            *rate = v;
            Ok(())
        }),
        "realtime_factor" => as_f64(value).map(|v| {
            *rtf = v;
            Ok(())
        }),
        "frame_id" => {
            if let ParameterValue::String(s) = value {
                encoder.set_frame_id(s);
            }
            Some(Ok(()))
        }
        _ => Some(Ok(())),
    };
    match r {
        Some(Ok(())) => Ok(()),
        Some(Err(e)) => Err(e.to_string()),
        None => Err(format!("unexpected value {value:?}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn coarse_lflow() -> Simulation {
        let mut s = Scene::load("lflow").unwrap();
        s.particle_spacing = 0.025;
        s.validate().unwrap();
        Simulation::from_scene(&s).unwrap()
    }

    /// The default frame (0.1 s) is one piece: the same bits as a plain
    /// advance_to, frame after frame (at t = 0.3, (t + 0.1) - t rounds above 0.1).
    #[test]
    fn a_default_frame_takes_the_steps_of_a_plain_advance() {
        let stop = AtomicBool::new(false);
        let (mut a, mut b) = (coarse_lflow(), coarse_lflow());
        for _ in 0..5 {
            let target = a.time() + 1.0 / 10.0;
            assert!(advance_interruptibly(&mut a, target, &stop).unwrap());
            b.advance_to(target).unwrap();
            assert_eq!(a.snapshot(), b.snapshot(), "at t = {}", a.time());
        }
    }

    /// A long frame stops after its first piece once the stop flag is up.
    #[test]
    fn a_long_frame_stops_between_pieces() {
        let stop = AtomicBool::new(true);
        let mut sim = coarse_lflow();
        assert!(!advance_interruptibly(&mut sim, 50.0, &stop).unwrap());
        assert!((sim.time() - 0.1).abs() < 1e-9, "{}", sim.time());
        stop.store(false, Ordering::Relaxed);
        assert!(advance_interruptibly(&mut sim, 0.45, &stop).unwrap());
        assert_eq!(sim.time(), 0.45);
        assert!(advance_interruptibly(&mut sim, f64::NAN, &stop).is_err());
    }

    #[test]
    fn parameters_are_checked() {
        assert!(check_parameter("yield_stress", &ParameterValue::Double(10.0)).is_ok());
        assert!(check_parameter("yield_stress", &ParameterValue::Double(0.0)).is_ok());
        let e = check_parameter("yield_stress", &ParameterValue::Double(-1.0)).unwrap_err();
        assert_eq!(e, "yield_stress must lie in [0, 1e6] Pa, got -1");
        // finite but past what the solver keeps finite: refused, as in the FMU and the scene
        let e = check_parameter("density", &ParameterValue::Double(1e300)).unwrap_err();
        assert!(
            e.contains("[0.01, 1e5] kg/m3") && e.contains("1e300"),
            "{e}"
        );
        let e =
            check_parameter("plastic_viscosity", &ParameterValue::Integer(i64::MAX)).unwrap_err();
        assert!(e.starts_with("plastic_viscosity must lie in"), "{e}");
        assert!(check_parameter("density", &ParameterValue::Integer(2300)).is_ok());
        assert!(check_parameter("yield_stress", &ParameterValue::Double(f64::NAN)).is_err());
        assert!(check_parameter("plastic_viscosity", &ParameterValue::Double(0.0)).is_err());
        assert!(check_parameter("density", &ParameterValue::String("x".into())).is_err());
        assert!(check_parameter("publish_rate", &ParameterValue::Double(f64::INFINITY)).is_err());
        assert!(check_parameter("frame_id", &ParameterValue::String(String::new())).is_err());
        assert!(check_parameter("scene", &ParameterValue::String("no-such-scene".into())).is_err());
        assert!(check_parameter("scene", &ParameterValue::String("lflow".into())).is_ok());
    }
}
