"""Benchmark: BagWriter against rosbags' own rosbag2 MCAP writer (throughput, crash safety).

rosbags (``rosbags.rosbag2.Writer``, version 9, storage ``mcap``) is the installed library
that writes rosbag2 bags without ROS; this measures whether BagWriter still earns its place.

* Throughput: both write the same serialized ``std_msgs/msg/Float64MultiArray`` payloads
  (100 doubles, CDR from rclpy) to one topic; rounds alternate; the best time of each counts.
  ``ratio`` = BagWriter messages/s over rosbags messages/s.
* Crash safety: a child process writes ``--crash-messages`` messages with each writer, says
  so on its stdout and waits; the parent SIGKILLs it, then counts the messages that can be
  read back: with rosbags' Reader as is, with the project's tolerant reader, and with
  rosbags' Reader after ``reindex_bag`` rebuilt ``metadata.yaml``.

Prints one JSON object. Usage: ``.venv/bin/python benchmarks/bench_bag_rosbags.py
[--messages N] [--rounds R] [--crash-messages N]``
"""

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_bag import payloads  # noqa: E402  (the same payloads as bench_bag.py)
from benchlib import add_out_argument, emit, machine  # noqa: E402

from aedist_ros.bag.qos import QosProfile  # noqa: E402
from aedist_ros.bag.schema import msg_definition, type_hash  # noqa: E402
from aedist_ros.bag.writer import BagWriter  # noqa: E402

TYPE = "std_msgs/msg/Float64MultiArray"
TOPIC = "/aedist/transition"


def open_rosbags(bag_dir):
    """A rosbags writer with the same topic, schema text and type hash as BagWriter's."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    writer = Writer(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    conn = writer.add_connection(TOPIC, TYPE, msgdef=msg_definition(TYPE),
                                 rihs01=type_hash(TYPE))
    return writer, conn


def run_rosbags(bag_dir, messages):
    start = time.perf_counter()
    writer, conn = open_rosbags(bag_dir)
    for i, data in enumerate(messages):
        writer.write(conn, 1000 + i, data)
    writer.close()
    return time.perf_counter() - start


def run_bag(bag_dir, messages):
    start = time.perf_counter()
    with BagWriter(bag_dir) as writer:
        writer.add_topic(TOPIC, TYPE, [QosProfile()])
        for i, data in enumerate(messages):
            writer.write(TOPIC, data, 1000 + i)
    return time.perf_counter() - start


def child(kind, bag_dir, count):
    """Write ``count`` messages, report, then wait to be killed (never closes the bag)."""
    messages = payloads(count)
    if kind == "rosbags":
        writer, conn = open_rosbags(bag_dir)
        for i, data in enumerate(messages):
            writer.write(conn, 1000 + i, data)
    else:
        writer = BagWriter(bag_dir)
        writer.add_topic(TOPIC, TYPE, [QosProfile()])
        for i, data in enumerate(messages):
            writer.write(TOPIC, data, 1000 + i)
    print("written", flush=True)
    time.sleep(600)


def count_rosbags(bag_dir):
    from rosbags.rosbag2 import Reader

    try:
        with Reader(bag_dir) as reader:
            return sum(1 for _ in reader.messages())
    except Exception as exc:  # noqa: BLE001 - the failure is the measurement
        return f"unreadable: {type(exc).__name__}"


def count_tolerant(bag_dir):
    from aedist_ros.bag.reader import open_bag

    try:
        return sum(1 for _ in open_bag(bag_dir).records())
    except Exception as exc:  # noqa: BLE001
        return f"unreadable: {type(exc).__name__}"


def crash(kind, root, count):
    bag_dir = root / f"crash_{kind}"
    proc = subprocess.Popen([sys.executable, __file__, "--child", kind, str(bag_dir),
                             str(count)], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline().strip()
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    if line != "written":
        return {"error": f"child said {line!r}"}
    out = {"written": count, "metadata_yaml_present": (bag_dir / "metadata.yaml").exists(),
           "rosbags_reader": count_rosbags(bag_dir), "tolerant_reader": count_tolerant(bag_dir)}
    res = subprocess.run([sys.executable, "-m", "aedist_ros.bag.recover", str(bag_dir)],
                         capture_output=True, text=True, timeout=300)
    out["reindex_exit"] = res.returncode
    out["rosbags_reader_after_reindex"] = count_rosbags(bag_dir)
    return out


def main():
    """Run the benchmark and print one JSON object."""
    if len(sys.argv) == 5 and sys.argv[1] == "--child":
        child(sys.argv[2], Path(sys.argv[3]), int(sys.argv[4]))
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=40_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--crash-messages", type=int, default=5_000)
    add_out_argument(parser)
    args = parser.parse_args()
    messages = payloads(args.messages)
    host = machine()   # the load before the rounds
    total_mb = sum(len(m) for m in messages) / 1e6
    times = {"rosbags": [], "bag_writer": []}
    root = Path(tempfile.mkdtemp(prefix="bench_bag_rosbags_"))
    try:
        for k in range(args.rounds):
            times["rosbags"].append(run_rosbags(root / f"rb_{k}", messages))
            times["bag_writer"].append(run_bag(root / f"bw_{k}", messages))
        crashes = {kind: crash(kind, root, args.crash_messages)
                   for kind in ("rosbags", "bag_writer")}
    finally:
        shutil.rmtree(root, ignore_errors=True)
    best = {k: min(v) for k, v in times.items()}
    result = {
        "benchmark": "bag_writer_vs_rosbags_writer",
        "messages": args.messages, "payload_bytes": len(messages[0]), "rounds": args.rounds,
        "machine": host,
        "throughput": {k: {"seconds": round(t, 4), "MB_per_s": round(total_mb / t, 1),
                           "messages_per_s": round(args.messages / t)}
                       for k, t in best.items()},
        "ratio": round(best["rosbags"] / best["bag_writer"], 3),
        "crash_after_sigkill": crashes,
    }
    emit(result, args.out)


if __name__ == "__main__":
    main()
