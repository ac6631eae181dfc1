//! The QoS of each topic, chosen per topic (the README's topic graph lists them).
//!
//! - **latched** (`/eds`): reliable, transient local, keep last 1. Sent once; every late joiner
//!   (a gateway that restarts, `ros2 topic echo`, a recorder) still gets the ED layout.
//! - **step** (poses, status, gains, association, associated EDs, setpoints, LoRa configs,
//!   metrics): reliable, transient local, keep last 10. Lock step needs every sample of a step
//!   delivered (reliable), and a node that joins or matches late must still get the step that is
//!   waiting on it (transient local), or the suite would deadlock at start-up. Depth 10 covers a
//!   slow reader (a recorder) in real-time mode; in lock step at most one step is in flight.
//!   Volatile ROS 2 subscribers (the `ros2 topic echo` default) match these writers.
//! - **clock** (`/clock`): best effort, volatile, keep last 1, as rclcpp's `ClockQoS`: only the
//!   newest time matters.

use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::QosProfile;

/// Depth of the step topics' history.
pub const STEP_DEPTH: usize = 10;

/// `/eds`: reliable, transient local, keep last 1.
pub fn latched() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// Per-step topics: reliable, transient local, keep last `STEP_DEPTH`.
pub fn step() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_reliable(WhenFull::DEFAULT)
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: STEP_DEPTH })
}

/// `/clock`: best effort, volatile, keep last 1.
pub fn clock() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 1 })
}
