"""recorder_node: records live topics into a rosbag2-layout MCAP bag (what ``ros2 bag record
-s mcap`` writes), without rosbag2.

* Topics: the ``topics`` parameter (relative names resolve against the recorder's
  namespace), or (``['']`` / empty) every topic discovered in the recorder's namespace (in the
  root namespace: every topic; under ``/robot1``: the ``/robot1/...`` topics only, so a
  namespaced graph's bag holds its own graph's messages), polled every
  ``discovery_period_s`` with ``get_topic_names_and_types``; ``exclude`` is never recorded and
  hidden topics (a name token starting with ``_``) only when listed explicitly. A topic is
  subscribed once it has at least one publisher, so its offered QoS is known. Discovery and
  flushing run on the steady clock, so ``use_sim_time`` does not hold them back until /clock.
* Messages are taken RAW (the CDR bytes as received) and written by
  :class:`aedist_ros.bag.writer.BagWriter` with ``log_time`` = receive time and
  ``publish_time`` = the sender's source timestamp from the message info.
* The subscription's QoS is compatible with every publisher seen: reliable when all offer
  reliable (else best effort), transient_local when all offer it (else volatile), history
  keep_all: a reliable sample the recorder has not taken yet is never overwritten (the
  reader stops acknowledging instead and the publisher's history holds the rest). The
  publishers' QoS are recorded as ``offered_qos_profiles``.
* Receiving runs on its own thread: the subscriptions live on a helper node
  (``<name>_rx``, no parameter services, no rosout) spun by a private single-threaded
  executor, and each callback takes the rest of its topic's queue in one go (up to
  :data:`TAKE_BATCH`). The node itself (discovery, flush timer, parameters) spins in the
  executor of :func:`aedist_ros.nodes.common.run_nodes`.
* ``close()`` (called by ``run_nodes`` on shutdown/SIGINT, and by ``destroy_node``) stops the
  receive thread, takes what is still queued, finishes the bag (MCAP summary +
  ``metadata.yaml``) and logs per-topic counts. Completed chunks reach the OS at least every
  :data:`FLUSH_PERIOD_S`, so after a SIGKILL ``reindex_bag`` recovers all but the last second.

Invalid parameters (e.g. ``output`` exists and is not empty) raise
:class:`~aedist_ros.nodes.common.StartupError`: one error line, exit code 2.
"""
from __future__ import annotations

import functools
import importlib
import os
import threading
import time
from typing import Optional

import rclpy
import rclpy.logging
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rclpy.validate_full_topic_name import validate_full_topic_name

from aedist_ros.bag.errors import BagExistsError, WriterClosedError
from aedist_ros.bag.qos import QosProfile
from aedist_ros.bag.writer import BagWriter
from aedist_ros.nodes.common import (StartupError, declare_and_read, qos, run_nodes,
                                     status_array, steady_timer)
from aedist_ros.ros import params as P, topics as T

#: depth given with the (keep_all) recording subscriptions
QUEUE_DEPTH = 1000
#: most queued messages one callback takes after its own (amortises executor overhead)
TAKE_BATCH = 200
#: most messages per topic taken at shutdown after the receive thread stopped
DRAIN_LIMIT = 100_000
#: seconds between forced chunk flushes (bounds what a SIGKILL can lose)
FLUSH_PERIOD_S = 1.0


def default_bag_name(now: Optional[float] = None) -> str:
    """rosbag2's default bag directory name ``rosbag2_%Y_%m_%d-%H_%M_%S``."""
    return time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S", time.localtime(now))


def message_class(type_name: str):
    """The Python message class of ``<pkg>/msg/<Name>``, resolved only for the interface
    packages of :data:`aedist_ros.ros.topics.INTERFACE_PACKAGES` (ValueError before anything is
    imported otherwise; ImportError/AttributeError if the type is absent)."""
    pkg, name = T.check_type_name(type_name)
    cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
    if not isinstance(cls, type):
        raise ValueError(f"type {type_name!r} does not name a message class")
    return cls


def _duration_ns(value) -> int:
    ns = getattr(value, "nanoseconds", value)
    return max(int(ns), 0)


def to_bag_qos(profile) -> QosProfile:
    """Convert an ``rclpy.qos.QoSProfile`` (e.g. from ``get_publishers_info_by_topic``) into
    the bag core's :class:`~aedist_ros.bag.qos.QosProfile` (rosbag2's recorded form)."""
    return QosProfile(
        history=int(profile.history), depth=int(profile.depth),
        reliability=int(profile.reliability), durability=int(profile.durability),
        deadline=_duration_ns(profile.deadline), lifespan=_duration_ns(profile.lifespan),
        liveliness=int(profile.liveliness),
        liveliness_lease_duration=_duration_ns(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offered, depth: int = QUEUE_DEPTH) -> QoSProfile:
    """A subscription QoS every offered profile (rclpy QoSProfiles) is compatible with
    (history keep_all: nothing received is overwritten before the recorder takes it)."""
    offered = list(offered)
    reliable = bool(offered) and all(
        q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_ALL, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class RecorderNode(Node):
    """Records topics into a bag directory (see the module docstring)."""

    node_name = "recorder_node"

    def __init__(self, **kwargs):
        super().__init__(self.node_name, **kwargs)
        self.cfg = cfg = declare_and_read(self, P.RECORDER, self._apply_params)
        self.wanted = self._names(cfg["topics"], "topics")
        self.exclude = set(self._names(cfg["exclude"], "exclude"))
        out = cfg["output"] or default_bag_name()
        self.bag_dir = os.path.abspath(out)
        try:
            self.writer = BagWriter(self.bag_dir, max_bag_size=int(cfg["max_bag_size"]),
                                    flush_interval_s=FLUSH_PERIOD_S)
        except BagExistsError as exc:
            raise StartupError(f"parameter 'output'={out!r}: {exc}") from None
        except (ValueError, TypeError, OSError) as exc:
            raise StartupError(f"cannot create the bag {self.bag_dir!r}: {exc}") from None
        self._closed = False
        self._close_lock = threading.Lock()
        self.subs = {}            # topic -> Subscription (on the helper node)
        self.counts = {}          # topic -> messages written
        self.write_errors = 0
        self._skipped = set()     # topics that cannot be recorded (logged once)
        # receiving: helper node + private executor on a dedicated thread
        self._rx_node = rclpy.create_node(
            f"{self.get_name()}_rx", namespace=self.get_namespace(), context=self.context,
            use_global_arguments=False, start_parameter_services=False, enable_rosout=False)
        self._rx_executor = SingleThreadedExecutor(context=self.context)
        self._rx_executor.add_node(self._rx_node)
        self._rx_stop = threading.Event()
        self._rx_thread = threading.Thread(target=self._rx_spin, name="recorder_rx",
                                           daemon=True)
        self._rx_thread.start()
        self._group = group = MutuallyExclusiveCallbackGroup()
        from diagnostic_msgs.msg import DiagnosticArray
        self.pub_status = self.create_publisher(DiagnosticArray, T.RECORDER_STATUS,
                                                qos("reliable_latched"))
        self.exclude.add(self.pub_status.topic_name)   # its own counters are not recorded
        steady_timer(self, 1.0, self._publish_status, callback_group=group)
        self._discovery_timer = steady_timer(self, float(cfg["discovery_period_s"]),
                                             self.discover, callback_group=group)
        steady_timer(self, FLUSH_PERIOD_S, self._flush, callback_group=group)
        ns = self.get_namespace()
        what = ", ".join(self.wanted) if self.wanted else \
            "every discovered topic" + ("" if ns == "/" else f" under {ns}/")
        self.get_logger().info(f"recording {what} into {self.bag_dir}")
        self.discover()

    # -- configuration ------------------------------------------------------------------------
    def _apply_params(self, changed: dict) -> None:
        """Run-time parameter changes (the dynamic ones of ``params.RECORDER``)."""
        self.cfg.update(changed)
        if "discovery_period_s" in changed:
            self.destroy_timer(self._discovery_timer)
            self._discovery_timer = steady_timer(
                self, float(self.cfg["discovery_period_s"]), self.discover,
                callback_group=self._group)

    def _names(self, names, param: str) -> list:
        out = []
        for name in names:
            if name == "":
                continue
            try:
                full = expand_topic_name(name, self.get_name(), self.get_namespace())
                validate_full_topic_name(full)
            except Exception as exc:  # rclpy raises its own InvalidTopicNameException
                raise StartupError(f"parameter {param!r}: {name!r} is not a valid topic name "
                                   f"({exc}); use names such as '/aedist/transition'") from None
            out.append(full)
        return out

    def _wants(self, topic: str) -> bool:
        if topic in self.exclude:
            return False
        if self.wanted:
            return topic in self.wanted
        ns = self.get_namespace()
        return (ns == "/" or topic.startswith(ns + "/")) and \
            not topic_or_service_is_hidden(topic)

    # -- discovery ----------------------------------------------------------------------------
    def discover(self) -> None:
        """One discovery pass: subscribe to every wanted topic that has publishers."""
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or topic in self._skipped or not self._wants(topic):
                continue
            self._try_subscribe(topic, types)

    def _skip(self, topic: str, why: str) -> None:
        self._skipped.add(topic)
        self.get_logger().warning(f"not recording {topic}: {why}")

    def _try_subscribe(self, topic: str, types: list) -> None:
        if len(types) != 1:
            self._skip(topic, f"it has several types {types}; rosbag2 records one type per "
                       "topic")
            return
        type_name = types[0]
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return  # only subscribers so far: wait for a publisher to learn its QoS
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as exc:
            self._skip(topic, f"message type {type_name!r} is not importable here ({exc})")
            return
        offered = [i.qos_profile for i in infos]
        try:
            self.writer.add_topic(topic, type_name, [to_bag_qos(q) for q in offered])
        except WriterClosedError:
            return
        except (ValueError, TypeError, FileNotFoundError) as exc:
            self._skip(topic, str(exc))
            return
        self.counts[topic] = 0
        sub_qos = subscription_qos(offered)
        holder = []
        callback = functools.partial(self._on_message, topic, holder)
        sub = self._rx_node.create_subscription(cls, topic, callback, sub_qos, raw=True)
        holder.append(sub)
        self.subs[topic] = sub
        self.get_logger().info(
            f"recording {topic} [{type_name}] ({len(infos)} publisher(s), "
            f"{sub_qos.reliability.name.lower()}, {sub_qos.durability.name.lower()})")

    # -- recording ----------------------------------------------------------------------------
    def _rx_spin(self) -> None:
        while not self._rx_stop.is_set() and self.context.ok():
            try:
                self._rx_executor.spin_once(timeout_sec=0.1)
            except Exception:  # noqa: BLE001 - context shut down (SIGINT) or node destroyed
                if self._rx_stop.is_set() or not self.context.ok():
                    return
                raise

    def _write(self, topic: str, data: bytes, info: Optional[dict]) -> bool:
        log_ns = time.time_ns()
        pub_ns = (info or {}).get("source_timestamp") or log_ns
        try:
            self.writer.write(topic, data, log_ns, pub_ns)
        except WriterClosedError:
            return False
        except (TypeError, ValueError) as exc:
            self.write_errors += 1
            self.get_logger().error(f"could not write a message of {topic}: {exc}",
                                    throttle_duration_sec=5)
            return False
        self.counts[topic] += 1
        return True

    def _take(self, sub):
        """Take one queued message of ``sub`` directly: ``(bytes, info)`` or None."""
        try:
            with sub.handle:
                got = sub.handle.take_message(sub.msg_type, True)
        except Exception:  # noqa: BLE001 - handle destroyed or context invalid
            return None
        if got is None:
            return None
        return got[0], (got[1] if len(got) > 1 else None)

    def _on_message(self, topic: str, holder: list, data: bytes, info: dict) -> None:
        # (data, info): two free parameters, so rclpy passes the MessageInfo
        self._write(topic, data, info)
        sub = holder[0] if holder else None
        for _ in range(TAKE_BATCH if sub is not None else 0):
            got = self._take(sub)
            if got is None:
                break
            self._write(topic, *got)

    def _publish_status(self) -> None:
        if self._closed:
            return
        counters = {"written": sum(self.counts.values()), "write_errors": self.write_errors,
                    "skipped_topics": len(self._skipped)}
        counters.update({f"written{t}": n for t, n in sorted(self.counts.items())})
        self.pub_status.publish(status_array(self, "recorder_node", counters,
                                             message=self.bag_dir,
                                             warn=bool(self.write_errors)))

    def _flush(self) -> None:
        if not self._closed:
            try:
                self.writer.flush()
            except WriterClosedError:
                pass

    # -- shutdown -----------------------------------------------------------------------------
    def _drain(self) -> int:
        """Write what the subscriptions hold but the receive thread did not take (messages
        already acknowledged to reliable publishers must not be lost on SIGINT)."""
        n = 0
        for topic, sub in list(self.subs.items()):
            for _ in range(DRAIN_LIMIT):
                got = self._take(sub)
                if got is None:
                    break
                self._write(topic, *got)
                n += 1
        return n

    def close(self) -> None:
        """Stop receiving, write what is still queued, finish the bag (MCAP summary and
        metadata.yaml) and log per-topic counts. Idempotent."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._rx_stop.set()
        self._rx_thread.join(5)
        drained = self._drain()
        try:
            self._rx_executor.shutdown(timeout_sec=1)
        except Exception:  # noqa: BLE001 - context already shut down
            pass
        self.writer.close()
        self._rx_node.destroy_node()
        stats = self.writer.topics()
        total = sum(s.message_count for s in stats.values())
        # after SIGINT the context is shut down: a logger not tied to /rosout avoids rcl's
        # "Failed to publish log message to rosout" noise
        log = self.get_logger() if self.context.ok() else \
            rclpy.logging.get_logger(f"{self.get_name()}.bag")
        log.info(f"bag {self.bag_dir}: {total} messages on {len(stats)} topics"
                 + (f" ({drained} taken at shutdown)" if drained else ""))
        for name in sorted(stats):
            log.info(f"  {name} [{stats[name].type_name}]: {stats[name].message_count}")
        if self.write_errors:
            log.warning(f"{self.write_errors} messages could not be written")

    def destroy_node(self):
        """Finish the bag first, then destroy the node."""
        self.close()
        return super().destroy_node()


def main(args=None) -> int:
    """Console script ``recorder_node``."""
    return run_nodes([RecorderNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
