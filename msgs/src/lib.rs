//! The messages of the GLo node suite as serde types, field for field as the `.msg` files of the
//! `glo_msgs` ROS 2 package beside this crate (`msg/*.msg`), plus the standard ROS 2 types the
//! nodes use (ros2-client ships none of them): `builtin_interfaces/Time`, `std_msgs/Header`,
//! `geometry_msgs/{Point, Quaternion, Pose, PoseStamped, PoseArray}` and `rosgraph_msgs/Clock`.
//! [`px4_msgs`] has PX4 v1.16's `px4_msgs` types of its uXRCE-DDS bridge (offboard control).
//!
//! Serialised by ros2-client as CDR, these are wire compatible with any ROS 2 peer: field order
//! and types follow the ROS 2 interface definitions (`tests/python/test_msgs.py` checks every
//! type against the `.msg` files with the `rosbags` CDR codec).

use serde::{Deserialize, Serialize};

/// A ROS 2 message type: its package and name (`package/msg/Name`).
pub trait RosMessage {
    /// The ROS 2 package, e.g. `geometry_msgs`.
    const PACKAGE: &'static str;
    /// The message name, e.g. `PoseStamped`.
    const NAME: &'static str;
    /// `package/msg/Name`, the ROS 2 interface name.
    fn ros_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }
    /// `package::msg::dds_::Name_`, the DDS type name ROS 2 uses on the wire.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

macro_rules! ros_message {
    ($t:ty, $pkg:literal, $name:literal) => {
        impl RosMessage for $t {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
        }
    };
}

pub mod builtin_interfaces {
    use super::*;

    /// `builtin_interfaces/msg/Time`: seconds and nanoseconds.
    #[derive(
        Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize,
    )]
    pub struct Time {
        pub sec: i32,
        pub nanosec: u32,
    }

    impl Time {
        /// The time `seconds` after the epoch (sim time zero), rounded to the nanosecond.
        pub fn from_secs_f64(seconds: f64) -> Time {
            let ns = (seconds * 1e9).round() as i64;
            Time {
                sec: ns.div_euclid(1_000_000_000) as i32,
                nanosec: ns.rem_euclid(1_000_000_000) as u32,
            }
        }
        /// Seconds since the epoch.
        pub fn as_secs_f64(&self) -> f64 {
            f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
        }
        /// Nanoseconds since the epoch.
        pub fn as_nanos(&self) -> i64 {
            i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
        }
    }
    ros_message!(Time, "builtin_interfaces", "Time");
}

pub mod std_msgs {
    use super::*;
    use crate::builtin_interfaces::Time;

    /// `std_msgs/msg/Header`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Header {
        pub stamp: Time,
        pub frame_id: String,
    }
    ros_message!(Header, "std_msgs", "Header");
}

pub mod geometry_msgs {
    use super::*;
    use crate::std_msgs::Header;

    /// `geometry_msgs/msg/Point`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Point {
        pub x: f64,
        pub y: f64,
        pub z: f64,
    }
    ros_message!(Point, "geometry_msgs", "Point");

    /// `geometry_msgs/msg/Quaternion` (x, y, z, w).
    #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
    pub struct Quaternion {
        pub x: f64,
        pub y: f64,
        pub z: f64,
        pub w: f64,
    }
    impl Default for Quaternion {
        /// The identity rotation (the ROS default is w = 1).
        fn default() -> Self {
            Quaternion {
                x: 0.0,
                y: 0.0,
                z: 0.0,
                w: 1.0,
            }
        }
    }
    impl Quaternion {
        /// A rotation by `yaw` radians about z (ENU: counter-clockwise from east).
        pub fn from_yaw(yaw: f64) -> Quaternion {
            let (s, c) = (yaw / 2.0).sin_cos();
            Quaternion {
                x: 0.0,
                y: 0.0,
                z: s,
                w: c,
            }
        }
        /// The yaw angle about z, radians in (-pi, pi].
        pub fn yaw(&self) -> f64 {
            let siny = 2.0 * (self.w * self.z + self.x * self.y);
            let cosy = 1.0 - 2.0 * (self.y * self.y + self.z * self.z);
            siny.atan2(cosy)
        }
    }
    ros_message!(Quaternion, "geometry_msgs", "Quaternion");

    /// `geometry_msgs/msg/Pose`.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Pose {
        pub position: Point,
        pub orientation: Quaternion,
    }
    ros_message!(Pose, "geometry_msgs", "Pose");

    /// `geometry_msgs/msg/PoseStamped`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct PoseStamped {
        pub header: Header,
        pub pose: Pose,
    }
    ros_message!(PoseStamped, "geometry_msgs", "PoseStamped");

    /// `geometry_msgs/msg/PoseArray`: poses in one frame, with one header.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct PoseArray {
        pub header: Header,
        pub poses: Vec<Pose>,
    }
    ros_message!(PoseArray, "geometry_msgs", "PoseArray");
}

pub mod rosgraph_msgs {
    use super::*;
    use crate::builtin_interfaces::Time;

    /// `rosgraph_msgs/msg/Clock`: the sim time, published on /clock.
    #[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
    pub struct Clock {
        pub clock: Time,
    }
    ros_message!(Clock, "rosgraph_msgs", "Clock");
}

pub mod glo_msgs {
    //! The `glo_msgs` package (`msgs/msg/*.msg`); each type's documentation is its `.msg` file's.
    use super::*;
    use crate::geometry_msgs::Point;
    use crate::std_msgs::Header;

    /// `glo_msgs/msg/EdPositions`: ED ground positions, ED index order, frame `map`.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct EdPositions {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub positions: Vec<Point>,
    }
    ros_message!(EdPositions, "glo_msgs", "EdPositions");

    /// `glo_msgs/msg/GainMatrix`: G[t] in dB, row-major U x V.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct GainMatrix {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub step: u32,
        pub n_uavs: u32,
        pub n_eds: u32,
        pub gain_db: Vec<f64>,
        /// Per UAV: whether its gateway is up at this step (empty: all are).
        pub gateway_up: Vec<bool>,
    }
    ros_message!(GainMatrix, "glo_msgs", "GainMatrix");

    /// `glo_msgs/msg/Association`: A[t], the UAV of each ED (-1 for none), and each UAV's load.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Association {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub step: u32,
        pub uav_of_ed: Vec<i32>,
        pub load: Vec<u32>,
    }
    ros_message!(Association, "glo_msgs", "Association");

    /// `glo_msgs/msg/AssociatedEds`: one gateway's associated EDs with positions and gains (dB).
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct AssociatedEds {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub step: u32,
        pub uav: u32,
        pub ed_ids: Vec<u32>,
        pub positions: Vec<Point>,
        pub gain_db: Vec<f64>,
    }
    ros_message!(AssociatedEds, "glo_msgs", "AssociatedEds");

    /// `glo_msgs/msg/LoraConfig`: a gateway's SF and TP for its EDs.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct LoraConfig {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub step: u32,
        pub spreading_factor: u8,
        pub tx_power_dbm: f64,
        /// The gateway's return guard flew this step's move.
        pub returning: bool,
    }
    ros_message!(LoraConfig, "glo_msgs", "LoraConfig");

    /// `glo_msgs/msg/UavStatus`: propulsion power, speed and flags of one UAV.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct UavStatus {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub step: u32,
        pub propulsion_power_w: f64,
        pub speed_mps: f64,
        pub returning: bool,
        pub collision: bool,
        pub arrived: bool,
    }
    ros_message!(UavStatus, "glo_msgs", "UavStatus");

    /// `glo_msgs/msg/StepMetrics`: what one step produced.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct StepMetrics {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        pub step: u32,
        pub ee_sys_bit_per_j: f64,
        pub ee_global_bit_per_j: f64,
        pub team_reward: f64,
        pub zeta_bit_per_j: Vec<f64>,
        pub rate_bps: Vec<f64>,
        pub ed_tx_power_w: Vec<f64>,
        pub associated: Vec<u32>,
        pub decoded: Vec<u32>,
        pub reward: Vec<f64>,
        pub done: bool,
        /// Per UAV: whether its gateway was up during the step.
        pub gateway_up: Vec<bool>,
        /// Per UAV: D_safe,u[t] (closer than D_safe to another UAV).
        pub collision: Vec<bool>,
        /// With a vehicle source: per UAV, whether its vehicle ended the step outside the area.
        pub outside_area: Vec<bool>,
        /// With a vehicle source: per UAV, whether its vehicle's position was lost (no good
        /// report for the lease).
        pub position_lost: Vec<bool>,
    }
    ros_message!(StepMetrics, "glo_msgs", "StepMetrics");

    /// `glo_msgs/msg/Heartbeat`: a node's sign of life.
    #[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
    pub struct Heartbeat {
        pub header: Header,
        /// The mission this sample belongs to (nodes ignore other missions' samples).
        pub mission: u64,
        /// `sim`, `association` or `gateway`.
        pub node: String,
        /// The gateway's UAV, -1 for the other nodes.
        pub uav: i32,
        /// Counts up from 0 at the node's start.
        pub seq: u64,
        /// The node stops in order.
        pub leaving: bool,
    }
    ros_message!(Heartbeat, "glo_msgs", "Heartbeat");
}

pub mod px4_msgs;

/// The `.msg` files of `glo_msgs`, by message name (for bag writers that embed definitions).
pub const GLO_MSG_FILES: &[(&str, &str)] = &[
    ("EdPositions", include_str!("../msg/EdPositions.msg")),
    ("GainMatrix", include_str!("../msg/GainMatrix.msg")),
    ("Association", include_str!("../msg/Association.msg")),
    ("AssociatedEds", include_str!("../msg/AssociatedEds.msg")),
    ("LoraConfig", include_str!("../msg/LoraConfig.msg")),
    ("UavStatus", include_str!("../msg/UavStatus.msg")),
    ("StepMetrics", include_str!("../msg/StepMetrics.msg")),
    ("Heartbeat", include_str!("../msg/Heartbeat.msg")),
];

/// The `.msg` texts of the standard ROS 2 types above (fields and defaults as ROS 2 Jazzy
/// defines them), for bag writers that embed full definitions.
pub mod definitions {
    /// `builtin_interfaces/msg/Time`.
    pub const TIME_MSG: &str = "\
# Time since the epoch (ROS time): seconds and nanoseconds.

# Seconds, any int32.
int32 sec

# Nanoseconds in [0, 1e9), added to the seconds.
uint32 nanosec
";

    /// `std_msgs/msg/Header`.
    pub const HEADER_MSG: &str = "\
# Standard metadata of stamped data: when, and in which coordinate frame.

# Seconds and nanoseconds.
builtin_interfaces/Time stamp

# The frame this data is associated with.
string frame_id
";

    /// `geometry_msgs/msg/Point`.
    pub const POINT_MSG: &str = "\
# A position in free space.
float64 x
float64 y
float64 z
";

    /// `geometry_msgs/msg/Quaternion`.
    pub const QUATERNION_MSG: &str = "\
# An orientation in free space as a quaternion.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

    /// `geometry_msgs/msg/Pose`.
    pub const POSE_MSG: &str = "\
# A pose in free space: position and orientation.

Point position
Quaternion orientation
";

    /// `geometry_msgs/msg/PoseStamped`.
    pub const POSE_STAMPED_MSG: &str = "\
# A pose with a reference frame and a timestamp.

std_msgs/Header header
Pose pose
";

    /// `geometry_msgs/msg/PoseArray`.
    pub const POSE_ARRAY_MSG: &str = "\
# An array of poses with a header for global reference.

std_msgs/Header header

Pose[] poses
";

    /// `rosgraph_msgs/msg/Clock`.
    pub const CLOCK_MSG: &str = "\
# The current time (published on /clock; sim time).
builtin_interfaces/Time clock
";
}

#[cfg(test)]
mod tests {
    use super::builtin_interfaces::Time;
    use super::geometry_msgs::Quaternion;
    use super::*;

    #[test]
    fn time_round_trips_half_steps() {
        let t = Time::from_secs_f64(199.5);
        assert_eq!(
            t,
            Time {
                sec: 199,
                nanosec: 500_000_000
            }
        );
        assert_eq!(t.as_secs_f64(), 199.5);
    }

    #[test]
    fn yaw_quaternion_is_a_z_rotation() {
        // 90 deg about z: (0, 0, sin 45, cos 45).
        let q = Quaternion::from_yaw(std::f64::consts::FRAC_PI_2);
        assert!((q.z - 0.5f64.sqrt()).abs() < 1e-15 && (q.w - 0.5f64.sqrt()).abs() < 1e-15);
        assert!((q.yaw() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn type_names_follow_ros2() {
        assert_eq!(
            geometry_msgs::PoseStamped::dds_type_name(),
            "geometry_msgs::msg::dds_::PoseStamped_"
        );
        assert_eq!(glo_msgs::GainMatrix::ros_name(), "glo_msgs/msg/GainMatrix");
    }
}
