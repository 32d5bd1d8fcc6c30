"""recorder_node, replay_bag and watch_scores over real DDS (Fast DDS, isolated domain).

The recorder runs as its own process through its console script; its bags are checked with
independent readers (rosbags, mcap + mcap_ros2).
"""
import os
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import graph_utils as G

from aedist_ros.ros import codec

rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue  # noqa: E402
from rclpy.duration import Duration  # noqa: E402
from rclpy.qos import (  # noqa: E402
    DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from std_msgs.msg import Float64MultiArray, String  # noqa: E402

from aedist_ros.nodes import watch_scores as W  # noqa: E402

RELIABLE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
DEEP_SUB = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE)


def _wire(data: bytes) -> bytes:
    """serialize_message's output padded with zeros to a multiple of 4 bytes, as Fast DDS
    sends it. (Its alignment gaps may hold stale bytes where the wire has zeros, so
    published and recorded messages are compared deserialized; bags replay byte for byte.)"""
    return bytes(data) + b"\0" * (-len(data) % 4)


# -- message factories ------------------------------------------------------------------------
def _f64(i):
    tr = codec.Transition("incline_10", i // 10, i % 10, 0.05 * i, -0.5 * i, i % 10 == 9,
                          np.arange(4.0) + i, np.array([0.1, -0.2]) * i, np.arange(4.0) - i,
                          "meta")
    return codec.to_msg(*codec.encode_transition(tr))


def _str(i):
    return String(data=f"event {i}: {'x' * (i % 7)}")


def _diag(i):
    st = DiagnosticStatus(name=f"task_{i % 3}", message=f"round {i}", hardware_id="test")
    st.level = DiagnosticStatus.OK
    st.values = [KeyValue(key="distance", value=f"{0.1 * i:.3f}"),
                 KeyValue(key="n_samples", value=str(10 * i))]
    arr = DiagnosticArray(status=[st])
    arr.header.stamp.sec, arr.header.stamp.nanosec = 100 + i, 7 * i
    arr.header.frame_id = "scores"
    return arr


TYPES = {"f64": ("std_msgs/msg/Float64MultiArray", Float64MultiArray, _f64),
         "str": ("std_msgs/msg/String", String, _str),
         "diag": ("diagnostic_msgs/msg/DiagnosticArray", DiagnosticArray, _diag)}


def _recorder(bag_dir, tmp_path, *params):
    args = ["--ros-args", "-p", f"output:={bag_dir}", "-p", "discovery_period_s:=0.1"]
    for p in params:
        args += ["-p", p]
    return G.spawn("recorder_node", *args, log_dir=str(tmp_path))


def _publish_all(node, prefix, n, pubs=None, wait_recorder=True, timeout=15.0):
    """Publish ``n`` messages of each type on ``<prefix>/<kind>``; returns {topic: [msg]}."""
    pubs = pubs or {kind: node.create_publisher(cls, f"{prefix}/{kind}", RELIABLE)
                    for kind, (_, cls, _) in TYPES.items()}
    if wait_recorder:
        for p in pubs.values():
            G.wait_for_subscribers(p, 1, timeout)
    sent = {p.topic_name: [] for p in pubs.values()}
    for i in range(n):
        for kind, p in pubs.items():
            msg = TYPES[kind][2](i)
            p.publish(msg)
            sent[p.topic_name].append(msg)
    for p in pubs.values():
        assert p.wait_for_all_acked(Duration(seconds=10)), f"{p.topic_name} not acknowledged"
    return sent


def _rosbags_raw(path):
    from rosbags.rosbag2 import Reader

    got = {}
    with Reader(path) as reader:
        for conn, _t, raw in reader.messages():
            got.setdefault(conn.topic, []).append(bytes(raw))
    return got


# -- recorder -----------------------------------------------------------------------------------
def test_recorder_records_every_message_readable_by_independent_readers(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "bag"
    prefix = "/rec_t1"
    n = 60
    latched_msg = String(data="published before the recorder started")
    with G.ros_graph() as g:
        node = g.node("pub_t1")
        latched = node.create_publisher(String, f"{prefix}/latched", LATCHED)
        latched.publish(latched_msg)
        rec = _recorder(bag, tmp_path)
        try:
            G.wait_for_subscribers(latched, 1, 15)
            sent = _publish_all(node, prefix, n)
            assert rec.poll() is None, rec.output()
            rc = rec.stop(timeout=15)
        finally:
            rec.stop()
    assert rc == 0, rec.output()
    assert (bag / "metadata.yaml").is_file() and (bag / "bag_0.mcap").is_file()

    # rosbags: raw bytes, exactly what was published, in order
    raw = _rosbags_raw(bag)
    assert set(raw) == set(sent) | {f"{prefix}/latched"}, rec.output()
    # transient_local: the recorder asked for the sample published before it existed
    assert [deserialize_message(r, String) for r in raw[f"{prefix}/latched"]] == [latched_msg]
    for topic in sent:
        cls = TYPES[topic.rsplit("/", 1)[1]][1]
        assert len(raw[topic]) == len(sent[topic]), topic
        assert [deserialize_message(r, cls) for r in raw[topic]] == sent[topic], topic
        assert [len(r) for r in raw[topic]] == \
            [len(_wire(serialize_message(m))) for m in sent[topic]]

    # rosbags AnyReader deserialising with the types built from the bag's schemas
    with AnyReader([bag]) as reader:
        decoded = {}
        for conn, _t, data in reader.messages():
            decoded.setdefault(conn.topic, []).append(reader.deserialize(data, conn.msgtype))
    tr = [codec.decode_transition(m) for m in decoded[f"{prefix}/f64"]]
    assert [t.step for t in tr] == [i % 10 for i in range(n)]
    np.testing.assert_array_equal(tr[7].s, np.arange(4.0) + 7)
    assert [m.data for m in decoded[f"{prefix}/str"]] == [_str(i).data for i in range(n)]
    d = decoded[f"{prefix}/diag"][5]
    assert d.status[0].name == "task_2" and d.status[0].values[1].value == "50"
    assert (d.header.stamp.sec, d.header.stamp.nanosec) == (105, 35)

    # mcap + mcap_ros2 decoding the same file
    with open(bag / "bag_0.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        by_topic = {}
        for _schema, channel, message, obj in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append((message, obj))
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
    expected = {**{t: n for t in sent}, f"{prefix}/latched": 1}
    assert {t: len(v) for t, v in by_topic.items()} == expected
    assert [o.data for _m, o in by_topic[f"{prefix}/str"]] == [_str(i).data for i in range(n)]
    assert [bytes(m.data) for m, _o in by_topic[f"{prefix}/f64"]] == raw[f"{prefix}/f64"]
    for topic, items in by_topic.items():
        logs = [m.log_time for m, _o in items]
        assert all(m.publish_time <= m.log_time for m, _o in items)  # sender's timestamp
        assert logs == sorted(logs)

    # metadata.yaml: counts, types and the publishers' QoS
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["message_count"] == 3 * n + 1
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert topics[f"{prefix}/diag"]["topic_metadata"]["type"] == TYPES["diag"][0]
    qos = topics[f"{prefix}/str"]["topic_metadata"]["offered_qos_profiles"]
    assert len(qos) == 1 and qos[0]["reliability"] == "reliable" \
        and qos[0]["durability"] == "volatile"
    qos = topics[f"{prefix}/latched"]["topic_metadata"]["offered_qos_profiles"]
    assert qos[0]["durability"] == "transient_local"
    assert f"{3 * n + 1} messages on 4 topics" in rec.stderr()


def test_recorder_sigkill_leaves_a_recoverable_bag(tmp_path):
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader, make_reader
    from rosbags.rosbag2 import Reader

    bag = tmp_path / "bag"
    topic = "/rec_t2/str"
    rec = _recorder(bag, tmp_path)
    sent = []
    try:
        with G.ros_graph() as g:
            pub = g.node("pub_t2").create_publisher(String, topic, RELIABLE)
            G.wait_for_subscribers(pub, 1, 15)
            t_end = time.monotonic() + 2.5   # > 2 flush periods: chunks reach the disk
            i = 0
            while time.monotonic() < t_end:
                msg = _str(i)
                pub.publish(msg)
                sent.append(msg)
                i += 1
                time.sleep(0.005)
            time.sleep(1.3)                  # one more flush period after the last message
            assert rec.poll() is None, rec.output()
            assert rec.kill() == -9
    finally:
        rec.stop()
    mcap_file = bag / "bag_0.mcap"
    assert mcap_file.is_file() and not (bag / "metadata.yaml").exists()

    # mcap's streaming reader still gets the completed chunks of the unfinished file (it
    # ends at a record boundary, without summary and footer: EndOfFile at the end)
    got = []
    with open(mcap_file, "rb") as f:
        try:
            for _s, _c, m in NonSeekingReader(f).iter_messages(log_time_order=False):
                got.append(bytes(m.data))
        except EndOfFile:
            pass
    assert len(got) >= len(sent) // 2, (len(got), len(sent))
    assert [deserialize_message(r, String) for r in got] == sent[:len(got)]

    out = G.run_exe("reindex_bag", str(bag))
    assert out.returncode == 0, out.stdout + out.stderr
    assert (bag / "metadata.yaml").is_file()
    with Reader(bag) as reader:
        assert reader.message_count == len(got)
        recovered = [bytes(raw) for _c, _t, raw in reader.messages()]
    assert recovered == got
    with open(mcap_file, "rb") as f:      # finished in place: the seeking reader works now
        assert sum(1 for _ in make_reader(f).iter_messages()) == len(got)


@pytest.mark.parametrize("param, why", [
    ("output:={existing}", "not empty"),
    ("output:={existing}/keep.txt", "not a directory"),
    ("topics:=['bad topic!']", "not a valid topic name"),
    ("discovery_period_s:=-1.0", "discovery_period_s"),
])
def test_recorder_invalid_params_exit_2_before_recording(tmp_path, param, why):
    existing = tmp_path / "old_bag"
    existing.mkdir()
    (existing / "keep.txt").write_text("x")
    fresh = tmp_path / "fresh"
    args = ["--ros-args", "-p", f"output:={fresh}", "-p", param.format(existing=existing)]
    out = G.run_exe("recorder_node", *args, timeout=20)
    assert out.returncode == 2, out.stdout + out.stderr
    text = out.stdout + out.stderr
    assert "invalid configuration" in text and why in text, text
    assert "Traceback" not in text, text
    assert sorted(os.listdir(existing)) == ["keep.txt"]
    assert (existing / "keep.txt").read_text() == "x"
    if "existing" not in param:
        assert not fresh.exists()


# -- replay -------------------------------------------------------------------------------------
def _write_bag(path, n, span_s=0.5):
    """A bag written by the bag core: n messages per type, log times spread over span_s."""
    from aedist_ros.bag.qos import QosProfile
    from aedist_ros.bag.writer import BagWriter

    sent = {}
    t0 = time.time_ns()
    with BagWriter(path) as w:
        for kind, (type_name, _cls, _make) in TYPES.items():
            w.add_topic(f"/replay/{kind}", type_name, [QosProfile(depth=100)])
        for i in range(n):
            for kind, (_tn, _cls, make) in TYPES.items():
                data = _wire(serialize_message(make(i)))
                w.write(f"/replay/{kind}", data, t0 + int(i * span_s * 1e9 / max(n - 1, 1)))
                sent.setdefault(f"/replay/{kind}", []).append(data)
    return sent


def _subscribe_raw(node, topics):
    got = {t: [] for t in topics}
    stamps = {t: [] for t in topics}
    for topic in topics:
        kind = topic.rsplit("/", 1)[1]

        def cb(data, topic=topic):
            got[topic].append(bytes(data))
            stamps[topic].append(time.monotonic())
        node.create_subscription(TYPES[kind][1], topic, cb, DEEP_SUB, raw=True)
    return got, stamps


def _replay_and_receive(tmp_path, bag, sent, *flags, timeout=20.0):
    with G.ros_graph() as g:
        got, stamps = _subscribe_raw(g.node("replay_sink"), list(sent))
        proc = G.spawn("replay_bag", str(bag), *flags, "--wait-subscribers", "1",
                       log_dir=str(tmp_path))
        try:
            rc = proc.wait(timeout)
        finally:
            proc.stop()
        assert rc == 0, proc.output()
        G.wait_for(lambda: all(len(got[t]) >= len(sent[t]) for t in sent), 10,
                   what=f"replayed messages ({ {t: len(v) for t, v in got.items()} })")
        time.sleep(0.1)
    return got, stamps, proc


def test_replay_fast_delivers_every_message_byte_identical(tmp_path):
    bag = tmp_path / "bag"
    sent = _write_bag(bag, 300)
    got, _stamps, proc = _replay_and_receive(tmp_path, bag, sent, "--fast")
    for topic in sent:
        assert got[topic] == sent[topic], topic
    assert "published 900 messages on 3 topics" in proc.stderr()


def test_replay_keeps_recorded_timing_scaled_by_rate(tmp_path):
    bag = tmp_path / "bag"
    sent = _write_bag(bag, 21, span_s=1.0)
    sent = {"/replay/str": sent["/replay/str"]}
    got, stamps, _proc = _replay_and_receive(tmp_path, bag, sent, "--rate", "2.0",
                                             "--topics", "/replay/str")
    assert got["/replay/str"] == sent["/replay/str"]
    span = stamps["/replay/str"][-1] - stamps["/replay/str"][0]
    assert 0.35 < span < 1.2, span   # 1.0 s recorded at rate 2 -> 0.5 s


def test_replay_plays_a_truncated_bag_and_reports_the_damage(tmp_path):
    from aedist_ros.bag.reader import open_bag
    from aedist_ros.bag.writer import BagWriter

    bag = tmp_path / "bag"
    sent = _write_bag(bag, 400)
    # a small-chunk copy of the bag, cut in the middle of the file (a crash mid-write)
    cut = tmp_path / "cut"
    with BagWriter(cut, chunk_size=4096) as w:
        from aedist_ros.bag.qos import QosProfile
        for topic in sent:
            w.add_topic(topic, TYPES[topic.rsplit("/", 1)[1]][0], [QosProfile()])
        for rec in open_bag(bag).records():
            w.write(rec.topic, rec.data, rec.log_time_ns)
    f = cut / "cut_0.mcap"
    data = f.read_bytes()
    f.write_bytes(data[:len(data) // 2 + 1234])
    os.remove(cut / "metadata.yaml")
    readable = {}
    for rec in open_bag(cut).records():
        readable.setdefault(rec.topic, []).append(rec.data)
    assert 0 < sum(map(len, readable.values())) < sum(map(len, sent.values()))
    got, _stamps, proc = _replay_and_receive(tmp_path, cut, readable, "--fast")
    for topic in readable:
        assert got[topic] == readable[topic] == sent[topic][:len(readable[topic])]
    err = proc.stderr()
    assert "damaged" in err and "cut-off" in err, err


def test_replay_missing_or_unreadable_bag_exits_2(tmp_path):
    out = G.run_exe("replay_bag", str(tmp_path / "nope"))
    assert out.returncode == 2 and "no bag at" in out.stderr, out.stderr
    (tmp_path / "junk.txt").write_text("not a bag")
    out = G.run_exe("replay_bag", str(tmp_path / "junk.txt"))
    assert out.returncode == 2 and "not an .mcap" in out.stderr, out.stderr
    out = G.run_exe("replay_bag", str(tmp_path), "--rate", "0")
    assert out.returncode == 2 and "--rate" in out.stderr, out.stderr


def test_record_then_replay_round_trip(tmp_path):
    """A bag recorded by recorder_node replays byte-identical into a live subscriber."""
    bag = tmp_path / "bag"
    rec = _recorder(bag, tmp_path)
    try:
        with G.ros_graph() as g:
            published = _publish_all(g.node("pub_t9"), "/replay", 40)
            rc = rec.stop(timeout=15)
    finally:
        rec.stop()
    assert rc == 0, rec.output()
    recorded = _rosbags_raw(bag)
    assert {t: len(v) for t, v in recorded.items()} == {t: 40 for t in published}
    got, _stamps, _proc = _replay_and_receive(tmp_path, bag, recorded, "--fast")
    assert got == recorded


# -- watch_scores -------------------------------------------------------------------------------
def _scores_msg(tasks):
    arr = DiagnosticArray()
    for task, dist, n, status in tasks:
        st = DiagnosticStatus(name=task, message="")
        st.values = [KeyValue(key="distance", value=str(dist)),
                     KeyValue(key="n_samples", value=str(n)),
                     KeyValue(key="source", value="incline_00"),
                     KeyValue(key="metric", value="ae"),
                     KeyValue(key="status", value=status)]
        arr.status.append(st)
    return arr


def test_watch_scores_table_formatting():
    msg = _scores_msg([("incline_30", 0.123456789, 640, "ok"),
                       ("incline_10", float("nan"), 12, "insufficient_data")])
    entries = W.entries_from_msg(msg, now=100.0)
    entries[0].updated = 97.5
    text = W.format_table(entries, now=100.0, title="scores")
    lines = text.splitlines()
    assert lines[0] == "scores"
    assert lines[1].split() == list(W.COLUMNS)
    assert set(lines[2]) <= {"-", " "}
    rows = [ln.split() for ln in lines[3:]]
    assert rows == [["incline_10", "nan", "12", "insufficient_data", "incline_00", "ae", "0.0"],
                    ["incline_30", "0.123457", "640", "ok", "incline_00", "ae", "2.5"]]
    assert len({len(ln) for ln in lines[1:3]}) == 1   # header and rule aligned
    # numbers right-aligned: the distance column ends at the same place in every row
    col_end = lines[1].index("distance") + len("distance")
    assert all(ln[col_end - 1] != " " for ln in lines[3:])
    # missing keys fall back to '-' and the status message / level name
    st = DiagnosticStatus(name="t", message="", level=DiagnosticStatus.WARN)
    row = W.table_rows(W.entries_from_msg(DiagnosticArray(status=[st]), 5.0), 5.0)[0]
    assert row == ("t", "-", "-", "WARN", "-", "-", "0.0")
    assert "(no tasks" in W.format_table({}, 0.0)


def test_watch_scores_once_prints_the_latched_table(tmp_path):
    topic = "/watch_t1/scores"
    with G.ros_graph() as g:
        pub = g.node("scores_pub").create_publisher(DiagnosticArray, topic, LATCHED)
        pub.publish(_scores_msg([("incline_20", 0.5, 100, "ok"), ("incline_00", 0.0, 90, "ok")]))
        out = G.run_exe("watch_scores", "--once", "--timeout", "15", "--topic", topic,
                        timeout=30)
    assert out.returncode == 0, out.stdout + out.stderr
    rows = [ln.split() for ln in out.stdout.splitlines() if ln.startswith("incline_")]
    assert [r[:4] for r in rows] == [["incline_00", "0", "90", "ok"],
                                     ["incline_20", "0.5", "100", "ok"]]


def test_watch_scores_timeout_exits_1(tmp_path):
    out = G.run_exe("watch_scores", "--once", "--timeout", "0.5", "--topic", "/watch_t2/none",
                    timeout=30)
    assert out.returncode == 1 and "no scores" in out.stderr, out.stdout + out.stderr
    out = G.run_exe("watch_scores", "--period", "0", timeout=30)
    assert out.returncode == 2 and "--period" in out.stderr


def test_graph_utils_domain_is_isolated():
    assert 1 <= G.DOMAIN_ID <= 101
    env = G.ros_env()
    assert env["ROS_DOMAIN_ID"] == str(G.DOMAIN_ID)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["RMW_IMPLEMENTATION"] == "rmw_fastrtps_cpp"
    lock = Path(G._LOCK_DIR) / f"{G.DOMAIN_ID}.lock"
    assert lock.is_file()


def test_replay_and_recorder_resolve_message_types_only_from_the_allow_list(tmp_path):
    """A crafted bag naming ``unittest/__main__/Evil`` is skipped with a warning (nothing
    imported, unittest's main never runs); the allowed topic is still played."""
    from mcap.writer import Writer
    from aedist_ros.nodes.recorder_node import message_class

    path = tmp_path / "evil.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start(profile="ros2", library="test")
        for k, (topic, type_name) in enumerate((("/evil", "unittest/__main__/Evil"),
                                                ("/ok", "std_msgs/msg/String"),
                                                ("/os", "os/msg/System"))):
            sid = w.register_schema(type_name, "ros2msg", b"string data")
            cid = w.register_channel(topic, "cdr", sid)
            w.add_message(cid, log_time=1000 + k, publish_time=1000 + k, sequence=0,
                          data=serialize_message(String(data=f"hello {k}")))
        w.finish()
    proc = G.spawn("replay_bag", str(path), "--fast", log_dir=str(tmp_path))
    rc = proc.wait(60)
    out = proc.output()
    assert rc == 0, out
    assert "not replaying /evil: type 'unittest/__main__/Evil'" in out
    assert "not of the form '<pkg>/msg/<Name>'" in out
    assert "not replaying /os" in out and "not an interface package" in out
    assert "/ok: 1" in out and "Ran 0 tests" not in out
    with pytest.raises(ValueError, match="not an interface package"):
        message_class("rcl_interfaces/msg/Log")
    assert message_class("std_msgs/msg/String") is String
