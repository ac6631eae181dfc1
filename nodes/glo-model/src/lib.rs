//! The GLo-MAPPO system model (Sections III to V and Algorithm 1 of the paper, with the readings
//! of docs/READINGS.md): a pure, deterministic library with no I/O.
//!
//! The sim node, the gateway's observation builder and the Python training environment all
//! call this crate; nothing else implements an equation of the paper.

// Per-UAV quantities live in parallel arrays indexed by u; index loops read best there.
#![allow(clippy::needless_range_loop)]

pub mod action;
pub mod association;
pub mod batch;
pub mod channel;
pub mod config;
pub mod dynamics;
pub mod energy;
pub mod env;
pub mod episode;
pub mod error;
pub mod lora;
pub mod mobility;
pub mod observation;
pub mod policy;
pub mod propulsion;
pub mod reward;
pub mod rng;

pub use nalgebra;

pub use action::{Action, ActionSpace};
pub use batch::{BatchEnv, LayoutSchedule};
pub use config::Scenario;
pub use env::{
    Env, EpisodeMetric, EpisodeSummary, FlownCommand, FlownStep, GuardMove, MetricValue, Model,
    StepMetrics, EPISODE_METRICS,
};
pub use error::{ConfigError, ModelError};
pub use policy::{AgentPolicy, BuiltinPolicy};
