//! `concrete-mps-node`: the concrete-mps simulation as a ROS 2 node
//! (ros2-client on RustDDS), and replay of its MCAP recordings.
//!
//! ```text
//! concrete-mps-node run [--scene NAME|FILE] [--mcap FILE] [--duration S] [--rate HZ] [--realtime-factor F]
//! concrete-mps-node replay FILE.mcap [--rate F] [--loop]
//! concrete-mps-node record --scene S --mcap FILE [--duration S] [--frame-dt S]
//! concrete-mps-node param get NAME... | param set NAME VALUE
//! ```
//!
//! Node `/concrete_mps` publishes `/concrete/particles` (PointCloud2),
//! `/concrete/flow_distance` (Float64), `/concrete/walls` (PointCloud2, once,
//! transient-local) and `/clock`, subscribes `/concrete/pour_rate` (Float64,
//! m3/s), and serves the parameters `yield_stress`, `plastic_viscosity`,
//! `density`, `scene`, `publish_rate`, `frame_id`, `realtime_factor`.

mod bench;
mod param;
mod record_cmd;
mod replay;
mod ros;
mod run;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser, Debug)]
#[command(
    name = "concrete-mps-node",
    version,
    about = "concrete-mps as a ROS 2 node; MCAP replay"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Simulate a scene and publish it (and record it with --mcap).
    #[command(allow_negative_numbers = true)]
    Run {
        /// Built-in scene name (lflow, dam-break, hydrostatic, slump, channel-pour) or a scene TOML file.
        #[arg(long, default_value = "lflow")]
        scene: String,
        /// Record every published message to this MCAP file.
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// Simulated seconds to run; without it the node runs until Ctrl-C / SIGTERM.
        #[arg(long)]
        duration: Option<f64>,
        /// Frames published per wall-clock second.
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        /// Simulated seconds per wall-clock second (runs as fast as it can when the solver is slower).
        #[arg(long, default_value_t = 1.0)]
        realtime_factor: f64,
        /// frame_id of every header.
        #[arg(long, default_value = "concrete")]
        frame_id: String,
        /// Wait up to this many seconds for a subscriber on /concrete/particles before starting.
        #[arg(long, default_value_t = 0.0)]
        wait_for_subscriber: f64,
        /// One JSON line of timings per frame on stderr.
        #[arg(long)]
        verbose: bool,
        /// Uncompressed KiB per MCAP chunk (a crash loses at most the chunk being filled).
        #[arg(long, default_value_t = 1024)]
        mcap_chunk_kib: u64,
    },
    /// Republish the topics of an MCAP recording with their recorded timing.
    #[command(allow_negative_numbers = true)]
    Replay {
        file: PathBuf,
        /// Playback speed factor (2 = twice as fast).
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Start again at the end, until Ctrl-C / SIGTERM.
        #[arg(long = "loop")]
        looped: bool,
        /// Wait up to this many seconds for a subscriber before the first message.
        #[arg(long, default_value_t = 2.0)]
        wait_for_subscriber: f64,
    },
    /// Simulate and record to MCAP without DDS (concrete_mps::record used directly).
    #[command(allow_negative_numbers = true)]
    Record {
        #[arg(long, default_value = "lflow")]
        scene: String,
        #[arg(long)]
        mcap: PathBuf,
        /// Simulated seconds.
        #[arg(long, default_value_t = 1.0)]
        duration: f64,
        /// Simulated seconds between frames.
        #[arg(long, default_value_t = 0.1)]
        frame_dt: f64,
        #[arg(long, default_value = "concrete")]
        frame_id: String,
    },
    /// Publish synthetic particle clouds (a transport benchmark; no solver).
    #[command(hide = true)]
    BenchPublish {
        #[arg(long, default_value_t = 10000)]
        points: usize,
        #[arg(long, default_value_t = 10.0)]
        rate: f64,
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        #[arg(long, default_value_t = 10.0)]
        wait_for_subscriber: f64,
    },
    /// Get or set a parameter of the running node (through its parameter services).
    Param {
        #[command(subcommand)]
        op: ParamOp,
        /// Seconds to wait for the node and its answer.
        #[arg(long, global = true, default_value_t = 10.0)]
        timeout: f64,
    },
}

#[derive(Subcommand, Debug)]
enum ParamOp {
    /// Print `name=value` for each parameter.
    Get { names: Vec<String> },
    /// Set one parameter (true/false, a number (sent as a double) or a string); exits 1 when the node refuses it.
    Set {
        name: String,
        #[arg(allow_hyphen_values = true)]
        value: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Cmd::Run {
            scene,
            mcap,
            duration,
            rate,
            realtime_factor,
            frame_id,
            wait_for_subscriber,
            verbose,
            mcap_chunk_kib,
        } => run::run(run::RunArgs {
            scene,
            mcap,
            duration,
            rate,
            realtime_factor,
            frame_id,
            wait_for_subscriber,
            verbose,
            mcap_chunk_kib,
        }),
        Cmd::Replay {
            file,
            rate,
            looped,
            wait_for_subscriber,
        } => replay::replay(replay::ReplayArgs {
            file,
            rate,
            looped,
            wait_for_subscriber,
        }),
        Cmd::Record {
            scene,
            mcap,
            duration,
            frame_dt,
            frame_id,
        } => record_cmd::record(&scene, mcap, duration, frame_dt, &frame_id),
        Cmd::BenchPublish {
            points,
            rate,
            seconds,
            wait_for_subscriber,
        } => bench::bench(points, rate, seconds, wait_for_subscriber),
        Cmd::Param { op, timeout } => {
            if !(timeout.is_finite() && timeout > 0.0 && timeout < 1e6) {
                Err(format!(
                    "--timeout must be a number of seconds > 0, got {timeout}"
                ))
            } else {
                let t = std::time::Duration::from_secs_f64(timeout);
                match op {
                    ParamOp::Get { names } => param::get(names, t),
                    ParamOp::Set { name, value } => param::set(name, value, t),
                }
            }
        }
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("concrete-mps-node: error: {e}");
            ExitCode::FAILURE
        }
    }
}
