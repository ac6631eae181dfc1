//! The recorder: subscribes to every topic of the suite's topic table (`glo_ros::topics`, for
//! the scenario's U) with the table's types and QoS, like `ros2 bag record -a`, and writes each
//! sample to a bag as it arrives.
//!
//! The step topics' writers are reliable and transient local with a bounded history
//! (`glo_ros::qos`): a recorder matched from the start (`glo mission --record`) gets every step,
//! one that matches late the newest 64 steps of a step topic (8 of a bulk one). `/clock` is best effort and volatile (rclcpp's clock QoS):
//! the recorder gets the clock samples published after it matched the sim's writer.
//!
//! Each sample is taken as its Rust type by ros2-client and written back to CDR through the
//! very serializer the suite's publishers use (`types::to_cdr`), which gives the bytes that were
//! on the wire (`msgs/examples/cdr.rs`, `tests/python/test_msgs.py`). log_time is the wall time
//! the recorder took the sample; publish_time the writer's DDS source timestamp.
//!
//! On SIGINT or SIGTERM the recorder takes what is still arriving (until nothing came for
//! `drain_idle`, at most `drain_max`), then closes the bag: summary, indexes, metadata.yaml.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::{Context, Result};
use futures::stream::{LocalBoxStream, StreamExt};
use glo_ros::dds;
use glo_ros::topics::AnyTopic;
use ros2_client::Node;

use crate::bag::{BagSummary, BagWriter};
use crate::metadata::OfferedQos;
use crate::types::{to_cdr, MsgVisitor, SuiteMessage};

/// How the recorder runs.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Written (with the bag directory) once every subscription exists.
    pub ready_file: Option<PathBuf>,
    /// After the stop signal: stop once nothing arrived for this long...
    pub drain_idle: Duration,
    /// ...or this long after the signal at the latest.
    pub drain_max: Duration,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            ready_file: None,
            drain_idle: Duration::from_millis(300),
            drain_max: Duration::from_secs(3),
        }
    }
}

/// What a recording holds.
#[derive(Debug, Clone)]
pub struct Recorded {
    pub summary: BagSummary,
    /// Messages per topic.
    pub counts: BTreeMap<String, u64>,
    /// Samples that could not be taken or re-encoded (logged).
    pub errors: u64,
}

struct Sample {
    topic: usize,
    got: std::result::Result<(Vec<u8>, i64, Option<i64>), String>,
}

/// The history depth of the recorder's readers: samples received and not yet taken that it
/// keeps (as rosbag2 subscribes with a queue of its own).
const RECORDER_DEPTH: usize = 1000;

/// Subscribes to one topic of the plan: a stream of its samples, owning its subscription.
struct Subscribe<'a> {
    node: &'a mut Node,
    topic: &'a AnyTopic,
    index: usize,
}

impl MsgVisitor for Subscribe<'_> {
    type Output = Result<LocalBoxStream<'static, Sample>>;
    fn visit<M: SuiteMessage>(self) -> Self::Output {
        // The topic's reliability and durability, but a deep history of its own: a sample that
        // arrives before the recorder took the one before it is kept, not replaced (a reader
        // keeps its depth, and /clock's is 1). History does not enter DDS QoS matching.
        let qos = self
            .topic
            .qos
            .clone()
            .history(ros2_client::qos::History::KeepLast {
                depth: RECORDER_DEPTH,
            });
        let sub = dds::subscription_at::<M>(self.node, &self.topic.name, &qos)?;
        let topic = self.index;
        Ok(futures::stream::unfold(sub, move |sub| async move {
            let got = match sub.async_take().await {
                Ok((m, info)) => to_cdr(&m)
                    .map(|b| {
                        (
                            b,
                            info.sequence_number(),
                            info.source_timestamp().map(|t| t.to_nanos()),
                        )
                    })
                    .map_err(|e| format!("{e:#}")),
                Err(e) => Err(format!("{e:?}")),
            };
            Some((Sample { topic, got }, sub))
        })
        .boxed_local())
    }
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// Resolves on SIGINT or SIGTERM; the handlers are installed when this is called.
fn stop_signal() -> Result<impl std::future::Future<Output = ()>> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut int = signal(SignalKind::interrupt()).context("installing a SIGINT handler")?;
        let mut term = signal(SignalKind::terminate()).context("installing a SIGTERM handler")?;
        Ok(async move {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        })
    }
    #[cfg(not(unix))]
    {
        Ok(dds::shutdown_signal())
    }
}

/// Records `plan` (the suite's topics: `glo_ros::topics::Topics::all`) on `node` into `bag`
/// until SIGINT/SIGTERM, then closes the bag.
pub async fn record(
    node: &mut Node,
    plan: &[AnyTopic],
    mut bag: BagWriter,
    opts: &RecordOptions,
) -> Result<Recorded> {
    let mut streams = Vec::with_capacity(plan.len());
    for (i, p) in plan.iter().enumerate() {
        let idx = bag.add_topic(
            &p.name.ros(),
            &p.ty.ros_name(),
            &[OfferedQos::from_profile(&p.qos)],
        )?;
        debug_assert_eq!(idx, i);
        streams.push(p.ty.visit(Subscribe {
            node,
            topic: p,
            index: i,
        })?);
    }
    let mut incoming = futures::stream::select_all(streams);
    // The handlers exist before anyone is told the recorder is ready, so a stop signal sent
    // right after the ready file appears closes the bag instead of killing the process.
    let shutdown = stop_signal()?;
    tokio::pin!(shutdown);
    let mcap = bag.mcap_path();
    tracing::info!(
        topics = plan.len(),
        bag = %mcap.display(),
        domain_id = node.domain_id(),
        "recording; SIGINT or SIGTERM closes the bag"
    );
    if let Some(f) = &opts.ready_file {
        std::fs::write(f, format!("{}\n", mcap.display()))
            .with_context(|| format!("writing the ready file {}", f.display()))?;
    }
    let mut counts = vec![0u64; plan.len()];
    let mut errors = 0u64;
    let mut put = |bag: &mut BagWriter, s: Sample| -> Result<()> {
        let t = now_ns();
        match s.got {
            Ok((data, seq, src)) => {
                let publish = src.map_or(t, |n| n.max(0) as u64);
                bag.write(
                    s.topic,
                    seq.clamp(0, i64::from(u32::MAX)) as u32,
                    t,
                    publish,
                    &data,
                )?;
                counts[s.topic] += 1;
            }
            Err(e) => {
                errors += 1;
                tracing::warn!(topic = %plan[s.topic].name.ros(), error = %e, "dropped a sample");
            }
        }
        Ok(())
    };
    let mut tick = tokio::time::interval(Duration::from_millis(100));
    loop {
        tokio::select! {
            s = incoming.next() => match s {
                Some(s) => put(&mut bag, s)?,
                None => break,
            },
            _ = tick.tick() => bag.tick()?,
            _ = &mut shutdown => break,
        }
    }
    let until = tokio::time::Instant::now() + opts.drain_max;
    loop {
        tokio::select! {
            s = incoming.next() => match s {
                Some(s) => put(&mut bag, s)?,
                None => break,
            },
            _ = tokio::time::sleep(opts.drain_idle) => break,
            _ = tokio::time::sleep_until(until) => break,
        }
    }
    drop(incoming);
    let summary = bag.finish()?;
    tracing::info!(
        messages = summary.metadata.message_count,
        bytes = summary.bytes,
        bag = %summary.dir.display(),
        "bag closed"
    );
    Ok(Recorded {
        counts: plan
            .iter()
            .zip(&counts)
            .map(|(p, &c)| (p.name.ros(), c))
            .collect(),
        errors,
        summary,
    })
}
