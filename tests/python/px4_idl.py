"""PX4 v1.16's `px4_msgs` types as Cyclone DDS (`cyclonedds.idl`) structs, built from the `.msg`
files vendored in `third_party/px4_msgs` alone (not from the Rust code): each file is parsed
(`TYPE NAME` fields in file order, `T[N]` fixed arrays; constants `TYPE NAME = VALUE` and
comments are skipped) and turned into an `IdlStruct` dataclass with `dataclasses.make_dataclass`,
named `px4_msgs::msg::dds_::Name_` as ROS 2 (and PX4's uXRCE-DDS bridge) names it on the wire.
Field order is the wire order; Cyclone serialises these final structs as XCDR1 (plain CDR), the
representation ROS 2 uses.

    from px4_idl import px4_types
    T = px4_types()["TrajectorySetpoint"]
    T(timestamp=1, position=[1.0, 2.0, 3.0], ...).serialize()
"""

from __future__ import annotations

import dataclasses
import re
from functools import lru_cache
from pathlib import Path

from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import (
    array,
    float32,
    float64,
    int8,
    int16,
    int32,
    int64,
    uint8,
    uint16,
    uint32,
    uint64,
)

PX4_MSGS = Path(__file__).resolve().parents[2] / "third_party" / "px4_msgs"
PACKAGE = "px4_msgs"

# The .msg primitive types of px4_msgs and their Cyclone DDS annotations and defaults.
PRIMITIVES = {
    "float32": (float32, 0.0),
    "float64": (float64, 0.0),
    "int8": (int8, 0),
    "int16": (int16, 0),
    "int32": (int32, 0),
    "int64": (int64, 0),
    "uint8": (uint8, 0),
    "uint16": (uint16, 0),
    "uint32": (uint32, 0),
    "uint64": (uint64, 0),
    "bool": (bool, False),
}

_FIELD = re.compile(r"^(?P<type>[a-z0-9]+)(?:\[(?P<n>[0-9]+)\])?\s+(?P<name>[a-z][a-z0-9_]*)$")


def dds_type_name(name: str, package: str = PACKAGE) -> str:
    """`package::msg::dds_::Name_`, the DDS type name ROS 2 gives `package/msg/Name`."""
    return f"{package}::msg::dds_::{name}_"


def parse_msg(text: str) -> list[tuple[str, str, int | None]]:
    """The fields of a `.msg` text in order, as `(name, type, array length or None)`.
    Comments (`#` to the end of the line) and constants (`TYPE NAME = VALUE`) are skipped; any
    other type than the px4_msgs primitives and their fixed arrays is refused."""
    fields = []
    for number, line in enumerate(text.splitlines(), 1):
        code = line.split("#", 1)[0].strip()
        if not code or "=" in code:
            continue
        m = _FIELD.match(" ".join(code.split()))
        if not m or m["type"] not in PRIMITIVES:
            raise ValueError(f"line {number}: `{line}` is not a field this parser supports")
        fields.append((m["name"], m["type"], int(m["n"]) if m["n"] else None))
    return fields


def make_struct(name: str, text: str, package: str = PACKAGE) -> type:
    """An IdlStruct dataclass `name` with the fields of the `.msg` text `text`, typename
    `package::msg::dds_::name_`."""
    spec = []
    for field, ty, n in parse_msg(text):
        annotation, default = PRIMITIVES[ty]
        if n is None:
            spec.append((field, annotation, dataclasses.field(default=default)))
        else:
            spec.append((field, array[annotation, n],
                         dataclasses.field(default_factory=lambda d=default, n=n: [d] * n)))
    return dataclasses.make_dataclass(
        name, spec, bases=(IdlStruct,),
        namespace={"__idl_typename__": dds_type_name(name, package)},
    )


@lru_cache(maxsize=None)
def px4_types() -> dict[str, type]:
    """The IdlStruct of every `.msg` file in third_party/px4_msgs, by message name."""
    return {f.stem: make_struct(f.stem, f.read_text()) for f in sorted(PX4_MSGS.glob("*.msg"))}
