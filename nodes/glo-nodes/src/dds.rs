//! The DDS side: a ros2-client context on the configured domain, nodes, typed topics.

use anyhow::{bail, Context as _, Result};
use glo_msgs::RosMessage;
use ros2_client::{
    Context, MessageTypeName, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};
use serde::{de::DeserializeOwned, Serialize};

use crate::topics::TopicName;

/// The highest domain id ROS 2 accepts (the RTPS port mapping leaves room for 0..=232).
pub const MAX_DOMAIN_ID: u16 = 232;

/// The domain id: `explicit` if given, else `ROS_DOMAIN_ID`, else 0. ros2-client's
/// `Context::new()` always uses domain 0, so the nodes read the variable themselves.
pub fn domain_id(explicit: Option<u16>) -> Result<u16> {
    let id = match explicit {
        Some(id) => id,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(s) if s.trim().is_empty() => 0,
            Ok(s) => s.trim().parse::<u16>().with_context(|| {
                format!("ROS_DOMAIN_ID=`{s}` is not a domain id (an integer 0..={MAX_DOMAIN_ID})")
            })?,
            Err(_) => 0,
        },
    };
    if id > MAX_DOMAIN_ID {
        bail!("domain id {id} is out of range 0..={MAX_DOMAIN_ID}");
    }
    Ok(id)
}

/// A ROS 2 context on `domain`; with `loopback`, DDS uses the loopback interface only.
pub fn context(domain: u16, loopback: bool) -> Result<Context> {
    let mut b = rustdds::DomainParticipantBuilder::new(domain);
    if loopback {
        b = b.with_only_networks([std::net::IpAddr::from([127, 0, 0, 1])]);
    }
    let dp = b
        .build()
        .with_context(|| format!("creating a DDS participant on domain {domain}"))?;
    Context::from_domain_participant(dp).context("creating the ROS 2 context")
}

/// A ROS 2 node `namespace/name` (rosout and parameter services on, as rclcpp's defaults).
pub fn node(ctx: &Context, namespace: &str, name: &str) -> Result<Node> {
    let nn = NodeName::new(namespace, name)
        .with_context(|| format!("node name `{name}` in namespace `{namespace}`"))?;
    ctx.new_node(nn, NodeOptions::new().enable_rosout(true))
        .with_context(|| format!("creating node {name}"))
}

/// The ROS 2 topic of message type `M` named `topic`.
fn topic<M: RosMessage>(
    node: &Node,
    topic: &TopicName,
    qos: &QosProfile,
) -> Result<rustdds::Topic> {
    node.create_topic(
        &topic.name().with_context(|| topic.ros())?,
        MessageTypeName::new(M::PACKAGE, M::NAME),
        qos,
    )
    .with_context(|| format!("creating topic {}", topic.ros()))
}

/// A publisher of `M` on `topic` with `qos`.
pub fn publisher<M: RosMessage + Serialize>(
    node: &mut Node,
    name: &TopicName,
    qos: &QosProfile,
) -> Result<Publisher<M>> {
    let t = topic::<M>(node, name, qos)?;
    node.create_publisher::<M>(&t, Some(qos.clone()))
        .with_context(|| format!("creating a publisher on {}", name.ros()))
}

/// A subscription to `M` on `topic` with `qos`.
pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
    node: &mut Node,
    name: &TopicName,
    qos: &QosProfile,
) -> Result<Subscription<M>> {
    let t = topic::<M>(node, name, qos)?;
    node.create_subscription::<M>(&t, Some(qos.clone()))
        .with_context(|| format!("subscribing to {}", name.ros()))
}

/// Runs `f` as a node of the suite on a single-threaded tokio runtime (see `with_node`).
pub fn run_node<T>(
    domain: u16,
    loopback: bool,
    namespace: &str,
    name: &str,
    f: impl AsyncFnOnce(&mut Node) -> Result<T>,
) -> Result<T> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the tokio runtime")?
        .block_on(with_node(domain, loopback, namespace, name, f))
}

/// Runs `f` on a fresh node `namespace/name` of a context on `domain`, with the node's spinner
/// (ROS graph discovery info, parameter services) running beside it; then stops the spinner and
/// drops node, spinner and context in order, so that peers are told the node is gone.
pub async fn with_node<T>(
    domain: u16,
    loopback: bool,
    namespace: &str,
    name: &str,
    f: impl AsyncFnOnce(&mut Node) -> Result<T>,
) -> Result<T> {
    let ctx = context(domain, loopback)?;
    let mut node = node(&ctx, namespace, name)?;
    let spinner = node.spinner().context("creating the node's spinner")?;
    let spin = tokio::spawn(async move {
        if let Err(e) = spinner.spin().await {
            tracing::warn!(error = ?e, "the ROS 2 spinner stopped");
        }
    });
    let r = f(&mut node).await;
    // Dropping the node signals its spinner to stop; wait for it before the context goes.
    drop(node);
    let _ = tokio::time::timeout(std::time::Duration::from_secs(2), spin).await;
    drop(ctx);
    r
}

/// Resolves on SIGINT (Ctrl-C) or SIGTERM.
pub async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut term = signal(SignalKind::terminate()).expect("installing a SIGTERM handler");
        tokio::select! {
            _ = tokio::signal::ctrl_c() => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}
