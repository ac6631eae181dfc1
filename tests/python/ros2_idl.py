"""The ROS 2 message types of the GLo node suite as Cyclone DDS (`cyclonedds.idl`) structs, written
from the ROS 2 interface definitions and `msgs/msg/*.msg` alone (not from the Rust code), so that a
Cyclone DDS participant talks to the nodes the way any ROS 2 peer (rmw_cyclonedds_cpp) would.

ROS 2 maps `pkg/msg/Name` to the DDS struct `pkg::msg::dds_::Name_`; the type name is what DDS
matches a reader and a writer on, so every struct below carries that name. All are final structs,
which Cyclone serialises as XCDR1 (plain CDR, little endian here), the representation ROS 2 uses.
Field order is the wire order. (No `from __future__ import annotations` here: cyclonedds resolves
the field annotations itself and cannot resolve builtins such as `str` from strings.)"""

from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, int32, sequence, uint8, uint32, uint64


def dds_type_name(package: str, name: str) -> str:
    """`package::msg::dds_::Name_`, the DDS type name ROS 2 gives `package/msg/Name`."""
    return f"{package}::msg::dds_::{name}_"


# --- builtin_interfaces, std_msgs, geometry_msgs -------------------------------------------------


@dataclass
class Time(IdlStruct, typename=dds_type_name("builtin_interfaces", "Time")):
    sec: int32 = 0
    nanosec: uint32 = 0


@dataclass
class Header(IdlStruct, typename=dds_type_name("std_msgs", "Header")):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class Point(IdlStruct, typename=dds_type_name("geometry_msgs", "Point")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename=dds_type_name("geometry_msgs", "Quaternion")):
    x: float64 = 0.0
    y: float64 = 0.0
    z: float64 = 0.0
    w: float64 = 1.0


@dataclass
class Pose(IdlStruct, typename=dds_type_name("geometry_msgs", "Pose")):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename=dds_type_name("geometry_msgs", "PoseStamped")):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


# --- glo_msgs (msgs/msg/*.msg) -------------------------------------------------------------------


@dataclass
class EdPositions(IdlStruct, typename=dds_type_name("glo_msgs", "EdPositions")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    positions: sequence[Point] = field(default_factory=list)


@dataclass
class GainMatrix(IdlStruct, typename=dds_type_name("glo_msgs", "GainMatrix")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    step: uint32 = 0
    n_uavs: uint32 = 0
    n_eds: uint32 = 0
    gain_db: sequence[float64] = field(default_factory=list)
    gateway_up: sequence[bool] = field(default_factory=list)


@dataclass
class LoraConfig(IdlStruct, typename=dds_type_name("glo_msgs", "LoraConfig")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    step: uint32 = 0
    spreading_factor: uint8 = 0
    tx_power_dbm: float64 = 0.0
    returning: bool = False


@dataclass
class UavStatus(IdlStruct, typename=dds_type_name("glo_msgs", "UavStatus")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    step: uint32 = 0
    propulsion_power_w: float64 = 0.0
    speed_mps: float64 = 0.0
    returning: bool = False
    collision: bool = False
    arrived: bool = False


@dataclass
class StepMetrics(IdlStruct, typename=dds_type_name("glo_msgs", "StepMetrics")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    step: uint32 = 0
    ee_sys_bit_per_j: float64 = 0.0
    ee_global_bit_per_j: float64 = 0.0
    team_reward: float64 = 0.0
    zeta_bit_per_j: sequence[float64] = field(default_factory=list)
    rate_bps: sequence[float64] = field(default_factory=list)
    ed_tx_power_w: sequence[float64] = field(default_factory=list)
    associated: sequence[uint32] = field(default_factory=list)
    decoded: sequence[uint32] = field(default_factory=list)
    reward: sequence[float64] = field(default_factory=list)
    done: bool = False
    gateway_up: sequence[bool] = field(default_factory=list)
    collision: sequence[bool] = field(default_factory=list)
    outside_area: sequence[bool] = field(default_factory=list)
    position_lost: sequence[bool] = field(default_factory=list)


@dataclass
class Heartbeat(IdlStruct, typename=dds_type_name("glo_msgs", "Heartbeat")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    node: str = ""
    uav: int32 = 0
    seq: uint64 = 0
    leaving: bool = False


@dataclass
class Association(IdlStruct, typename=dds_type_name("glo_msgs", "Association")):
    header: Header = field(default_factory=Header)
    mission: uint64 = 0
    step: uint32 = 0
    uav_of_ed: sequence[int32] = field(default_factory=list)
    load: sequence[uint32] = field(default_factory=list)
