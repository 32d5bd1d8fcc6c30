"""replay_bag: republish a recorded bag into a live ROS 2 graph (what ``ros2 bag play`` does).

Usage::

    replay_bag <bag_dir_or.mcap> [--rate R | --fast] [--topics T ...] [--loop]
               [--wait-subscribers N] [--wait-timeout S] [-- --ros-args ...]

* Messages are published as the serialized bytes stored in the bag (``Publisher.publish``
  with ``bytes``), so they arrive byte-identical.
* QoS: per topic from the recorded ``offered_qos_profiles``: reliable when every recorded
  publisher offered reliable (or nothing was recorded), else best effort; transient_local
  when every one offered it, else volatile; history keep_last :data:`HISTORY_DEPTH`
  (transient_local topics: as deep as their message count, at most :data:`MAX_DEPTH`, so a
  late subscriber gets all of them).
* Pacing: every reliable topic waits for its subscribers' acknowledgements after each
  :data:`ACK_CHUNK` messages and at the end, so the publisher never overwrites a sample a
  reliable subscriber has not acknowledged: a reliable keep_all subscriber (aedist_node,
  recorder_node) loses nothing at any ``--rate`` or ``--fast``; it only slows the replay down
  to the subscriber's pace. A subscriber that does not acknowledge within
  :data:`ACK_TIMEOUT_S` is reported (and the exit code is 1).
* Timing: the recorded receive times (``log_time``), scaled by ``--rate``; ``--fast``
  publishes as fast as the subscribers take it.
* ``--wait-subscribers N`` waits (up to ``--wait-timeout`` s) until every replayed topic has
  at least ``N`` subscribers before the first message.
* A corrupt or truncated bag plays what could be read; what was skipped is reported.

Exit codes: 0 played, 1 a ``--wait-subscribers`` wait or an acknowledgement wait timed out,
2 the bag is missing or not readable (or bad arguments).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Optional

from aedist_ros.bag.errors import BagReadError
from aedist_ros.bag.reader import open_bag
from aedist_ros.ros.params import split_ros_args

#: publisher history depth (keep_last) of a replayed volatile topic
HISTORY_DEPTH = 1000
#: largest publisher history depth of a replayed transient_local topic
MAX_DEPTH = 100_000
#: messages of a reliable topic between two waits for its subscribers' acknowledgements
#: (at most the history depth, so nothing unacknowledged is overwritten)
ACK_CHUNK = HISTORY_DEPTH // 2
#: longest wait (s) for a reliable topic's acknowledgements before going on (reported)
ACK_TIMEOUT_S = 60.0


class ReplayError(RuntimeError):
    """The bag cannot be replayed (missing, unreadable, nothing to play)."""


def parse_args(argv: list) -> argparse.Namespace:
    """Parse replay_bag's own arguments (argparse errors exit 2)."""
    parser = argparse.ArgumentParser(
        prog="replay_bag", description="Republish a rosbag2 MCAP bag into a live ROS 2 graph "
        "(ROS arguments go after '-- --ros-args').")
    parser.add_argument("bag", help="bag directory or .mcap file")
    speed = parser.add_mutually_exclusive_group()
    speed.add_argument("--rate", type=float, default=1.0,
                       help="playback speed factor (default 1.0 = recorded timing)")
    speed.add_argument("--fast", action="store_true",
                       help="publish as fast as possible (reliable subscribers still get "
                            "every message)")
    parser.add_argument("--topics", nargs="+", default=None, metavar="TOPIC",
                        help="replay only these topics (default: all)")
    parser.add_argument("--loop", action="store_true", help="replay until interrupted")
    parser.add_argument("--wait-subscribers", type=int, default=0, metavar="N",
                        help="before playing, wait until every replayed topic has N "
                             "subscribers")
    parser.add_argument("--wait-timeout", type=float, default=30.0, metavar="S",
                        help="longest wait for --wait-subscribers (default 30 s)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.rate) and args.rate > 0):
        parser.error(f"--rate must be a positive number, got {args.rate}")
    if args.wait_subscribers < 0:
        parser.error(f"--wait-subscribers must be >= 0, got {args.wait_subscribers}")
    if not (math.isfinite(args.wait_timeout) and args.wait_timeout > 0):
        parser.error(f"--wait-timeout must be a positive number, got {args.wait_timeout}")
    return args


def replay_qos(offered: list, depth: int = HISTORY_DEPTH):
    """The publisher QoS for a topic from its recorded offered profiles (list of dicts with
    rosbag2 v9 strings, as :func:`aedist_ros.bag.reader.bag_info` gives them)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    rel = [str(p.get("reliability", "")) for p in offered]
    dur = [str(p.get("durability", "")) for p in offered]
    reliable = not rel or all(r == "reliable" for r in rel)
    latched = bool(dur) and all(d == "transient_local" for d in dur)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class Player:
    """Publishers for a bag's topics on ``node`` and the playback loop."""

    def __init__(self, node, bag, topics: Optional[list] = None, log=print):
        from aedist_ros.nodes.recorder_node import message_class

        self.node, self.bag, self.log = node, bag, log
        info = bag.info()
        self.info = info
        wanted = None if topics is None else set(topics)
        self.publishers = {}
        self.reliable = set()
        self.unplayable = {}
        self.ack_timeouts = {}   # topic -> waits for acknowledgements that timed out
        for t in info["topics"]:
            name, type_name = t["name"], t["type"]
            if wanted is not None and name not in wanted:
                continue
            try:
                cls = message_class(type_name)
            except (ImportError, AttributeError, ValueError) as exc:
                self.unplayable[name] = f"type {type_name!r} not importable ({exc})"
                continue
            q = replay_qos(t.get("offered_qos_profiles") or [], HISTORY_DEPTH)
            if q.durability.name == "TRANSIENT_LOCAL":
                q.depth = min(max(int(t.get("message_count", 0)), HISTORY_DEPTH), MAX_DEPTH)
            self.publishers[name] = node.create_publisher(cls, name, q)
            if q.reliability.name == "RELIABLE":
                self.reliable.add(name)
        if wanted is not None:
            for name in sorted(wanted - {t["name"] for t in info["topics"]}):
                self.unplayable[name] = "not in the bag"
        for name, why in self.unplayable.items():
            log(f"replay_bag: not replaying {name}: {why}")
        self.counts = {name: 0 for name in self.publishers}
        self.skipped = 0

    def wait_subscribers(self, n: int, timeout: float, spin) -> bool:
        """Wait until every publisher has ``n`` subscribers; False on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            missing = [t for t, p in self.publishers.items() if p.get_subscription_count() < n]
            if not missing:
                return True
            if time.monotonic() > deadline:
                self.log(f"replay_bag: timed out after {timeout:g} s waiting for {n} "
                         f"subscriber(s) on {', '.join(sorted(missing))}")
                return False
            spin(0.05)

    def _wait_acked(self, topic: str) -> bool:
        """Wait until every subscriber acknowledged everything published on ``topic``; a
        timeout is counted and reported."""
        from rclpy.duration import Duration

        if self.publishers[topic].wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
            return True
        self.ack_timeouts[topic] = self.ack_timeouts.get(topic, 0) + 1
        if self.ack_timeouts[topic] == 1:
            self.log(f"replay_bag: a subscriber of {topic} did not acknowledge within "
                     f"{ACK_TIMEOUT_S:g} s; going on (it may miss messages)")
        return False

    def play_once(self, rate: float, fast: bool, ok) -> int:
        """One pass over the bag; returns the messages published. ``ok()`` False stops."""
        published = 0
        since_ack = {t: 0 for t in self.reliable}
        t0_wall = t0_bag = None
        for rec in self.bag.records(list(self.publishers)):
            if not ok():
                break
            pub = self.publishers.get(rec.topic)
            if pub is None:
                continue
            if not fast:
                if t0_bag is None:
                    t0_wall, t0_bag = time.monotonic(), rec.log_time_ns
                due = t0_wall + (rec.log_time_ns - t0_bag) / 1e9 / rate
                while ok():
                    delay = due - time.monotonic()
                    if delay <= 0:
                        break
                    time.sleep(min(delay, 0.1))
            pub.publish(bytes(rec.data))
            self.counts[rec.topic] += 1
            published += 1
            if rec.topic in since_ack:
                since_ack[rec.topic] += 1
                if since_ack[rec.topic] >= ACK_CHUNK:
                    self._wait_acked(rec.topic)
                    since_ack[rec.topic] = 0
        for topic in self.reliable:
            self._wait_acked(topic)  # the tail of every reliable topic reaches subscribers
        report = self.bag.report
        self.skipped += report.messages_skipped
        if not report.ok:
            what = [f"{report.messages_skipped} messages skipped"]
            if report.truncated:
                what.append("a file ends in a cut-off record (its tail is lost)")
            if report.unfinished_files:
                what.append(f"unfinished files {report.unfinished_files}")
            self.log("replay_bag: the bag is damaged, played what could be read: "
                     + "; ".join(what))
            for err in report.errors[:10]:
                self.log(f"replay_bag:   {err}")
        return published


def main(argv: Optional[list] = None) -> int:
    """Console script ``replay_bag`` (see the module docstring)."""
    own, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = parse_args(own)

    def log(text):
        print(text, file=sys.stderr, flush=True)

    try:
        bag = open_bag(args.bag)
    except (FileNotFoundError, BagReadError, OSError) as exc:
        log(f"replay_bag: error: cannot open bag {args.bag!r}: {exc}")
        return 2

    from aedist_ros.nodes.common import StartupError, tool_node

    code = 0
    try:
        with tool_node("replay_bag", ros_args) as (node, executor, context):
            try:
                player = Player(node, bag, args.topics, log)
            except (BagReadError, OSError, ValueError) as exc:
                log(f"replay_bag: error: cannot read bag {args.bag!r}: {exc}")
                return 2
            if not player.publishers:
                log(f"replay_bag: error: nothing to replay in {args.bag!r} (topics: "
                    f"{[t['name'] for t in player.info['topics']] or 'none'})")
                return 2
            if args.wait_subscribers and not player.wait_subscribers(
                    args.wait_subscribers, args.wait_timeout,
                    lambda s: executor.spin_once(timeout_sec=s)):
                return 1
            start = time.monotonic()
            passes = 0
            try:
                while context.ok():
                    player.play_once(args.rate, args.fast, context.ok)
                    passes += 1
                    if not args.loop:
                        break
            except KeyboardInterrupt:
                log("replay_bag: interrupted")
            dt = time.monotonic() - start
            total = sum(player.counts.values())
            log(f"replay_bag: published {total} messages on {len(player.publishers)} topics "
                f"in {dt:.2f} s ({passes} full pass{'es' if passes != 1 else ''})")
            for name in sorted(player.counts):
                log(f"replay_bag:   {name}: {player.counts[name]}")
            if player.skipped:
                log(f"replay_bag: {player.skipped} messages could not be read and were skipped")
            if player.ack_timeouts:
                log(f"replay_bag: acknowledgement waits timed out: {player.ack_timeouts}")
                code = 1
    except StartupError as exc:
        log(f"replay_bag: error: {exc}")
        return 2
    except KeyboardInterrupt:
        log("replay_bag: interrupted")
    return code


if __name__ == "__main__":
    raise SystemExit(main())
