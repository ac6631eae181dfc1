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
use glo_ros::dds;
use glo_ros::topics::TopicName;
use ros2_client::{Node, Publisher, QosProfile};

use crate::bag::Bag;
use crate::metadata::OfferedQos;
use crate::types::{from_cdr, MsgType, MsgVisitor, SuiteMessage};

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

/// A typed publisher of one topic, behind its message type.
trait AnyPublisher {
    /// Decodes `data` as the topic's type and publishes it.
    fn publish<'a>(
        &'a self,
        data: &'a [u8],
    ) -> std::pin::Pin<Box<dyn std::future::Future<Output = Result<()>> + 'a>>;
    /// How many subscriptions match it.
    fn subscriptions(&self, node: &Node) -> usize;
}

impl<M: SuiteMessage> AnyPublisher for Publisher<M> {
    fn publish<'a>(
        &'a self,
        data: &'a [u8],
    ) -> std::pin::Pin<Box<dyn std::future::Future<Output = Result<()>> + 'a>> {
        Box::pin(async move {
            let m: M = from_cdr(data)?;
            self.async_publish(m)
                .await
                .map_err(|e| anyhow::anyhow!("publishing: {e:?}"))
        })
    }

    fn subscriptions(&self, node: &Node) -> usize {
        self.get_subscription_count(node)
    }
}

/// Creates the publisher of one recorded topic for its type.
struct MakePublisher<'a> {
    node: &'a mut Node,
    topic: &'a str,
    qos: &'a QosProfile,
}

impl MsgVisitor for MakePublisher<'_> {
    type Output = Result<Box<dyn AnyPublisher>>;
    fn visit<M: SuiteMessage>(self) -> Self::Output {
        let name = TopicName::parse(self.topic)?;
        let p = dds::publisher_at::<M>(self.node, &name, self.qos)?;
        Ok(Box::new(p))
    }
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
    let mut pubs: BTreeMap<u16, (String, Box<dyn AnyPublisher>)> = BTreeMap::new();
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
                MsgType::ALL.map(MsgType::ros_name).join(", ")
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
        let p = ty.visit(MakePublisher {
            node,
            topic: &c.topic,
            qos: &qos,
        })?;
        pubs.insert(c.id, (c.topic.clone(), p));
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
    fn recorded_qos_is_offered_again() {
        let step = glo_ros::qos::step(400);
        assert_eq!(replay_qos(&[OfferedQos::from_profile(&step)], 401), step);
        let none = replay_qos(&[], 5);
        assert_eq!(
            none.history,
            ros2_client::qos::History::KeepLast { depth: 10 }
        );
    }
}
