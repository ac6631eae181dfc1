//! Every topic of the suite, in one place: names, types and QoS (the README's topic graph).
//!
//! Topics are relative to a suite namespace (default `/`): `/eds`, `/gains`, `/association`,
//! `/metrics` and, per UAV N, `/uavN/pose`, `/uavN/status`, `/uavN/associated_eds`,
//! `/uavN/setpoint`, `/uavN/lora_config`. `/clock` is always global, as ROS 2 expects.
//! On the wire (DDS) ROS 2 prefixes `rt`: `rt/uav0/pose`.

use ros2_client::names::NameError;
use ros2_client::Name;

/// The suite's topic names under one namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// The suite namespace, `/` or `/a/b` (no trailing slash).
    pub namespace: String,
}

/// One topic: the ROS 2 namespace and base name (`Name::new(namespace, base)`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicName {
    pub namespace: String,
    pub base: &'static str,
}

impl TopicName {
    /// The ros2-client name.
    pub fn name(&self) -> Result<Name, NameError> {
        Name::new(&self.namespace, self.base)
    }
    /// The fully qualified ROS 2 name, e.g. `/uav0/pose`.
    pub fn ros(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.base)
        } else {
            format!("{}/{}", self.namespace, self.base)
        }
    }
    /// The DDS topic name, e.g. `rt/uav0/pose`.
    pub fn dds(&self) -> String {
        format!("rt{}", self.ros())
    }
}

impl Topics {
    /// The topics under `namespace` (`""` or `/` for the root); refuses a malformed one.
    pub fn new(namespace: &str) -> Result<Topics, NameError> {
        let ns = namespace.trim_end_matches('/');
        let ns = if ns.is_empty() {
            "/".to_string()
        } else if ns.starts_with('/') {
            ns.to_string()
        } else {
            format!("/{ns}")
        };
        // Validate once, with a real topic under it.
        Name::new(&ns, "eds")?;
        Ok(Topics { namespace: ns })
    }

    fn at(&self, base: &'static str) -> TopicName {
        TopicName {
            namespace: self.namespace.clone(),
            base,
        }
    }

    /// The namespace of UAV `u`: `<ns>/uav<u>`.
    pub fn uav_namespace(&self, u: usize) -> String {
        if self.namespace == "/" {
            format!("/uav{u}")
        } else {
            format!("{}/uav{u}", self.namespace)
        }
    }

    fn uav(&self, u: usize, base: &'static str) -> TopicName {
        TopicName {
            namespace: self.uav_namespace(u),
            base,
        }
    }

    /// `/clock`, rosgraph_msgs/Clock: sim time (global, never namespaced).
    pub fn clock(&self) -> TopicName {
        TopicName {
            namespace: "/".into(),
            base: "clock",
        }
    }
    /// `/eds`, glo_msgs/EdPositions.
    pub fn eds(&self) -> TopicName {
        self.at("eds")
    }
    /// `/gains`, glo_msgs/GainMatrix.
    pub fn gains(&self) -> TopicName {
        self.at("gains")
    }
    /// `/association`, glo_msgs/Association.
    pub fn association(&self) -> TopicName {
        self.at("association")
    }
    /// `/metrics`, glo_msgs/StepMetrics.
    pub fn metrics(&self) -> TopicName {
        self.at("metrics")
    }
    /// `/uavN/pose`, geometry_msgs/PoseStamped (frame `map`).
    pub fn pose(&self, u: usize) -> TopicName {
        self.uav(u, "pose")
    }
    /// `/uavN/status`, glo_msgs/UavStatus.
    pub fn status(&self, u: usize) -> TopicName {
        self.uav(u, "status")
    }
    /// `/uavN/associated_eds`, glo_msgs/AssociatedEds.
    pub fn associated_eds(&self, u: usize) -> TopicName {
        self.uav(u, "associated_eds")
    }
    /// `/uavN/setpoint`, geometry_msgs/PoseStamped (frame `map`).
    pub fn setpoint(&self, u: usize) -> TopicName {
        self.uav(u, "setpoint")
    }
    /// `/uavN/lora_config`, glo_msgs/LoraConfig.
    pub fn lora_config(&self, u: usize) -> TopicName {
        self.uav(u, "lora_config")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_ros2_conventions() {
        let t = Topics::new("").unwrap();
        assert_eq!(t.pose(0).ros(), "/uav0/pose");
        assert_eq!(t.pose(0).dds(), "rt/uav0/pose");
        assert_eq!(t.gains().ros(), "/gains");
        let t = Topics::new("glo/").unwrap();
        assert_eq!(t.setpoint(3).ros(), "/glo/uav3/setpoint");
        assert_eq!(t.clock().ros(), "/clock");
        assert!(Topics::new("/bad name").is_err());
    }
}
