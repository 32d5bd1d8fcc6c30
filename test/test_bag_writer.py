"""Tests for aedist_ros.bag.writer: rosbag2 layout, checked with rosbags and mcap_ros2."""

import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore, get_types_from_msg
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension

from aedist_ros.bag import schema
from aedist_ros.bag.errors import BagExistsError, UnknownTopicError, WriterClosedError
from aedist_ros.bag.qos import DURATION_INFINITE, QosProfile, dump_qos_profiles
from aedist_ros.bag.writer import BagWriter

T0 = 1_700_000_000_000_000_000


def make_messages(i):
    """One message of each nested type, every field set (values vary with i)."""
    fma = Float64MultiArray()
    fma.layout.dim = [MultiArrayDimension(label="rows", size=4, stride=8),
                      MultiArrayDimension(label="cols", size=2, stride=2)]
    fma.layout.data_offset = i
    fma.data = [float(i) + k / 8 for k in range(8)]
    joint = JointState()
    joint.header.stamp.sec, joint.header.stamp.nanosec = 10 + i, 500 + i
    joint.header.frame_id = f"base_{i}"
    joint.name = ["hip", "knee"]
    joint.position, joint.velocity, joint.effort = [0.5, -i], [1.0, 2.0], [3.0, 4.5]
    diag = DiagnosticArray()
    diag.header.frame_id = "diag"
    diag.header.stamp.sec = i
    diag.status = [DiagnosticStatus(level=bytes([i % 3]), name=f"node{i}", message="ok",
                                    hardware_id="hw", values=[KeyValue(key="k", value=str(i)),
                                                              KeyValue(key="x", value="y")])]
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 100 + i, 999
    return {
        "/scores": ("std_msgs/msg/Float64MultiArray", fma),
        "/joints": ("sensor_msgs/msg/JointState", joint),
        "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", diag),
        "/value": ("std_msgs/msg/Float64", Float64(data=i * 0.25)),
        "/clock": ("rosgraph_msgs/msg/Clock", clock),
    }


def assert_same(ref, other, path="msg"):
    """Field-by-field equality of an rclpy message and a decoded one."""
    if hasattr(ref, "get_fields_and_field_types"):
        for name in ref.get_fields_and_field_types():
            assert_same(getattr(ref, name), getattr(other, name), f"{path}.{name}")
        return
    if isinstance(ref, bytes) and len(ref) == 1:
        ref = ref[0]
    if isinstance(ref, (list, tuple, np.ndarray)) or type(ref).__name__ == "array":
        ref, other = list(ref), list(other)
        assert len(ref) == len(other), path
        for k, (a, b) in enumerate(zip(ref, other)):
            assert_same(a, b, f"{path}[{k}]")
        return
    if isinstance(other, np.generic):
        other = other.item()
    assert ref == other, path


N_EACH = 20


@pytest.fixture
def bag(tmp_path):
    """A bag with N_EACH messages on each of five topics, small chunks."""
    bag_dir = tmp_path / "run_bag"
    sent = []
    with BagWriter(bag_dir, chunk_size=2048) as writer:
        for topic, (type_name, _) in make_messages(0).items():
            writer.add_topic(topic, type_name, [QosProfile(reliability="best_effort")])
        for i in range(N_EACH):
            for k, (topic, (_, msg)) in enumerate(make_messages(i).items()):
                t = T0 + i * 1_000_000 + k
                writer.write(topic, serialize_message(msg), t, t - 7)
                sent.append((topic, t, msg))
    return bag_dir, sent


def test_layout_and_metadata_yaml(bag):
    bag_dir, sent = bag
    assert sorted(p.name for p in bag_dir.iterdir()) == ["metadata.yaml", "run_bag_0.mcap"]
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time",
                          "message_count", "topics_with_message_count", "compression_format",
                          "compression_mode", "relative_file_paths", "files", "custom_data",
                          "ros_distro"]
    times = [t for _, t, _ in sent]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy" and info["custom_data"] is None
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert info["message_count"] == len(sent)
    assert info["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert info["duration"]["nanoseconds"] == max(times) - min(times)
    assert info["relative_file_paths"] == ["run_bag_0.mcap"]
    assert info["files"] == [{"path": "run_bag_0.mcap",
                              "starting_time": {"nanoseconds_since_epoch": min(times)},
                              "duration": {"nanoseconds": max(times) - min(times)},
                              "message_count": len(sent)}]
    for entry in info["topics_with_message_count"]:
        tm = entry["topic_metadata"]
        assert list(tm) == ["name", "type", "serialization_format", "offered_qos_profiles",
                            "type_description_hash"]
        assert entry["message_count"] == N_EACH
        assert tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == schema.type_hash(tm["type"]) != ""
        assert tm["offered_qos_profiles"] == [QosProfile(reliability="best_effort").to_dict()]


def test_rosbags_reads_every_field(bag):
    bag_dir, sent = bag
    store = get_typestore(Stores.EMPTY)
    with Reader(bag_dir) as reader:
        assert reader.message_count == len(sent)
        assert reader.start_time == min(t for _, t, _ in sent)
        assert reader.end_time == max(t for _, t, _ in sent) + 1
        for conn in reader.connections:
            assert conn.msgcount == N_EACH
            assert conn.digest == schema.type_hash(conn.msgtype)
            assert conn.ext.offered_qos_profiles[0].reliability.name == "BEST_EFFORT"
            assert conn.msgdef.data == schema.msg_definition(conn.msgtype)
            store.register(get_types_from_msg(conn.msgdef.data, conn.msgtype))
        got = [(conn.topic, t, store.deserialize_cdr(raw, conn.msgtype))
               for conn, t, raw in reader.messages()]
    assert len(got) == len(sent)
    by_key = {(topic, t): msg for topic, t, msg in got}
    for topic, t, msg in sent:
        assert_same(msg, by_key[(topic, t)], topic)


def test_mcap_ros2_decodes_every_field(bag):
    bag_dir, sent = bag
    expected = {(topic, t): msg for topic, t, msg in sent}
    count = 0
    with open(bag_dir / "run_bag_0.mcap", "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for schema_, channel, message, decoded in reader.iter_decoded_messages():
            assert message.sequence == 0
            assert message.publish_time == message.log_time - 7
            assert_same(expected[(channel.topic, message.log_time)], decoded, channel.topic)
            count += 1
    assert count == len(sent)


def test_mcap_records(bag):
    bag_dir, sent = bag
    with open(bag_dir / "run_bag_0.mcap", "rb") as handle:
        reader = make_reader(handle)
        header = reader.get_header()
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    assert header.profile == "ros2" and header.library.startswith("aedist_ros.bag")
    assert summary.statistics.message_count == len(sent)
    assert summary.statistics.chunk_count > 1
    for channel in summary.channels.values():
        assert channel.message_encoding == "cdr"
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert channel.metadata["offered_qos_profiles"] == dump_qos_profiles(
            [QosProfile(reliability="best_effort")])
        schema_ = summary.schemas[channel.schema_id]
        assert channel.metadata["topic_type_hash"] == schema.type_hash(schema_.name)
        assert schema_.encoding == "ros2msg"
        assert schema_.data.decode() == schema.msg_definition(schema_.name)
    assert [m.name for m in metadata] == ["rosbag2"]
    assert list(metadata[0].metadata) == ["serialized_metadata"]
    serialized = yaml.safe_load(metadata[0].metadata["serialized_metadata"])
    on_disk = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    assert serialized == on_disk["rosbag2_bagfile_information"]


def test_writer_stats_and_file_paths(tmp_path):
    with BagWriter(tmp_path / "b") as writer:
        writer.add_topic("/v", "std_msgs/Float64", [])
        for t in (30, 10, 20):
            writer.write("/v", serialize_message(Float64(data=1.0)), t)
        stats = writer.topics()["/v"]
        assert writer.message_count == 3
        assert (stats.first_log_time_ns, stats.last_log_time_ns) == (10, 30)
        assert stats.type_name == "std_msgs/msg/Float64"
        assert writer.file_paths == [tmp_path / "b" / "b_0.mcap"]
    assert writer.closed
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["starting_time"]["nanoseconds_since_epoch"] == 10
    assert info["duration"]["nanoseconds"] == 20
    topic = info["topics_with_message_count"][0]["topic_metadata"]
    assert topic["offered_qos_profiles"] == []


def test_overrides_custom_data_and_empty_topic(tmp_path):
    with BagWriter(tmp_path / "b", custom_data={"task": "ant_dir"}) as writer:
        writer.add_topic("/v", "std_msgs/msg/Float64",
                         [QosProfile(durability="transient_local", deadline=DURATION_INFINITE)],
                         type_hash="RIHS01_" + "0" * 64,
                         message_definition="float64 data\n")
        writer.add_topic("/v", "std_msgs/msg/Float64")  # same type again: no-op
        writer.add_topic("/never", "std_msgs/msg/Float64")
        writer.write("/v", serialize_message(Float64(data=2.0)), 5)
    with Reader(tmp_path / "b") as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/v"].digest == "RIHS01_" + "0" * 64
        assert conns["/v"].msgdef.data == "float64 data\n"
        assert conns["/never"].msgcount == 0
        assert reader.storage.metadata.custom == {"task": "ant_dir"}
        assert reader.ros_distro == "jazzy"
        assert [len(raw) for _, _, raw in reader.messages()] == [12]


def test_split_by_size(tmp_path):
    payload = serialize_message(Float64MultiArray(data=[0.5] * 100))
    with BagWriter(tmp_path / "s", chunk_size=4096, max_bag_size=10_000) as writer:
        writer.add_topic("/m", "std_msgs/msg/Float64MultiArray")
        for i in range(120):
            writer.write("/m", payload, 1000 + i)
    names = sorted(p.name for p in (tmp_path / "s").glob("*.mcap"))
    assert len(names) >= 3 and "s_0.mcap" in names and "s_2.mcap" in names
    info = yaml.safe_load((tmp_path / "s" / "metadata.yaml").read_text())
    info = info["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == [f"s_{k}.mcap" for k in range(len(names))]
    assert sum(f["message_count"] for f in info["files"]) == 120 == info["message_count"]
    with Reader(tmp_path / "s") as reader:
        assert [t for _, t, _ in reader.messages()] == list(range(1000, 1120))
    for name in names:  # every split file is a complete MCAP with its own channel
        with open(tmp_path / "s" / name, "rb") as handle:
            summary = make_reader(handle).get_summary()
        assert [c.topic for c in summary.channels.values()] == ["/m"]


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_compression(tmp_path, compression):
    payload = serialize_message(Float64MultiArray(data=[0.0] * 100))
    with BagWriter(tmp_path / "c", compression=compression, chunk_size=8192) as writer:
        writer.add_topic("/m", "std_msgs/msg/Float64MultiArray")
        for i in range(50):
            writer.write("/m", payload, i)
    size = (tmp_path / "c" / "c_0.mcap").stat().st_size
    assert size < 50 * len(payload) / 3
    with Reader(tmp_path / "c") as reader:
        assert [raw for _, _, raw in reader.messages()] == [payload] * 50
    with open(tmp_path / "c" / "c_0.mcap", "rb") as handle:
        chunks = make_reader(handle).get_summary().chunk_indexes
    assert {c.compression for c in chunks} == {compression}


def test_concurrent_writes(tmp_path):
    payloads = {f"/t{k}": serialize_message(Float64(data=float(k))) for k in range(4)}
    with BagWriter(tmp_path / "mt", chunk_size=1024) as writer:
        for topic in payloads:
            writer.add_topic(topic, "std_msgs/msg/Float64")

        def work(topic):
            for i in range(300):
                writer.write(topic, payloads[topic], i)

        threads = [threading.Thread(target=work, args=(t,)) for t in payloads]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    with Reader(tmp_path / "mt") as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == {t: 300 for t in payloads}
        for conn, _, raw in reader.messages():
            assert raw == payloads[conn.topic]


def test_bytes_written_verbatim_even_with_rclpy_slack(tmp_path):
    # rclpy's serializer leaves up to 8 slack bytes after an empty trailing float64[]
    # (Fast CDR sizing); the bag stores the bytes untouched and mcap_ros2 decodes them.
    raw = serialize_message(JointState(name=["a"], position=[1.0]))
    with BagWriter(tmp_path / "q") as writer:
        writer.add_topic("/j", "sensor_msgs/msg/JointState")
        writer.write("/j", bytearray(raw), 1)
        writer.write("/j", memoryview(raw), 2)
    with open(tmp_path / "q" / "q_0.mcap", "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        out = [(m.data, d) for _, _, m, d in reader.iter_decoded_messages()]
    assert [data for data, _ in out] == [raw, raw]
    assert out[0][1].name == ["a"] and list(out[0][1].position) == [1.0]


# ----------------------------------------------------------------------- bad inputs
def test_refuses_existing_non_empty_dir(tmp_path):
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "metadata.yaml").write_text("x")
    with pytest.raises(BagExistsError, match="not empty"):
        BagWriter(tmp_path / "old")
    (tmp_path / "file").write_text("x")
    with pytest.raises(FileExistsError, match="not a directory"):
        BagWriter(tmp_path / "file")
    (tmp_path / "empty").mkdir()
    BagWriter(tmp_path / "empty").close()
    assert (tmp_path / "empty" / "empty_0.mcap").is_file()


def test_unknown_type_is_clear(tmp_path):
    with BagWriter(tmp_path / "b") as writer:
        with pytest.raises(FileNotFoundError, match="nonexistent_pkg/msg/Nope.msg"):
            writer.add_topic("/x", "nonexistent_pkg/msg/Nope")
        with pytest.raises(ValueError, match="<package>/msg/<Type>"):
            writer.add_topic("/x", "NotAType")


@pytest.mark.parametrize("name", ["scores", "/", "/a b", 3])
def test_bad_topic_names(tmp_path, name):
    with BagWriter(tmp_path / "b") as writer:
        with pytest.raises(ValueError, match="topic name"):
            writer.add_topic(name, "std_msgs/msg/Float64")


def test_bad_add_topic_arguments(tmp_path):
    with BagWriter(tmp_path / "b") as writer:
        with pytest.raises(ValueError, match="'cdr'"):
            writer.add_topic("/x", "std_msgs/msg/Float64", [], "json")
        with pytest.raises(TypeError, match="list of QosProfile"):
            writer.add_topic("/x", "std_msgs/msg/Float64", QosProfile())
        with pytest.raises(TypeError, match="QosProfile"):
            writer.add_topic("/x", "std_msgs/msg/Float64", [{"depth": 1}])
        writer.add_topic("/x", "std_msgs/msg/Float64")
        with pytest.raises(ValueError, match="already registered"):
            writer.add_topic("/x", "std_msgs/msg/Float32")
        with pytest.raises(ValueError, match="different definition"):
            writer.add_topic("/y", "std_msgs/msg/Float64", message_definition="float64 x\n")


def test_write_errors(tmp_path):
    writer = BagWriter(tmp_path / "b")
    writer.add_topic("/x", "std_msgs/msg/Float64")
    data = serialize_message(Float64(data=1.0))
    with pytest.raises(UnknownTopicError, match=r"add_topic\(\).*'/x'"):
        writer.write("/y", data, 1)
    with pytest.raises(TypeError, match="bytes"):
        writer.write("/x", Float64(data=1.0), 1)
    with pytest.raises(TypeError, match="bytes"):
        writer.write("/x", "text", 1)
    with pytest.raises(TypeError, match="nanoseconds"):
        writer.write("/x", data, 1.5)
    with pytest.raises(ValueError, match="log_time_ns"):
        writer.write("/x", data, -1)
    with pytest.raises(ValueError, match="publish_time_ns"):
        writer.write("/x", data, 1, 2**64)
    writer.write("/x", data, np.int64(7))
    writer.close()
    writer.close()  # idempotent
    with pytest.raises(WriterClosedError, match="closed"):
        writer.write("/x", data, 2)
    with pytest.raises(WriterClosedError, match="closed"):
        writer.add_topic("/z", "std_msgs/msg/Float64")
    with pytest.raises(WriterClosedError):
        writer.flush()
    with Reader(tmp_path / "b") as reader:
        assert reader.message_count == 1


@pytest.mark.parametrize("kwargs, exc, text", [
    ({"compression": "gzip"}, ValueError, "allowed"),
    ({"chunk_size": 0}, ValueError, "chunk_size"),
    ({"chunk_size": "big"}, TypeError, "chunk_size"),
    ({"max_bag_size": 100}, ValueError, "1024"),
    ({"flush_interval_s": 0}, ValueError, "flush_interval_s"),
    ({"custom_data": {"a": 1}}, TypeError, "custom_data"),
])
def test_bad_constructor_arguments(tmp_path, kwargs, exc, text):
    with pytest.raises(exc, match=text):
        BagWriter(tmp_path / "b", **kwargs)
    assert not (tmp_path / "b").exists()


def test_flush_interval_puts_chunks_on_disk(tmp_path):
    writer = BagWriter(tmp_path / "f", flush_interval_s=1e-9)
    writer.add_topic("/x", "std_msgs/msg/Float64")
    writer.write("/x", serialize_message(Float64(data=1.0)), 1)
    writer.write("/x", serialize_message(Float64(data=2.0)), 2)
    size = Path(writer.file_paths[0]).stat().st_size
    assert size > 200  # header + at least one chunk, before close
    writer.close()


def test_bag_files_get_rosbag2s_mode_0644(tmp_path):
    import os
    import stat
    old = os.umask(0o022)
    try:
        with BagWriter(tmp_path / "b") as w:
            w.add_topic("/x", "std_msgs/msg/String")
    finally:
        os.umask(old)
    for name in ("metadata.yaml", "b_0.mcap"):
        mode = stat.S_IMODE(os.stat(tmp_path / "b" / name).st_mode)
        assert mode == 0o644, (name, oct(mode))
    assert sorted(os.listdir(tmp_path / "b")) == ["b_0.mcap", "metadata.yaml"]


def test_reindexed_metadata_gets_mode_0644(tmp_path):
    import os
    import stat
    from aedist_ros.bag.recover import reindex
    with BagWriter(tmp_path / "b") as w:
        w.add_topic("/x", "std_msgs/msg/String")
        w.write("/x", bytes([0, 1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0]), 1)   # CDR of String('')
    os.unlink(tmp_path / "b" / "metadata.yaml")
    old = os.umask(0o022)
    try:
        reindex(tmp_path / "b")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "b" / "metadata.yaml").st_mode) == 0o644


def test_refuses_links_to_files_and_dangling_links(tmp_path):
    import os
    (tmp_path / "file").write_text("keep")
    os.symlink(tmp_path / "file", tmp_path / "to_file")
    with pytest.raises(BagExistsError, match="not a directory"):
        BagWriter(tmp_path / "to_file")
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    with pytest.raises(BagExistsError, match="link to nothing"):
        BagWriter(tmp_path / "dangling")
    assert not (tmp_path / "nowhere").exists()
    assert (tmp_path / "file").read_text() == "keep"
    (tmp_path / "empty").mkdir()
    os.symlink(tmp_path / "empty", tmp_path / "to_empty")
    BagWriter(tmp_path / "to_empty").close()       # an empty directory, through a link
    assert (tmp_path / "empty" / "empty_0.mcap").is_file()
