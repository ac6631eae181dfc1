//! What can fail in the ROS plumbing: each variant names what was being done, with the
//! ros2-client or RustDDS error as its source.

use ros2_client::names::NameError;
use ros2_client::{CreateError, NodeCreateError};

use crate::dds::MAX_DOMAIN_ID;

/// An error of the ROS plumbing.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// `ROS_DOMAIN_ID` holds no integer.
    #[error("ROS_DOMAIN_ID=`{value}` is not a domain id (an integer 0..={MAX_DOMAIN_ID})")]
    DomainIdVar {
        value: String,
        #[source]
        source: std::num::ParseIntError,
    },
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` holds no range ROS 2 defines.
    #[error(
        "ROS_AUTOMATIC_DISCOVERY_RANGE=`{0}` is not a discovery range (SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT)"
    )]
    DiscoveryRange(String),
    /// An entry of `ROS_STATIC_PEERS` that is no address and does not resolve.
    #[error(
        "ROS_STATIC_PEERS entry `{peer}` is neither an IP address nor a host name that resolves"
    )]
    StaticPeer {
        peer: String,
        #[source]
        source: std::io::Error,
    },
    /// Static peers off this host while DDS is held to the loopback interface.
    #[error(
        "ROS_STATIC_PEERS names {peer}, which a participant on the loopback interface only cannot reach (fly with --network, or set loopback = false in the suite config)"
    )]
    StaticPeerUnreachable { peer: std::net::IpAddr },
    /// A domain id above `MAX_DOMAIN_ID`.
    #[error("domain id {0} is out of range 0..={MAX_DOMAIN_ID}")]
    DomainIdRange(u16),
    /// RustDDS could not create the participant.
    #[error("creating a DDS participant on domain {domain}")]
    Participant {
        domain: u16,
        #[source]
        source: rustdds::dds::CreateError,
    },
    /// ros2-client could not create the context.
    #[error("creating the ROS 2 context")]
    Context(#[source] CreateError),
    /// A malformed node name or namespace.
    #[error("node name `{name}` in namespace `{namespace}`")]
    NodeName {
        name: String,
        namespace: String,
        #[source]
        source: NameError,
    },
    /// ros2-client could not create the node.
    #[error("creating node {name}")]
    Node {
        name: String,
        #[source]
        source: NodeCreateError,
    },
    /// The node's spinner could not be created.
    #[error("creating the node's spinner")]
    Spinner(#[source] CreateError),
    /// A malformed suite namespace.
    #[error("namespace `{namespace}` is not a ROS 2 namespace")]
    Namespace {
        namespace: String,
        #[source]
        source: NameError,
    },
    /// A malformed topic name.
    #[error("{topic}")]
    TopicName {
        topic: String,
        #[source]
        source: NameError,
    },
    /// A name that is not fully qualified (it must start with `/`).
    #[error("topic `{0}` is not a fully qualified name (it must start with /)")]
    NotQualified(String),
    /// The topic could not be created.
    #[error("creating topic {topic}")]
    Topic {
        topic: String,
        #[source]
        source: CreateError,
    },
    /// The publisher could not be created.
    #[error("creating a publisher on {topic}")]
    Publisher {
        topic: String,
        #[source]
        source: CreateError,
    },
    /// The subscription could not be created.
    #[error("subscribing to {topic}")]
    Subscription {
        topic: String,
        #[source]
        source: CreateError,
    },
    /// The tokio runtime of a node could not start.
    #[error("starting the tokio runtime")]
    Runtime(#[source] std::io::Error),
    /// A bag or peer holds the suite's topics under more than one namespace.
    #[error("topics of the suite under several namespaces: {}", .0.join(", "))]
    Namespaces(Vec<String>),
    /// CDR bytes that do not encode or decode (the message says which step failed).
    #[error("{0}")]
    Cdr(String),
}

/// A result of the ROS plumbing.
pub type Result<T, E = Error> = std::result::Result<T, E>;
