//! PX4's ROS 2 topics, as PX4 v1.16's uXRCE-DDS bridge names them and with the QoS it uses
//! (see `glo_msgs::px4_msgs` for the release, the names and where the facts come from): the
//! second topic table of the suite, for the gateways that command PX4 over DDS
//! (`gateway_node --px4-dds`), the sim that reads where PX4 is (`sim_node --vehicle-source
//! px4-dds`) and the stand-in PX4 (`vehicle_node --px4-dds`).
//!
//! | topic | type | writer | QoS |
//! |---|---|---|---|
//! | `[/NS]/fmu/in/offboard_control_mode` | `px4_msgs/OffboardControlMode` | gateway | [`to_px4`] |
//! | `[/NS]/fmu/in/trajectory_setpoint` | `px4_msgs/TrajectorySetpoint` | gateway | [`to_px4`] |
//! | `[/NS]/fmu/in/vehicle_command` | `px4_msgs/VehicleCommand` | gateway | [`to_px4`] |
//! | `[/NS]/fmu/out/vehicle_local_position` | `px4_msgs/VehicleLocalPosition` | PX4 | [`from_px4`] |
//! | `[/NS]/fmu/out/vehicle_status_v1` | `px4_msgs/VehicleStatus` | PX4 | [`from_px4`] |
//!
//! `NS` is the PX4 instance's client namespace: none for SITL instance 0, `px4_N` for instance
//! N (`glo_msgs::px4_msgs::sitl_namespace`); UAV N flies PX4 instance N. These topics are not
//! under the suite namespace: PX4's bridge does not know it.

use glo_msgs::px4_msgs::Px4Topic;
use ros2_client::qos::{Durability, History};
use ros2_client::QosProfile;

use crate::topics::TopicName;
use crate::Result;

/// The QoS of what PX4 reads (`/fmu/in/*`): best effort, volatile, keep last 1 on our
/// writers, the suite's heartbeat profile (`qos::heartbeat`). PX4's readers are best effort and
/// volatile, so any writer matches; the offboard stream repeats every 100 ms, so a lost sample
/// is replaced within a period.
pub fn to_px4() -> QosProfile {
    crate::qos::heartbeat()
}

/// The QoS of what PX4 writes (`/fmu/out/*`): PX4's writers are best effort and transient
/// local, keep last; our readers are best effort and volatile, keep last 1 (a reliable reader
/// would not match a best-effort writer). The stand-in PX4's writers use PX4's own profile,
/// [`px4_writer`].
pub fn from_px4() -> QosProfile {
    to_px4()
}

/// The profile of PX4's own writers of `/fmu/out/*`: best effort, transient local, keep last 1.
pub fn px4_writer() -> QosProfile {
    QosProfile::publisher_default()
        .reliability_best_effort()
        .durability(Durability::TransientLocal)
        .history(History::KeepLast { depth: 1 })
}

/// The topic of message `M` for the PX4 client namespace `namespace` ("" for none).
pub fn topic<M: Px4Topic>(namespace: &str) -> Result<TopicName> {
    TopicName::parse(&M::topic(namespace))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_msgs::px4_msgs::{
        sitl_namespace, OffboardControlMode, TrajectorySetpoint, VehicleCommand,
        VehicleLocalPosition, VehicleStatus,
    };

    #[test]
    fn the_topics_are_px4_v1_16s_per_sitl_instance() {
        let names = |ns: &str| {
            [
                topic::<OffboardControlMode>(ns).unwrap().ros(),
                topic::<TrajectorySetpoint>(ns).unwrap().ros(),
                topic::<VehicleCommand>(ns).unwrap().ros(),
                topic::<VehicleLocalPosition>(ns).unwrap().ros(),
                topic::<VehicleStatus>(ns).unwrap().ros(),
            ]
        };
        assert_eq!(
            names(&sitl_namespace(0)),
            [
                "/fmu/in/offboard_control_mode",
                "/fmu/in/trajectory_setpoint",
                "/fmu/in/vehicle_command",
                "/fmu/out/vehicle_local_position",
                "/fmu/out/vehicle_status_v1",
            ]
        );
        assert_eq!(
            topic::<TrajectorySetpoint>(&sitl_namespace(2))
                .unwrap()
                .dds(),
            "rt/px4_2/fmu/in/trajectory_setpoint"
        );
    }
}
