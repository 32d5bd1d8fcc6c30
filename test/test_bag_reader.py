"""Tests for aedist_ros.bag.reader: open_bag, decoding, bag_info and its CLI."""

import json
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from aedist_ros.bag.errors import BagReadError
from aedist_ros.bag.qos import QosProfile
from aedist_ros.bag.reader import bag_info, format_info, main, open_bag
from aedist_ros.bag.schema import type_hash
from aedist_ros.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[1]


def joint(i):
    return JointState(name=["a", "b"], position=[i, 2.0], velocity=[0.1, 0.2],
                      effort=[1.0, -1.0])


@pytest.fixture
def bag_dir(tmp_path):
    path = tmp_path / "two_topics"
    with BagWriter(path, chunk_size=512) as writer:
        writer.add_topic("/v", "std_msgs/msg/Float64", [QosProfile(depth=5)])
        writer.add_topic("/j", "sensor_msgs/msg/JointState")
        for i in range(30):
            writer.write("/v", serialize_message(Float64(data=i / 2)), 100 + 2 * i, 99 + 2 * i)
            if i % 3 == 0:
                writer.write("/j", serialize_message(joint(float(i))), 101 + 2 * i)
    return path


def test_iterate_raw_and_decoded(bag_dir):
    bag = open_bag(bag_dir)
    raw = list(bag)
    assert len(raw) == 40 and bag.report.ok and bag.report.messages_read == 40
    topic, type_name, t, data = raw[0]
    assert (topic, type_name, t) == ("/v", "std_msgs/msg/Float64", 100)
    assert data == serialize_message(Float64(data=0.0))
    decoded = [m for m in bag.decoded_messages(topics=["/j"])]
    assert len(decoded) == 10 and bag.report.messages_read == 10
    assert decoded[3].message.position == [9.0, 2.0]
    assert decoded[3].message.name == ["a", "b"] and decoded[3].type_name.endswith("JointState")
    records = list(bag.records(topics={"/v"}))
    assert [r.publish_time_ns for r in records[:2]] == [99, 101]
    assert {r.sequence for r in records} == {0}


def test_bare_mcap_and_dir_without_metadata(bag_dir):
    mcap_file = bag_dir / "two_topics_0.mcap"
    assert sum(1 for _ in open_bag(mcap_file)) == 40
    (bag_dir / "metadata.yaml").unlink()
    bag = open_bag(bag_dir)
    assert bag.metadata is None and sum(1 for _ in bag) == 40


def test_bad_metadata_yaml_falls_back_with_error(bag_dir):
    (bag_dir / "metadata.yaml").write_text("{unbalanced: [")
    bag = open_bag(bag_dir)
    assert sum(1 for _ in bag) == 40
    assert bag.files == [bag_dir / "two_topics_0.mcap"]


def test_bag_info(bag_dir):
    info = bag_info(bag_dir)
    assert info["message_count"] == 40
    assert (info["start_ns"], info["end_ns"], info["duration_ns"]) == (100, 158, 58)
    assert info["ros_distro"] == "jazzy" and info["has_metadata_yaml"]
    assert info["files"][0]["finished"] and info["files"][0]["path"] == "two_topics_0.mcap"
    topics = {t["name"]: t for t in info["topics"]}
    assert topics["/v"]["message_count"] == 30 and topics["/j"]["message_count"] == 10
    assert topics["/j"]["type"] == "sensor_msgs/msg/JointState"
    assert topics["/j"]["type_hash"] == type_hash("sensor_msgs/msg/JointState")
    assert topics["/v"]["offered_qos_profiles"][0]["depth"] == 5
    text = format_info(info)
    assert "Topic: /j | Type: sensor_msgs/msg/JointState | Count: 10" in text


def test_bag_info_of_unfinished_file_scans(bag_dir):
    path = bag_dir / "two_topics_0.mcap"
    with open(path, "r+b") as handle:
        handle.truncate(path.stat().st_size - 40)
    info = bag_info(bag_dir)
    assert info["message_count"] == 40 and not info["files"][0]["finished"]
    assert "Unfinished files" in format_info(info)


def test_undecodable_schema_is_reported_not_raised(tmp_path):
    with BagWriter(tmp_path / "b") as writer:
        writer.add_topic("/bad", "demo_pkg/msg/Bad", message_definition="not a msg ??\n")
        writer.add_topic("/ok", "std_msgs/msg/Float64")
        for topic in ("/bad", "/ok"):
            writer.write(topic, serialize_message(Float64(data=1.0)), 1)
    bag = open_bag(tmp_path / "b")
    decoded = list(bag.decoded_messages())
    assert [d.topic for d in decoded] == ["/ok"] and decoded[0].message.data == 1.0
    assert bag.report.messages_skipped == 1 and "/bad" in bag.report.errors[0]


def test_garbage_file_gives_report(tmp_path):
    path = tmp_path / "junk.mcap"
    path.write_bytes(b"\x00" * 100)
    bag = open_bag(path)
    assert list(bag) == [] and bag.report.truncated and "bad magic" in bag.report.errors[0]


def test_open_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no bag"):
        open_bag(tmp_path / "missing")
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(BagReadError, match="not an .mcap"):
        open_bag(tmp_path / "notes.txt")
    (tmp_path / "emptydir").mkdir()
    with pytest.raises(BagReadError, match="no .mcap"):
        open_bag(tmp_path / "emptydir")


def test_cli_info(bag_dir, capsys):
    assert main(["info", str(bag_dir), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["message_count"] == 40
    assert main([str(bag_dir)]) == 0
    assert "Messages:          40" in capsys.readouterr().out
    assert main(["info", str(bag_dir / "nope")]) == 2
    assert "error:" in capsys.readouterr().err
    proc = subprocess.run([sys.executable, "-m", "aedist_ros.bag.reader", "info",
                           str(bag_dir)], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "Count: 30" in proc.stdout and proc.stderr == ""
