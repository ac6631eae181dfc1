//! The GLo ROS 2 node suite over RustDDS (ros2-client): the sim, association and gateway nodes
//! as libraries. Their command lines are library functions too (`cli`): the binaries are
//! one-line wrappers, and `glo node sim|association|gateway` runs the same code inside `glo`.
//!
//! Every equation comes from `glo-model`: the sim node steps the model's `Env`, the association
//! node runs the model's `Associator`, the gateway builds its observation with the model's
//! `ObservationLayout::write` and flies the model's moves. The ROS plumbing (topic table, QoS,
//! DDS, wire conversions, logging) is `glo-ros`'s; its modules are re-exported here under their
//! old paths.

pub mod associator;
pub mod cli;
pub mod companion;
pub mod config;
/// The vehicle dynamics live in the model (one implementation for glo episode, glo_env and the stand-ins).
pub use glo_model::dynamics;
pub mod gateway;
pub mod mavlink_link;
pub mod px4;
pub mod sim;
pub mod standin;
pub mod vehicle;
pub mod vehicle_source;

pub use glo_ros::{dds, logging, qos, topics, wire};
