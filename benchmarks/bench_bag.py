"""Benchmark: BagWriter throughput against the raw ``mcap.writer.Writer`` (same process).

Both write the same serialized ``std_msgs/msg/Float64MultiArray`` payloads (100 doubles,
from rclpy's serializer) with the same chunk size and no compression, to a temporary
directory. Rounds alternate between the two writers; the best time of each is used.
Prints one JSON object: MB/s and messages/s of both, and ``ratio`` = BagWriter messages/s
over raw messages/s (goal >= 0.7).

Usage: ``.venv/bin/python benchmarks/bench_bag.py [--messages N] [--rounds R] [--out FILE]``
"""

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchlib import add_out_argument, emit, machine  # noqa: E402
from mcap.writer import CompressionType, Writer  # noqa: E402

from aedist_ros.bag.qos import QosProfile, dump_qos_profiles  # noqa: E402
from aedist_ros.bag.schema import msg_definition, type_hash  # noqa: E402
from aedist_ros.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter  # noqa: E402

TYPE = "std_msgs/msg/Float64MultiArray"
TOPIC = "/aedist/scores"


def payloads(count):
    """Distinct serialized Float64MultiArray messages of 100 doubles (CDR via rclpy)."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64MultiArray

    base = [serialize_message(Float64MultiArray(data=[float(i + k) for k in range(100)]))
            for i in range(64)]
    return [base[i % len(base)] for i in range(count)]


def run_raw(path, messages, chunk_size):
    """The baseline: mcap's Writer with the same schema, channel metadata and chunks."""
    start = time.perf_counter()
    with open(path, "wb") as handle:
        writer = Writer(handle, chunk_size=chunk_size, compression=CompressionType.NONE)
        writer.start(profile="ros2", library="bench")
        schema_id = writer.register_schema(TYPE, "ros2msg", msg_definition(TYPE).encode())
        channel_id = writer.register_channel(TOPIC, "cdr", schema_id, {
            "offered_qos_profiles": dump_qos_profiles([QosProfile()]),
            "topic_type_hash": type_hash(TYPE)})
        for i, data in enumerate(messages):
            writer.add_message(channel_id, 1000 + i, data, 1000 + i)
        writer.finish()
    return time.perf_counter() - start


def run_bag(bag_dir, messages, chunk_size):
    """BagWriter: add_topic + write per message + close (summary, metadata.yaml)."""
    start = time.perf_counter()
    with BagWriter(bag_dir, chunk_size=chunk_size) as writer:
        writer.add_topic(TOPIC, TYPE, [QosProfile()])
        for i, data in enumerate(messages):
            writer.write(TOPIC, data, 1000 + i)
    return time.perf_counter() - start


def main():
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=40_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE)
    add_out_argument(parser)
    args = parser.parse_args()
    messages = payloads(args.messages)
    total_mb = sum(len(m) for m in messages) / 1e6
    raw_times, bag_times = [], []
    root = Path(tempfile.mkdtemp(prefix="bench_bag_"))
    try:
        for k in range(args.rounds):
            raw_times.append(run_raw(root / f"raw_{k}.mcap", messages, args.chunk_size))
            bag_times.append(run_bag(root / f"bag_{k}", messages, args.chunk_size))
        bag_size = (root / "bag_0" / "bag_0_0.mcap").stat().st_size
        raw_size = (root / "raw_0.mcap").stat().st_size
    finally:
        shutil.rmtree(root, ignore_errors=True)
    raw_best, bag_best = min(raw_times), min(bag_times)
    result = {
        "benchmark": "bag_writer_vs_raw_mcap",
        "machine": machine(),
        "messages": args.messages,
        "payload_bytes": len(messages[0]),
        "chunk_size": args.chunk_size,
        "compression": "none",
        "rounds": args.rounds,
        "raw_mcap": {"seconds": round(raw_best, 4), "MB_per_s": round(total_mb / raw_best, 1),
                     "messages_per_s": round(args.messages / raw_best), "file_bytes": raw_size},
        "bag_writer": {"seconds": round(bag_best, 4), "MB_per_s": round(total_mb / bag_best, 1),
                       "messages_per_s": round(args.messages / bag_best),
                       "file_bytes": bag_size},
        "ratio": round(raw_best / bag_best, 3),
        "goal": ">= 0.7",
    }
    emit(result, args.out)


if __name__ == "__main__":
    main()
