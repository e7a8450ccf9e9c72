//! ROS 2 message types (serde, CDR) and the MCAP recorder, shared by the CLI
//! (`concrete-mps run --mcap FILE`), the FMU (`mcap_path`) and the ROS 2 node,
//! so all three write the same files.
//!
//! # What a file holds
//!
//! | topic | type | when |
//! |---|---|---|
//! | `/concrete/particles` | `sensor_msgs/msg/PointCloud2` | every frame: one point per concrete particle, `x y z vx vy vz pressure` FLOAT32 + `unyielded` UINT8 (29 bytes, packed, little endian, height 1, dense) |
//! | `/concrete/flow_distance` | `std_msgs/msg/Float64` | every frame (m) |
//! | `/concrete/inlet_blocked` | `std_msgs/msg/Bool` | every frame: the formwork is full at the nozzle and the pour waits (false without an inlet); latched (transient-local) in the node |
//! | `/clock` | `rosgraph_msgs/msg/Clock` | every frame (simulated time) |
//! | `/concrete/walls` | `sensor_msgs/msg/PointCloud2` | once (`x y z`, wall and dummy particles); latched (transient-local) in the node |
//!
//! The MCAP file has profile `ros2`, one channel per topic with message
//! encoding `cdr`, one schema per type with encoding `ros2msg` (the `.msg` text
//! and every dependency, see [`schema`]), zstd-compressed chunks, message
//! indexes, statistics and a summary. Log time and publish time are the
//! simulated time in nanoseconds, and so is every header stamp. Each channel
//! carries rosbag2's `offered_qos_profiles` metadata, so `ros2 bag play`
//! re-offers the walls latched.
//!
//! Chunks are assembled in memory and written whole to the file when full
//! (`RecorderOptions::chunk_size`, 1 MiB by default): a process that dies
//! mid-way leaves a file whose every completed chunk reads with a streaming
//! reader (it lacks the summary and the last chunk only).
//!
//! # Use
//!
//! ```no_run
//! use concrete_mps::{record::Recorder, Scene, Simulation};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let mut sim = Simulation::from_scene(&Scene::load("lflow")?)?;
//! let mut rec = Recorder::create(std::path::Path::new("run.mcap"), "concrete")?; // fails here on a bad path
//! rec.write_walls(&sim)?;
//! for k in 1..=20 {
//!     sim.advance_to(0.1 * k as f64)?;
//!     rec.write_frame(&sim)?; // particles, flow distance, clock at the simulated time
//! }
//! rec.finish()?; // also done (errors ignored) when the recorder is dropped
//! # Ok(()) }
//! ```
//!
//! A publisher that wants to send the very bytes it records (the node) encodes
//! a frame once with [`FrameEncoder`] and hands the [`EncodedFrame`] to both
//! the middleware and [`Recorder::write_encoded_frame`]; [`msgs::encode_cdr`]
//! and [`msgs::RawCdrBody`] are the pieces for other messages.

pub mod msgs;
pub mod schema;

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::simulation::{ParticleState, Simulation};
use msgs::{encode_cdr, secs_to_nanos, Bool, Clock, Float64, PointCloud2, RosMessage, Time};

/// What went wrong while encoding or recording.
#[derive(Debug, Error)]
pub enum RecordError {
    /// The file cannot be created or written.
    #[error("MCAP file `{path}`: {reason}")]
    Io { path: PathBuf, reason: String },
    /// The MCAP writer failed.
    #[error("MCAP writer: {0}")]
    Mcap(String),
    /// CDR encoding or decoding failed (a malformed message).
    #[error("CDR: {0}")]
    Cdr(String),
    /// The recorder was already finished.
    #[error("the MCAP recorder is already finished")]
    Finished,
}

/// The topics every recording has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    Particles,
    FlowDistance,
    Walls,
    Clock,
    InletBlocked,
}

/// Number of topics (channels) of a recording.
const TOPICS: usize = 5;

impl Topic {
    pub const ALL: [Topic; TOPICS] = [
        Topic::Particles,
        Topic::FlowDistance,
        Topic::Walls,
        Topic::Clock,
        Topic::InletBlocked,
    ];

    /// ROS 2 topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Particles => "/concrete/particles",
            Topic::FlowDistance => "/concrete/flow_distance",
            Topic::Walls => "/concrete/walls",
            Topic::Clock => "/clock",
            Topic::InletBlocked => "/concrete/inlet_blocked",
        }
    }

    /// ROS 2 type name (`pkg/msg/Type`).
    pub fn type_name(self) -> &'static str {
        match self {
            Topic::Particles | Topic::Walls => PointCloud2::TYPE_NAME,
            Topic::FlowDistance => Float64::TYPE_NAME,
            Topic::Clock => Clock::TYPE_NAME,
            Topic::InletBlocked => Bool::TYPE_NAME,
        }
    }

    /// The `ros2msg` schema of the type.
    pub fn schema_text(self) -> String {
        match self {
            Topic::Particles | Topic::Walls => PointCloud2::schema_text(),
            Topic::FlowDistance => Float64::schema_text(),
            Topic::Clock => Clock::schema_text(),
            Topic::InletBlocked => Bool::schema_text(),
        }
    }

    /// Latched (transient-local durability): the walls, and the inlet's
    /// state (a late subscriber learns at once whether the pour waits).
    pub fn latched(self) -> bool {
        matches!(self, Topic::Walls | Topic::InletBlocked)
    }

    /// Reliable delivery (all but `/clock`, which is best effort like rclcpp's clock QoS).
    pub fn reliable(self) -> bool {
        !matches!(self, Topic::Clock)
    }

    /// Keep-last history depth the node offers.
    pub fn depth(self) -> usize {
        match self {
            Topic::Particles => 2,
            Topic::FlowDistance => 10,
            Topic::Walls | Topic::Clock | Topic::InletBlocked => 1,
        }
    }

    /// Topic by ROS 2 name.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    fn index(self) -> usize {
        self as usize
    }

    /// rosbag2's `offered_qos_profiles` channel metadata (YAML).
    pub fn offered_qos_yaml(self) -> String {
        let inf = "    sec: 2147483647\n    nsec: 4294967295\n";
        format!(
            "- history: 1\n  depth: {}\n  reliability: {}\n  durability: {}\n  deadline:\n{inf}  lifespan:\n{inf}  liveliness: 1\n  liveliness_lease_duration:\n{inf}  avoid_ros_namespace_conventions: false\n",
            self.depth(),
            if self.reliable() { 1 } else { 2 },
            if self.latched() { 1 } else { 2 },
        )
    }
}

/// One frame, encoded: serialized messages (encapsulation header + CDR body).
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedFrame {
    /// Stamp and log time (ns of simulated time).
    pub time_ns: u64,
    /// `/concrete/particles`.
    pub particles: Vec<u8>,
    /// `/concrete/flow_distance`.
    pub flow_distance: Vec<u8>,
    /// `/clock`.
    pub clock: Vec<u8>,
    /// `/concrete/inlet_blocked`.
    pub inlet_blocked: Vec<u8>,
    /// Points in the cloud.
    pub particle_count: usize,
}

impl EncodedFrame {
    /// The frame's messages by topic, in the order they are published and recorded.
    pub fn messages(&self) -> [(Topic, &[u8]); 4] {
        [
            (Topic::Particles, &self.particles),
            (Topic::FlowDistance, &self.flow_distance),
            (Topic::InletBlocked, &self.inlet_blocked),
            (Topic::Clock, &self.clock),
        ]
    }
}

/// Encodes frames of a simulation into the messages of a recording.
#[derive(Debug, Clone)]
pub struct FrameEncoder {
    frame_id: String,
    buf: Vec<ParticleState>,
}

impl FrameEncoder {
    /// `frame_id` goes into every header.
    pub fn new(frame_id: &str) -> FrameEncoder {
        FrameEncoder {
            frame_id: frame_id.to_string(),
            buf: Vec::new(),
        }
    }

    pub fn frame_id(&self) -> &str {
        &self.frame_id
    }

    pub fn set_frame_id(&mut self, frame_id: &str) {
        self.frame_id = frame_id.to_string();
    }

    /// The particles, flow distance, inlet state and clock of `sim` now, stamped `time_ns`
    /// (normally [`sim_time_ns`] of `sim`).
    pub fn encode_frame(
        &mut self,
        sim: &Simulation,
        time_ns: u64,
    ) -> Result<EncodedFrame, RecordError> {
        // the cloud carries no shear rate: none is measured for it
        sim.fill_fluid_particles_without_shear_rates(&mut self.buf);
        let stamp = Time::from_nanos(time_ns);
        let cloud = PointCloud2::from_particles(&self.buf, &self.frame_id, stamp);
        let o = sim.observables();
        let flow = Float64 {
            data: o.flow_distance_m,
        };
        Ok(EncodedFrame {
            time_ns,
            particles: encode_cdr(&cloud)?,
            flow_distance: encode_cdr(&flow)?,
            clock: encode_cdr(&Clock { clock: stamp })?,
            inlet_blocked: encode_cdr(&Bool {
                data: o.inlet_blocked,
            })?,
            particle_count: self.buf.len(),
        })
    }

    /// The wall cloud of `sim`, stamped `time_ns`.
    pub fn encode_walls(&self, sim: &Simulation, time_ns: u64) -> Result<Vec<u8>, RecordError> {
        let walls = sim.wall_positions();
        encode_cdr(&PointCloud2::from_positions(
            &walls,
            &self.frame_id,
            Time::from_nanos(time_ns),
        ))
    }
}

/// Simulated time of `sim` in nanoseconds.
pub fn sim_time_ns(sim: &Simulation) -> u64 {
    secs_to_nanos(sim.time())
}

/// Settings of a [`Recorder`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecorderOptions {
    /// Uncompressed bytes per chunk before it is compressed and written (1 MiB).
    pub chunk_size: u64,
    /// zstd level (0 = zstd's default, 3).
    pub compression_level: u32,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            chunk_size: 1 << 20,
            compression_level: 0,
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordSummary {
    pub path: PathBuf,
    pub message_count: u64,
    pub chunk_count: u32,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
}

/// Writes a simulation run to an MCAP file (see the [module docs](self)).
///
/// Dropping a recorder finishes the file (errors are then only printed to
/// stderr); call [`Recorder::finish`] to see them.
pub struct Recorder {
    writer: Option<mcap::Writer<File>>,
    channels: [u16; TOPICS],
    sequence: [u32; TOPICS],
    encoder: FrameEncoder,
    path: PathBuf,
    walls_written: bool,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .field("finished", &self.writer.is_none())
            .finish()
    }
}

/// An error with its causes: the mcap crate's "I/O error from writing, or
/// reading a compression stream" alone does not say that the disk is full.
fn with_causes(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let more = c.to_string();
        if !text.contains(&more) {
            text = format!("{text}: {more}");
        }
        cause = c.source();
    }
    text
}

impl Recorder {
    /// Create (truncate) `path` and write the header, schemas and channels.
    /// Fails here, with the path and the reason, when the file cannot be created.
    pub fn create(path: &Path, frame_id: &str) -> Result<Recorder, RecordError> {
        Recorder::create_with_options(path, frame_id, RecorderOptions::default())
    }

    pub fn create_with_options(
        path: &Path,
        frame_id: &str,
        opts: RecorderOptions,
    ) -> Result<Recorder, RecordError> {
        let io_err = |e: &dyn std::fmt::Display| RecordError::Io {
            path: path.to_path_buf(),
            reason: e.to_string(),
        };
        let mcap_io_err = |e: mcap::McapError| RecordError::Io {
            path: path.to_path_buf(),
            reason: with_causes(&e),
        };
        if path.is_dir() {
            return Err(io_err(&"is a directory"));
        }
        let file = File::create(path).map_err(|e| io_err(&e))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("concrete-mps-", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_level(opts.compression_level)
            .compression_threads(0)
            .chunk_size(Some(opts.chunk_size.max(1024)))
            // Buffer each chunk in memory and write it whole: no seeking back into
            // the file, so what is on disk is always a sequence of complete records.
            .disable_seeking(true)
            .create(file)
            .map_err(mcap_io_err)?;
        let mut channels = [0u16; TOPICS];
        let mut schema_ids: BTreeMap<&'static str, u16> = BTreeMap::new();
        for t in Topic::ALL {
            let sid = match schema_ids.get(t.type_name()) {
                Some(&id) => id,
                None => {
                    let id = writer
                        .add_schema(t.type_name(), "ros2msg", t.schema_text().as_bytes())
                        .map_err(|e| RecordError::Mcap(with_causes(&e)))?;
                    schema_ids.insert(t.type_name(), id);
                    id
                }
            };
            let mut md = BTreeMap::new();
            md.insert("offered_qos_profiles".to_string(), t.offered_qos_yaml());
            channels[t.index()] = writer
                .add_channel(sid, t.name(), "cdr", &md)
                .map_err(|e| RecordError::Mcap(with_causes(&e)))?;
        }
        Ok(Recorder {
            writer: Some(writer),
            channels,
            sequence: [0; TOPICS],
            encoder: FrameEncoder::new(frame_id),
            path: path.to_path_buf(),
            walls_written: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The frame id written into headers by [`write_frame`](Self::write_frame).
    pub fn set_frame_id(&mut self, frame_id: &str) {
        self.encoder.set_frame_id(frame_id);
    }

    /// `/concrete/walls` at the simulated time (once, at the start; the first
    /// [`write_frame`](Self::write_frame) does it when it has not been done).
    pub fn write_walls(&mut self, sim: &Simulation) -> Result<(), RecordError> {
        let t = sim_time_ns(sim);
        let bytes = self.encoder.encode_walls(sim, t)?;
        self.write_message(Topic::Walls, t, &bytes)
    }

    /// `/concrete/particles`, `/concrete/flow_distance`, `/concrete/inlet_blocked`
    /// and `/clock` at the simulated time (preceded by the walls if none were
    /// written yet).
    pub fn write_frame(&mut self, sim: &Simulation) -> Result<(), RecordError> {
        if !self.walls_written {
            self.write_walls(sim)?;
        }
        let t = sim_time_ns(sim);
        let frame = self.encoder.encode_frame(sim, t)?;
        self.write_encoded_frame(&frame)
    }

    /// A frame encoded by a [`FrameEncoder`] (the bytes a node also published).
    pub fn write_encoded_frame(&mut self, frame: &EncodedFrame) -> Result<(), RecordError> {
        for (topic, bytes) in frame.messages() {
            self.write_message(topic, frame.time_ns, bytes)?;
        }
        Ok(())
    }

    /// One serialized message (encapsulation header + CDR body) on `topic`,
    /// with log and publish time `log_time_ns`.
    pub fn write_message(
        &mut self,
        topic: Topic,
        log_time_ns: u64,
        serialized: &[u8],
    ) -> Result<(), RecordError> {
        let w = self.writer.as_mut().ok_or(RecordError::Finished)?;
        if topic == Topic::Walls {
            self.walls_written = true;
        }
        let i = topic.index();
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[i],
            sequence: self.sequence[i],
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.sequence[i] = self.sequence[i].wrapping_add(1);
        w.write_to_known_channel(&header, serialized)
            .map_err(|e| RecordError::Mcap(with_causes(&e)))
    }

    /// Write the last chunk, the summary and the footer; the file is complete.
    pub fn finish(mut self) -> Result<RecordSummary, RecordError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<RecordSummary, RecordError> {
        let mut w = self.writer.take().ok_or(RecordError::Finished)?;
        let summary = w.finish().map_err(|e| RecordError::Mcap(with_causes(&e)));
        let file = w.into_inner();
        let summary = summary?;
        file.sync_all().map_err(|e| RecordError::Io {
            path: self.path.clone(),
            reason: e.to_string(),
        })?;
        let stats = summary.stats.clone().unwrap_or_default();
        let mut counts = BTreeMap::new();
        for (id, n) in &stats.channel_message_counts {
            if let Some(ch) = summary.channels.get(id) {
                counts.insert(ch.topic.clone(), *n);
            }
        }
        Ok(RecordSummary {
            path: self.path.clone(),
            message_count: stats.message_count,
            chunk_count: stats.chunk_count,
            counts,
        })
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.writer.is_some() {
            if let Err(e) = self.finish_inner() {
                eprintln!("concrete-mps: finishing {}: {e}", self.path.display());
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scene;

    fn small_sim() -> Simulation {
        let text = crate::scene::builtin_text("channel-pour").expect("channel-pour built-in");
        let text = text.replace("particle_spacing = 0.01", "particle_spacing = 0.02");
        let scene = Scene::from_toml_str(&text).expect("scene");
        Simulation::from_scene(&scene).expect("sim")
    }

    #[test]
    fn unwritable_path_fails_at_create() {
        let e = Recorder::create(Path::new("/nonexistent-dir/x.mcap"), "concrete").unwrap_err();
        assert!(e.to_string().contains("/nonexistent-dir/x.mcap"), "{e}");
        let e = Recorder::create(Path::new("/tmp"), "concrete").unwrap_err();
        assert!(e.to_string().contains("directory"), "{e}");
    }

    #[test]
    fn records_and_reads_back() {
        let dir = std::env::temp_dir().join(format!("cmps-record-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.mcap");
        let mut sim = small_sim();
        let mut rec = Recorder::create(&path, "concrete").unwrap();
        rec.write_walls(&sim).unwrap();
        for k in 1..=3 {
            sim.advance_to(0.01 * k as f64).unwrap();
            rec.write_frame(&sim).unwrap();
        }
        let s = rec.finish().unwrap();
        assert_eq!(s.message_count, 13);
        assert_eq!(s.counts["/concrete/particles"], 3);
        assert_eq!(s.counts["/concrete/inlet_blocked"], 3);
        assert_eq!(s.counts["/concrete/walls"], 1);

        let bytes = std::fs::read(&path).unwrap();
        let mut n = 0;
        let mut last = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert!(m.log_time >= last);
            last = m.log_time;
            assert_eq!(m.channel.message_encoding, "cdr");
            let schema = m.channel.schema.as_ref().unwrap();
            assert_eq!(schema.encoding, "ros2msg");
            if m.channel.topic == "/concrete/particles" {
                let c: PointCloud2 = msgs::decode_cdr(&m.data).unwrap();
                assert_eq!(c.point_step, 29);
                assert_eq!(c.data.len(), 29 * c.width as usize);
                assert_eq!(c.header.stamp.as_nanos(), m.log_time);
            }
            if m.channel.topic == "/concrete/inlet_blocked" {
                assert_eq!(schema.name, "std_msgs/msg/Bool");
                // the channel pour has just begun: its nozzle is free
                assert!(!msgs::decode_cdr::<msgs::Bool>(&m.data).unwrap().data);
            }
            n += 1;
        }
        assert_eq!(n, 13);
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(summary.stats.unwrap().message_count, 13);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn dropped_recorder_finishes_and_crash_leaves_complete_chunks() {
        let dir = std::env::temp_dir().join(format!("cmps-record-drop-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let sim = small_sim();
        // Drop finishes; the first frame brings the walls with it.
        let path = dir.join("drop.mcap");
        {
            let mut rec = Recorder::create(&path, "concrete").unwrap();
            rec.write_frame(&sim).unwrap();
            rec.write_frame(&sim).unwrap();
        }
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = summary.stats.unwrap();
        assert_eq!(stats.message_count, 9);
        let walls = summary
            .channels
            .values()
            .find(|c| c.topic == "/concrete/walls")
            .unwrap();
        assert_eq!(stats.channel_message_counts[&walls.id], 1);

        // A "crash": the writer is leaked without finishing; the completed chunks are on disk.
        let path = dir.join("crash.mcap");
        let mut rec = Recorder::create_with_options(
            &path,
            "concrete",
            RecorderOptions {
                chunk_size: 4096,
                ..Default::default()
            },
        )
        .unwrap();
        for _ in 0..60 {
            rec.write_frame(&sim).unwrap();
        }
        std::mem::forget(rec);
        let bytes = std::fs::read(&path).unwrap();
        let mut n = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            match m {
                Ok(_) => n += 1,
                Err(_) => break,
            }
        }
        assert!(
            n >= 3,
            "only {n} messages readable from the unfinished file"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
