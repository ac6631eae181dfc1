"""The Cyclone DDS types of `px4_idl.py`, built from PX4 v1.16's `.msg` files in
`third_party/px4_msgs` alone, agree with rosbags (from the same files) and with the Rust types
of `glo_msgs::px4_msgs`: a TrajectorySetpoint Cyclone serialises decodes with rosbags to the
same values; the fields are the Rust samples' JSON keys in the same order; and for every sample
of the example `cdr`, Cyclone writes the very bytes a ros2-client Publisher sends and reads them
back to the value."""

from __future__ import annotations

import dataclasses
import struct

import pytest
from rosbags.typesys import Stores, get_typestore

from px4_idl import PX4_MSGS, parse_msg, px4_types
from test_msgs import assert_message, cdr, samples  # noqa: F401 - the fixtures, reused
from test_msgs import px4_types as rosbags_px4_types

NAMES = ["OffboardControlMode", "TrajectorySetpoint", "VehicleCommand", "VehicleLocalPosition",
         "VehicleStatus"]


@pytest.fixture(scope="module")
def rosbags_store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    ts.register(rosbags_px4_types())
    return ts


def test_the_types_are_built_from_the_vendored_files():
    types = px4_types()
    assert sorted(types) == NAMES == sorted(f.stem for f in PX4_MSGS.glob("*.msg"))
    for name, t in types.items():
        assert t.__idl_typename__ == f"px4_msgs::msg::dds_::{name}_"
        fields = [f.name for f in dataclasses.fields(t)]
        assert fields == [n for n, _, _ in parse_msg((PX4_MSGS / f"{name}.msg").read_text())]
    # Spot checks of the parse against the release: PX4 v1.16's VehicleStatus is version 1,
    # without the avoidance flags of version 0.
    status = [n for n, _, _ in parse_msg((PX4_MSGS / "VehicleStatus.msg").read_text())]
    assert len(status) == 39 and "avoidance_system_required" not in status
    assert parse_msg("float32[3] position # in meters\nuint8 X = 3# c\n") == [
        ("position", "float32", 3)]
    with pytest.raises(ValueError):
        parse_msg("string name\n")


def test_trajectory_setpoint_from_cyclone_decodes_with_rosbags(rosbags_store):
    T = px4_types()["TrajectorySetpoint"]
    # Values exact in float32, so that they compare equal after the float32 round trip.
    msg = T(timestamp=123_456_789_012, position=[1.5, -2.25, -30.0], velocity=[0.5, -0.125, 4.0],
            acceleration=[-1.0, 2.0, 0.0078125], jerk=[7.0, -8.5, 9.25], yaw=-3.0, yawspeed=0.75)
    wire = msg.serialize()
    assert wire[:4] == b"\x00\x01\x00\x00"  # CDR_LE, the representation ROS 2 uses
    got = rosbags_store.deserialize_cdr(wire, "px4_msgs/msg/TrajectorySetpoint")
    assert got.timestamp == msg.timestamp
    for name in ("position", "velocity", "acceleration", "jerk"):
        assert getattr(got, name).dtype.name == "float32"
        assert [float(x) for x in getattr(got, name)] == getattr(msg, name)
    assert (float(got.yaw), float(got.yawspeed)) == (msg.yaw, msg.yawspeed)


@pytest.mark.parametrize("name", NAMES)
def test_cyclone_agrees_with_the_rust_samples(name, samples, rosbags_store):  # noqa: F811
    T = px4_types()[name]
    typename = f"px4_msgs/msg/{name}"
    spec = {n: t for n, t, _ in parse_msg((PX4_MSGS / f"{name}.msg").read_text())}
    assert len(samples.get(typename, [])) >= 2, f"no samples of {typename}"
    for i, s in enumerate(samples[typename]):
        where, value = f"{typename} sample {i}", s["value"]
        # The Rust field names, in order, are those of the .msg file and of the Cyclone type.
        assert list(value) == list(spec) == [f.name for f in dataclasses.fields(T)], where
        msg = T(**value)
        # Cyclone writes the bytes a ros2-client Publisher sends ...
        wire = bytes.fromhex(s["cdr_hex"])
        assert msg.serialize() == wire, where
        # ... which rosbags reads as the Rust value, and Cyclone back to the value.
        assert_message(rosbags_store, typename, rosbags_store.deserialize_cdr(wire, typename), value,
                       where)
        back = T.deserialize(wire)
        for k, want in value.items():
            fmt = {"float32": "<f", "float64": "<d"}.get(spec[k])
            got = getattr(back, k)
            if fmt:  # by the bits, in the field's width (-0.0 != 0.0)
                as_bits = (lambda xs: [struct.pack(fmt, x) for x in xs])
                wants, gots = (want, got) if isinstance(want, list) else ([want], [got])
                assert as_bits(gots) == as_bits(wants), f"{where}.{k}"
            else:
                assert got == want and type(got) is type(want), f"{where}.{k}"
