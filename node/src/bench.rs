//! `concrete-mps-node bench-publish`: publish synthetic particle clouds of a
//! given size at a given rate, to measure the transport without the solver.

use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use concrete_mps::record::msgs::{encode_cdr, PointCloud2, Time};
use concrete_mps::record::Topic;
use concrete_mps::ParticleState;
use ros2_client::NodeOptions;

use crate::ros::{stop_flag, RosNode, TopicPublishers};

pub fn bench(points: usize, rate: f64, seconds: f64, wait: f64) -> Result<(), String> {
    if !(rate.is_finite() && rate > 0.0 && seconds.is_finite() && seconds > 0.0) {
        return Err("--rate and --seconds must be finite numbers > 0".into());
    }
    let stop = stop_flag();
    let mut ros = RosNode::new(NodeOptions::new().enable_rosout(false))?;
    let pubs = TopicPublishers::new(&mut ros)?;
    if wait > 0.0 {
        ros.wait_for_subscriber(
            pubs.get(Topic::Particles),
            Duration::from_secs_f64(wait),
            &stop,
        );
    }
    let mut particles: Vec<ParticleState> = (0..points)
        .map(|i| ParticleState {
            id: i as u32,
            position: [(i % 1000) as f64 * 1e-3, (i / 1000) as f64 * 1e-3, 0.0],
            velocity: [0.1, 0.0, 0.0],
            pressure: 1000.0,
            unyielded: i % 2 == 0,
            shear_rate: 0.0,
        })
        .collect();
    let frames = (seconds * rate).round().max(1.0) as u64;
    let period = Duration::from_secs_f64(1.0 / rate);
    let (mut late, mut enc_s, mut pub_s, mut pub_max) = (0u64, 0.0f64, 0.0f64, 0.0f64);
    let mut next = Instant::now();
    let mut sent = 0u64;
    for k in 0..frames {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        for p in particles.iter_mut() {
            p.position[0] += 1e-4;
        }
        let t0 = Instant::now();
        let stamp = Time::from_secs_f64(k as f64 / rate);
        let bytes = encode_cdr(&PointCloud2::from_particles(&particles, "concrete", stamp))
            .map_err(|e| e.to_string())?;
        let t1 = Instant::now();
        if let Err(e) = pubs.publish(Topic::Particles, &bytes) {
            eprintln!("concrete-mps-node: publish: {e}");
        } else {
            sent += 1;
        }
        let t2 = Instant::now();
        enc_s += (t1 - t0).as_secs_f64();
        pub_s += (t2 - t1).as_secs_f64();
        pub_max = pub_max.max((t2 - t1).as_secs_f64());
        next += period;
        let now = Instant::now();
        if now > next {
            late += 1;
        } else {
            std::thread::sleep(next - now);
        }
    }
    std::thread::sleep(Duration::from_millis(500));
    let n = frames.max(1) as f64;
    println!(
        "{{\"points\":{points},\"rate\":{rate},\"frames\":{frames},\"sent\":{sent},\"late_frames\":{late},\"bytes_per_frame\":{},\"encode_ms_mean\":{:.3},\"publish_ms_mean\":{:.3},\"publish_ms_max\":{:.3}}}",
        points * 29 + 130,
        1e3 * enc_s / n,
        1e3 * pub_s / n,
        1e3 * pub_max
    );
    drop(pubs);
    drop(ros);
    Ok(())
}
