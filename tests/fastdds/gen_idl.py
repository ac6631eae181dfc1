#!/usr/bin/env python3
"""Writes the DDS IDL of the ROS 2 message types that the Fast DDS peer (peer.cpp) needs, one file
per type, as ROS 2 names them on the wire: `pkg/msg/Name` becomes the struct `Name_` in module
`pkg::msg::dds_`, so its DDS type name is `pkg::msg::dds_::Name_` (what rmw_fastrtps registers and
what a reader and a writer are matched on). The file for `pkg/msg/Name` is `OUT/pkg/msg/Name.idl`
and includes the files of the types it uses as `"dep_pkg/msg/Dep.idl"` (fastddsgen turns these
into `#include "dep_pkg/msg/Dep.h"`, so each package's C++ goes to its own `pkg/msg/` folder).

Sources: the glo_msgs types from msgs/msg/*.msg (the suite's source of truth), and the standard
ROS 2 types they and the peer use (builtin_interfaces, std_msgs, geometry_msgs) from the ROS 2
interface definitions, embedded below as .msg text and parsed by the same code. Only the types
reachable from glo_msgs and from geometry_msgs/PoseStamped are written.

Usage: gen_idl.py OUT_DIR [--msg-dir DIR]   writes the IDL files and prints their paths
       gen_idl.py --list [--msg-dir DIR]    prints `pkg/msg/Name` of each type, dependencies first
Only the standard library; tests/python/test_fastdds_build.py checks the output."""

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MSG_DIR = ROOT / "msgs" / "msg"
PACKAGE = "glo_msgs"

# ROS 2 interface definitions (common_interfaces / rcl_interfaces, Humble), comments trimmed.
ROS_MSGS = {
    "builtin_interfaces/Time": """
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html
# The seconds component, valid over all int32 values.
int32 sec
# The nanoseconds component, valid in the range [0, 10e9).
uint32 nanosec
""",
    "std_msgs/Header": """
# Standard metadata for higher-level stamped data types.
# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp
# Transform frame with which this data is associated.
string frame_id
""",
    "geometry_msgs/Point": """
# This contains the position of a point in free space
float64 x
float64 y
float64 z
""",
    "geometry_msgs/Quaternion": """
# This represents an orientation in free space in quaternion form.
float64 x 0
float64 y 0
float64 z 0
float64 w 1
""",
    "geometry_msgs/Pose": """
# A representation of pose in free space, composed of position and orientation.
Point position
Quaternion orientation
""",
    "geometry_msgs/PoseStamped": """
# A Pose with reference coordinate frame and timestamp
std_msgs/Header header
Pose pose
""",
}

# Types the peer uses besides every glo_msgs type.
PEER_TYPES = ["geometry_msgs/PoseStamped"]

# ROS 2 primitive type -> IDL type, as rosidl_adapter maps them.
PRIMITIVES = {
    "bool": "boolean", "byte": "octet", "char": "uint8",
    "float32": "float", "float64": "double",
    "int8": "int8", "uint8": "uint8", "int16": "int16", "uint16": "uint16",
    "int32": "int32", "uint32": "uint32", "int64": "int64", "uint64": "uint64",
    "string": "string", "wstring": "wstring",
}

# IDL keywords (matched without case, as IDL does) that cannot be field names.
IDL_KEYWORDS = {
    "abstract", "any", "attribute", "bitfield", "bitmask", "bitset", "boolean", "case", "char", "component",
    "const", "consumes", "context", "custom", "default", "double", "emits", "enum", "eventtype", "exception",
    "factory", "false", "finder", "fixed", "float", "getraises", "home", "import", "in", "inout", "interface",
    "local", "long", "manages", "map", "module", "native", "object", "octet", "oneway", "out", "primarykey",
    "private", "provides", "public", "publishes", "raises", "readonly", "sequence", "setraises", "short",
    "string", "struct", "supports", "switch", "true", "truncatable", "typedef", "typeid", "typeprefix",
    "union", "unsigned", "uses", "valuebase", "void", "wchar", "wstring", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64",
}

FIELD_RE = re.compile(
    r"^(?P<type>[A-Za-z][\w/]*)(?P<strbound><=\d+)?(?P<array>\[(?:<=)?\d*\])?\s+"
    r"(?P<name>[A-Za-z]\w*)(?:\s*(?P<const>=)\s*(?P<cvalue>.+)|\s+(?P<default>.+))?$"
)


@dataclass
class Field:
    """One field (or constant) of a message: `base` is a primitive name or `pkg/Name`."""
    name: str
    base: str
    string_bound: int | None = None
    array: str | None = None        # None, "fixed", "bounded" or "unbounded"
    size: int | None = None         # length of a fixed array, bound of a bounded one
    default: str | None = None
    constant: str | None = None     # the value of a constant


def parse_msg(text: str, package: str) -> list[Field]:
    """The fields and constants of a .msg text in file order; nested types resolved to `pkg/Name`
    (a bare name is of the same package, `Header` is std_msgs/Header, as rosidl has it)."""
    fields = []
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = _strip_comment(raw)
        if not line:
            continue
        m = FIELD_RE.match(line)
        if m is None:
            raise ValueError(f"line {lineno}: cannot parse `{raw.strip()}`")
        base = m["type"]
        if base not in PRIMITIVES:
            base = base.replace("/msg/", "/")  # pkg/msg/Name, as .idl-era .msg files may spell it
            if base.count("/") > 1 or base.endswith("/"):
                raise ValueError(f"line {lineno}: bad type `{m['type']}`")
            if "/" not in base:
                base = "std_msgs/Header" if base == "Header" else f"{package}/{base}"
        f = Field(name=m["name"], base=base)
        if m["strbound"]:
            if base not in ("string", "wstring"):
                raise ValueError(f"line {lineno}: only strings take a bound `<=N`")
            f.string_bound = int(m["strbound"][2:])
        if m["array"]:
            inner = m["array"][1:-1]
            if inner == "":
                f.array = "unbounded"
            elif inner.startswith("<="):
                f.array, f.size = "bounded", int(inner[2:])
            else:
                f.array, f.size = "fixed", int(inner)
        if m["const"]:
            if f.array or base not in PRIMITIVES:
                raise ValueError(f"line {lineno}: constants must be of a primitive type")
            f.constant = m["cvalue"].strip()
        elif m["default"]:
            f.default = m["default"].strip()
        if f.constant is None and f.name.lower() in IDL_KEYWORDS:
            raise ValueError(f"line {lineno}: field name `{f.name}` is an IDL keyword")
        fields.append(f)
    return fields


def _strip_comment(raw: str) -> str:
    """A line without its comment: a `#` inside a quoted (string) default or constant stays."""
    out, quote = [], None
    for ch in raw.strip():
        if quote:
            quote = None if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == "#":
            break
        out.append(ch)
    return "".join(out).strip()


def dds_scoped(ros_type: str) -> str:
    """`pkg/Name` -> `pkg::msg::dds_::Name_`, the DDS type name ROS 2 gives it."""
    pkg, name = ros_type.split("/")
    return f"{pkg}::msg::dds_::{name}_"


def idl_type(f: Field) -> str:
    """The IDL element type of a field (without its array part)."""
    if f.base in PRIMITIVES:
        t = PRIMITIVES[f.base]
        return f"{t}<{f.string_bound}>" if f.string_bound is not None else t
    return dds_scoped(f.base)


def idl_member(f: Field) -> str:
    t = idl_type(f)
    if f.array == "unbounded":
        decl = f"sequence<{t}> {f.name};"
    elif f.array == "bounded":
        decl = f"sequence<{t}, {f.size}> {f.name};"
    elif f.array == "fixed":
        decl = f"{t} {f.name}[{f.size}];"
    else:
        decl = f"{t} {f.name};"
    return decl + (f"  // default {f.default}" if f.default is not None else "")


def idl_constant(f: Field) -> str:
    value = f.constant
    if f.base == "bool":
        value = "TRUE" if value.lower() in ("true", "1") else "FALSE"
    elif f.base in ("string", "wstring") and not value.startswith(("'", '"')):
        value = f'"{value}"'
    elif f.base in ("string", "wstring"):
        value = '"' + value[1:-1].replace('"', '\\"') + '"'
    return f"const {idl_type(f)} {f.name} = {value};"


def to_idl(ros_type: str, fields: list[Field], source: str) -> str:
    """The IDL file of one type, laid out as rosidl's DDS IDL (module dds_, struct Name_)."""
    pkg, name = ros_type.split("/")
    deps = []
    for f in fields:
        if f.base not in PRIMITIVES and f.base not in deps:
            deps.append(f.base)
    guard = f"__{pkg}__msg__{name}__idl__"
    out = [f"// {ros_type}, written by tests/fastdds/gen_idl.py from {source}; do not edit.",
           f"#ifndef {guard}", f"#define {guard}", ""]
    out += [f'#include "{d.split("/")[0]}/msg/{d.split("/")[1]}.idl"' for d in deps]
    if deps:
        out.append("")
    out += [f"module {pkg} {{", "  module msg {", "    module dds_ {"]
    constants = [f for f in fields if f.constant is not None]
    members = [f for f in fields if f.constant is None]
    if constants:
        out.append(f"      module {name}_Constants {{")
        out += [f"        {idl_constant(c)}" for c in constants]
        out.append("      };")
    out.append(f"      struct {name}_ {{")
    if not members:  # as rosidl: IDL structs need a member
        members = [Field(name="structure_needs_at_least_one_member", base="uint8")]
    out += [f"        {idl_member(f)}" for f in members]
    out += ["      };", "    };", "  };", "};", "", f"#endif  // {guard}", ""]
    return "\n".join(out)


def load_types(msg_dir: Path = MSG_DIR) -> dict[str, tuple[list[Field], str]]:
    """Every type needed, `pkg/Name` -> (fields, source), dependencies before their users."""
    sources = {t: (text, f"the ROS 2 definition of {t}") for t, text in ROS_MSGS.items()}
    msg_files = sorted(msg_dir.glob("*.msg"))
    if not msg_files:
        raise FileNotFoundError(f"no .msg files in {msg_dir}")
    for p in msg_files:
        rel = p.relative_to(ROOT) if p.is_relative_to(ROOT) else p
        sources[f"{PACKAGE}/{p.stem}"] = (p.read_text(), str(rel))
    ordered: dict[str, tuple[list[Field], str]] = {}

    def visit(t: str, stack: tuple[str, ...]):
        if t in ordered:
            return
        if t in stack:
            raise ValueError(f"recursive message types: {' -> '.join(stack + (t,))}")
        if t not in sources:
            raise KeyError(f"{stack[-1] if stack else '?'} uses {t}, which gen_idl.py does not know (add it to ROS_MSGS)")
        text, source = sources[t]
        try:
            fields = parse_msg(text, t.split("/")[0])
        except ValueError as e:
            raise ValueError(f"{source}: {e}") from None
        for f in fields:
            if f.base not in PRIMITIVES:
                visit(f.base, stack + (t,))
        ordered[t] = (fields, source)

    for t in [f"{PACKAGE}/{p.stem}" for p in msg_files] + PEER_TYPES:
        visit(t, ())
    return ordered


def write_idl(out_dir: Path, msg_dir: Path = MSG_DIR) -> list[Path]:
    """Writes OUT/pkg/msg/Name.idl for every type (only where the text changed, so that build
    tools see unchanged files as unchanged) and returns their paths."""
    written = []
    for t, (fields, source) in load_types(msg_dir).items():
        pkg, name = t.split("/")
        path = out_dir / pkg / "msg" / f"{name}.idl"
        text = to_idl(t, fields, source)
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
        written.append(path)
    return written


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("out_dir", nargs="?", type=Path, help="where to write pkg/msg/Name.idl")
    ap.add_argument("--msg-dir", type=Path, default=MSG_DIR, help="the glo_msgs .msg files (default msgs/msg)")
    ap.add_argument("--list", action="store_true", help="print pkg/msg/Name of each type and write nothing")
    args = ap.parse_args(argv)
    try:
        if args.list:
            for t in load_types(args.msg_dir):
                pkg, name = t.split("/")
                print(f"{pkg}/msg/{name}")
            return 0
        if args.out_dir is None:
            ap.error("OUT_DIR is required unless --list")
        for p in write_idl(args.out_dir, args.msg_dir):
            print(p)
    except (ValueError, KeyError, FileNotFoundError) as e:
        print(f"gen_idl.py: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
