//! The message types a GLo bag holds and their CDR bytes: the suite's message registry
//! (`glo_ros::msg`), re-exported here, and the check that each one has the full `ros2msg`
//! definition a bag's schema needs.

pub use glo_ros::msg::{from_cdr, to_cdr, Decoded, MsgType, MsgVisitor, SuiteMessage};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_type_has_its_full_definition() {
        for t in MsgType::ALL {
            assert_eq!(MsgType::from_ros_name(&t.ros_name()), Some(t));
            crate::schema::full_definition(&t.ros_name()).unwrap();
        }
    }
}
