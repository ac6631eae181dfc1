//! The QoS profiles of the suite's topics; the topic table (`topics`) names each topic's.
//!
//! - **latched** (`/eds`): reliable, transient local, keep last 1. Sent once; every late joiner
//!   (a gateway that restarts, `ros2 topic echo`, a recorder) still gets the ED layout.
//! - **step** (poses, status, neighbours, associated EDs, setpoints, LoRa configs, metrics):
//!   reliable, transient local, keep last `step_depth(T)` = min(T + 1, 64). Lock step needs
//!   every sample of a step delivered (reliable), and a node that joins or matches late must
//!   still get the step that is waiting on it (transient local), or the suite would deadlock at
//!   start-up. The history is bounded by what a node needs, not by the mission: a late joiner
//!   (a restarted gateway, `ros2 topic echo --qos-durability transient_local`, a recorder
//!   started mid-mission) gets the newest 64 steps, which hold the current one; a reader
//!   matched from the start gets every step, as long as it acknowledges (the writer keeps
//!   what a live reader has not acknowledged for repair, and a reader silent for 2 s with data
//!   outstanding, a dead one, no longer holds the writer back: see third_party/rustdds's
//!   GLO_PATCH.md). Nodes act on the newest complete step only, so the history never makes
//!   them act on stale data. Volatile ROS 2 subscribers (the `ros2 topic echo` default) match
//!   these writers.
//! - **bulk step** (`/gains`, U x V gains, and `/association`, V entries): as step, with
//!   `bulk_step_depth(T)` = min(T + 1, 8): at (20, 5000) a gain sample is 800 KB, and only the
//!   association node (the newest) and recorders read it.
//! - **clock** (`/clock`): best effort, volatile, keep last 1, as rclcpp's `ClockQoS`: only the
//!   newest time matters.
//! - **heartbeat** (`/heartbeat`): best effort, volatile, keep last 1. Only the newest sign of
//!   life matters and a late joiner needs no old one. Best effort because a reliable writer
//!   keeps resending to a matched reader that died (until the dead participant's lease ends),
//!   which was measured to delay the sim's heartbeats to the live nodes by more than a second
//!   after a gateway was killed; the lease of ten periods absorbs lost datagrams.
//! - **sensor** (`/uavN/vehicle_pose`): best effort, volatile, keep last 5, as rclcpp's
//!   `SensorDataQoS`, which MAVROS publishes `local_position/pose` with. A best-effort reader
//!   matches reliable and best-effort writers alike.

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::QosProfile;

/// Most steps a step topic keeps (`step`).
pub const STEP_HISTORY: usize = 64;

/// Most steps a bulk step topic keeps (`bulk_step`).
pub const BULK_STEP_HISTORY: usize = 8;

/// Depth of the step topics' history for a mission of `steps` steps: T + 1 samples (steps
/// 0..=T), at most `STEP_HISTORY`.
pub fn step_depth(steps: usize) -> usize {
    (steps + 1).min(STEP_HISTORY)
}

/// Depth of the bulk step topics' history: T + 1 samples, at most `BULK_STEP_HISTORY`.
pub fn bulk_step_depth(steps: usize) -> usize {
    (steps + 1).min(BULK_STEP_HISTORY)
}

/// `/eds`: reliable, transient local, keep last 1.
pub fn latched() -> QosProfile {
    durable(1)
}

/// Reliable, transient local, keep last `depth`: the latched, step and bulk step profiles.
fn durable(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth })
}

/// Per-step topics of a mission of `steps` steps: reliable, transient local, keep last
/// `step_depth(steps)`.
pub fn step(steps: usize) -> QosProfile {
    durable(step_depth(steps))
}

/// `/gains`, `/association`: reliable, transient local, keep last `bulk_step_depth(steps)`.
pub fn bulk_step(steps: usize) -> QosProfile {
    durable(bulk_step_depth(steps))
}

/// `/clock`: best effort, volatile, keep last 1.
pub fn clock() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// `/heartbeat`: best effort, volatile, keep last 1.
pub fn heartbeat() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}

/// `/uavN/vehicle_pose`: best effort, volatile, keep last 5 (rclcpp's `SensorDataQoS`).
pub fn sensor() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 5 })
}

/// Which of the suite's QoS profiles a topic uses (a column of the topic table).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum QosKind {
    /// `clock()`: best effort, volatile, keep last 1.
    Clock,
    /// `latched()`: reliable, transient local, keep last 1.
    Latched,
    /// `step(steps)`: reliable, transient local, keep last min(T + 1, 64).
    Step,
    /// `bulk_step(steps)`: reliable, transient local, keep last min(T + 1, 8).
    BulkStep,
    /// `heartbeat()`: best effort, volatile, keep last 1.
    Heartbeat,
    /// `sensor()`: best effort, volatile, keep last 5.
    Sensor,
}

impl QosKind {
    /// The profile for a mission of `steps` steps.
    pub fn profile(self, steps: usize) -> QosProfile {
        match self {
            QosKind::Clock => clock(),
            QosKind::Latched => latched(),
            QosKind::Step => step(steps),
            QosKind::BulkStep => bulk_step(steps),
            QosKind::Heartbeat => heartbeat(),
            QosKind::Sensor => sensor(),
        }
    }
}
