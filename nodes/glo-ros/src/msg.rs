//! The message types of the suite, listed once (`suite_messages!` below), and their CDR bytes
//! exactly as ros2-client puts them on the wire (and rosbag2 stores them): the 4-byte
//! encapsulation header (CDR_LE, options 0), then the CDR body. The code path is
//! `msgs/examples/cdr.rs`'s, which `tests/python/test_msgs.py` checks against rosbags' codec
//! built from the `.msg` files.
//!
//! Adding a message type is its Rust type in `glo-msgs` and one line in the list below; code
//! that handles any message (the recorder, the player, a bag's decoder) is generic over
//! [`SuiteMessage`] and reaches the type of a runtime [`MsgType`] through [`MsgVisitor`].

use std::fmt::Debug;

use glo_msgs::RosMessage;
use rustdds::bytes::Bytes;
use rustdds::no_key::{DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::serialization::{CDRDeserializerAdapter, CDRSerializerAdapter};
use rustdds::SerializedPayload;
use serde::{de::DeserializeOwned, Serialize};

use crate::{Error, Result};

/// A message type of the suite: what the recorder, the player and the decoders need of it.
pub trait SuiteMessage:
    RosMessage + Serialize + DeserializeOwned + Clone + Debug + PartialEq + Into<Decoded> + 'static
{
    /// Its runtime tag.
    const TYPE: MsgType;
}

/// Code generic over the message types, run for the type of a runtime [`MsgType`].
pub trait MsgVisitor {
    /// What the visit returns.
    type Output;
    /// Runs for message type `M`.
    fn visit<M: SuiteMessage>(self) -> Self::Output;
}

macro_rules! suite_messages {
    ($($(#[$doc:meta])* $variant:ident => $ty:ty),+ $(,)?) => {
        /// A message type of the suite.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum MsgType {
            $($(#[$doc])* $variant),+
        }

        /// One decoded message.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Decoded {
            $($(#[$doc])* $variant($ty)),+
        }

        impl MsgType {
            /// Every message type, in the list's order.
            pub const ALL: [MsgType; [$(stringify!($variant)),+].len()] = [$(MsgType::$variant),+];

            /// Runs `v` for this type.
            pub fn visit<V: MsgVisitor>(self, v: V) -> V::Output {
                match self {
                    $(MsgType::$variant => v.visit::<$ty>()),+
                }
            }
        }

        $(
            impl SuiteMessage for $ty {
                const TYPE: MsgType = MsgType::$variant;
            }
            impl From<$ty> for Decoded {
                fn from(m: $ty) -> Decoded {
                    Decoded::$variant(m)
                }
            }
        )+
    };
}

suite_messages! {
    /// `rosgraph_msgs/Clock`.
    Clock => glo_msgs::rosgraph_msgs::Clock,
    /// `glo_msgs/EdPositions`.
    EdPositions => glo_msgs::glo_msgs::EdPositions,
    /// `glo_msgs/GainMatrix`.
    GainMatrix => glo_msgs::glo_msgs::GainMatrix,
    /// `glo_msgs/Association`.
    Association => glo_msgs::glo_msgs::Association,
    /// `glo_msgs/AssociatedEds`.
    AssociatedEds => glo_msgs::glo_msgs::AssociatedEds,
    /// `geometry_msgs/PoseStamped`.
    PoseStamped => glo_msgs::geometry_msgs::PoseStamped,
    /// `geometry_msgs/PoseArray`.
    PoseArray => glo_msgs::geometry_msgs::PoseArray,
    /// `glo_msgs/UavStatus`.
    UavStatus => glo_msgs::glo_msgs::UavStatus,
    /// `glo_msgs/LoraConfig`.
    LoraConfig => glo_msgs::glo_msgs::LoraConfig,
    /// `glo_msgs/StepMetrics`.
    StepMetrics => glo_msgs::glo_msgs::StepMetrics,
    /// `glo_msgs/Heartbeat`.
    Heartbeat => glo_msgs::glo_msgs::Heartbeat,
}

struct RosName;
impl MsgVisitor for RosName {
    type Output = String;
    fn visit<M: SuiteMessage>(self) -> String {
        M::ros_name()
    }
}

struct Decode<'a>(&'a [u8]);
impl MsgVisitor for Decode<'_> {
    type Output = Result<Decoded>;
    fn visit<M: SuiteMessage>(self) -> Result<Decoded> {
        from_cdr::<M>(self.0).map(Into::into)
    }
}

impl MsgType {
    /// `pkg/msg/Name`, the type name rosbag2 stores.
    pub fn ros_name(self) -> String {
        self.visit(RosName)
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
        self.visit(Decode(cdr))
    }
}

impl std::fmt::Display for MsgType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.ros_name())
    }
}

/// The payload bytes a ros2-client `Publisher<M>` sends for `m`.
pub fn to_cdr<M: Serialize>(m: &M) -> Result<Vec<u8>> {
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(m)
        .map_err(|e| Error::Cdr(format!("CDR serialization: {e}")))?;
    let encoding = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::output_encoding();
    Ok(Bytes::from(SerializedPayload::new_from_bytes(encoding, body)).to_vec())
}

/// The value a ros2-client `Subscription<M>` takes from the payload `cdr` (little or big
/// endian CDR, with its encapsulation header).
pub fn from_cdr<M: DeserializeOwned + 'static>(cdr: &[u8]) -> Result<M> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(cdr))
        .map_err(|e| Error::Cdr(format!("the CDR encapsulation header: {e}")))?;
    let rep_id = payload.representation_identifier;
    if !<CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::supported_encodings()
        .contains(&rep_id)
    {
        return Err(Error::Cdr(format!(
            "unsupported representation id {rep_id:?} (not CDR)"
        )));
    }
    <CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::from_bytes_with(
        &payload.value,
        rep_id,
        <CDRDeserializerAdapter<M> as DefaultDecoder<M>>::DECODER,
    )
    .map_err(|e| Error::Cdr(format!("CDR deserialization: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_msgs::builtin_interfaces::Time;
    use glo_msgs::glo_msgs::LoraConfig;
    use glo_msgs::rosgraph_msgs::Clock;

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
    fn names_resolve_both_ways_and_each_tag_is_its_types() {
        for t in MsgType::ALL {
            assert_eq!(MsgType::from_ros_name(&t.ros_name()), Some(t));
        }
        struct Tag;
        impl MsgVisitor for Tag {
            type Output = MsgType;
            fn visit<M: SuiteMessage>(self) -> MsgType {
                M::TYPE
            }
        }
        for t in MsgType::ALL {
            assert_eq!(t.visit(Tag), t);
        }
        assert_eq!(
            MsgType::from_ros_name("geometry_msgs/PoseStamped"),
            Some(MsgType::PoseStamped)
        );
        assert_eq!(MsgType::from_ros_name("std_msgs/msg/String"), None);
    }
}
