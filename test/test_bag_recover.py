"""Crash safety: SIGKILL mid-recording, reading the unfinished file, reindex + repair."""

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from std_msgs.msg import Float64MultiArray

from aedist_ros.bag.errors import BagReadError
from aedist_ros.bag.reader import open_bag
from aedist_ros.bag.recover import main, reindex
from aedist_ros.bag.writer import BagWriter

REPO = Path(__file__).resolve().parents[1]
CHILD = """
import sys, time
from aedist_ros.bag.writer import BagWriter
from aedist_ros.bag.qos import QosProfile
bag_dir, count, flush = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "flush"
writer = BagWriter(bag_dir, chunk_size=4096)
writer.add_topic("/m", "std_msgs/msg/Float64MultiArray", [QosProfile()])
writer.add_topic("/idle", "std_msgs/msg/Float64")
for i in range(count):
    data = bytes.fromhex(sys.argv[4]) + i.to_bytes(8, "little")
    writer.write("/m", data, 1000 + i)
if flush:
    writer.flush()
print("ready", flush=True)
time.sleep(120)
"""


def payload_prefix():
    # A Float64MultiArray whose last double is filled in per message (bytes 8 after prefix).
    raw = serialize_message(Float64MultiArray(data=[0.25] * 40 + [0.0]))
    return raw[:-8]


def killed_recording(bag_dir, count, flush):
    prefix = payload_prefix()
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(bag_dir), str(count),
                             "flush" if flush else "no", prefix.hex()],
                            cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return prefix


def test_sigkill_then_read_and_reindex(tmp_path):
    bag_dir = tmp_path / "killed"
    count = 400
    prefix = killed_recording(bag_dir, count, flush=False)
    mcap_path = bag_dir / "killed_0.mcap"
    assert not (bag_dir / "metadata.yaml").exists()

    # mcap's own reader streams the completed chunks of the unfinished file.
    streamed = []
    with open(mcap_path, "rb") as handle:
        reader = NonSeekingReader(handle, decoder_factories=[DecoderFactory()])
        with pytest.raises(EndOfFile):
            for _, _, message, decoded in reader.iter_decoded_messages(log_time_order=False):
                streamed.append((message.log_time, decoded.data[-1]))
    # Completed chunks are on disk: only the chunk in progress (< 4 KiB) is lost.
    per_chunk = 4096 // (len(prefix) + 8 + 31) + 1
    assert count - per_chunk <= len(streamed) <= count
    assert streamed == [(1000 + i, _as_double(i)) for i in range(len(streamed))]

    bag = open_bag(bag_dir)
    got = [(m.log_time_ns, m.data) for m in bag]
    assert len(got) == len(streamed)
    assert got[5] == (1005, prefix + (5).to_bytes(8, "little"))
    assert bag.report.unfinished_files == ["killed_0.mcap"]
    assert bag.report.messages_skipped == 0 and not bag.report.truncated

    report = reindex(bag_dir)
    assert report.messages_recovered == len(streamed)
    assert report.repaired_files == ["killed_0.mcap"] and not report.truncated

    with Reader(bag_dir) as rosbags_reader:  # strict metadata.yaml + needs a footer
        assert rosbags_reader.message_count == len(streamed)
        conns = {c.topic: c.msgcount for c in rosbags_reader.connections}
        assert conns == {"/m": len(streamed), "/idle": 0}
        times = [t for _, t, _ in rosbags_reader.messages()]
    assert times == [1000 + i for i in range(len(streamed))]
    with open(mcap_path, "rb") as handle:
        reader = make_reader(handle)
        assert reader.get_summary().statistics.message_count == len(streamed)
        assert [m.name for m in reader.iter_metadata()] == ["rosbag2"]
    assert open_bag(bag_dir).info()["files"][0]["finished"]
    again = reindex(bag_dir)  # idempotent on a finished bag
    assert again.repaired_files == [] and again.messages_recovered == len(streamed)


def _as_double(i):
    import struct

    return struct.unpack("<d", i.to_bytes(8, "little"))[0]


def test_sigkill_after_flush_loses_nothing(tmp_path):
    bag_dir = tmp_path / "flushed"
    killed_recording(bag_dir, 37, flush=True)
    report = reindex(bag_dir)
    assert report.messages_recovered == 37
    meta = yaml.safe_load((bag_dir / "metadata.yaml").read_text())
    info = meta["rosbag2_bagfile_information"]
    assert info["message_count"] == 37 and info["duration"]["nanoseconds"] == 36
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/m"]["topic_metadata"]["offered_qos_profiles"][0]["history"] == "keep_last"
    assert topics["/m"]["topic_metadata"]["type_description_hash"].startswith("RIHS01_")
    with Reader(bag_dir) as reader:
        assert sum(1 for _ in reader.messages()) == 37


def write_bag(bag_dir, count=200, chunk_size=2048):
    payload = serialize_message(Float64MultiArray(data=[1.5] * 30))
    with BagWriter(bag_dir, chunk_size=chunk_size) as writer:
        writer.add_topic("/m", "std_msgs/msg/Float64MultiArray")
        for i in range(count):
            writer.write("/m", payload, 10 + i)
    return bag_dir / f"{bag_dir.name}_0.mcap", payload


def chunk_offsets(path):
    with open(path, "rb") as handle:
        return make_reader(handle).get_summary().chunk_indexes


def test_truncated_mid_record_report_and_repair(tmp_path):
    path, payload = write_bag(tmp_path / "cut")
    chunks = chunk_offsets(path)
    last = chunks[-1]
    cut_at = last.chunk_start_offset + last.chunk_length // 2
    with open(path, "r+b") as handle:
        handle.truncate(cut_at)
    (tmp_path / "cut" / "metadata.yaml").unlink()

    bag = open_bag(tmp_path / "cut")
    readable = sum(1 for _ in bag)
    assert 0 < readable < 200
    assert bag.report.truncated and bag.report.unfinished_files == ["cut_0.mcap"]
    assert any("cut short" in e for e in bag.report.errors)

    report = reindex(tmp_path / "cut")
    assert report.truncated and report.messages_recovered == readable
    assert report.files[0].bytes_dropped == cut_at - last.chunk_start_offset
    with Reader(tmp_path / "cut") as reader:
        assert [raw for _, _, raw in reader.messages()] == [payload] * readable
    fresh = open_bag(tmp_path / "cut")
    assert sum(1 for _ in fresh) == readable and fresh.report.ok


def test_lost_message_indexes_are_rebuilt(tmp_path):
    path, _ = write_bag(tmp_path / "mi")
    last = chunk_offsets(path)[-1]
    with open(path, "r+b") as handle:  # killed between writing a chunk and its indexes
        handle.truncate(last.chunk_start_offset + last.chunk_length + 5)
    report = reindex(tmp_path / "mi")
    assert report.messages_recovered == 200
    with Reader(tmp_path / "mi") as reader:
        assert sum(1 for _ in reader.messages()) == 200
    assert chunk_offsets(path)[-1].message_index_length > 0


def test_corrupt_chunk_is_skipped_and_counted(tmp_path):
    path, _ = write_bag(tmp_path / "bad")
    chunks = chunk_offsets(path)
    victim = chunks[1]
    data = bytearray(path.read_bytes())
    middle = victim.chunk_start_offset + victim.chunk_length // 2
    data[middle:middle + 16] = b"\xff" * 16
    path.write_bytes(bytes(data))
    bag = open_bag(tmp_path / "bad")
    read = sum(1 for _ in bag)
    report = bag.report
    assert read + report.messages_skipped == 200 and report.messages_skipped > 0
    assert any("CRC" in e for e in report.errors) and not report.truncated


def test_cli(tmp_path, capsys):
    path, _ = write_bag(tmp_path / "cli", count=20)
    with open(path, "r+b") as handle:
        handle.truncate(path.stat().st_size - 50)
    assert main([str(tmp_path / "cli"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["messages_recovered"] == 20 and out["repaired_files"] == ["cli_0.mcap"]
    assert main([str(tmp_path / "cli")]) == 0
    assert "20 messages recovered" in capsys.readouterr().out
    proc = subprocess.run([sys.executable, "-m", "aedist_ros.bag.recover",
                           str(tmp_path / "nowhere")], cwd=REPO, capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "no bag directory" in proc.stderr


def test_no_repair_leaves_files_untouched(tmp_path):
    path, _ = write_bag(tmp_path / "keep", count=50)
    with open(path, "r+b") as handle:
        handle.truncate(path.stat().st_size - 50)
    before = path.read_bytes()
    report = reindex(tmp_path / "keep", repair=False)
    assert report.repaired_files == [] and path.read_bytes() == before
    assert report.messages_recovered == 50
    assert (tmp_path / "keep" / "metadata.yaml").is_file()


def test_bad_inputs(tmp_path):
    with pytest.raises(FileNotFoundError, match="no bag directory"):
        reindex(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagReadError, match="no .mcap"):
        reindex(tmp_path / "empty")
    (tmp_path / "f.mcap").write_bytes(b"x")
    with pytest.raises(BagReadError, match="not a directory"):
        reindex(tmp_path / "f.mcap")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "junk_0.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(BagReadError, match="nothing to recover.*bad magic"):
        reindex(tmp_path / "junk")
    assert (tmp_path / "junk" / "junk_0.mcap").read_bytes() == b"not an mcap at all"
    assert sorted(p.name for p in (tmp_path / "junk").iterdir()) == ["junk_0.mcap"]
