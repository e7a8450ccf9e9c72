//! `concrete-mps-node replay FILE.mcap`: republish a recording with its timing.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use concrete_mps::record::Topic;
use ros2_client::{NodeOptions, Publisher};

use crate::ros::{publish_raw, qos, stop_flag, topic_qos, RosNode};
use concrete_mps::record::msgs::RawCdrBody;

#[derive(Debug, Clone)]
pub struct ReplayArgs {
    pub file: PathBuf,
    /// Playback speed (2 = twice as fast as recorded).
    pub rate: f64,
    pub looped: bool,
    /// Seconds to wait for a subscriber before the first message.
    pub wait_for_subscriber: f64,
}

struct ChannelOut {
    topic: String,
    publisher: Publisher<RawCdrBody>,
}

/// QoS of a recorded channel: ours by topic, else from rosbag2's
/// `offered_qos_profiles` metadata (reliability / durability / depth), else
/// reliable volatile keep-last 10.
fn channel_qos(topic: &str, metadata: &BTreeMap<String, String>) -> ros2_client::QosProfile {
    if let Some(t) = Topic::from_name(topic) {
        return topic_qos(t);
    }
    let yaml = metadata
        .get("offered_qos_profiles")
        .map(String::as_str)
        .unwrap_or("");
    let field = |key: &str| -> Option<u64> {
        yaml.lines()
            .find_map(|l| l.trim().trim_start_matches("- ").strip_prefix(key))
            .and_then(|v| v.trim().parse().ok())
    };
    let reliable = field("reliability:") != Some(2);
    let latched = field("durability:") == Some(1);
    let depth = field("depth:").filter(|d| *d > 0).unwrap_or(10) as usize;
    qos(reliable, latched, depth)
}

pub fn replay(args: ReplayArgs) -> Result<(), String> {
    if !(args.rate.is_finite() && args.rate > 0.0) {
        return Err(format!(
            "--rate must be a finite number > 0, got {}",
            args.rate
        ));
    }
    let bytes = std::fs::read(&args.file).map_err(|e| format!("{}: {e}", args.file.display()))?;
    let stream = mcap::MessageStream::new(&bytes)
        .map_err(|e| format!("{}: not an MCAP file: {e}", args.file.display()))?;

    // Read every message (a file cut short by a crash plays up to its last complete chunk).
    let mut channel_of: BTreeMap<u16, Option<usize>> = BTreeMap::new();
    let mut channels_meta: Vec<(String, String, BTreeMap<String, String>)> = Vec::new();
    let mut messages: Vec<(usize, u64, Vec<u8>)> = Vec::new();
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => {
                eprintln!("concrete-mps-node: {}: stopped reading at a damaged record ({e}); playing what came before", args.file.display());
                break;
            }
        };
        let idx = *channel_of.entry(m.channel.id).or_insert_with(|| {
            let schema = m.channel.schema.as_ref();
            let ok = m.channel.message_encoding == "cdr"
                && schema.is_some_and(|s| s.encoding == "ros2msg");
            if !ok {
                eprintln!(
                    "concrete-mps-node: skipping channel {} (not ros2msg/cdr)",
                    m.channel.topic
                );
                return None;
            }
            channels_meta.push((
                m.channel.topic.clone(),
                schema.map(|s| s.name.clone()).unwrap_or_default(),
                m.channel.metadata.clone(),
            ));
            Some(channels_meta.len() - 1)
        });
        if let Some(i) = idx {
            messages.push((i, m.log_time, m.data.into_owned()));
        }
    }
    if messages.is_empty() {
        return Err(format!(
            "{}: no ROS 2 messages to replay",
            args.file.display()
        ));
    }
    messages.sort_by_key(|(_, t, _)| *t); // stable: equal times keep file order

    let stop = stop_flag();
    let mut ros = RosNode::new(NodeOptions::new().enable_rosout(false))?;
    let mut outs = Vec::new();
    for (topic, ty, md) in &channels_meta {
        outs.push(ChannelOut {
            topic: topic.clone(),
            publisher: ros.raw_publisher(topic, ty, &channel_qos(topic, md))?,
        });
    }
    if args.wait_for_subscriber > 0.0 {
        let which = outs
            .iter()
            .position(|c| c.topic == Topic::Particles.name())
            .unwrap_or(0);
        if !ros.wait_for_subscriber(
            &outs[which].publisher,
            Duration::from_secs_f64(args.wait_for_subscriber),
            &stop,
        ) {
            eprintln!(
                "concrete-mps-node: no subscriber on {} yet; replaying anyway",
                outs[which].topic
            );
        }
    }
    eprintln!(
        "concrete-mps-node: replaying {} messages on {} topics from {} at {}x{}",
        messages.len(),
        outs.len(),
        args.file.display(),
        args.rate,
        if args.looped { ", looping" } else { "" }
    );

    let t_first = messages[0].1;
    let mut published = 0u64;
    'outer: loop {
        let w0 = Instant::now();
        for (i, t, data) in &messages {
            let due = w0 + Duration::from_secs_f64((t - t_first) as f64 * 1e-9 / args.rate);
            loop {
                if stop.load(Ordering::Relaxed) {
                    break 'outer;
                }
                let now = Instant::now();
                if now >= due {
                    break;
                }
                std::thread::sleep((due - now).min(Duration::from_millis(20)));
            }
            match publish_raw(&outs[*i].publisher, data) {
                Ok(()) => published += 1,
                Err(e) => eprintln!("concrete-mps-node: publish {}: {e}", outs[*i].topic),
            }
        }
        if !args.looped {
            break;
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    println!("{{\"published\":{published}}}");
    drop(outs);
    drop(ros);
    Ok(())
}
