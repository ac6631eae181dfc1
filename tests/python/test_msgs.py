"""The Rust message types of `glo-msgs` are wire compatible with ROS 2: for every type, the CDR
bytes a ros2-client Publisher sends (the example `msgs/examples/cdr.rs`, through RustDDS's
`CDRSerializerAdapter`) decode with rosbags' CDR codec, driven by the `.msg` files of
`msgs/msg` and rosbags' bundled ROS 2 Jazzy definitions, to the same value field by field;
rosbags encodes that value to the very same bytes; and the Rust decoder (a Subscription's path)
reads rosbags' bytes, little and big endian, back to the value. The `.msg` files, the Rust
types, CMakeLists.txt and `GLO_MSG_FILES` list the same messages. The same checks hold for PX4
v1.16's `px4_msgs` types (`glo_msgs::px4_msgs`) against the `.msg` files vendored in
`third_party/px4_msgs` (package `px4_msgs`)."""

from __future__ import annotations

import json
import re
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

ROOT = Path(__file__).resolve().parents[2]
MSGS = ROOT / "msgs"
GLO_TYPES = sorted(f"glo_msgs/msg/{f.stem}" for f in (MSGS / "msg").glob("*.msg"))
PX4_MSGS = ROOT / "third_party" / "px4_msgs"
PX4_TYPES = sorted(f"px4_msgs/msg/{f.stem}" for f in PX4_MSGS.glob("*.msg"))
STD_TYPES = [
    "builtin_interfaces/msg/Time",
    "std_msgs/msg/Header",
    "geometry_msgs/msg/Point",
    "geometry_msgs/msg/Quaternion",
    "geometry_msgs/msg/Pose",
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseArray",
    "rosgraph_msgs/msg/Clock",
]
CDR_LE_HEADER = b"\x00\x01\x00\x00"  # representation id CDR_LE, options 0
INTS = {"int8": (-(2**7), 2**7 - 1), "uint8": (0, 2**8 - 1), "int16": (-(2**15), 2**15 - 1),
        "uint16": (0, 2**16 - 1), "int32": (-(2**31), 2**31 - 1), "uint32": (0, 2**32 - 1),
        "int64": (-(2**63), 2**63 - 1), "uint64": (0, 2**64 - 1)}


@pytest.fixture(scope="session")
def cdr():
    """The example `cdr`, built and located by cargo. `--workspace` unifies features as the
    workspace build does (`-p glo-msgs` alone would build a second RustDDS), so after
    `cargo test --workspace --all-targets --release` this compiles nothing."""
    r = subprocess.run(
        ["cargo", "build", "--release", "-q", "--workspace", "--example", "cdr", "--message-format=json"],
        cwd=ROOT, capture_output=True, text=True,
    )
    assert r.returncode == 0, f"building the example cdr failed:\n{r.stderr}"
    exes = [m["executable"] for m in map(json.loads, r.stdout.splitlines())
            if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "cdr" and m.get("executable")]
    assert len(exes) == 1, r.stdout
    return exes[0]


@pytest.fixture(scope="session")
def samples(cdr):
    out = subprocess.run([cdr, "samples"], check=True, capture_output=True, text=True).stdout
    by_type: dict[str, list[dict]] = {}
    for s in json.loads(out):
        by_type.setdefault(s["type"], []).append(s)
    return by_type


def glo_typestore(package="glo_msgs", edit=lambda name, text: text):
    """rosbags' ROS 2 Jazzy types plus the `.msg` files of msgs/msg as `package/msg/NAME`."""
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for f in sorted((MSGS / "msg").glob("*.msg")):
        types.update(get_types_from_msg(edit(f.stem, f.read_text()), f"{package}/msg/{f.stem}"))
    ts.register(types)
    return ts


def px4_types(package="px4_msgs", edit=lambda name, text: text):
    """The `.msg` files of third_party/px4_msgs (PX4 v1.16) as `package/msg/NAME`."""
    types = {}
    for f in sorted(PX4_MSGS.glob("*.msg")):
        types.update(get_types_from_msg(edit(f.stem, f.read_text()), f"{package}/msg/{f.stem}"))
    return types


@pytest.fixture(scope="session")
def typestore():
    ts = glo_typestore()
    ts.register(px4_types())
    return ts


def decode(cdr, typename, wire: bytes):
    r = subprocess.run([cdr, "decode", typename, wire.hex()], capture_output=True, text=True)
    assert r.returncode == 0, f"cdr decode {typename} failed: {r.stderr}"
    return json.loads(r.stdout)


def strict(v):
    """`v` with floats by their exact bits (-0.0 != 0.0), bools apart from ints, dict key order kept."""
    if isinstance(v, dict):
        return ("dict", tuple((k, strict(x)) for k, x in v.items()))
    if isinstance(v, list):
        return ("list", tuple(strict(x) for x in v))
    if isinstance(v, float):
        return ("float", v.hex())
    return (type(v).__name__, v)


def assert_message(ts, typename, msg, value, where=None):
    """The rosbags message `msg` of `typename` equals the Rust JSON `value`, field by field, with
    the `.msg` file's field names in its order as the JSON object's keys."""
    where = where or typename
    names = [n for n, _ in ts.fielddefs[typename][1]]
    assert list(value) == names, f"{where}: Rust fields {list(value)} != {typename} fields {names}"
    for name, (kind, spec) in ts.fielddefs[typename][1]:
        assert_field(ts, kind, spec, getattr(msg, name), value[name], f"{where}.{name}")


def assert_field(ts, kind, spec, got, want, where):
    if kind == Nodetype.NAME:
        assert_message(ts, spec, got, want, where)
    elif kind in (Nodetype.SEQUENCE, Nodetype.ARRAY):
        (ekind, espec), _ = spec
        assert isinstance(want, list), f"{where}: Rust {want!r} is not an array"
        assert len(got) == len(want), f"{where}: {len(got)} elements != Rust {len(want)}"
        if ekind == Nodetype.BASE and espec[0] != "string":
            assert isinstance(got, np.ndarray) and got.dtype == np.dtype(espec[0]), f"{where}: {got!r}"
        for i, (g, w) in enumerate(zip(got, want)):
            assert_field(ts, ekind, espec, g, w, f"{where}[{i}]")
    else:
        base = spec[0]
        if base == "string":
            ok = isinstance(want, str) and got == want
        elif base == "bool":
            ok = isinstance(want, bool) and bool(got) is want
        elif base == "float64":
            ok = isinstance(want, float) and struct.pack("<d", float(got)) == struct.pack("<d", want)
        elif base == "float32":
            # serde_json writes an f32 as its shortest decimal; packing both as float32 compares
            # the bits (-0.0 != 0.0 included).
            ok = isinstance(want, float) and struct.pack("<f", float(got)) == struct.pack("<f", want)
        elif base in INTS:
            lo, hi = INTS[base]
            ok = type(want) is int and lo <= want <= hi and int(got) == want
        else:
            raise AssertionError(f"{where}: {base} is not handled by this test")
        assert ok, f"{where} ({base}): rosbags {got!r} != Rust {want!r}"


def to_message(ts, typename, value):
    """The rosbags message of `typename` with the Rust JSON `value`."""
    fields = {}
    for name, (kind, spec) in ts.fielddefs[typename][1]:
        fields[name] = to_field(ts, kind, spec, value[name])
    return ts.types[typename](**fields)


def to_field(ts, kind, spec, v):
    if kind == Nodetype.NAME:
        return to_message(ts, spec, v)
    if kind in (Nodetype.SEQUENCE, Nodetype.ARRAY):
        (ekind, espec), _ = spec
        if ekind == Nodetype.BASE and espec[0] != "string":
            return np.array(v, dtype=espec[0])
        return [to_field(ts, ekind, espec, x) for x in v]
    return v


@pytest.mark.parametrize("typename", GLO_TYPES + STD_TYPES + PX4_TYPES)
def test_wire_compatible_with_rosbags(typename, samples, typestore, cdr):
    assert len(samples.get(typename, [])) >= 2, f"no samples of {typename}"
    for i, s in enumerate(samples[typename]):
        where, value = f"{typename} sample {i}", s["value"]
        wire = bytes.fromhex(s["cdr_hex"])
        assert wire[:4] == CDR_LE_HEADER, where
        # a. rosbags reads the Rust bytes as the Rust value.
        assert_message(typestore, typename, typestore.deserialize_cdr(wire, typename), value, where)
        # b. rosbags writes the Rust value as the Rust bytes.
        msg = to_message(typestore, typename, value)
        assert bytes(typestore.serialize_cdr(msg, typename)) == wire, where
        # c. The Rust decoder reads rosbags' bytes, little and big endian, as the value.
        for le in (True, False):
            theirs = bytes(typestore.serialize_cdr(msg, typename, little_endian=le))
            assert strict(decode(cdr, typename, theirs)) == strict(value), f"{where}, little_endian={le}"


def test_a_swapped_definition_is_caught(samples, cdr):
    """The checks above can fail: .msg files with two fields swapped (as package glo_swapped)
    do not read the Rust bytes as the Rust value, nor write them."""
    def swap(a, b):
        return lambda name, text: text.replace(a, "@").replace(b, a).replace("@", b)

    cases = [
        ("glo", "UavStatus", swap("float64 propulsion_power_w", "float64 speed_mps")),  # same type: order
        ("glo", "LoraConfig", swap("uint32 step", "uint8 spreading_factor")),  # different types: layout
        # The same for PX4's types (as package px4_swapped).
        ("px4", "TrajectorySetpoint", swap("float32 yaw #", "float32 yawspeed #")),  # same type: order
        ("px4", "VehicleCommand", swap("uint8 source_system", "uint16 source_component")),  # layout
    ]
    for kind, name, edit in cases:
        if kind == "glo":
            ts, pkg = glo_typestore("glo_swapped", edit), "glo_msgs"
        else:
            ts, pkg = get_typestore(Stores.ROS2_JAZZY), "px4_msgs"
            ts.register(px4_types("px4_swapped", edit))
        typename = f"{kind}_swapped/msg/{name}"
        for s in samples[f"{pkg}/msg/{name}"]:
            wire = bytes.fromhex(s["cdr_hex"])
            with pytest.raises(Exception):  # noqa: B017 - a rosbags decode error or our AssertionError
                assert_message(ts, typename, ts.deserialize_cdr(wire, typename), s["value"])
            with pytest.raises(AssertionError):
                assert_message(ts, typename, to_message(ts, typename, s["value"]), s["value"])
            assert bytes(ts.serialize_cdr(to_message(ts, typename, s["value"]), typename)) != wire
    # Bytes that do not fit the type are refused, not read as something.
    r = subprocess.run([cdr, "decode", "glo_msgs/msg/LoraConfig", CDR_LE_HEADER.hex() + "0000"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "deserializing" in r.stderr


def test_every_message_has_a_rust_twin(samples):
    """Each `.msg` file of glo_msgs and each standard type the nodes use is sampled, under the
    package and name of its file, and nothing else is."""
    assert GLO_TYPES, "no msg/*.msg files"
    assert PX4_TYPES == [f"px4_msgs/msg/{n}" for n in (
        "OffboardControlMode", "TrajectorySetpoint", "VehicleCommand", "VehicleLocalPosition",
        "VehicleStatus")]
    assert sorted(samples) == sorted(GLO_TYPES + STD_TYPES + PX4_TYPES)
    for typename, ss in samples.items():
        package, _, name = typename.split("/")
        for s in ss:
            assert (s["package"], s["name"]) == (package, name)
            assert s["dds_type_name"] == f"{package}::msg::dds_::{name}_"
    for typename in GLO_TYPES:
        assert (MSGS / "msg" / f"{typename.split('/')[-1]}.msg").is_file()


def test_package_files_list_exactly_the_msg_files():
    files = sorted(f.name for f in (MSGS / "msg").glob("*.msg"))
    cmake = (MSGS / "CMakeLists.txt").read_text()
    block = re.search(r"rosidl_generate_interfaces\((.*?)\)", cmake, re.S)
    assert block and "${PROJECT_NAME}" in block.group(1)
    listed = re.findall(r'"msg/([^"]+)"', block.group(1))
    assert sorted(listed) == files and len(listed) == len(set(listed)), listed
    assert re.search(r"project\(glo_msgs\)", cmake)
    assert "<name>glo_msgs</name>" in (MSGS / "package.xml").read_text()
    lib = (MSGS / "src" / "lib.rs").read_text()
    embedded = re.findall(r'\("(\w+)", include_str!\("\.\./msg/(\w+)\.msg"\)\)', lib)
    assert all(a == b for a, b in embedded) and sorted(f"{a}.msg" for a, _ in embedded) == files
