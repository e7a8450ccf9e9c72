//! The ROS 2 side: context, node, spinner thread, QoS and raw-CDR publishers.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use concrete_mps::record::msgs::RawCdrBody;
use concrete_mps::record::Topic;
use ros2_client::qos::{Durability, History, QosProfile, WhenFull};
use ros2_client::{
    Context, ContextOptions, MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher,
    Subscription,
};
use serde::de::DeserializeOwned;

/// The node name every run uses.
pub const NODE_NAME: &str = "concrete_mps";

/// QoS the node offers on one of the recorded topics: reliable keep-last for
/// the data topics, transient-local (latched) for the walls, best-effort
/// keep-last 1 for `/clock` (as rclcpp's clock QoS).
pub fn topic_qos(t: Topic) -> QosProfile {
    qos(t.reliable(), t.latched(), t.depth())
}

pub fn qos(reliable: bool, latched: bool, depth: usize) -> QosProfile {
    let mut q = QosProfile::publisher_default();
    q = if reliable {
        q.reliability_reliable(WhenFull::Wait(Duration::from_millis(200)))
    } else {
        q.reliability_best_effort()
    };
    q.durability(if latched {
        Durability::TransientLocal
    } else {
        Durability::Volatile
    })
    .history(History::KeepLast { depth })
}

/// `pkg/msg/Type` into the ros2-client type name.
pub fn message_type(ros_type: &str) -> Result<MessageTypeName, String> {
    let parts: Vec<&str> = ros_type.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] | [pkg, ty] if !pkg.is_empty() && !ty.is_empty() => {
            Ok(MessageTypeName::new(pkg, ty))
        }
        _ => Err(format!(
            "`{ros_type}` is not a ROS 2 message type name (pkg/msg/Type)"
        )),
    }
}

/// A node with its spinner (parameter services, discovery) on its own thread.
pub struct RosNode {
    pub node: Node,
    spinner: Option<JoinHandle<()>>,
    _context: Context,
}

impl RosNode {
    /// Domain from `ROS_DOMAIN_ID` (default 0).
    pub fn new(options: NodeOptions) -> Result<RosNode, String> {
        RosNode::new_named(NODE_NAME, options)
    }

    /// A node named `name` in `/`.
    pub fn new_named(node_name: &str, options: NodeOptions) -> Result<RosNode, String> {
        let domain = match std::env::var("ROS_DOMAIN_ID") {
            Ok(s) if !s.trim().is_empty() => s
                .trim()
                .parse::<u16>()
                .ok()
                .filter(|d| *d <= 232)
                .ok_or_else(|| format!("ROS_DOMAIN_ID `{s}` is not a domain id (0..=232)"))?,
            _ => 0,
        };
        let context = Context::with_options(ContextOptions::new().domain_id(domain))
            .map_err(|e| format!("cannot start DDS (domain {domain}): {e:?}"))?;
        let name = NodeName::new("/", node_name).map_err(|e| format!("node name: {e:?}"))?;
        let mut node = context
            .new_node(name, options)
            .map_err(|e| format!("cannot create node {node_name}: {e:?}"))?;
        let spinner = node
            .spinner()
            .map_err(|e| format!("cannot create spinner: {e:?}"))?;
        let handle = std::thread::Builder::new()
            .name("ros-spinner".into())
            .spawn(move || {
                if let Err(e) = futures::executor::block_on(spinner.spin()) {
                    eprintln!("concrete-mps-node: spinner stopped: {e:?}");
                }
            })
            .map_err(|e| format!("cannot start spinner thread: {e}"))?;
        Ok(RosNode {
            node,
            spinner: Some(handle),
            _context: context,
        })
    }

    /// A publisher of already-encoded messages on `topic` (`/a/b`).
    pub fn raw_publisher(
        &mut self,
        topic: &str,
        ros_type: &str,
        qos: &QosProfile,
    ) -> Result<Publisher<RawCdrBody>, String> {
        let name = Name::parse(topic).map_err(|e| format!("topic `{topic}`: {e:?}"))?;
        let t = self
            .node
            .create_topic(&name, message_type(ros_type)?, qos)
            .map_err(|e| format!("topic `{topic}`: {e:?}"))?;
        self.node
            .create_publisher::<RawCdrBody>(&t, None)
            .map_err(|e| format!("publisher `{topic}`: {e:?}"))
    }

    pub fn subscription<M: DeserializeOwned + 'static>(
        &mut self,
        topic: &str,
        ros_type: &str,
        qos: &QosProfile,
    ) -> Result<Subscription<M>, String> {
        let name = Name::parse(topic).map_err(|e| format!("topic `{topic}`: {e:?}"))?;
        let t = self
            .node
            .create_topic(&name, message_type(ros_type)?, qos)
            .map_err(|e| format!("topic `{topic}`: {e:?}"))?;
        self.node
            .create_subscription::<M>(&t, None)
            .map_err(|e| format!("subscription `{topic}`: {e:?}"))
    }

    /// Wait (up to `timeout`, or until `stop`) for a subscriber on `publisher`.
    pub fn wait_for_subscriber<M: serde::Serialize>(
        &self,
        publisher: &Publisher<M>,
        timeout: Duration,
        stop: &AtomicBool,
    ) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < timeout && !stop.load(Ordering::Relaxed) {
            if publisher.get_subscription_count(&self.node) > 0 {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        publisher.get_subscription_count(&self.node) > 0
    }
}

impl Drop for RosNode {
    fn drop(&mut self) {
        self.node.stop_spinner();
        if let Some(h) = self.spinner.take() {
            let _ = h.join();
        }
    }
}

/// Publishers of the recorded topics, by topic.
pub struct TopicPublishers {
    pubs: BTreeMap<Topic, Publisher<RawCdrBody>>,
}

impl TopicPublishers {
    pub fn new(ros: &mut RosNode) -> Result<TopicPublishers, String> {
        let mut pubs = BTreeMap::new();
        for t in Topic::ALL {
            pubs.insert(
                t,
                ros.raw_publisher(t.name(), t.type_name(), &topic_qos(t))?,
            );
        }
        Ok(TopicPublishers { pubs })
    }

    pub fn get(&self, t: Topic) -> &Publisher<RawCdrBody> {
        &self.pubs[&t]
    }

    /// Publish a serialized message (header + body) on `t`.
    pub fn publish(&self, t: Topic, serialized: &[u8]) -> Result<(), String> {
        publish_raw(&self.pubs[&t], serialized)
    }
}

/// Publish a serialized message (encapsulation header + CDR body) unchanged.
pub fn publish_raw(p: &Publisher<RawCdrBody>, serialized: &[u8]) -> Result<(), String> {
    let body = RawCdrBody::from_serialized(serialized)
        .ok_or_else(|| "not a little-endian CDR message (encapsulation 00 01)".to_string())?;
    p.publish(body).map_err(|e| format!("{e:?}"))
}

/// Ctrl-C and SIGTERM set the returned flag.
pub fn stop_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&flag)) {
            eprintln!("concrete-mps-node: cannot catch signal {sig}: {e}");
        }
    }
    flag
}
