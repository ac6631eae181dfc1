//! The message types a GLo bag holds and their CDR bytes, exactly as ros2-client puts them on
//! the wire (and rosbag2 stores them): the 4-byte encapsulation header (CDR_LE, options 0), then
//! the CDR body. The code path is `msgs/examples/cdr.rs`'s, which `tests/python/test_msgs.py`
//! checks against rosbags' codec built from the `.msg` files.

use anyhow::{anyhow, Result};
use glo_msgs::geometry_msgs::PoseStamped;
use glo_msgs::glo_msgs::{
    AssociatedEds, Association, EdPositions, GainMatrix, LoraConfig, StepMetrics, UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use glo_msgs::RosMessage;
use rustdds::bytes::Bytes;
use rustdds::no_key::{DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::serialization::{CDRDeserializerAdapter, CDRSerializerAdapter};
use rustdds::SerializedPayload;
use serde::{de::DeserializeOwned, Serialize};

/// The payload bytes a ros2-client `Publisher<M>` sends for `m`.
pub fn to_cdr<M: Serialize>(m: &M) -> Result<Vec<u8>> {
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(m)
        .map_err(|e| anyhow!("CDR serialization: {e}"))?;
    let encoding = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::output_encoding();
    Ok(Bytes::from(SerializedPayload::new_from_bytes(encoding, body)).to_vec())
}

/// The value a ros2-client `Subscription<M>` takes from the payload `cdr` (little or big
/// endian CDR, with its encapsulation header).
pub fn from_cdr<M: DeserializeOwned + 'static>(cdr: &[u8]) -> Result<M> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(cdr))
        .map_err(|e| anyhow!("the CDR encapsulation header: {e}"))?;
    let rep_id = payload.representation_identifier;
    if !<CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::supported_encodings()
        .contains(&rep_id)
    {
        return Err(anyhow!(
            "unsupported representation id {rep_id:?} (not CDR)"
        ));
    }
    <CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::from_bytes_with(
        &payload.value,
        rep_id,
        <CDRDeserializerAdapter<M> as DefaultDecoder<M>>::DECODER,
    )
    .map_err(|e| anyhow!("CDR deserialization: {e}"))
}

/// A message type of the suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum MsgType {
    Clock,
    EdPositions,
    GainMatrix,
    Association,
    AssociatedEds,
    PoseStamped,
    UavStatus,
    LoraConfig,
    StepMetrics,
}

/// One decoded message.
#[derive(Debug, Clone, PartialEq)]
pub enum Decoded {
    Clock(Clock),
    EdPositions(EdPositions),
    GainMatrix(GainMatrix),
    Association(Association),
    AssociatedEds(AssociatedEds),
    PoseStamped(PoseStamped),
    UavStatus(UavStatus),
    LoraConfig(LoraConfig),
    StepMetrics(StepMetrics),
}

impl MsgType {
    pub const ALL: [MsgType; 9] = [
        MsgType::Clock,
        MsgType::EdPositions,
        MsgType::GainMatrix,
        MsgType::Association,
        MsgType::AssociatedEds,
        MsgType::PoseStamped,
        MsgType::UavStatus,
        MsgType::LoraConfig,
        MsgType::StepMetrics,
    ];

    /// `pkg/msg/Name`, the type name rosbag2 stores.
    pub fn ros_name(self) -> String {
        match self {
            MsgType::Clock => Clock::ros_name(),
            MsgType::EdPositions => EdPositions::ros_name(),
            MsgType::GainMatrix => GainMatrix::ros_name(),
            MsgType::Association => Association::ros_name(),
            MsgType::AssociatedEds => AssociatedEds::ros_name(),
            MsgType::PoseStamped => PoseStamped::ros_name(),
            MsgType::UavStatus => UavStatus::ros_name(),
            MsgType::LoraConfig => LoraConfig::ros_name(),
            MsgType::StepMetrics => StepMetrics::ros_name(),
        }
    }

    /// The type of a stored type name (`pkg/msg/Name`; `pkg/Name` is accepted too).
    pub fn from_ros_name(name: &str) -> Option<MsgType> {
        let canonical = match name.split('/').collect::<Vec<_>>().as_slice() {
            [p, n] => format!("{p}/msg/{n}"),
            _ => name.to_string(),
        };
        MsgType::ALL.into_iter().find(|t| t.ros_name() == canonical)
    }

    /// Decodes CDR bytes of this type.
    pub fn decode(self, cdr: &[u8]) -> Result<Decoded> {
        Ok(match self {
            MsgType::Clock => Decoded::Clock(from_cdr(cdr)?),
            MsgType::EdPositions => Decoded::EdPositions(from_cdr(cdr)?),
            MsgType::GainMatrix => Decoded::GainMatrix(from_cdr(cdr)?),
            MsgType::Association => Decoded::Association(from_cdr(cdr)?),
            MsgType::AssociatedEds => Decoded::AssociatedEds(from_cdr(cdr)?),
            MsgType::PoseStamped => Decoded::PoseStamped(from_cdr(cdr)?),
            MsgType::UavStatus => Decoded::UavStatus(from_cdr(cdr)?),
            MsgType::LoraConfig => Decoded::LoraConfig(from_cdr(cdr)?),
            MsgType::StepMetrics => Decoded::StepMetrics(from_cdr(cdr)?),
        })
    }
}

impl std::fmt::Display for MsgType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.ros_name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_msgs::builtin_interfaces::Time;

    #[test]
    fn cdr_round_trips_and_has_the_encapsulation_header() {
        let m = LoraConfig {
            step: 12,
            spreading_factor: 9,
            tx_power_dbm: 8.0,
            ..Default::default()
        };
        let b = to_cdr(&m).unwrap();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(
            MsgType::LoraConfig.decode(&b).unwrap(),
            Decoded::LoraConfig(m)
        );
        let c = Clock {
            clock: Time { sec: 3, nanosec: 5 },
        };
        // Time is two 4-byte integers after the header.
        assert_eq!(to_cdr(&c).unwrap(), [0, 1, 0, 0, 3, 0, 0, 0, 5, 0, 0, 0]);
        assert!(MsgType::Clock.decode(&[0, 1, 0, 0, 3]).is_err());
    }

    #[test]
    fn names_resolve_both_ways() {
        for t in MsgType::ALL {
            assert_eq!(MsgType::from_ros_name(&t.ros_name()), Some(t));
            crate::schema::full_definition(&t.ros_name()).unwrap();
        }
        assert_eq!(
            MsgType::from_ros_name("geometry_msgs/PoseStamped"),
            Some(MsgType::PoseStamped)
        );
        assert_eq!(MsgType::from_ros_name("std_msgs/msg/String"), None);
    }
}
