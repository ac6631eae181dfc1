//! PX4's ROS 2 messages (`px4_msgs`) as PX4's uXRCE-DDS bridge carries them, for **PX4 v1.16**
//! (px4_msgs branch `release/1.16`, the definitions of PX4-Autopilot `v1.16.x`; px4_msgs 1.16.1
//! and 1.16.2 are identical to 1.16.0). Five types, field for field and in wire order as the
//! `.msg` files vendored in `third_party/px4_msgs/` (see its README for their provenance):
//! [`OffboardControlMode`], [`TrajectorySetpoint`], [`VehicleCommand`], [`VehicleLocalPosition`]
//! and [`VehicleStatus`]. `tests/python/test_msgs.py` checks each against those files with the
//! `rosbags` CDR codec, and `tests/python/test_px4_idl.py` against Cyclone DDS types built from
//! the same files.
//!
//! # Topic names
//!
//! The bridge (`src/modules/uxrce_dds_client`) maps the uORB topics of `dds_topics.yaml` to DDS
//! topics named `rt/[NS/]fmu/{in,out}/NAME[_vN]`, i.e. the ROS 2 topics
//! `[/NS]/fmu/in/NAME[_vN]` (PX4 subscribes: `subscriptions:` in `dds_topics.yaml`) and
//! `[/NS]/fmu/out/NAME[_vN]` (PX4 publishes: `publications:`). The suffix `_vN` is appended
//! only when the message's `MESSAGE_VERSION` N is greater than 0 (message versioning is new in
//! v1.16: `utilities.hpp::generate_topic_name` takes `get_message_version<T>()`, 0 for a message
//! without the constant, and appends `_v%u` only `if (message_version != 0)`; the same rule is
//! `getVersionedTopicName` in `msg/translation_node/src/util.h`). In v1.16 the five topics are
//!
//! | type | topic (instance 0) | `MESSAGE_VERSION` |
//! |---|---|---|
//! | [`OffboardControlMode`] | `/fmu/in/offboard_control_mode` | none (unversioned) |
//! | [`TrajectorySetpoint`] | `/fmu/in/trajectory_setpoint` | 0 |
//! | [`VehicleCommand`] | `/fmu/in/vehicle_command` | 0 |
//! | [`VehicleLocalPosition`] | `/fmu/out/vehicle_local_position` | 0 |
//! | [`VehicleStatus`] | `/fmu/out/vehicle_status_v1` | 1 |
//!
//! The namespace `NS` is the client's (`uxrce_dds_client start -n NS`). In simulation, per the
//! PX4 v1.16 guide "Multi-Vehicle Simulation with ROS 2", instance `px4_instance = 0` has no
//! namespace and every instance N > 0 gets `px4_N` (unless `PX4_UXRCE_DDS_NS` overrides it), and
//! `UXRCE_DDS_KEY` = N + 1 = `MAV_SYS_ID`; the same guide notes that PX4 accepts a
//! [`VehicleCommand`] only if its `target_system` is 0 or its own `MAV_SYS_ID`. See
//! [`topic_name`], [`sitl_namespace`] and [`Px4Topic`].
//!
//! # QoS of the bridge
//!
//! As `src/modules/uxrce_dds_client/utilities.hpp` creates the entities (`uxrQoS_t`):
//!
//! - `/fmu/out/*` (PX4's DataWriters): reliability **BEST_EFFORT**, durability
//!   **TRANSIENT_LOCAL**, history **KEEP_LAST**, depth **0** as passed to the agent.
//! - `/fmu/in/*` (PX4's DataReaders): reliability **BEST_EFFORT**, durability **VOLATILE**,
//!   history **KEEP_LAST**, depth = twice the uORB queue length of the topic
//!   (`orb_get_queue_size(..) * 2` in `dds_topics.h.em`): 16 for `vehicle_command`
//!   (`ORB_QUEUE_LENGTH = 8`), 2 for `offboard_control_mode` and `trajectory_setpoint` (queue 1).
//!
//! By the DDS request/offered rules a peer's reader of `/fmu/out/*` must be BEST_EFFORT (a
//! RELIABLE reader does not match a BEST_EFFORT writer), with VOLATILE or TRANSIENT_LOCAL
//! durability; a peer's writer to `/fmu/in/*` may be RELIABLE or BEST_EFFORT with any durability.

use serde::{Deserialize, Serialize};

use crate::RosMessage;

/// The PX4 release these definitions are of.
pub const PX4_RELEASE: &str = "v1.16";

/// The px4_msgs branch these definitions are of.
pub const PX4_MSGS_BRANCH: &str = "release/1.16";

/// The ROS 2 package of these types.
pub const PACKAGE: &str = "px4_msgs";

/// The direction of a bridge topic, seen from PX4: `in` (PX4 subscribes) or `out` (PX4
/// publishes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Dir {
    /// `/fmu/in/...`: PX4 reads (offboard setpoints, commands).
    In,
    /// `/fmu/out/...`: PX4 writes (estimates, status).
    Out,
}

impl Dir {
    /// `"in"` or `"out"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Dir::In => "in",
            Dir::Out => "out",
        }
    }
}

/// The ROS 2 topic name PX4 v1.16's uXRCE-DDS bridge gives the uORB topic `base` (as named in
/// `dds_topics.yaml` after `/fmu/in/` or `/fmu/out/`) of a message with `MESSAGE_VERSION`
/// `version` (0 for a message without one), for the client namespace `namespace` ("" for none;
/// leading and trailing `/` are ignored): `[/namespace]/fmu/{in|out}/base`, with `_v{version}`
/// appended only when `version > 0` (see the module documentation).
///
/// ```
/// use glo_msgs::px4_msgs::{topic_name, Dir};
/// assert_eq!(topic_name("px4_1", Dir::In, "trajectory_setpoint", 0), "/px4_1/fmu/in/trajectory_setpoint");
/// assert_eq!(topic_name("", Dir::Out, "vehicle_status", 1), "/fmu/out/vehicle_status_v1");
/// ```
pub fn topic_name(namespace: &str, direction: Dir, base: &str, version: u32) -> String {
    let ns = namespace.trim_matches('/');
    let suffix = if version > 0 {
        format!("_v{version}")
    } else {
        String::new()
    };
    let prefix = if ns.is_empty() {
        String::new()
    } else {
        format!("/{ns}")
    };
    format!("{prefix}/fmu/{}/{base}{suffix}", direction.as_str())
}

/// The client namespace PX4 v1.16's SITL start-up gives instance `px4_instance` when
/// `PX4_UXRCE_DDS_NS` is not set: none for instance 0, `px4_N` for instance N > 0.
pub fn sitl_namespace(px4_instance: u32) -> String {
    if px4_instance == 0 {
        String::new()
    } else {
        format!("px4_{px4_instance}")
    }
}

/// A px4_msgs type with its bridge topic: direction, uORB topic name and the version the bridge
/// puts in the topic name (the message's `MESSAGE_VERSION`, 0 when it has none).
pub trait Px4Topic: RosMessage {
    /// `in` (PX4 subscribes) or `out` (PX4 publishes).
    const DIRECTION: Dir;
    /// The topic name after `/fmu/in/` or `/fmu/out/` in `dds_topics.yaml`.
    const TOPIC: &'static str;
    /// The version in the topic name: `MESSAGE_VERSION`, or 0 for an unversioned message.
    const TOPIC_VERSION: u32;
    /// The full ROS 2 topic name for the client namespace `namespace` ("" for none).
    fn topic(namespace: &str) -> String {
        topic_name(namespace, Self::DIRECTION, Self::TOPIC, Self::TOPIC_VERSION)
    }
}

macro_rules! px4_topic {
    ($t:ty, $name:literal, $dir:expr, $topic:literal, $version:expr) => {
        ros_message!($t, "px4_msgs", $name);
        impl Px4Topic for $t {
            const DIRECTION: Dir = $dir;
            const TOPIC: &'static str = $topic;
            const TOPIC_VERSION: u32 = $version;
        }
    };
}

/// `px4_msgs/msg/OffboardControlMode` (unversioned in v1.16: no `MESSAGE_VERSION`): which
/// setpoint types an offboard controller sends; PX4 stays in offboard mode while these arrive
/// (at 2 Hz or more). Subscribed by PX4 on `/fmu/in/offboard_control_mode`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OffboardControlMode {
    /// Time since system start (microseconds).
    pub timestamp: u64,
    pub position: bool,
    pub velocity: bool,
    pub acceleration: bool,
    pub attitude: bool,
    pub body_rate: bool,
    pub thrust_and_torque: bool,
    pub direct_actuator: bool,
}
px4_topic!(
    OffboardControlMode,
    "OffboardControlMode",
    Dir::In,
    "offboard_control_mode",
    0
);

/// `px4_msgs/msg/TrajectorySetpoint`: a trajectory setpoint in the NED local frame (NaN: not
/// controlled). Subscribed by PX4 on `/fmu/in/trajectory_setpoint`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectorySetpoint {
    /// Time since system start (microseconds).
    pub timestamp: u64,
    /// NED, metres.
    pub position: [f32; 3],
    /// NED, metres/second.
    pub velocity: [f32; 3],
    /// NED, metres/second^2.
    pub acceleration: [f32; 3],
    /// NED, metres/second^3 (for logging only).
    pub jerk: [f32; 3],
    /// Euler yaw of the desired attitude, radians in -PI..+PI.
    pub yaw: f32,
    /// Angular velocity about the NED z axis, radians/second.
    pub yawspeed: f32,
}
impl TrajectorySetpoint {
    /// `MESSAGE_VERSION` of TrajectorySetpoint in PX4 v1.16.
    pub const MESSAGE_VERSION: u32 = 0;
}
px4_topic!(
    TrajectorySetpoint,
    "TrajectorySetpoint",
    Dir::In,
    "trajectory_setpoint",
    TrajectorySetpoint::MESSAGE_VERSION
);

/// `px4_msgs/msg/VehicleCommand`: a MAVLink COMMAND_LONG/COMMAND_INT-like command. Subscribed by
/// PX4 on `/fmu/in/vehicle_command`. Only the constants the GLo nodes use are given here; the
/// full list is the vendored `.msg` file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleCommand {
    /// Time since system start (microseconds).
    pub timestamp: u64,
    pub param1: f32,
    pub param2: f32,
    pub param3: f32,
    pub param4: f32,
    pub param5: f64,
    pub param6: f64,
    pub param7: f32,
    /// Command ID (`VEHICLE_CMD_*`).
    pub command: u32,
    /// System which should execute the command (0: all; else PX4's `MAV_SYS_ID`).
    pub target_system: u8,
    /// Component which should execute the command, 0 for all components.
    pub target_component: u8,
    pub source_system: u8,
    /// Component / mode executor sending the command.
    pub source_component: u16,
    /// 0: first transmission of this command; 1-255: confirmation transmissions.
    pub confirmation: u8,
    pub from_external: bool,
}
impl VehicleCommand {
    /// `MESSAGE_VERSION` of VehicleCommand in PX4 v1.16.
    pub const MESSAGE_VERSION: u32 = 0;
    /// Set system mode (`|Mode, as defined by ENUM MAV_MODE| ...`, the `.msg` file says).
    pub const VEHICLE_CMD_DO_SET_MODE: u16 = 176;
    /// Arm (param1 = 1) or disarm (param1 = 0) a component.
    pub const VEHICLE_CMD_COMPONENT_ARM_DISARM: u16 = 400;
    /// param1 of VEHICLE_CMD_COMPONENT_ARM_DISARM: disarm.
    pub const ARMING_ACTION_DISARM: i8 = 0;
    /// param1 of VEHICLE_CMD_COMPONENT_ARM_DISARM: arm.
    pub const ARMING_ACTION_ARM: i8 = 1;
    /// The uORB queue length of vehicle_command (the bridge's reader depth is twice this).
    pub const ORB_QUEUE_LENGTH: u8 = 8;
}
px4_topic!(
    VehicleCommand,
    "VehicleCommand",
    Dir::In,
    "vehicle_command",
    VehicleCommand::MESSAGE_VERSION
);

/// `px4_msgs/msg/VehicleLocalPosition`: the fused local position in NED (origin: where EKF2
/// started). Published by PX4 on `/fmu/out/vehicle_local_position`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleLocalPosition {
    /// Time since system start (microseconds).
    pub timestamp: u64,
    /// The timestamp of the raw data (microseconds).
    pub timestamp_sample: u64,
    pub xy_valid: bool,
    pub z_valid: bool,
    pub v_xy_valid: bool,
    pub v_z_valid: bool,
    /// North, metres.
    pub x: f32,
    /// East, metres.
    pub y: f32,
    /// Down (negative altitude), metres.
    pub z: f32,
    pub delta_xy: [f32; 2],
    pub xy_reset_counter: u8,
    pub delta_z: f32,
    pub z_reset_counter: u8,
    /// North velocity, metres/second.
    pub vx: f32,
    /// East velocity, metres/second.
    pub vy: f32,
    /// Down velocity, metres/second.
    pub vz: f32,
    pub z_deriv: f32,
    pub delta_vxy: [f32; 2],
    pub vxy_reset_counter: u8,
    pub delta_vz: f32,
    pub vz_reset_counter: u8,
    pub ax: f32,
    pub ay: f32,
    pub az: f32,
    /// Euler yaw, radians in -PI..+PI.
    pub heading: f32,
    pub heading_var: f32,
    pub unaided_heading: f32,
    pub delta_heading: f32,
    pub heading_reset_counter: u8,
    pub heading_good_for_control: bool,
    pub tilt_var: f32,
    pub xy_global: bool,
    pub z_global: bool,
    pub ref_timestamp: u64,
    /// Reference point latitude, degrees.
    pub ref_lat: f64,
    /// Reference point longitude, degrees.
    pub ref_lon: f64,
    /// Reference altitude AMSL, metres.
    pub ref_alt: f32,
    pub dist_bottom_valid: bool,
    pub dist_bottom: f32,
    pub dist_bottom_var: f32,
    pub delta_dist_bottom: f32,
    pub dist_bottom_reset_counter: u8,
    pub dist_bottom_sensor_bitfield: u8,
    pub eph: f32,
    pub epv: f32,
    pub evh: f32,
    pub evv: f32,
    pub dead_reckoning: bool,
    pub vxy_max: f32,
    pub vz_max: f32,
    pub hagl_min: f32,
    pub hagl_max: f32,
}
impl VehicleLocalPosition {
    /// `MESSAGE_VERSION` of VehicleLocalPosition in PX4 v1.16.
    pub const MESSAGE_VERSION: u32 = 0;
}
px4_topic!(
    VehicleLocalPosition,
    "VehicleLocalPosition",
    Dir::Out,
    "vehicle_local_position",
    VehicleLocalPosition::MESSAGE_VERSION
);

/// `px4_msgs/msg/VehicleStatus` (version 1 in PX4 v1.16: the avoidance flags of version 0 are
/// gone): the system state published by commander, on `/fmu/out/vehicle_status_v1`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleStatus {
    /// Time since system start (microseconds).
    pub timestamp: u64,
    pub armed_time: u64,
    pub takeoff_time: u64,
    /// `ARMING_STATE_*`.
    pub arming_state: u8,
    pub latest_arming_reason: u8,
    pub latest_disarming_reason: u8,
    pub nav_state_timestamp: u64,
    pub nav_state_user_intention: u8,
    /// `NAVIGATION_STATE_*`: the currently active mode.
    pub nav_state: u8,
    pub executor_in_charge: u8,
    pub valid_nav_states_mask: u32,
    pub can_set_nav_states_mask: u32,
    pub failure_detector_status: u16,
    pub hil_state: u8,
    pub vehicle_type: u8,
    pub failsafe: bool,
    pub failsafe_and_user_took_over: bool,
    pub failsafe_defer_state: u8,
    pub gcs_connection_lost: bool,
    pub gcs_connection_lost_counter: u8,
    pub high_latency_data_link_lost: bool,
    pub is_vtol: bool,
    pub is_vtol_tailsitter: bool,
    pub in_transition_mode: bool,
    pub in_transition_to_fw: bool,
    pub system_type: u8,
    pub system_id: u8,
    pub component_id: u8,
    pub safety_button_available: bool,
    pub safety_off: bool,
    pub power_input_valid: bool,
    pub usb_connected: bool,
    pub open_drone_id_system_present: bool,
    pub open_drone_id_system_healthy: bool,
    pub parachute_system_present: bool,
    pub parachute_system_healthy: bool,
    pub rc_calibration_in_progress: bool,
    pub calibration_enabled: bool,
    pub pre_flight_checks_pass: bool,
}
impl VehicleStatus {
    /// `MESSAGE_VERSION` of VehicleStatus in PX4 v1.16 (hence the topic suffix `_v1`).
    pub const MESSAGE_VERSION: u32 = 1;
    pub const ARMING_STATE_DISARMED: u8 = 1;
    pub const ARMING_STATE_ARMED: u8 = 2;
    pub const NAVIGATION_STATE_POSCTL: u8 = 2;
    pub const NAVIGATION_STATE_AUTO_LOITER: u8 = 4;
    pub const NAVIGATION_STATE_AUTO_RTL: u8 = 5;
    pub const NAVIGATION_STATE_OFFBOARD: u8 = 14;
    pub const NAVIGATION_STATE_AUTO_TAKEOFF: u8 = 17;
    pub const NAVIGATION_STATE_AUTO_LAND: u8 = 18;
}
px4_topic!(
    VehicleStatus,
    "VehicleStatus",
    Dir::Out,
    "vehicle_status",
    VehicleStatus::MESSAGE_VERSION
);

/// The vendored `.msg` files of `third_party/px4_msgs/`, by message name.
pub const PX4_MSG_FILES: &[(&str, &str)] = &[
    (
        "OffboardControlMode",
        include_str!("../../third_party/px4_msgs/OffboardControlMode.msg"),
    ),
    (
        "TrajectorySetpoint",
        include_str!("../../third_party/px4_msgs/TrajectorySetpoint.msg"),
    ),
    (
        "VehicleCommand",
        include_str!("../../third_party/px4_msgs/VehicleCommand.msg"),
    ),
    (
        "VehicleLocalPosition",
        include_str!("../../third_party/px4_msgs/VehicleLocalPosition.msg"),
    ),
    (
        "VehicleStatus",
        include_str!("../../third_party/px4_msgs/VehicleStatus.msg"),
    ),
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_of_instance_0_have_no_namespace() {
        assert_eq!(
            topic_name("", Dir::In, "trajectory_setpoint", 0),
            "/fmu/in/trajectory_setpoint"
        );
        assert_eq!(
            topic_name("", Dir::Out, "vehicle_status", 1),
            "/fmu/out/vehicle_status_v1"
        );
        assert_eq!(sitl_namespace(0), "");
        assert_eq!(
            OffboardControlMode::topic(""),
            "/fmu/in/offboard_control_mode"
        );
        assert_eq!(TrajectorySetpoint::topic(""), "/fmu/in/trajectory_setpoint");
        assert_eq!(VehicleCommand::topic(""), "/fmu/in/vehicle_command");
        assert_eq!(
            VehicleLocalPosition::topic(""),
            "/fmu/out/vehicle_local_position"
        );
        assert_eq!(VehicleStatus::topic(""), "/fmu/out/vehicle_status_v1");
    }

    #[test]
    fn topic_names_of_instance_n_are_under_px4_n() {
        let ns = sitl_namespace(1);
        assert_eq!(ns, "px4_1");
        assert_eq!(
            topic_name(&ns, Dir::In, "trajectory_setpoint", 0),
            "/px4_1/fmu/in/trajectory_setpoint"
        );
        assert_eq!(
            TrajectorySetpoint::topic(&sitl_namespace(3)),
            "/px4_3/fmu/in/trajectory_setpoint"
        );
        assert_eq!(
            VehicleStatus::topic(&sitl_namespace(12)),
            "/px4_12/fmu/out/vehicle_status_v1"
        );
        assert_eq!(
            VehicleLocalPosition::topic("px4_2"),
            "/px4_2/fmu/out/vehicle_local_position"
        );
        assert_eq!(
            VehicleCommand::topic("/uav7/"),
            "/uav7/fmu/in/vehicle_command"
        );
        // Only a version above 0 gives a suffix.
        assert_eq!(topic_name("px4_1", Dir::Out, "x", 0), "/px4_1/fmu/out/x");
        assert_eq!(topic_name("px4_1", Dir::Out, "x", 2), "/px4_1/fmu/out/x_v2");
    }

    #[test]
    fn constants_are_those_of_the_release() {
        assert_eq!(PX4_RELEASE, "v1.16");
        assert_eq!(VehicleCommand::VEHICLE_CMD_DO_SET_MODE, 176);
        assert_eq!(VehicleCommand::VEHICLE_CMD_COMPONENT_ARM_DISARM, 400);
        assert_eq!(VehicleStatus::NAVIGATION_STATE_OFFBOARD, 14);
        assert_eq!(VehicleStatus::ARMING_STATE_DISARMED, 1);
        assert_eq!(VehicleStatus::ARMING_STATE_ARMED, 2);
        assert_eq!(VehicleStatus::MESSAGE_VERSION, 1);
        assert_eq!(TrajectorySetpoint::MESSAGE_VERSION, 0);
        assert_eq!(VehicleCommand::MESSAGE_VERSION, 0);
        assert_eq!(VehicleLocalPosition::MESSAGE_VERSION, 0);
        assert_eq!(OffboardControlMode::TOPIC_VERSION, 0);
        assert_eq!(VehicleStatus::ros_name(), "px4_msgs/msg/VehicleStatus");
        assert_eq!(
            TrajectorySetpoint::dds_type_name(),
            "px4_msgs::msg::dds_::TrajectorySetpoint_"
        );
    }

    /// The constants above and `MESSAGE_VERSION` are those of the vendored `.msg` files.
    #[test]
    fn constants_match_the_vendored_files() {
        let file = |name: &str| {
            PX4_MSG_FILES
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, t)| *t)
                .unwrap()
        };
        let constant = |name: &str, constant: &str| -> Option<i64> {
            file(name).lines().find_map(|line| {
                let code = line.split('#').next().unwrap_or("");
                let (lhs, rhs) = code.split_once('=')?;
                let id = lhs.split_whitespace().nth(1)?;
                (id == constant).then(|| rhs.trim().parse().unwrap())
            })
        };
        let cases: &[(&str, &str, i64)] = &[
            ("VehicleCommand", "VEHICLE_CMD_DO_SET_MODE", 176),
            ("VehicleCommand", "VEHICLE_CMD_COMPONENT_ARM_DISARM", 400),
            ("VehicleCommand", "ARMING_ACTION_ARM", 1),
            ("VehicleCommand", "ARMING_ACTION_DISARM", 0),
            ("VehicleCommand", "ORB_QUEUE_LENGTH", 8),
            ("VehicleStatus", "NAVIGATION_STATE_OFFBOARD", 14),
            ("VehicleStatus", "NAVIGATION_STATE_POSCTL", 2),
            ("VehicleStatus", "NAVIGATION_STATE_AUTO_LOITER", 4),
            ("VehicleStatus", "NAVIGATION_STATE_AUTO_RTL", 5),
            ("VehicleStatus", "NAVIGATION_STATE_AUTO_TAKEOFF", 17),
            ("VehicleStatus", "NAVIGATION_STATE_AUTO_LAND", 18),
            ("VehicleStatus", "ARMING_STATE_DISARMED", 1),
            ("VehicleStatus", "ARMING_STATE_ARMED", 2),
        ];
        for &(name, c, value) in cases {
            assert_eq!(constant(name, c), Some(value), "{name}.{c}");
        }
        let versions: &[(&str, Option<i64>, u32)] = &[
            (
                "OffboardControlMode",
                None,
                OffboardControlMode::TOPIC_VERSION,
            ),
            (
                "TrajectorySetpoint",
                Some(TrajectorySetpoint::MESSAGE_VERSION.into()),
                TrajectorySetpoint::TOPIC_VERSION,
            ),
            (
                "VehicleCommand",
                Some(VehicleCommand::MESSAGE_VERSION.into()),
                VehicleCommand::TOPIC_VERSION,
            ),
            (
                "VehicleLocalPosition",
                Some(VehicleLocalPosition::MESSAGE_VERSION.into()),
                VehicleLocalPosition::TOPIC_VERSION,
            ),
            (
                "VehicleStatus",
                Some(VehicleStatus::MESSAGE_VERSION.into()),
                VehicleStatus::TOPIC_VERSION,
            ),
        ];
        for &(name, version, topic_version) in versions {
            assert_eq!(constant(name, "MESSAGE_VERSION"), version, "{name}");
            assert_eq!(i64::from(topic_version), version.unwrap_or(0), "{name}");
        }
    }
}
