//! The ROS 2 plumbing of the GLo node suite, over ros2-client and RustDDS (no ROS 2
//! installation): what every process that speaks DDS shares, and nothing of the model or the
//! policies.
//!
//! - `topics`: the one topic table (name under the suite namespace, message type, QoS), used by
//!   the nodes, the recorder, the player and the plots;
//! - `msg`: the registry of the suite's message types and their CDR encoding;
//! - `qos`: the QoS profiles the table names;
//! - `px4`: PX4's uXRCE-DDS topics (v1.16) and the QoS of its bridge;
//! - `dds`: the context on a domain, nodes, typed publishers and subscriptions, the node
//!   runner with its spinner;
//! - `wire`: sim-time stamps and `map`-frame poses;
//! - `mission`: the mission id every keyed sample carries, the participants that vouch for
//!   poses and setpoints, and the tally of dropped samples;
//! - `liveness`: the heartbeats every node sends and the peers each watches;
//! - `logging`: the stderr subscriber with the DDS log filters.

pub mod dds;
pub mod error;
pub mod liveness;
pub mod logging;
pub mod mission;
pub mod msg;
pub mod px4;
pub mod qos;
pub mod topics;
pub mod wire;

pub use error::{Error, Result};
