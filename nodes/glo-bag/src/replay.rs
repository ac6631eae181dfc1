//! The player: publishes a bag's messages back onto DDS at the recorded pace, or `rate` times
//! it, like `ros2 bag play --rate`: message i goes out `(log_time_i - log_time_0) / rate` after
//! the start, on its recorded topic and type, with the QoS its publishers offered (rosbag2's
//! `offered_qos_profiles`; a topic recorded without them gets reliable, volatile, keep last
//! 10, as `ros2 bag play` does).
//!
//! Every type of the suite can be played; the messages are decoded with ros2-client's CDR
//! deserializer and published through a typed ros2-client publisher, so what goes out is the
//! CDR of the stored value (byte for byte the stored bytes when they came from a ros2-client
//! or rosbags writer, `tests/python/test_msgs.py`).

use std::collections::BTreeMap;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use glo_msgs::geometry_msgs::PoseStamped;
use glo_msgs::glo_msgs::{
    AssociatedEds, Association, EdPositions, GainMatrix, LoraConfig, StepMetrics, UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use glo_msgs::RosMessage;
use glo_nodes::dds;
use ros2_client::{MessageTypeName, Name, Node, Publisher, QosProfile};
use serde::Serialize;

use crate::bag::Bag;
use crate::metadata::OfferedQos;
use crate::types::{from_cdr, MsgType};

/// How a bag is played.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// Speed factor: 1 the recorded pace, 2 twice as fast, 0.5 half.
    pub rate: f64,
    /// Play only these topics (all when empty).
    pub topics: Vec<String>,
    /// Wait this long after creating the publishers before the first message.
    pub delay: Duration,
    /// Before playing, wait (at most this long) until every publisher has a subscriber.
    pub wait_for_subscribers: Option<Duration>,
    /// Stay up this long after the last message, so reliable readers get it.
    pub linger: Duration,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        ReplayOptions {
            rate: 1.0,
            topics: Vec::new(),
            delay: Duration::ZERO,
            wait_for_subscribers: None,
            linger: Duration::from_secs(1),
        }
    }
}

/// What was played.
#[derive(Debug, Clone)]
pub struct Replayed {
    pub per_topic: BTreeMap<String, u64>,
    pub published: u64,
    /// Wall time from the first to the last message, seconds.
    pub wall_s: f64,
    /// Whether SIGINT/SIGTERM cut it short.
    pub interrupted: bool,
}

/// A typed publisher of one topic.
enum AnyPublisher {
    Clock(Publisher<Clock>),
    EdPositions(Publisher<EdPositions>),
    GainMatrix(Publisher<GainMatrix>),
    Association(Publisher<Association>),
    AssociatedEds(Publisher<AssociatedEds>),
    PoseStamped(Publisher<PoseStamped>),
    UavStatus(Publisher<UavStatus>),
    LoraConfig(Publisher<LoraConfig>),
    StepMetrics(Publisher<StepMetrics>),
}

async fn send<M: Serialize + serde::de::DeserializeOwned + std::fmt::Debug + 'static>(
    p: &Publisher<M>,
    data: &[u8],
) -> Result<()> {
    let m: M = from_cdr(data)?;
    p.async_publish(m)
        .await
        .map_err(|e| anyhow::anyhow!("publishing: {e:?}"))
}

impl AnyPublisher {
    async fn publish(&self, data: &[u8]) -> Result<()> {
        match self {
            AnyPublisher::Clock(p) => send(p, data).await,
            AnyPublisher::EdPositions(p) => send(p, data).await,
            AnyPublisher::GainMatrix(p) => send(p, data).await,
            AnyPublisher::Association(p) => send(p, data).await,
            AnyPublisher::AssociatedEds(p) => send(p, data).await,
            AnyPublisher::PoseStamped(p) => send(p, data).await,
            AnyPublisher::UavStatus(p) => send(p, data).await,
            AnyPublisher::LoraConfig(p) => send(p, data).await,
            AnyPublisher::StepMetrics(p) => send(p, data).await,
        }
    }

    fn subscriptions(&self, node: &Node) -> usize {
        match self {
            AnyPublisher::Clock(p) => p.get_subscription_count(node),
            AnyPublisher::EdPositions(p) => p.get_subscription_count(node),
            AnyPublisher::GainMatrix(p) => p.get_subscription_count(node),
            AnyPublisher::Association(p) => p.get_subscription_count(node),
            AnyPublisher::AssociatedEds(p) => p.get_subscription_count(node),
            AnyPublisher::PoseStamped(p) => p.get_subscription_count(node),
            AnyPublisher::UavStatus(p) => p.get_subscription_count(node),
            AnyPublisher::LoraConfig(p) => p.get_subscription_count(node),
            AnyPublisher::StepMetrics(p) => p.get_subscription_count(node),
        }
    }
}

/// `(namespace, base)` of a fully qualified topic name: `/uav0/pose` -> (`/uav0`, `pose`).
pub fn split_topic(topic: &str) -> Result<(String, String)> {
    let Some(rest) = topic.strip_prefix('/') else {
        bail!("topic `{topic}` is not a fully qualified name (it must start with /)");
    };
    match rest.rsplit_once('/') {
        Some((ns, base)) => Ok((format!("/{ns}"), base.to_string())),
        None => Ok(("/".to_string(), rest.to_string())),
    }
}

fn publisher_of<M: RosMessage + Serialize>(
    node: &mut Node,
    topic: &str,
    qos: &QosProfile,
) -> Result<Publisher<M>> {
    let (ns, base) = split_topic(topic)?;
    let name = Name::new(&ns, &base).with_context(|| format!("topic name {topic}"))?;
    let t = node
        .create_topic(&name, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
        .with_context(|| format!("creating topic {topic}"))?;
    node.create_publisher::<M>(&t, Some(qos.clone()))
        .with_context(|| format!("creating a publisher on {topic}"))
}

fn make_publisher(
    node: &mut Node,
    ty: MsgType,
    topic: &str,
    qos: &QosProfile,
) -> Result<AnyPublisher> {
    Ok(match ty {
        MsgType::Clock => AnyPublisher::Clock(publisher_of(node, topic, qos)?),
        MsgType::EdPositions => AnyPublisher::EdPositions(publisher_of(node, topic, qos)?),
        MsgType::GainMatrix => AnyPublisher::GainMatrix(publisher_of(node, topic, qos)?),
        MsgType::Association => AnyPublisher::Association(publisher_of(node, topic, qos)?),
        MsgType::AssociatedEds => AnyPublisher::AssociatedEds(publisher_of(node, topic, qos)?),
        MsgType::PoseStamped => AnyPublisher::PoseStamped(publisher_of(node, topic, qos)?),
        MsgType::UavStatus => AnyPublisher::UavStatus(publisher_of(node, topic, qos)?),
        MsgType::LoraConfig => AnyPublisher::LoraConfig(publisher_of(node, topic, qos)?),
        MsgType::StepMetrics => AnyPublisher::StepMetrics(publisher_of(node, topic, qos)?),
    })
}

/// The QoS a player offers for a topic recorded with `offered` and holding `count` messages.
pub fn replay_qos(offered: &[OfferedQos], count: usize) -> QosProfile {
    match offered.first() {
        Some(q) => q.to_profile(count),
        None => QosProfile::publisher_default()
            .durability(ros2_client::qos::Durability::Volatile)
            .history(ros2_client::qos::History::KeepLast { depth: 10 }),
    }
}

/// Plays `bag` on `node`.
pub async fn replay(node: &mut Node, bag: &Bag, opts: &ReplayOptions) -> Result<Replayed> {
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        bail!("--rate must be a positive number, got {}", opts.rate);
    }
    for t in &opts.topics {
        if bag.channel(t).is_none() {
            let have: Vec<&str> = bag.channels.values().map(|c| c.topic.as_str()).collect();
            bail!("topic {t} is not in the bag (it has {})", have.join(", "));
        }
    }
    let mut pubs: BTreeMap<u16, (String, AnyPublisher)> = BTreeMap::new();
    for c in bag.channels.values() {
        if !opts.topics.is_empty() && !opts.topics.contains(&c.topic) {
            continue;
        }
        let Some(ty) = MsgType::from_ros_name(&c.type_name) else {
            bail!(
                "{}: topic {} has type `{}`, which GLo cannot play (it plays {})",
                bag.mcap.display(),
                c.topic,
                c.type_name,
                MsgType::ALL.map(|t| t.ros_name()).join(", ")
            );
        };
        if c.message_encoding != "cdr" {
            bail!(
                "{}: topic {} is encoded `{}`, not cdr",
                bag.mcap.display(),
                c.topic,
                c.message_encoding
            );
        }
        let count = bag.messages.iter().filter(|m| m.channel == c.id).count();
        let qos = replay_qos(&c.offered_qos, count);
        pubs.insert(
            c.id,
            (c.topic.clone(), make_publisher(node, ty, &c.topic, &qos)?),
        );
    }
    let mut order: Vec<usize> = (0..bag.messages.len())
        .filter(|&i| pubs.contains_key(&bag.messages[i].channel))
        .collect();
    order.sort_by_key(|&i| bag.messages[i].log_time_ns);
    tracing::info!(
        topics = pubs.len(),
        messages = order.len(),
        rate = opts.rate,
        bag = %bag.mcap.display(),
        "replaying"
    );
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    if let Some(limit) = opts.wait_for_subscribers {
        let until = tokio::time::Instant::now() + limit;
        loop {
            let lonely: Vec<&str> = pubs
                .values()
                .filter(|(_, p)| p.subscriptions(node) == 0)
                .map(|(t, _)| t.as_str())
                .collect();
            if lonely.is_empty() {
                break;
            }
            if tokio::time::Instant::now() >= until {
                tracing::warn!(topics = ?lonely, "no subscriber matched these topics; playing anyway");
                break;
            }
            tokio::select! {
                _ = tokio::time::sleep(Duration::from_millis(20)) => {}
                _ = &mut shutdown => bail!("interrupted while waiting for subscribers"),
            }
        }
    }
    tokio::select! {
        _ = tokio::time::sleep(opts.delay) => {}
        _ = &mut shutdown => bail!("interrupted before playing"),
    }
    let mut per_topic: BTreeMap<String, u64> = BTreeMap::new();
    let start = tokio::time::Instant::now();
    let t0 = order.first().map_or(0, |&i| bag.messages[i].log_time_ns);
    let mut interrupted = false;
    let mut published = 0;
    for &i in &order {
        let m = &bag.messages[i];
        let offset = Duration::from_secs_f64((m.log_time_ns - t0) as f64 * 1e-9 / opts.rate);
        tokio::select! {
            _ = tokio::time::sleep_until(start + offset) => {}
            _ = &mut shutdown => { interrupted = true; break; }
        }
        let (topic, p) = &pubs[&m.channel];
        p.publish(&m.data).await.with_context(|| {
            format!(
                "{}: message {i} of {topic} (log_time {})",
                bag.mcap.display(),
                m.log_time_ns
            )
        })?;
        *per_topic.entry(topic.clone()).or_default() += 1;
        published += 1;
    }
    let wall_s = start.elapsed().as_secs_f64();
    if !interrupted {
        tokio::select! {
            _ = tokio::time::sleep(opts.linger) => {}
            _ = &mut shutdown => {}
        }
    }
    Ok(Replayed {
        per_topic,
        published,
        wall_s,
        interrupted,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topics_split_into_namespace_and_name() {
        assert_eq!(split_topic("/clock").unwrap(), ("/".into(), "clock".into()));
        assert_eq!(
            split_topic("/glo/uav1/pose").unwrap(),
            ("/glo/uav1".into(), "pose".into())
        );
        assert!(split_topic("uav0/pose").is_err());
    }

    #[test]
    fn recorded_qos_is_offered_again() {
        let step = glo_nodes::qos::step(400);
        assert_eq!(replay_qos(&[OfferedQos::from_profile(&step)], 401), step);
        let none = replay_qos(&[], 5);
        assert_eq!(
            none.history,
            ros2_client::qos::History::KeepLast { depth: 10 }
        );
    }
}
