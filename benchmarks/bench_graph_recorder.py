"""recorder_node throughput: sustained zero-loss message rate over DDS, and MB/s against the
raw ``mcap.writer.Writer`` on the same messages in the same run.

Part 1 (DDS, end to end): ``recorder_node`` runs as its own process (console script); this
process floods one topic per rate level (reliable, publisher depth = the level's message
count, pre-serialized ``Float64MultiArray`` tensegrity transitions of 221 doubles, about
1.8 KB) at increasing offered rates. Per level: messages recorded vs published (loss) and
whether the recorder kept up (its first-to-last receive span at most 10 % + 50 ms longer
than the publishing span). The sustained rate is the highest level with zero loss that kept
up.

Part 2 (write path, same messages, same process): the recorder's per-message path
(``RecorderNode._write``: receive stamp, BagWriter with rosbag2 layout, counters) against a
bare ``mcap.writer.Writer`` (same chunk size, no compression) writing the same bytes with the
same timestamps. Both are CPU-bound, so they are timed in process CPU time (robust against
other processes on a shared machine; wall-clock figures are given too), in 7 pairs whose
order alternates. Ratio = median over the pairs of recorder MB/s / raw MB/s (goal >= 0.7).
The recorder's ``close()`` (summary, fsync, metadata.yaml) and the raw ``finish()`` are
timed separately. The end-to-end DDS MB/s of part 1 is also given as a ratio to the raw
writer, for scale.

Prints one JSON object. Usage: ``python benchmarks/bench_graph_recorder.py [--quick]``.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(HERE), "test"))

import graph_utils as G  # noqa: E402  (isolated domain, spawn, env)
from benchlib import add_out_argument, emit, machine  # noqa: E402

RATES = (500, 1000, 2000, 4000, 8000, 16000, 32000, 64000)
MAX_PER_LEVEL = 20000  # messages per level at most (fast levels run shorter than 1 s)
DOUBLES = 221          # tensegrity transition: 5 header + 96 + 24 + 96


def _payloads(n: int) -> list:
    """``n`` distinct serialized transition messages (CDR bytes as rclpy makes them)."""
    import numpy as np
    from rclpy.serialization import serialize_message

    from aedist_ros.ros import codec

    rng = np.random.default_rng(0)
    out = []
    base = rng.normal(size=DOUBLES - 5)
    for i in range(n):
        tr = codec.Transition("incline_10", i // 100, i % 100, 0.05 * i, float(base[0]), False,
                              base[:96] + i, base[96:120], base[120:216] - i, "meta")
        data = serialize_message(codec.to_msg(*codec.encode_transition(tr)))
        out.append(data + b"\0" * (-len(data) % 4))
    return out


# -- part 1: DDS ------------------------------------------------------------------------------
def dds_levels(rates, seconds_per_level: float, tmp: str) -> dict:
    """Flood one topic per rate level into a spawned recorder; per-level loss and speed."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    from aedist_ros.bag.reader import open_bag

    bag = os.path.join(tmp, "dds_bag")
    counts = {r: min(max(int(r * seconds_per_level), 200), MAX_PER_LEVEL) for r in rates}
    payloads = _payloads(max(counts.values()))
    rec = G.spawn("recorder_node", "--ros-args", "-p", f"output:={bag}",
                  "-p", "discovery_period_s:=0.1", log_dir=tmp)
    levels = []
    try:
        with G.ros_graph() as g:
            node = g.node("bench_flood")
            pubs = {r: node.create_publisher(
                Float64MultiArray, f"/bench/rate_{r}",
                QoSProfile(depth=counts[r], reliability=ReliabilityPolicy.RELIABLE))
                for r in rates}
            for p in pubs.values():
                G.wait_for_subscribers(p, 1, 20)
            spans = {}
            for r in rates:
                pub, n = pubs[r], counts[r]
                period = 1.0 / r
                t0 = time.perf_counter()
                for i in range(n):
                    due = t0 + i * period
                    while True:
                        now = time.perf_counter()
                        if now >= due:
                            break
                        if due - now > 0.002:
                            time.sleep(due - now - 0.001)
                    pub.publish(payloads[i])
                spans[r] = time.perf_counter() - t0
                pub.wait_for_all_acked(Duration(seconds=15))
                time.sleep(0.2)
            rc = rec.stop(timeout=30)
    finally:
        rec.stop()
    if rc != 0:
        raise RuntimeError(f"recorder exited with {rc}:\n{rec.output()}")
    got = {}
    for m in open_bag(bag).messages():
        got.setdefault(m.topic, []).append((m.log_time_ns, len(m.data)))
    for r in rates:
        items = got.get(f"/bench/rate_{r}", [])
        n = counts[r]
        span = (items[-1][0] - items[0][0]) / 1e9 if len(items) > 1 else 0.0
        kept_up = span <= 1.1 * spans[r] + 0.05
        levels.append({
            "offered_rate": r, "published": n, "recorded": len(items), "lost": n - len(items),
            "achieved_publish_rate": round(n / spans[r], 1),
            "recorded_rate": round(len(items) / span, 1) if span > 0 else None,
            "kept_up": kept_up,
            "mb_per_s": round(sum(b for _t, b in items) / span / 1e6, 3) if span > 0 else None,
        })
    ok = [lv for lv in levels if lv["lost"] == 0 and lv["kept_up"]]
    best = max(ok, key=lambda lv: lv["offered_rate"]) if ok else None
    return {"levels": levels, "lost_total": sum(lv["lost"] for lv in levels),
            "max_recorded_rate": max((lv["recorded_rate"] or 0) for lv in levels),
            "sustained_rate_zero_loss": best["offered_rate"] if best else 0,
            "sustained_achieved_rate": best["achieved_publish_rate"] if best else 0,
            "sustained_mb_per_s": best["mb_per_s"] if best else 0.0,
            "bag_bytes": sum(os.path.getsize(os.path.join(bag, f)) for f in os.listdir(bag))}


# -- part 2: write path vs raw mcap -----------------------------------------------------------
class _Timer:
    """CPU and wall time of a block."""

    def __enter__(self):
        self.cpu0, self.wall0 = time.process_time(), time.perf_counter()
        return self

    def __exit__(self, *exc):
        self.cpu = time.process_time() - self.cpu0
        self.wall = time.perf_counter() - self.wall0


def raw_mcap_run(payloads, stamps, path) -> dict:
    """A bare mcap Writer (rosbag2's chunk size, no compression) on the messages: seconds of
    the write loop (cpu, wall) and of ``finish()``."""
    from mcap.writer import CompressionType, Writer

    from aedist_ros.bag.schema import msg_definition

    with open(path, "wb") as f:
        w = Writer(f, chunk_size=768 * 1024, compression=CompressionType.NONE)
        w.start(profile="ros2", library="bench")
        sid = w.register_schema("std_msgs/msg/Float64MultiArray", "ros2msg",
                                msg_definition("std_msgs/msg/Float64MultiArray").encode())
        cid = w.register_channel("/bench/raw", "cdr", sid, {})
        with _Timer() as loop:
            for data, ns in zip(payloads, stamps):
                w.add_message(cid, ns, data, ns)
        with _Timer() as fin:
            w.finish()
    return {"cpu": loop.cpu, "wall": loop.wall, "end_wall": fin.wall}


def recorder_run(payloads, stamps, bag: str) -> dict:
    """RecorderNode's own write path (``_write`` per message), then ``close()`` (summary,
    fsync, atomic metadata.yaml): seconds of the loop (cpu, wall) and of close."""
    import rclpy
    from rclpy.context import Context
    from rclpy.qos import QoSProfile

    from aedist_ros.nodes.recorder_node import RecorderNode, to_bag_qos

    ctx = Context()
    rclpy.init(context=ctx, domain_id=G.DOMAIN_ID,
               args=["bench", "--ros-args", "-p", f"output:={bag}",
                     "-p", "topics:=['/bench/none']", "--log-level", "warn"])
    node = RecorderNode(context=ctx)
    topic = "/bench/path"
    try:
        node.writer.add_topic(topic, "std_msgs/msg/Float64MultiArray",
                              [to_bag_qos(QoSProfile(depth=10))])
        node.counts[topic] = 0
        with _Timer() as loop:
            for data, ns in zip(payloads, stamps):
                node._write(topic, data, {"source_timestamp": ns})
        with _Timer() as fin:
            node.close()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    if node.counts[topic] != len(payloads):
        raise RuntimeError(f"recorder path wrote {node.counts[topic]} of {len(payloads)}")
    return {"cpu": loop.cpu, "wall": loop.wall, "end_wall": fin.wall}


def write_path(payloads, stamps, tmp: str, pairs: int = 7) -> dict:
    """Alternating pairs of :func:`raw_mcap_run` and :func:`recorder_run`; MB/s and ratios."""
    mb = sum(map(len, payloads)) / 1e6
    raw, rec = [], []
    for k in range(pairs):
        order = ("raw", "rec") if k % 2 == 0 else ("rec", "raw")
        for which in order:
            if which == "raw":
                raw.append(raw_mcap_run(payloads, stamps, os.path.join(tmp, f"raw{k}.mcap")))
            else:
                rec.append(recorder_run(payloads, stamps, os.path.join(tmp, f"path{k}")))
        shutil.rmtree(os.path.join(tmp, f"path{k}"), ignore_errors=True)
        os.remove(os.path.join(tmp, f"raw{k}.mcap"))

    def med(xs):
        xs = sorted(xs)
        return xs[len(xs) // 2]

    ratios_cpu = [r["cpu"] / c["cpu"] for r, c in zip(raw, rec)]
    ratios_wall = [r["wall"] / c["wall"] for r, c in zip(raw, rec)]
    return {
        "messages": len(payloads), "megabytes": round(mb, 2), "pairs": pairs,
        "raw_mcap_writer_mb_per_s_cpu": round(mb / med([r["cpu"] for r in raw]), 1),
        "recorder_write_path_mb_per_s_cpu": round(mb / med([c["cpu"] for c in rec]), 1),
        "ratio": round(med(ratios_cpu), 3),
        "ratio_min_max": [round(min(ratios_cpu), 3), round(max(ratios_cpu), 3)],
        "goal": 0.7,
        "raw_mcap_writer_mb_per_s_wall": round(mb / med([r["wall"] for r in raw]), 1),
        "recorder_write_path_mb_per_s_wall": round(mb / med([c["wall"] for c in rec]), 1),
        "ratio_wall": round(med(ratios_wall), 3),
        "raw_finish_s": round(med([r["end_wall"] for r in raw]), 4),
        "recorder_close_s": round(med([c["end_wall"] for c in rec]), 4),
        "ratio_incl_finish_close_wall": round(med(
            [(r["wall"] + r["end_wall"]) / (c["wall"] + c["end_wall"])
             for r, c in zip(raw, rec)]), 3),
    }


def main(argv=None) -> int:
    """Run both parts and print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer rate levels and messages (a smoke run)")
    add_out_argument(parser)
    args = parser.parse_args(argv)
    rates = RATES[:3] if args.quick else RATES
    seconds = 0.5 if args.quick else 1.0
    n_path = 5000 if args.quick else 30000
    host = machine()   # the load before the runs
    tmp = tempfile.mkdtemp(prefix="bench_recorder_")
    try:
        payloads = _payloads(n_path)
        t0 = time.time_ns()
        stamps = [t0 + 1000 * i for i in range(n_path)]
        wp = write_path(payloads, stamps, tmp)
        dds = dds_levels(rates, seconds, tmp)
        result = {
            "benchmark": "graph_recorder",
            "message_bytes": len(payloads[0]),
            "dds": dds,
            "write_path": wp,
            "dds_end_to_end_ratio_to_raw_writer": round(
                dds["sustained_mb_per_s"] / wp["raw_mcap_writer_mb_per_s_wall"], 4),
            "machine": host,
        }
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    emit(result, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
