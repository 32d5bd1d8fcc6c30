"""Helpers every node shares: QoS objects from :mod:`aedist_ros.ros.topics`, start-up
validation that exits non-zero before anything is published, and the spin/shutdown wrapper."""
from __future__ import annotations

import sys
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from aedist_ros.ros import params as P
from aedist_ros.ros.topics import QOS, SUBSCRIBER_KEEP_ALL

_REL = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
_DUR = {"volatile": DurabilityPolicy.VOLATILE,
        "transient_local": DurabilityPolicy.TRANSIENT_LOCAL}


class StartupError(RuntimeError):
    """Invalid configuration found while a node starts (logged once, exit code 2)."""


def qos(name: str, subscriber: bool = False) -> QoSProfile:
    """The rclpy QoS profile of a named entry of :data:`aedist_ros.ros.topics.QOS` (for a
    subscription with ``subscriber``: keep_all where :data:`SUBSCRIBER_KEEP_ALL` says so)."""
    rel, dur, depth = QOS[name]
    keep_all = subscriber and name in SUBSCRIBER_KEEP_ALL
    return QoSProfile(history=HistoryPolicy.KEEP_ALL if keep_all else HistoryPolicy.KEEP_LAST,
                      depth=depth, reliability=_REL[rel], durability=_DUR[dur])


def status_array(node, name: str, counters: dict, message: str = "", warn: bool = False):
    """A ``DiagnosticArray`` with one status ``name`` holding ``counters`` as key/values."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    st = DiagnosticStatus(name=name, hardware_id=node.get_name(), message=message,
                          level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK)
    st.values = [KeyValue(key=str(k), value=str(v)) for k, v in counters.items()]
    arr = DiagnosticArray(status=[st])
    arr.header.stamp = node.get_clock().now().to_msg()
    return arr


def declare_and_read(node, specs) -> dict:
    """Declare the node's parameters and return them validated (StartupError if invalid)."""
    P.declare(node, specs)
    try:
        return P.read(node, specs)
    except P.ParamError as exc:
        raise StartupError(str(exc)) from None


def run_nodes(factories: Sequence[Callable[[], object]], args: Optional[list] = None,
              executor_threads: Optional[int] = None) -> int:
    """Init rclpy, build the nodes, spin them on a MultiThreadedExecutor until shutdown.

    A :class:`StartupError` (or ValueError/FileNotFoundError) raised while a node is built is
    logged as one error line and gives exit code 2, before any node publishes.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    nodes = []
    code = 0
    try:
        try:
            for make in factories:
                nodes.append(make())
        except (StartupError, ValueError, FileNotFoundError, KeyError) as exc:
            name = getattr(make, "__name__", "node")
            rclpy.logging.get_logger(name).error(f"invalid configuration: {exc}")
            return 2
        executor = MultiThreadedExecutor(num_threads=executor_threads)
        for n in nodes:
            executor.add_node(n)
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            for n in nodes:   # end long callbacks (training) instead of waiting for them
                getattr(n, "request_stop", lambda: None)()
            executor.shutdown()
    finally:
        for n in nodes:
            closer = getattr(n, "close", None)
            if closer is not None:
                closer()
            n.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code


def quiet_events():
    """Event callbacks for per-control-step publishers and subscriptions: no QoS event
    handlers. rclpy adds each handler (incompatible QoS, incompatible type) to the wait set
    that every spin rebuilds; on the lockstep loop they cost about a third of the time
    (measured with ``benchmarks/bench_graph_lockstep.py``). The price: no incompatible-QoS
    warning on these topics (their QoS is in the README's interface table)."""
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks

    return (PublisherEventCallbacks(use_default_callbacks=False),
            SubscriptionEventCallbacks(use_default_callbacks=False))


def hot_publisher(node, msg_type, topic: str, qos_name: str):
    """A publisher for a per-step topic (see :func:`quiet_events`)."""
    return node.create_publisher(msg_type, topic, qos(qos_name),
                                 event_callbacks=quiet_events()[0])


def hot_subscription(node, msg_type, topic: str, callback, qos_name: str, **kwargs):
    """A subscription to a per-step topic (see :func:`quiet_events`)."""
    return node.create_subscription(msg_type, topic, callback, qos(qos_name, subscriber=True),
                                    event_callbacks=quiet_events()[1], **kwargs)
