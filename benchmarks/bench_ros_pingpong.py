"""Raw rclpy ping-pong: round trips per second between two nodes in one process.

Node ``ping`` publishes a ``std_msgs/Float64MultiArray`` of ``payload_doubles`` doubles, node
``pong`` echoes it back, and ``ping`` sends the next one when the echo arrives; both nodes
spin on one ``SingleThreadedExecutor`` (reliable, volatile, depth 10, Fast DDS). This is the
transport's ceiling for any lockstep exchange (the sim/policy control loop is one round trip
per step). The baseline, in the same process, is the same exchange without DDS: each round
trip serializes and deserializes the message twice in plain Python calls.

Prints one JSON object: ``{"round_trips_per_s", "us_per_round_trip", "baseline_...",
"ratio_to_baseline", ...}``. Usage: ``python benchmarks/bench_ros_pingpong.py [--seconds S]
[--payload N]``. Reuse: ``from bench_ros_pingpong import pingpong_rate``.
"""
from __future__ import annotations

import argparse
import os
import time
from typing import Optional

from benchlib import add_out_argument, emit, machine


def _isolate(domain_id: Optional[int]) -> int:
    """Keep discovery on this host; domain from the argument, ROS_DOMAIN_ID or the pid."""
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if domain_id is None:
        env = os.environ.get("ROS_DOMAIN_ID")
        domain_id = int(env) if env else 1 + os.getpid() % 101
    return domain_id


def _message(payload_doubles: int):
    import array

    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="pingpong", size=payload_doubles,
                                          stride=payload_doubles)]
    msg.data = array.array("d", [0.5 * i for i in range(payload_doubles)])
    return msg


def pingpong_rate(seconds: float = 3.0, payload_doubles: int = 80,
                  domain_id: Optional[int] = None, warmup_s: float = 0.5) -> float:
    """Round trips per second of a ping-pong between two rclpy nodes in one process.

    Args:
        seconds: measuring time after the warm-up.
        payload_doubles: length of the ``Float64MultiArray`` data (80 = a typical
            observation+action exchange).
        domain_id: ROS domain (default: ``ROS_DOMAIN_ID`` or one derived from the pid).
        warmup_s: round trips before measuring (discovery, allocations).
    """
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray

    if seconds <= 0 or payload_doubles < 0:
        raise ValueError(f"seconds must be > 0 and payload_doubles >= 0, got {seconds}, "
                         f"{payload_doubles}")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=_isolate(domain_id))
    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    ping = rclpy.create_node("bench_ping", context=ctx)
    pong = rclpy.create_node("bench_pong", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    try:
        msg = _message(payload_doubles)
        ping_pub = ping.create_publisher(Float64MultiArray, "/bench/ping", qos)
        pong_pub = pong.create_publisher(Float64MultiArray, "/bench/pong", qos)
        count = [0]
        pong.create_subscription(Float64MultiArray, "/bench/ping", pong_pub.publish, qos)

        def on_pong(m):
            count[0] += 1
            ping_pub.publish(m)
        ping.create_subscription(Float64MultiArray, "/bench/pong", on_pong, qos)
        executor.add_node(ping)
        executor.add_node(pong)
        deadline = time.monotonic() + 10.0
        while ping_pub.get_subscription_count() < 1 or pong_pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise RuntimeError("ping and pong nodes did not discover each other in 10 s")
            executor.spin_once(timeout_sec=0.05)
        ping_pub.publish(msg)
        end_warm = time.monotonic() + warmup_s
        while time.monotonic() < end_warm:
            executor.spin_once(timeout_sec=0.5)
        if count[0] == 0:
            raise RuntimeError("no round trip completed during the warm-up")
        start_count, t0 = count[0], time.perf_counter()
        end = t0 + seconds
        while time.perf_counter() < end:
            executor.spin_once(timeout_sec=0.5)
        return (count[0] - start_count) / (time.perf_counter() - t0)
    finally:
        executor.shutdown(timeout_sec=1)
        ping.destroy_node()
        pong.destroy_node()
        rclpy.shutdown(context=ctx)


def serialization_rate(seconds: float = 1.0, payload_doubles: int = 80) -> float:
    """Baseline: 'round trips' per second done as plain calls (serialize + deserialize twice
    per round trip, as the two hops do), no DDS."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray

    msg = _message(payload_doubles)
    n, t0 = 0, time.perf_counter()
    end = t0 + seconds
    while time.perf_counter() < end:
        for _ in range(100):
            back = deserialize_message(serialize_message(msg), Float64MultiArray)
            msg = deserialize_message(serialize_message(back), Float64MultiArray)
        n += 100
    return n / (time.perf_counter() - t0)


def main(argv=None) -> int:
    """Run the benchmark and print one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--payload", type=int, default=80, help="doubles per message")
    add_out_argument(parser)
    args = parser.parse_args(argv)
    host = machine()   # the load before the runs
    rate = pingpong_rate(args.seconds, args.payload)
    base = serialization_rate(min(args.seconds, 1.0), args.payload)
    emit({
        "benchmark": "ros_pingpong",
        "payload_doubles": args.payload,
        "seconds": args.seconds,
        "round_trips_per_s": round(rate, 1),
        "us_per_round_trip": round(1e6 / rate, 1),
        "baseline": "serialize+deserialize x2 per round trip, no DDS (same process)",
        "baseline_round_trips_per_s": round(base, 1),
        "ratio_to_baseline": round(rate / base, 4),
        "executor": "SingleThreadedExecutor, 2 nodes, 1 process",
        "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp"),
        "machine": host,
    }, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
