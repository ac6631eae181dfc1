//! The DDS side: a ros2-client context on the configured domain, nodes, typed publishers and
//! subscriptions of the topic table's topics, and the node runner (spinner beside the node,
//! orderly teardown).

use ros2_client::{
    Context, MessageTypeName, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};

use crate::msg::SuiteMessage;
use crate::topics::{Topic, TopicName};
use crate::{Error, Result};

/// The highest domain id ROS 2 accepts (the RTPS port mapping leaves room for 0..=232).
pub const MAX_DOMAIN_ID: u16 = 232;

/// The domain id: `explicit` if given, else `ROS_DOMAIN_ID`, else 0. ros2-client's
/// `Context::new()` always uses domain 0, so the nodes read the variable themselves.
pub fn domain_id(explicit: Option<u16>) -> Result<u16> {
    let id = match explicit {
        Some(id) => id,
        None => match std::env::var("ROS_DOMAIN_ID") {
            Ok(s) if s.trim().is_empty() => 0,
            Ok(s) => s
                .trim()
                .parse::<u16>()
                .map_err(|source| Error::DomainIdVar { value: s, source })?,
            Err(_) => 0,
        },
    };
    if id > MAX_DOMAIN_ID {
        return Err(Error::DomainIdRange(id));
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
        .map_err(|source| Error::Participant { domain, source })?;
    Context::from_domain_participant(dp).map_err(Error::Context)
}

/// A ROS 2 node `namespace/name` (rosout and parameter services on, as rclcpp's defaults).
pub fn node(ctx: &Context, namespace: &str, name: &str) -> Result<Node> {
    let nn = NodeName::new(namespace, name).map_err(|source| Error::NodeName {
        name: name.into(),
        namespace: namespace.into(),
        source,
    })?;
    ctx.new_node(nn, NodeOptions::new().enable_rosout(true))
        .map_err(|source| Error::Node {
            name: name.into(),
            source,
        })
}

/// The DDS topic of message type `M` named `name`.
fn dds_topic<M: SuiteMessage>(
    node: &Node,
    name: &TopicName,
    qos: &QosProfile,
) -> Result<rustdds::Topic> {
    let n = name.name().map_err(|source| Error::TopicName {
        topic: name.ros(),
        source,
    })?;
    node.create_topic(&n, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
        .map_err(|source| Error::Topic {
            topic: name.ros(),
            source,
        })
}

/// A publisher of `M` on `name` with `qos`, for a topic outside the table (a bag's).
pub fn publisher_at<M: SuiteMessage>(
    node: &mut Node,
    name: &TopicName,
    qos: &QosProfile,
) -> Result<Publisher<M>> {
    let t = dds_topic::<M>(node, name, qos)?;
    node.create_publisher::<M>(&t, Some(qos.clone()))
        .map_err(|source| Error::Publisher {
            topic: name.ros(),
            source,
        })
}

/// A subscription to `M` on `name` with `qos`, for a topic outside the table.
pub fn subscription_at<M: SuiteMessage>(
    node: &mut Node,
    name: &TopicName,
    qos: &QosProfile,
) -> Result<Subscription<M>> {
    let t = dds_topic::<M>(node, name, qos)?;
    node.create_subscription::<M>(&t, Some(qos.clone()))
        .map_err(|source| Error::Subscription {
            topic: name.ros(),
            source,
        })
}

/// A publisher on a topic of the table, with the table's type and QoS.
pub fn publisher<M: SuiteMessage>(node: &mut Node, topic: &Topic<M>) -> Result<Publisher<M>> {
    publisher_at(node, &topic.name, &topic.qos)
}

/// A subscription to a topic of the table, with the table's type and QoS.
pub fn subscription<M: SuiteMessage>(node: &mut Node, topic: &Topic<M>) -> Result<Subscription<M>> {
    subscription_at(node, &topic.name, &topic.qos)
}

/// Runs `f` as a node of the suite on a single-threaded tokio runtime (see `with_node`).
pub fn run_node<T, E: From<Error>>(
    domain: u16,
    loopback: bool,
    namespace: &str,
    name: &str,
    f: impl AsyncFnOnce(&mut Node) -> Result<T, E>,
) -> Result<T, E> {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(Error::Runtime)?
        .block_on(with_node(domain, loopback, namespace, name, f))
}

/// Runs `f` on a fresh node `namespace/name` of a context on `domain`, with the node's spinner
/// (ROS graph discovery info, parameter services) running beside it; then stops the spinner and
/// drops node, spinner and context in order, so that peers are told the node is gone.
pub async fn with_node<T, E: From<Error>>(
    domain: u16,
    loopback: bool,
    namespace: &str,
    name: &str,
    f: impl AsyncFnOnce(&mut Node) -> Result<T, E>,
) -> Result<T, E> {
    let ctx = context(domain, loopback)?;
    let mut node = node(&ctx, namespace, name)?;
    let spinner = node.spinner().map_err(Error::Spinner)?;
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
