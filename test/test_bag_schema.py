"""Tests for aedist_ros.bag.schema: ros2msg schema text, .msg parsing and type hashes."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from aedist_ros.bag import schema
from aedist_ros.bag.errors import MessageDefinitionNotFoundError, MessageDefinitionSyntaxError

REPO = Path(__file__).resolve().parents[1]
SEP = "\n" + "=" * 80 + "\n"
NESTED_TYPES = [
    "diagnostic_msgs/msg/DiagnosticArray",
    "std_msgs/msg/Float64MultiArray",
    "sensor_msgs/msg/JointState",
    "std_msgs/msg/Float64",
    "rosgraph_msgs/msg/Clock",
]
# rosbag2_storage_mcap message_definition_cache.cpp's field regex and primitive list.
ROSBAG2_FIELD_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
ROSBAG2_PRIMITIVES = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                      "uint16", "int32", "uint32", "int64", "uint64", "string"}


def share(pkg, name, ext=".msg"):
    return Path(sys.prefix, "share", pkg, "msg", name + ext)


def msg_text(pkg, name):
    with open(share(pkg, name), encoding="utf-8", newline="") as handle:
        return handle.read()


def test_float64multiarray_text_is_exactly_rosbag2s_concatenation():
    expected = (msg_text("std_msgs", "Float64MultiArray")
                + SEP + "MSG: std_msgs/MultiArrayLayout\n"
                + msg_text("std_msgs", "MultiArrayLayout")
                + SEP + "MSG: std_msgs/MultiArrayDimension\n"
                + msg_text("std_msgs", "MultiArrayDimension"))
    assert schema.msg_definition("std_msgs/msg/Float64MultiArray") == expected


def test_jointstate_depth_first_with_names_as_written():
    expected = (msg_text("sensor_msgs", "JointState")
                + SEP + "MSG: std_msgs/Header\n" + msg_text("std_msgs", "Header")
                + SEP + "MSG: builtin_interfaces/Time\n" + msg_text("builtin_interfaces", "Time"))
    assert schema.msg_definition("sensor_msgs/msg/JointState") == expected


def test_diagnostic_array_each_dependency_once_sorted():
    text = schema.msg_definition("diagnostic_msgs/msg/DiagnosticArray")
    names = re.findall(r"^MSG: (\S+)$", text, flags=re.M)
    # DiagnosticArray's deps sorted: DiagnosticStatus before std_msgs/Header (byte order);
    # each nested type's own deps follow it depth first.
    assert names == ["diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue",
                     "std_msgs/Header", "builtin_interfaces/Time"]
    assert text.startswith(msg_text("diagnostic_msgs", "DiagnosticArray"))
    assert text.count(SEP) == 4


def test_leaf_types_have_no_separator():
    assert schema.msg_definition("std_msgs/msg/Float64") == msg_text("std_msgs", "Float64")
    clock = schema.msg_definition("rosgraph_msgs/msg/Clock")
    assert clock == (msg_text("rosgraph_msgs", "Clock") + SEP + "MSG: builtin_interfaces/Time\n"
                     + msg_text("builtin_interfaces", "Time"))


def test_short_type_name_gives_same_text():
    assert schema.msg_definition("std_msgs/Float64MultiArray") == \
        schema.msg_definition("std_msgs/msg/Float64MultiArray")


def test_dependencies_match_rosbag2_regex_for_every_installed_msg():
    files = sorted(Path(sys.prefix, "share").glob("*/msg/*.msg"))
    assert len(files) > 50
    for path in files:
        package = path.parent.parent.name
        text = path.read_text(encoding="utf-8")
        expected = set()
        for match in ROSBAG2_FIELD_RE.finditer(text):
            name = match.group(1)
            if name not in ROSBAG2_PRIMITIVES:
                expected.add(name if "/" in name else f"{package}/{name}")
        assert schema.msg_dependencies(text, package) == sorted(expected), path


@pytest.mark.parametrize("type_name", NESTED_TYPES)
def test_rosbags_parses_schema_text(type_name):
    from rosbags.typesys import get_types_from_msg

    types = get_types_from_msg(schema.msg_definition(type_name), type_name)
    assert type_name in types


@pytest.mark.parametrize("type_name", NESTED_TYPES)
def test_mcap_ros2_parses_schema_text(type_name):
    from mcap_ros2._dynamic import generate_dynamic

    decoders = generate_dynamic(type_name, schema.msg_definition(type_name))
    assert type_name in decoders


def make_prefix(root, files):
    """An ament prefix with the given {(pkg, Type): text} .msg files."""
    for (pkg, name), text in files.items():
        path = root / "share" / pkg / "msg" / f"{name}.msg"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(text.encode())
        marker = root / "share" / "ament_index" / "resource_index" / "packages" / pkg
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
    return root


def test_ament_prefix_path_searched_first_and_relative_types(tmp_path, monkeypatch):
    # The case of rosbag2's own test (can_find_msg_deps), plus a relative type.
    prefix = make_prefix(tmp_path / "ws", {
        ("demo_pkg", "ComplexMsg"): "demo_pkg/BasicMsg b\n",
        ("demo_pkg", "BasicMsg"): "float32 c\n",
        ("demo_pkg", "Rel"): "BasicMsg[<=3] items  # relative, bounded\nint32 X=1\n",
        ("std_msgs", "Float64"): "float64 shadowed\n",
    })
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{prefix}:{tmp_path / 'missing'}")
    assert schema.msg_definition("demo_pkg/ComplexMsg") == (
        "demo_pkg/BasicMsg b\n\n" + "=" * 80 + "\nMSG: demo_pkg/BasicMsg\nfloat32 c\n")
    assert schema.msg_definition("demo_pkg/msg/Rel") == (
        "BasicMsg[<=3] items  # relative, bounded\nint32 X=1\n" + SEP
        + "MSG: demo_pkg/BasicMsg\nfloat32 c\n")
    assert schema.msg_definition("std_msgs/msg/Float64") == "float64 shadowed\n"
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    assert schema.msg_definition("std_msgs/msg/Float64") == msg_text("std_msgs", "Float64")


def test_crlf_file_kept_verbatim(tmp_path, monkeypatch):
    prefix = make_prefix(tmp_path, {("crlf_pkg", "A"): "int32 a\r\nint32 b\r\n"})
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert schema.msg_definition("crlf_pkg/msg/A") == "int32 a\r\nint32 b\r\n"


def test_missing_type_lists_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))
    with pytest.raises(MessageDefinitionNotFoundError) as err:
        schema.msg_definition("nonexistent_pkg/msg/Nothing")
    text = str(err.value)
    assert str(tmp_path / "share" / "nonexistent_pkg" / "msg" / "Nothing.msg") in text
    assert str(Path(sys.prefix) / "share" / "nonexistent_pkg" / "msg" / "Nothing.msg") in text
    assert "AMENT_PREFIX_PATH" in text
    assert isinstance(err.value, FileNotFoundError)


def test_missing_dependency_names_the_root(tmp_path, monkeypatch):
    prefix = make_prefix(tmp_path, {("dep_pkg", "Top"): "dep_pkg/Gone g\n"})
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    with pytest.raises(MessageDefinitionNotFoundError, match="needed by 'dep_pkg/msg/Top'"):
        schema.msg_definition("dep_pkg/msg/Top")


def test_legacy_time_is_not_a_primitive(tmp_path, monkeypatch):
    prefix = make_prefix(tmp_path, {("old_pkg", "Stamp"): "time t\n"})
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    with pytest.raises(MessageDefinitionNotFoundError, match="old_pkg/time"):
        schema.msg_definition("old_pkg/msg/Stamp")


@pytest.mark.parametrize("bad", ["Float64", "std_msgs/srv/Float64", "std_msgs/msg/", "a/b/c/d",
                                 "std msgs/Float64", ""])
def test_malformed_type_names(bad):
    with pytest.raises(ValueError, match="pkg|package"):
        schema.msg_definition(bad)


def test_non_string_type_name():
    with pytest.raises(TypeError, match="str"):
        schema.msg_definition(42)


def test_parse_msg_is_rosidls_parser():
    text = ("# comment line\n"
            "  # indented comment\n"
            "int32 A=1  # constant with comment\n"
            "string S=text\n"
            "float64[] xs\n"
            "float64[3] fixed\n"
            "int8[<=4] bounded\n"
            "string<=10 short_name\n"
            "string<=5[<=2] names\n"
            "wstring w\n"
            "uint8 level 2 # default\n"
            "Header header\n"
            "geometry_msgs/Point p\n")
    spec = schema.parse_msg(text, "my_pkg", "Demo")
    consts = {c.name: c for c in spec.constants}
    assert consts["A"].value == 1 and consts["S"].value == "text"
    fields = {f.name: f for f in spec.fields}
    assert fields["xs"].type.is_array and fields["xs"].type.array_size is None
    assert fields["fixed"].type.array_size == 3 and not fields["fixed"].type.is_upper_bound
    assert fields["bounded"].type.is_upper_bound and fields["bounded"].type.array_size == 4
    assert fields["short_name"].type.string_upper_bound == 10
    assert fields["names"].type.string_upper_bound == 5 and fields["names"].type.array_size == 2
    assert fields["level"].default_value == 2
    assert schema.msg_dependencies(text, "my_pkg") == ["geometry_msgs/Point", "my_pkg/Header"]


@pytest.mark.parametrize("line", ["int32", "float64[x] a", "int32<=3 a", "int32[<=] a",
                                  "int32 1abc", "float64[] C=1"])
def test_parse_msg_rejects_bad_lines(line):
    with pytest.raises(MessageDefinitionSyntaxError, match="my_pkg/msg/Bad"):
        schema.parse_msg(line + "\n", "my_pkg", "Bad")
    with pytest.raises(MessageDefinitionSyntaxError):
        schema.msg_dependencies(line + "\n", "my_pkg")


@pytest.mark.parametrize("type_name", NESTED_TYPES)
def test_type_hash_matches_json(type_name):
    pkg, _, name = type_name.split("/")
    data = json.loads(share(pkg, name, ".json").read_text())
    expected = next(e["hash_string"] for e in data["type_hashes"] if e["type_name"] == type_name)
    assert schema.type_hash(type_name) == expected
    assert expected.startswith("RIHS01_")


def test_type_hash_unknown_is_empty(tmp_path, monkeypatch):
    assert schema.type_hash("nonexistent_pkg/msg/Nothing") == ""
    prefix = make_prefix(tmp_path, {("bad_pkg", "A"): "int32 a\n"})
    (prefix / "share" / "bad_pkg" / "msg" / "A.json").write_text("{not json")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert schema.type_hash("bad_pkg/msg/A") == ""


def test_bag_package_never_imports_rclpy():
    code = ("import sys, aedist_ros.bag.schema, aedist_ros.bag.qos, aedist_ros.bag.writer, "
            "aedist_ros.bag.reader, aedist_ros.bag.recover, aedist_ros.bag.metadata; "
            "print('rclpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, check=True, timeout=60)
    assert out.stdout.strip() == "False"
    for path in (REPO / "aedist_ros" / "bag").glob("*.py"):
        assert not re.search(r"^\s*(import|from)\s+rclpy", path.read_text(), flags=re.M), path
