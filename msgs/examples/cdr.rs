//! CDR samples of every message type of `glo-msgs`, and a decoder, for the wire-compatibility
//! test `tests/python/test_msgs.py` (which checks them against the `.msg` files with `rosbags`).
//!
//! ```text
//! cargo run --release -p glo-msgs --example cdr -- samples
//! cargo run --release -p glo-msgs --example cdr -- decode glo_msgs/msg/GainMatrix 00010000...
//! ```
//!
//! `samples` prints a JSON array with one object per sample value (keys in this order):
//! `{"type", "package", "name", "dds_type_name", "value", "cdr_hex"}`, where `value` is the
//! serde_json of the struct (keys in field order) and `cdr_hex` the serialized payload exactly as a ros2-client
//! `Publisher` puts it on the wire (4-byte encapsulation header, then the CDR body).
//! `decode TYPE HEX` reads such a payload as a ros2-client `Subscription` does and prints the
//! serde_json of the value.
//!
//! The code path is ros2-client 0.12.1's: its `Publisher<M>` wraps a
//! `rustdds::no_key::DataWriterCdr<M>` = `DataWriter<M, CDRSerializerAdapter<M>>`, whose
//! `write` builds `SerializedPayload::new_from_bytes(SA::output_encoding(), SA::to_bytes(&m))`
//! (CDR_LE, options 0) and sends it as representation id, options and body. Its
//! `Subscription<M>` wraps a `no_key::SimpleDataReaderCdr<M>` =
//! `SimpleDataReader<M, CDRDeserializerAdapter<M>>`, which parses the received bytes with
//! `SerializedPayload::from_bytes`, accepts the representation ids in
//! `DA::supported_encodings()` and decodes the body with `DA::from_bytes_with(.., DA::DECODER)`.

use std::io::Write as _;
use std::process::ExitCode;

use glo_msgs::builtin_interfaces::Time;
use glo_msgs::geometry_msgs::{Point, Pose, PoseArray, PoseStamped, Quaternion};
use glo_msgs::glo_msgs::{
    AssociatedEds, Association, EdPositions, GainMatrix, Heartbeat, LoraConfig, StepMetrics,
    UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use glo_msgs::std_msgs::Header;
use glo_msgs::RosMessage;
use rustdds::bytes::Bytes;
use rustdds::no_key::{DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::serialization::{CDRDeserializerAdapter, CDRSerializerAdapter};
use rustdds::SerializedPayload;
use serde::{de::DeserializeOwned, Serialize};

/// The payload bytes a ros2-client `Publisher<M>` sends for `m` (see the module docs).
fn wire_bytes<M: Serialize>(m: &M) -> Result<Vec<u8>, String> {
    let body = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::to_bytes(m)
        .map_err(|e| format!("serializing: {e}"))?;
    let encoding = <CDRSerializerAdapter<M> as SerializerAdapter<M>>::output_encoding();
    Ok(Bytes::from(SerializedPayload::new_from_bytes(encoding, body)).to_vec())
}

/// The value a ros2-client `Subscription<M>` takes from the payload `wire` (see the module docs).
fn from_wire<M: DeserializeOwned + 'static>(wire: &[u8]) -> Result<M, String> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(wire))
        .map_err(|e| format!("payload: {e}"))?;
    let rep_id = payload.representation_identifier;
    if !<CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::supported_encodings()
        .contains(&rep_id)
    {
        return Err(format!("unknown representation id {rep_id:?}"));
    }
    <CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::from_bytes_with(
        &payload.value,
        rep_id,
        <CDRDeserializerAdapter<M> as DefaultDecoder<M>>::DECODER,
    )
    .map_err(|e| format!("deserializing: {e}"))
}

/// One message type: its ROS name, its sample objects (JSON text) and its decoder.
struct Entry {
    ros_name: String,
    samples: Result<Vec<String>, String>,
    decode: fn(&[u8]) -> Result<String, String>,
}

/// JSON text of `v`. The structs are serialized directly, not through `serde_json::Value`
/// (whose maps sort their keys), so an object's keys are in the struct's field order.
fn to_json<T: Serialize + ?Sized>(v: &T) -> Result<String, String> {
    serde_json::to_string(v).map_err(|e| e.to_string())
}

/// The sample objects of type `M`.
fn sample_objects<M: RosMessage + Serialize>(values: &[M]) -> Result<Vec<String>, String> {
    values
        .iter()
        .map(|m| {
            Ok(format!(
                r#"{{"type": {}, "package": {}, "name": {}, "dds_type_name": {}, "value": {}, "cdr_hex": {}}}"#,
                to_json(&M::ros_name())?,
                to_json(M::PACKAGE)?,
                to_json(M::NAME)?,
                to_json(&M::dds_type_name())?,
                to_json(m)?,
                to_json(&hex(&wire_bytes(m)?))?,
            ))
        })
        .collect()
}

fn decode_json<M: Serialize + DeserializeOwned + 'static>(wire: &[u8]) -> Result<String, String> {
    to_json(&from_wire::<M>(wire)?)
}

/// The entry of type `$t` with the sample values `$samples`.
macro_rules! entry {
    ($t:ty, $samples:expr) => {
        Entry {
            ros_name: <$t>::ros_name(),
            samples: sample_objects::<$t>(&$samples),
            decode: decode_json::<$t>,
        }
    };
}

fn time(sec: i32, nanosec: u32) -> Time {
    Time { sec, nanosec }
}

fn header(sec: i32, nanosec: u32, frame_id: &str) -> Header {
    Header {
        stamp: time(sec, nanosec),
        frame_id: frame_id.to_string(),
    }
}

fn point(x: f64, y: f64, z: f64) -> Point {
    Point { x, y, z }
}

fn headers() -> [Header; 3] {
    // Frame ids of 0, 3 and 21 UTF-8 bytes leave what follows at different alignments.
    [
        header(0, 0, ""),
        header(1_700_000_000, 123_456_789, "map"),
        header(-1, 999_999_999, "ŭav_7/карта ✓"),
    ]
}

fn points() -> [Point; 3] {
    [
        point(-1.5, 1e300, -2.2250738585072014e-308),
        point(0.1, -0.0, 5e-324),
        point(f64::MAX, f64::MIN, 12_345.678_901_234_5),
    ]
}

fn entries() -> Vec<Entry> {
    vec![
        entry!(
            Time,
            [time(0, 0), time(i32::MIN, 1), time(i32::MAX, u32::MAX)]
        ),
        entry!(Header, headers()),
        entry!(Point, points()),
        entry!(
            Quaternion,
            [
                Quaternion::default(),
                Quaternion::from_yaw(-2.5),
                Quaternion {
                    x: 0.1,
                    y: -0.2,
                    z: 0.3,
                    w: -0.9,
                },
            ]
        ),
        entry!(
            Pose,
            [
                Pose::default(),
                Pose {
                    position: points()[0],
                    orientation: Quaternion::from_yaw(1.0),
                },
            ]
        ),
        entry!(
            PoseStamped,
            [
                PoseStamped::default(),
                PoseStamped {
                    header: headers()[2].clone(),
                    pose: Pose {
                        position: points()[2],
                        orientation: Quaternion::from_yaw(3.0),
                    },
                },
                PoseStamped {
                    header: headers()[1].clone(),
                    pose: Pose {
                        position: point(250.0, -17.25, 100.0),
                        orientation: Quaternion::from_yaw(-0.5),
                    },
                },
            ]
        ),
        entry!(
            PoseArray,
            [
                PoseArray::default(),
                PoseArray {
                    header: headers()[1].clone(),
                    poses: vec![
                        Pose {
                            position: points()[1],
                            orientation: Quaternion::from_yaw(2.0),
                        },
                        Pose::default(),
                    ],
                },
            ]
        ),
        entry!(
            Clock,
            [
                Clock::default(),
                Clock {
                    clock: time(199, 500_000_000)
                },
                Clock {
                    clock: time(-7, u32::MAX)
                },
            ]
        ),
        entry!(
            EdPositions,
            [
                EdPositions {
                    header: headers()[0].clone(),
                    mission: 0x0123_4567_89ab_cdef,
                    positions: vec![],
                },
                EdPositions {
                    header: headers()[2].clone(),
                    mission: 1,
                    positions: points().to_vec(),
                },
            ]
        ),
        entry!(
            GainMatrix,
            [
                GainMatrix {
                    header: headers()[1].clone(),
                    mission: 0,
                    step: 0,
                    n_uavs: 0,
                    n_eds: 0,
                    gain_db: vec![],
                    gateway_up: vec![],
                },
                GainMatrix {
                    header: headers()[2].clone(),
                    mission: u64::MAX,
                    step: u32::MAX,
                    n_uavs: 2,
                    n_eds: 3,
                    gain_db: vec![-120.5, -98.25, -1e-9, -0.0, -133.333_333_333_333_34, 3.5],
                    gateway_up: vec![true, false],
                },
            ]
        ),
        entry!(
            Association,
            [
                Association {
                    header: headers()[0].clone(),
                    mission: 0x0123_4567_89ab_cdef,
                    step: 1,
                    uav_of_ed: vec![],
                    load: vec![],
                },
                Association {
                    header: headers()[1].clone(),
                    mission: 1,
                    step: 4_000_000_000,
                    uav_of_ed: vec![-1, 0, 1, -1, i32::MIN, i32::MAX],
                    load: vec![2, 0, u32::MAX],
                },
            ]
        ),
        entry!(
            AssociatedEds,
            [
                AssociatedEds {
                    header: headers()[2].clone(),
                    mission: 0,
                    step: 7,
                    uav: 0,
                    ed_ids: vec![],
                    positions: vec![],
                    gain_db: vec![],
                },
                AssociatedEds {
                    header: headers()[1].clone(),
                    mission: u64::MAX,
                    step: 199,
                    uav: 3,
                    ed_ids: vec![0, 5, u32::MAX],
                    positions: points().to_vec(),
                    gain_db: vec![-101.5, -87.125, -1e300],
                },
            ]
        ),
        entry!(
            LoraConfig,
            [
                LoraConfig {
                    header: headers()[0].clone(),
                    mission: 0x0123_4567_89ab_cdef,
                    step: 0,
                    spreading_factor: 7,
                    tx_power_dbm: 14.0,
                },
                LoraConfig {
                    header: headers()[2].clone(),
                    mission: 1,
                    step: u32::MAX,
                    spreading_factor: u8::MAX,
                    tx_power_dbm: -3.5,
                },
                LoraConfig {
                    header: headers()[1].clone(),
                    mission: 0,
                    step: 12,
                    spreading_factor: 0,
                    tx_power_dbm: 2.000_000_000_000_000_4,
                },
            ]
        ),
        entry!(
            UavStatus,
            [
                UavStatus {
                    header: headers()[1].clone(),
                    mission: u64::MAX,
                    step: 3,
                    propulsion_power_w: 167.892_734_1,
                    speed_mps: 24.0,
                    returning: true,
                    collision: false,
                    arrived: true,
                },
                UavStatus {
                    header: headers()[2].clone(),
                    mission: 0x0123_4567_89ab_cdef,
                    step: 0,
                    propulsion_power_w: -0.0,
                    speed_mps: 1e-300,
                    returning: false,
                    collision: true,
                    arrived: false,
                },
            ]
        ),
        entry!(
            StepMetrics,
            [
                StepMetrics {
                    header: headers()[0].clone(),
                    mission: 1,
                    step: 0,
                    ee_sys_bit_per_j: 0.0,
                    ee_global_bit_per_j: -0.0,
                    team_reward: -1e6,
                    zeta_bit_per_j: vec![],
                    rate_bps: vec![],
                    ed_tx_power_w: vec![],
                    associated: vec![],
                    decoded: vec![],
                    reward: vec![],
                    done: false,
                    gateway_up: vec![],
                },
                StepMetrics {
                    header: headers()[1].clone(),
                    mission: 0,
                    step: 199,
                    ee_sys_bit_per_j: 1_234.567_8,
                    ee_global_bit_per_j: 9.87e12,
                    team_reward: -0.25,
                    zeta_bit_per_j: vec![100.5, 0.0],
                    rate_bps: vec![5468.75, 1e-3],
                    ed_tx_power_w: vec![0.025_118_864_315_095_8, 0.0],
                    associated: vec![3, 0],
                    decoded: vec![2, 0],
                    reward: vec![-1.5, 2.5],
                    done: true,
                    gateway_up: vec![false],
                },
                StepMetrics {
                    header: headers()[2].clone(),
                    mission: u64::MAX,
                    step: u32::MAX,
                    ee_sys_bit_per_j: f64::MAX,
                    ee_global_bit_per_j: f64::MIN_POSITIVE,
                    team_reward: 0.1,
                    zeta_bit_per_j: vec![1.0],
                    rate_bps: vec![],
                    ed_tx_power_w: vec![1e-12, 2e-12, 3e-12],
                    associated: vec![u32::MAX],
                    decoded: vec![],
                    reward: vec![-0.0],
                    done: false,
                    gateway_up: vec![true, true, false],
                },
            ]
        ),
        entry!(
            Heartbeat,
            [
                Heartbeat {
                    header: headers()[0].clone(),
                    mission: 0,
                    node: String::new(),
                    uav: -1,
                    seq: 0,
                    leaving: false,
                },
                Heartbeat {
                    header: headers()[2].clone(),
                    mission: u64::MAX,
                    node: "gateway".into(),
                    uav: i32::MAX,
                    seq: u64::MAX,
                    leaving: true,
                },
            ]
        ),
    ]
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(s: &str) -> Result<Vec<u8>, String> {
    let s = s.trim();
    if s.len() % 2 != 0 || !s.is_ascii() {
        return Err(format!("`{s}` is not hex (an even number of hex digits)"));
    }
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).map_err(|e| format!("hex: {e}")))
        .collect()
}

fn run(args: &[String]) -> Result<String, String> {
    let entries = entries();
    match args {
        [mode] if mode == "samples" => {
            let mut all = Vec::new();
            for e in &entries {
                all.extend(e.samples.clone()?);
            }
            Ok(format!("[\n{}\n]", all.join(",\n")))
        }
        [mode, ty, h] if mode == "decode" => {
            let e = entries.iter().find(|e| e.ros_name == *ty).ok_or_else(|| {
                let known: Vec<&str> = entries.iter().map(|e| e.ros_name.as_str()).collect();
                format!("unknown type `{ty}`; known: {}", known.join(", "))
            })?;
            (e.decode)(&unhex(h)?)
        }
        _ => Err("usage: cdr samples | cdr decode TYPE HEX (TYPE like glo_msgs/msg/GainMatrix, HEX the payload with its encapsulation header)".to_string()),
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match run(&args) {
        Ok(out) => match writeln!(std::io::stdout().lock(), "{out}") {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("cdr: writing the output: {e}");
                ExitCode::FAILURE
            }
        },
        Err(e) => {
            eprintln!("cdr: {e}");
            ExitCode::FAILURE
        }
    }
}
