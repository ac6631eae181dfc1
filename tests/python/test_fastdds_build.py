"""The Fast DDS peer (tests/fastdds): its IDL, written by gen_idl.py, has exactly the fields of each
.msg file in order under the ROS 2 type names, and the peer builds (skipped, with the Debian
packages to install, where Fast DDS is missing). The .msg files are parsed here independently of
gen_idl.py, and the IDL is parsed back from the files it wrote."""

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import fastdds_peer
import pytest

ROOT = Path(__file__).resolve().parents[2]
MSG_DIR = ROOT / "msgs" / "msg"
GLO_TYPES = sorted(p.stem for p in MSG_DIR.glob("*.msg"))

_spec = importlib.util.spec_from_file_location("gen_idl", ROOT / "tests" / "fastdds" / "gen_idl.py")
gen_idl = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(gen_idl)

# The ROS 2 spelling of the IDL types the .msg files use.
IDL_OF = {"float64": "double", "float32": "float", "bool": "boolean", "string": "string", "byte": "octet",
          **{t: t for t in ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64")}}


def msg_fields(path: Path) -> list[tuple[str, str]]:
    """(IDL type, name) of each field of a .msg file, in order (its comments and blank lines skipped)."""
    fields = []
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        typ, name = line.split()[:2]
        assert "=" not in line, f"{path.name}: constants are not expected in glo_msgs ({line})"
        unbounded = typ.endswith("[]")
        typ = typ.removesuffix("[]")
        if "/" in typ:
            pkg, base = typ.split("/")
            typ = f"{pkg}::msg::dds_::{base}_"
        else:
            typ = IDL_OF[typ]
        fields.append((f"sequence<{typ}>" if unbounded else typ, name))
    return fields


def idl_struct(path: Path) -> tuple[str, list[tuple[str, str]]]:
    """The scoped name (`a::b::S`) of the one struct of an IDL file and its (type, name) members."""
    text = re.sub(r"//[^\n]*", "", path.read_text())
    text = re.sub(r"^\s*#.*$", "", text, flags=re.M)
    modules = [m for m in re.findall(r"module\s+(\w+)\s*\{", text.split("struct")[0]) if not m.endswith("_Constants")]
    structs = re.findall(r"struct\s+(\w+)\s*\{([^}]*)\}", text)
    assert len(structs) == 1, f"{path}: {len(structs)} structs"
    name, body = structs[0]
    members = []
    for decl in filter(None, (d.strip() for d in body.split(";"))):
        m = re.fullmatch(r"(.+?)\s+(\w+)(\[\d+\])?", " ".join(decl.split()))
        assert m, f"{path}: cannot parse member `{decl}`"
        members.append((m[1] + (m[3] or ""), m[2]))
    return "::".join([*modules, name]), members


@pytest.fixture(scope="module")
def idl_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("idl")
    r = subprocess.run([sys.executable, ROOT / "tests" / "fastdds" / "gen_idl.py", out], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return out


def test_glo_msgs_idl_has_the_fields_of_the_msg_files(idl_dir):
    assert len(GLO_TYPES) == 8, GLO_TYPES
    written = sorted(p.stem for p in (idl_dir / "glo_msgs" / "msg").glob("*.idl"))
    assert written == GLO_TYPES
    for t in GLO_TYPES:
        scoped, members = idl_struct(idl_dir / "glo_msgs" / "msg" / f"{t}.idl")
        assert scoped == f"glo_msgs::msg::dds_::{t}_"
        assert members == msg_fields(MSG_DIR / f"{t}.msg"), t


def test_ros_types_idl(idl_dir):
    """The standard ROS 2 types, as their interface definitions have them; only those needed."""
    expected = {
        "builtin_interfaces/Time": [("int32", "sec"), ("uint32", "nanosec")],
        "std_msgs/Header": [("builtin_interfaces::msg::dds_::Time_", "stamp"), ("string", "frame_id")],
        "geometry_msgs/Point": [("double", "x"), ("double", "y"), ("double", "z")],
        "geometry_msgs/Quaternion": [("double", "x"), ("double", "y"), ("double", "z"), ("double", "w")],
        "geometry_msgs/Pose": [("geometry_msgs::msg::dds_::Point_", "position"),
                               ("geometry_msgs::msg::dds_::Quaternion_", "orientation")],
        "geometry_msgs/PoseStamped": [("std_msgs::msg::dds_::Header_", "header"),
                                      ("geometry_msgs::msg::dds_::Pose_", "pose")],
    }
    others = {p.relative_to(idl_dir).with_suffix("").as_posix().replace("/msg/", "/")
              for p in idl_dir.rglob("*.idl") if p.parent.parent.name != "glo_msgs"}
    assert others == set(expected)
    for t, fields in expected.items():
        pkg, name = t.split("/")
        scoped, members = idl_struct(idl_dir / pkg / "msg" / f"{name}.idl")
        assert (scoped, members) == (f"{pkg}::msg::dds_::{name}_", fields)
    # Dependencies come before their users (the order CMake's fastddsgen runs need nothing else).
    listed = gen_idl.load_types()
    pos = {t: i for i, t in enumerate(listed)}
    for t, (fields, _) in listed.items():
        for f in fields:
            if f.base in pos:
                assert pos[f.base] < pos[t], (f.base, t)


def test_msg_parser_cases():
    """What the .msg files may use beyond today's glo_msgs: fixed and bounded arrays, bounded
    strings, defaults, constants, same-package and bare Header names."""
    fields = gen_idl.parse_msg(
        "uint8 MODE_A=1  # a constant\nstring NAME='a#b'\nHeader header\nfloat64[3] v\n"
        "Other[<=4] others\nstring<=8 label \"x\"\nbool flag true\n", "pkg")
    idl = gen_idl.to_idl("pkg/Msg", fields, "test")
    assert "const uint8 MODE_A = 1;" in idl and 'const string NAME = "a#b";' in idl
    assert "std_msgs::msg::dds_::Header_ header;" in idl and '#include "std_msgs/msg/Header.idl"' in idl
    assert "double v[3];" in idl and "sequence<pkg::msg::dds_::Other_, 4> others;" in idl
    assert "string<8> label;" in idl and "boolean flag;" in idl
    with pytest.raises(ValueError, match="IDL keyword"):
        gen_idl.parse_msg("uint32 module\n", "pkg")
    with pytest.raises(ValueError, match="cannot parse"):
        gen_idl.parse_msg("uint32\n", "pkg")


def test_fastdds_peer_builds():
    exe = fastdds_peer.peer_or_skip()
    # The type support carries the ROS 2 names (fastddsgen did not mangle them again).
    for t in GLO_TYPES:
        src = (fastdds_peer.BUILD_DIR / "gen" / "glo_msgs" / "msg" / f"{t}PubSubTypes.cxx").read_text()
        assert f'setName("glo_msgs::msg::dds_::{t}_");' in src, t
    r = subprocess.run([exe], capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "usage" in r.stderr
    # A watch participant comes up and exits by itself after --duration with its summary.
    r = subprocess.run([exe, "watch", "--domain", "199", "--duration", "0.5"], capture_output=True, text=True,
                       timeout=30, env=fastdds_peer.peer_env())
    assert r.returncode == 0, r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert lines and lines[-1]["event"] == "summary", r.stdout
