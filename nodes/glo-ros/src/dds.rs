//! The DDS side: a ros2-client context on the configured domain, nodes, typed publishers and
//! subscriptions of the topic table's topics, and the node runner (spinner beside the node,
//! orderly teardown).

use ros2_client::{
    Context, MessageTypeName, Node, NodeName, NodeOptions, Publisher, QosProfile, Subscription,
};

use crate::msg::SuiteMessage;
use crate::topics::{Topic, TopicName};
use crate::{Error, Result};
use glo_msgs::RosMessage;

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

/// How far automatic (multicast) discovery reaches: ROS 2's `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DiscoveryRange {
    /// Multicast on the selected interfaces (the default, as `SYSTEM_DEFAULT`).
    #[default]
    Subnet,
    /// This host only: DDS uses the loopback interface.
    Localhost,
    /// No multicast at all: peers are found through `ROS_STATIC_PEERS` (and same-host
    /// loopback) only, and no multicast locator is advertised.
    Off,
}

/// How DDS finds its peers: the range of automatic discovery and the static peers, read from
/// `ROS_AUTOMATIC_DISCOVERY_RANGE` and `ROS_STATIC_PEERS` (semicolon-separated addresses or
/// host names) as ROS 2 (Iron and later) defines them.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Discovery {
    pub range: DiscoveryRange,
    /// Hosts SPDP is also announced to by unicast, whatever the range.
    pub static_peers: Vec<std::net::IpAddr>,
}

impl Discovery {
    /// The discovery settings of the environment (`ROS_AUTOMATIC_DISCOVERY_RANGE`,
    /// `ROS_STATIC_PEERS`); unset or empty variables give the defaults.
    pub fn from_env() -> Result<Discovery> {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.trim().is_empty());
        Discovery::parse(
            var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref(),
            var("ROS_STATIC_PEERS").as_deref(),
        )
    }

    /// The discovery settings of the two variables' values.
    pub fn parse(range: Option<&str>, peers: Option<&str>) -> Result<Discovery> {
        use std::net::ToSocketAddrs;
        let range = match range.map(|r| r.trim().to_ascii_uppercase()) {
            None => DiscoveryRange::Subnet,
            Some(r) => match r.as_str() {
                "SUBNET" | "SYSTEM_DEFAULT" => DiscoveryRange::Subnet,
                "LOCALHOST" => DiscoveryRange::Localhost,
                "OFF" => DiscoveryRange::Off,
                _ => return Err(Error::DiscoveryRange(r)),
            },
        };
        let mut static_peers = Vec::new();
        for p in peers.unwrap_or("").split(';').map(str::trim) {
            if p.is_empty() {
                continue;
            }
            let ip = match p.parse::<std::net::IpAddr>() {
                Ok(ip) => ip,
                Err(_) => (p, 0)
                    .to_socket_addrs()
                    .and_then(|mut a| {
                        a.next().map(|a| a.ip()).ok_or_else(|| {
                            std::io::Error::new(std::io::ErrorKind::NotFound, "no address")
                        })
                    })
                    .map_err(|source| Error::StaticPeer {
                        peer: p.into(),
                        source,
                    })?,
            };
            if !static_peers.contains(&ip) {
                static_peers.push(ip);
            }
        }
        Ok(Discovery {
            range,
            static_peers,
        })
    }
}

/// A ROS 2 context on `domain`; with `loopback`, DDS uses the loopback interface only. How it
/// discovers peers comes from the environment ([`Discovery::from_env`]).
pub fn context(domain: u16, loopback: bool) -> Result<Context> {
    context_with(domain, loopback, &Discovery::from_env()?)
}

/// A ROS 2 context on `domain` that discovers its peers as `discovery` says; with `loopback`
/// (or a `Localhost` range), DDS uses the loopback interface only.
pub fn context_with(domain: u16, loopback: bool, discovery: &Discovery) -> Result<Context> {
    let loopback = loopback || discovery.range == DiscoveryRange::Localhost;
    let mut b = rustdds::DomainParticipantBuilder::new(domain);
    if loopback {
        if let Some(peer) = discovery.static_peers.iter().find(|p| !p.is_loopback()) {
            return Err(Error::StaticPeerUnreachable { peer: *peer });
        }
        b = b.with_only_networks([std::net::IpAddr::from([127, 0, 0, 1])]);
    }
    if !discovery.static_peers.is_empty() {
        b = b.with_static_peers(discovery.static_peers.iter().copied());
    }
    if discovery.range == DiscoveryRange::Off {
        b = b.multicast(false);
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
fn dds_topic<M: RosMessage>(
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
pub fn publisher_at<M: RosMessage + serde::Serialize>(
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
pub fn subscription_at<M: RosMessage + serde::de::DeserializeOwned + 'static>(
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::net::IpAddr;

    #[test]
    fn discovery_reads_ros_2s_range_and_static_peers() {
        let d = Discovery::parse(None, None).unwrap();
        assert_eq!(d, Discovery::default());
        assert_eq!(d.range, DiscoveryRange::Subnet);
        let d =
            Discovery::parse(Some("off"), Some(" 10.0.0.2; ;10.0.0.3;10.0.0.2;localhost")).unwrap();
        assert_eq!(d.range, DiscoveryRange::Off);
        let ip = |s: &str| s.parse::<IpAddr>().unwrap();
        assert_eq!(d.static_peers[..2], [ip("10.0.0.2"), ip("10.0.0.3")]);
        assert_eq!(d.static_peers.len(), 3, "{:?}", d.static_peers);
        assert!(d.static_peers[2].is_loopback());
        for (r, want) in [
            ("SUBNET", DiscoveryRange::Subnet),
            ("SYSTEM_DEFAULT", DiscoveryRange::Subnet),
            ("LOCALHOST", DiscoveryRange::Localhost),
        ] {
            assert_eq!(Discovery::parse(Some(r), None).unwrap().range, want);
        }
        let e = Discovery::parse(Some("LAN"), None).unwrap_err().to_string();
        assert!(e.contains("ROS_AUTOMATIC_DISCOVERY_RANGE=`LAN`"), "{e}");
        let e = Discovery::parse(None, Some("10.0.0.2;no such host.invalid"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`no such host.invalid`"), "{e}");
    }

    #[test]
    fn a_loopback_participant_refuses_static_peers_it_cannot_reach() {
        let d = Discovery::parse(None, Some("10.0.0.2")).unwrap();
        let e = context_with(0, true, &d)
            .err()
            .expect("refused")
            .to_string();
        assert!(e.contains("10.0.0.2") && e.contains("--network"), "{e}");
        let d = Discovery::parse(Some("LOCALHOST"), Some("10.0.0.2")).unwrap();
        assert!(context_with(0, false, &d).is_err());
    }
}
