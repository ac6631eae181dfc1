//! The GLo ROS 2 node suite over RustDDS (ros2-client): the sim, association and gateway nodes
//! as libraries (the binaries only parse flags and call `run`), and the launcher of `glo mission`.
//!
//! Every equation comes from `glo-model`: the sim node steps the model's `Env`, the association
//! node runs the model's `Associator`, the gateway builds its observation with the model's
//! `ObservationLayout::write` and flies the model's moves.

pub mod associator;
pub mod companion;
pub mod config;
pub mod dds;
pub mod gateway;
pub mod launch;
pub mod logging;
pub mod mavlink_link;
pub mod qos;
pub mod sim;
pub mod topics;
pub mod vehicle;
pub mod wire;
