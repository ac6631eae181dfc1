//! CDR samples of every message type of `glo-msgs`, and a decoder, for the wire-compatibility
//! test `tests/python/test_msgs.py` (which checks them against the `.msg` files with `rosbags`:
//! `msgs/msg`, ROS 2 Jazzy's, and PX4 v1.16's vendored in `third_party/px4_msgs`).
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
use glo_msgs::px4_msgs::{
    OffboardControlMode, TrajectorySetpoint, VehicleCommand, VehicleLocalPosition, VehicleStatus,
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
    let mut entries = vec![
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
                    returning: false,
                },
                LoraConfig {
                    header: headers()[2].clone(),
                    mission: 1,
                    step: u32::MAX,
                    spreading_factor: u8::MAX,
                    tx_power_dbm: -3.5,
                    returning: true,
                },
                LoraConfig {
                    header: headers()[1].clone(),
                    mission: 0,
                    step: 12,
                    spreading_factor: 0,
                    tx_power_dbm: 2.000_000_000_000_000_4,
                    returning: false,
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
                    collision: vec![],
                    outside_area: vec![],
                    position_lost: vec![],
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
                    collision: vec![false, true],
                    outside_area: vec![true],
                    position_lost: vec![false, true],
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
                    collision: vec![true],
                    outside_area: vec![false, false, true],
                    position_lost: vec![],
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
    ];
    entries.extend(px4_entries());
    entries
}

/// Samples of the PX4 v1.16 types (`glo_msgs::px4_msgs`): every field away from its default,
/// distinct values, and the extremes of each width (f32 subnormals, maxima, -0.0).
fn px4_entries() -> Vec<Entry> {
    vec![
        entry!(
            OffboardControlMode,
            [
                OffboardControlMode {
                    timestamp: 1_234_567_890_123,
                    position: true,
                    velocity: true,
                    acceleration: true,
                    attitude: true,
                    body_rate: true,
                    thrust_and_torque: true,
                    direct_actuator: true,
                },
                OffboardControlMode {
                    timestamp: u64::MAX,
                    position: true,
                    velocity: false,
                    acceleration: true,
                    attitude: false,
                    body_rate: false,
                    thrust_and_torque: true,
                    direct_actuator: false,
                },
            ]
        ),
        entry!(
            TrajectorySetpoint,
            [
                TrajectorySetpoint {
                    timestamp: 42_000_001,
                    position: [1.5, -2.25, -30.0],
                    velocity: [0.1, -0.2, 0.3],
                    acceleration: [4.0, 5.5, -6.75],
                    jerk: [7.0e-3, -8.0e3, 9.125],
                    yaw: -3.0,
                    yawspeed: 0.7,
                },
                TrajectorySetpoint {
                    timestamp: u64::MAX - 1,
                    position: [f32::MAX, f32::MIN, 1.0e-45],
                    velocity: [f32::MIN_POSITIVE, -0.0, 123_456.79],
                    acceleration: [-1.0e-38, 2.0e38, 3.3],
                    jerk: [11.0, 12.0, -13.0],
                    yaw: std::f32::consts::PI,
                    yawspeed: -1.0e-10,
                },
            ]
        ),
        entry!(
            VehicleCommand,
            [
                VehicleCommand {
                    timestamp: 17_000_000,
                    param1: 1.0,
                    param2: 21_196.0,
                    param3: -3.5,
                    param4: 4.25,
                    param5: 47.397_742_000_000_01,
                    param6: 8.545_594,
                    param7: 488.5,
                    command: u32::from(VehicleCommand::VEHICLE_CMD_COMPONENT_ARM_DISARM),
                    target_system: 2,
                    target_component: 1,
                    source_system: 255,
                    source_component: 190,
                    confirmation: 3,
                    from_external: true,
                },
                VehicleCommand {
                    timestamp: u64::MAX,
                    param1: 1.0,
                    param2: 6.0,
                    param3: f32::MIN_POSITIVE,
                    param4: -0.0,
                    param5: f64::MIN,
                    param6: 5e-324,
                    param7: f32::MAX,
                    command: u32::MAX,
                    target_system: u8::MAX,
                    target_component: 254,
                    source_system: 7,
                    source_component: u16::MAX,
                    confirmation: 9,
                    from_external: true,
                },
            ]
        ),
        entry!(
            VehicleLocalPosition,
            [
                VehicleLocalPosition {
                    timestamp: 1_000_001,
                    timestamp_sample: 1_000_002,
                    xy_valid: true,
                    z_valid: true,
                    v_xy_valid: true,
                    v_z_valid: true,
                    x: 10.5,
                    y: -20.25,
                    z: -100.125,
                    delta_xy: [0.5, -0.75],
                    xy_reset_counter: 3,
                    delta_z: -1.5,
                    z_reset_counter: 4,
                    vx: 5.0,
                    vy: -6.0,
                    vz: 0.25,
                    z_deriv: 0.3,
                    delta_vxy: [0.01, -0.02],
                    vxy_reset_counter: 5,
                    delta_vz: 0.03,
                    vz_reset_counter: 6,
                    ax: 0.4,
                    ay: -0.5,
                    az: -9.81,
                    heading: 1.25,
                    heading_var: 0.001,
                    unaided_heading: 1.3,
                    delta_heading: -0.05,
                    heading_reset_counter: 7,
                    heading_good_for_control: true,
                    tilt_var: 0.0002,
                    xy_global: true,
                    z_global: true,
                    ref_timestamp: 999_999,
                    ref_lat: 47.397_742_1,
                    ref_lon: 8.545_594_3,
                    ref_alt: 488.25,
                    dist_bottom_valid: true,
                    dist_bottom: 99.5,
                    dist_bottom_var: 0.04,
                    delta_dist_bottom: 0.06,
                    dist_bottom_reset_counter: 8,
                    dist_bottom_sensor_bitfield: 3,
                    eph: 0.7,
                    epv: 0.8,
                    evh: 0.09,
                    evv: 0.11,
                    dead_reckoning: true,
                    vxy_max: 12.0,
                    vz_max: 3.0,
                    hagl_min: 0.5,
                    hagl_max: 150.0,
                },
                VehicleLocalPosition {
                    timestamp: u64::MAX,
                    timestamp_sample: u64::MAX - 7,
                    xy_valid: true,
                    z_valid: false,
                    v_xy_valid: true,
                    v_z_valid: false,
                    x: f32::MAX,
                    y: f32::MIN,
                    z: 1.0e-45,
                    delta_xy: [-0.0, f32::MIN_POSITIVE],
                    xy_reset_counter: u8::MAX,
                    delta_z: 2.5e-40,
                    z_reset_counter: 254,
                    vx: -1.0e30,
                    vy: 1.0e-30,
                    vz: 33.0,
                    z_deriv: -34.0,
                    delta_vxy: [35.5, -36.5],
                    vxy_reset_counter: 253,
                    delta_vz: 37.0,
                    vz_reset_counter: 252,
                    ax: 38.0,
                    ay: 39.0,
                    az: 40.0,
                    heading: -std::f32::consts::PI,
                    heading_var: 41.0,
                    unaided_heading: 42.0,
                    delta_heading: 43.0,
                    heading_reset_counter: 251,
                    heading_good_for_control: true,
                    tilt_var: 44.0,
                    xy_global: false,
                    z_global: true,
                    ref_timestamp: u64::MAX - 1,
                    ref_lat: -90.0,
                    ref_lon: f64::MAX,
                    ref_alt: -45.5,
                    dist_bottom_valid: false,
                    dist_bottom: 46.0,
                    dist_bottom_var: 47.0,
                    delta_dist_bottom: 48.0,
                    dist_bottom_reset_counter: 250,
                    dist_bottom_sensor_bitfield: 2,
                    eph: 49.0,
                    epv: 50.0,
                    evh: 51.0,
                    evv: 52.0,
                    dead_reckoning: false,
                    vxy_max: 53.0,
                    vz_max: 54.0,
                    hagl_min: 55.0,
                    hagl_max: 56.0,
                },
            ]
        ),
        entry!(
            VehicleStatus,
            [
                VehicleStatus {
                    timestamp: 5_000_001,
                    armed_time: 4_000_002,
                    takeoff_time: 4_500_003,
                    arming_state: VehicleStatus::ARMING_STATE_ARMED,
                    latest_arming_reason: 4,
                    latest_disarming_reason: 7,
                    nav_state_timestamp: 4_900_004,
                    nav_state_user_intention: 2,
                    nav_state: VehicleStatus::NAVIGATION_STATE_OFFBOARD,
                    executor_in_charge: 1,
                    valid_nav_states_mask: 0x7fff_ffff,
                    can_set_nav_states_mask: 0x0123_4567,
                    failure_detector_status: 0x0102,
                    hil_state: 1,
                    vehicle_type: 1,
                    failsafe: true,
                    failsafe_and_user_took_over: true,
                    failsafe_defer_state: 2,
                    gcs_connection_lost: true,
                    gcs_connection_lost_counter: 9,
                    high_latency_data_link_lost: true,
                    is_vtol: true,
                    is_vtol_tailsitter: true,
                    in_transition_mode: true,
                    in_transition_to_fw: true,
                    system_type: 13,
                    system_id: 2,
                    component_id: 1,
                    safety_button_available: true,
                    safety_off: true,
                    power_input_valid: true,
                    usb_connected: true,
                    open_drone_id_system_present: true,
                    open_drone_id_system_healthy: true,
                    parachute_system_present: true,
                    parachute_system_healthy: true,
                    rc_calibration_in_progress: true,
                    calibration_enabled: true,
                    pre_flight_checks_pass: true,
                },
                VehicleStatus {
                    timestamp: u64::MAX,
                    armed_time: u64::MAX - 1,
                    takeoff_time: u64::MAX - 2,
                    arming_state: VehicleStatus::ARMING_STATE_DISARMED,
                    latest_arming_reason: u8::MAX,
                    latest_disarming_reason: 254,
                    nav_state_timestamp: u64::MAX - 3,
                    nav_state_user_intention: 31,
                    nav_state: 30,
                    executor_in_charge: 253,
                    valid_nav_states_mask: u32::MAX,
                    can_set_nav_states_mask: u32::MAX - 1,
                    failure_detector_status: u16::MAX,
                    hil_state: 252,
                    vehicle_type: 3,
                    failsafe: true,
                    failsafe_and_user_took_over: false,
                    failsafe_defer_state: 1,
                    gcs_connection_lost: false,
                    gcs_connection_lost_counter: 251,
                    high_latency_data_link_lost: true,
                    is_vtol: false,
                    is_vtol_tailsitter: true,
                    in_transition_mode: false,
                    in_transition_to_fw: true,
                    system_type: 250,
                    system_id: 249,
                    component_id: 248,
                    safety_button_available: false,
                    safety_off: true,
                    power_input_valid: false,
                    usb_connected: true,
                    open_drone_id_system_present: false,
                    open_drone_id_system_healthy: true,
                    parachute_system_present: false,
                    parachute_system_healthy: true,
                    rc_calibration_in_progress: false,
                    calibration_enabled: true,
                    pre_flight_checks_pass: false,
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
