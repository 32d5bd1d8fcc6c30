"""Tests for the metadata.yaml builder and the yaml-cpp style emitter."""

import pytest
import yaml
from ruamel.yaml import YAML

from aedist_ros.bag._yaml import dump_yaml
from aedist_ros.bag.metadata import (
    FileInfo, TopicInfo, build_metadata, metadata_yaml_text, write_metadata_file,
)
from aedist_ros.bag.qos import QosProfile

TRICKY = ["", "true", "null", "~", "123", "1e3", "-", "- a", "a: b", "#x", " lead", "trail ",
          "it's", 'say "hi"', "line\nbreak", "ünïcode", "/topic/name", "RIHS01_ab", "0x1F",
          "yes", "2024-01-01", "@at", "a #b"]


def test_tricky_strings_round_trip_through_both_yaml_parsers():
    doc = {"values": TRICKY, "nested": {s or "empty": s for s in TRICKY[:5]}}
    text = dump_yaml(doc)
    assert yaml.safe_load(text) == doc
    assert YAML(typ="safe").load(text) == doc


def test_block_style_safe_yaml():
    doc = {"a": [{"b": 1, "c": {"d": True}}, 2], "e": [], "f": None, "g": {}, "h": 1.5}
    text = dump_yaml(doc)
    assert yaml.safe_load(text) == doc and YAML(typ="safe").load(text) == doc
    assert text.startswith("a:\n- b: 1\n  c:\n    d: true\n")  # insertion order, block style
    assert dump_yaml([]) == "[]\n"
    with pytest.raises(TypeError, match="dict or list"):
        dump_yaml("text")
    with pytest.raises(yaml.representer.RepresenterError):
        dump_yaml({"x": object()})


def test_build_metadata_spans_files_with_messages_only():
    topics = [TopicInfo("/a", "std_msgs/msg/Float64", "cdr", [QosProfile()], "RIHS01_x", 5)]
    files = [FileInfo("b_0.mcap", 100, 50, 3), FileInfo("b_1.mcap", 200, 10, 2),
             FileInfo("b_2.mcap")]
    meta = build_metadata(topics, files, custom_data={"k": "v"})
    assert meta["starting_time"] == {"nanoseconds_since_epoch": 100}
    assert meta["duration"] == {"nanoseconds": 110}
    assert meta["message_count"] == 5
    assert meta["relative_file_paths"] == ["b_0.mcap", "b_1.mcap", "b_2.mcap"]
    assert meta["custom_data"] == {"k": "v"}
    parsed = yaml.safe_load(metadata_yaml_text(meta))
    assert parsed == {"rosbag2_bagfile_information": meta}
    with pytest.raises(TypeError, match="custom_data"):
        build_metadata(topics, files, custom_data={"k": 1})


def test_write_metadata_file_is_atomic_and_leaves_no_temp(tmp_path):
    meta = build_metadata([], [FileInfo("x_0.mcap")])
    (tmp_path / "metadata.yaml").write_text("old")
    path = write_metadata_file(tmp_path, meta)
    assert path == tmp_path / "metadata.yaml"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metadata.yaml"]
    assert yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]["version"] == 9
