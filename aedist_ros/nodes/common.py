"""Helpers every node shares: QoS objects from :mod:`aedist_ros.ros.topics`, start-up
validation that exits non-zero before anything is published (parameters, the namespace), the
spin/shutdown wrapper, steady-clock timers and the graph's use_sim_time consistency check."""
from __future__ import annotations

import sys
from contextlib import contextmanager
from typing import Callable, Optional, Sequence

import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from aedist_ros.ros import params as P
from aedist_ros.ros.topics import QOS, SUBSCRIBER_KEEP_ALL, check_namespace as check_ns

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


def check_namespace(namespace: str) -> str:
    """:func:`aedist_ros.ros.topics.check_namespace` raising StartupError."""
    try:
        return check_ns(namespace)
    except ValueError as exc:
        raise StartupError(str(exc)) from None


def namespace_remaps(ros_args) -> list:
    """The namespaces that ``__ns`` remap rules in a command line set (``-r __ns:=/x``,
    ``--remap __ns:=/x``, ``-r node:__ns:=/x``)."""
    out, args = [], list(ros_args or [])
    for i, arg in enumerate(args):
        rule = None
        if arg in ("-r", "--remap") and i + 1 < len(args):
            rule = args[i + 1]
        elif arg.startswith("--remap="):
            rule = arg.split("=", 1)[1]
        if rule is None:
            continue
        lhs, sep, rhs = rule.partition(":=")
        if sep and lhs.rsplit(":", 1)[-1] == "__ns":
            out.append(rhs)
    return out


def check_namespace_args(ros_args) -> None:
    """StartupError if a ``__ns`` remap in ``ros_args`` sets an invalid namespace (rcl would
    fail with a traceback instead). Namespaces must be absolute, as rcl requires."""
    for ns in namespace_remaps(ros_args):
        if not ns.startswith("/"):
            raise StartupError(f"invalid namespace {ns!r} in '__ns:={ns}' (it must be "
                               f"absolute: '__ns:=/{ns}')")
        check_namespace(ns)


def steady_timer(node, period_s: float, callback, **kwargs):
    """A timer on the steady clock: it runs whatever ``use_sim_time`` says (the sim publishes
    /clock, so its own stepping must not wait for it; discovery and diagnostics are wall-time
    chores)."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME),
                             **kwargs)


def warn_dropped(node, what: str, count: int, why: str) -> None:
    """The warning a node logs for a message it drops (``count``: its drops so far), at most
    once per 5 s (rclpy throttles per logger and call site: one per node)."""
    node.get_logger().warning(f"dropped {what} ({count} so far): {why}", throttle_duration_sec=5)


def declare_and_read(node, specs, apply=None) -> dict:
    """Declare the node's parameters (with descriptors and run-time callbacks, see
    :func:`aedist_ros.ros.params.declare`; ``apply(dict)`` receives accepted run-time
    changes) and return them validated (StartupError if invalid)."""
    try:
        P.declare(node, specs, apply)
        return P.read(node, specs)
    except (P.ParamError, ParameterException) as exc:
        raise StartupError(_one_line(exc)) from None


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


#: what a node's construction raises on bad configuration (one error line, exit 2)
STARTUP_ERRORS = (StartupError, ValueError, FileNotFoundError, KeyError, ParameterException,
                  NameValidationException)


def startup_failure(name: str, exc) -> int:
    """Log ``exc`` as the one ``invalid configuration`` error line of ``name``; exit code 2."""
    rclpy.logging.get_logger(name).error(f"invalid configuration: {_one_line(exc)}")
    return 2


def preflight(name: str, argv: list, nodes: Sequence[str], overrides=None, check=None):
    """Validate the ROS arguments for ``nodes`` before ``rclpy.init`` (see
    :func:`aedist_ros.ros.params.preflight`; ``check(configs)`` may raise ParamError on
    checks across nodes) and init rclpy with ``argv``: None when all is well, else the exit
    code (2) after one error line. Warnings (sections that match no node) are logged."""
    try:
        configs, warnings = P.preflight(argv, nodes, overrides)
        if check is not None:
            check(configs)
    except P.ParamError as exc:
        return startup_failure(name, exc)
    for w in warnings:
        rclpy.logging.get_logger(name).warning(w)
    try:
        rclpy.init(args=argv)
    except RuntimeError as exc:   # rcl's RCLError: arguments rcl could not parse
        return startup_failure(name, f"invalid ROS arguments: {exc}")
    return None


def run_nodes(factories: Sequence[Callable[[], object]], args: Optional[list] = None,
              executor_threads: Optional[int] = None) -> int:
    """Validate the ROS arguments, init rclpy, build the nodes, spin them on a
    MultiThreadedExecutor until shutdown.

    Every user error (bad ROS arguments or params files, unknown parameters, values of the
    wrong type or range, and a :class:`StartupError` / ValueError / FileNotFoundError /
    rclpy parameter exception raised while a node is built) is logged as one error line and
    gives exit code 2, before any node publishes. Each factory's ``node_name`` attribute
    names its section of :data:`aedist_ros.ros.params.NODES`.
    """
    argv = list(args if args is not None else sys.argv)
    names = [getattr(f, "node_name", None) for f in factories]
    try:
        check_namespace_args(argv)
    except StartupError as exc:
        return startup_failure(names[0] or "node", exc)
    code = preflight(names[0] or "node", argv, [n for n in names if n])
    if code is not None:
        return code
    nodes = []
    code = 0
    try:
        try:
            for make in factories:
                nodes.append(make())
        except STARTUP_ERRORS as exc:
            return startup_failure(getattr(make, "node_name", "node"), exc)
        executor = MultiThreadedExecutor(num_threads=executor_threads)
        for n in nodes:
            executor.add_node(n)
        try:
            executor.spin()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except RCLError:
            # a SIGINT's shutdown of the context between the executor's checks: rcl refuses
            # the next wait set; a normal stop, not an error (anything else is re-raised)
            if rclpy.ok():
                raise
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


@contextmanager
def tool_node(name: str, ros_args: Sequence[str]):
    """A command-line tool's own rclpy context, node ``name`` and single-threaded executor,
    yielded as ``(node, executor, context)`` and shut down on exit. ROS arguments rcl cannot
    parse: StartupError ('invalid ROS arguments: ...') before anything is created."""
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    context = Context()
    try:
        rclpy.init(args=[name, *ros_args], context=context)
    except RuntimeError as exc:   # rcl's RCLError: ROS arguments it cannot parse
        raise StartupError(f"invalid ROS arguments: {_one_line(exc)}") from None
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor, context
    finally:
        executor.shutdown(timeout_sec=1)
        node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)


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


class SimTimeCheck:
    """Warns once per peer node whose ``use_sim_time`` differs from ``node``'s.

    The peers are the nodes subscribed to ``node``'s publishers or publishing to its
    subscriptions on ``topics`` (graph names); each is asked for its ``use_sim_time`` through
    its parameter service (nodes without one, such as the recorder's receive node, are
    skipped after a few tries). Runs on a steady timer, so it works before /clock exists.
    """

    TRIES = 10

    def __init__(self, node, topics, period_s: float = 1.0):
        self.node = node
        self.topics = [node.resolve_topic_name(t) for t in topics]
        self.own = bool(node.get_parameter("use_sim_time").value)
        self.done: set = set()
        self.tries: dict = {}
        self.pending: dict = {}
        self.mismatches: dict = {}
        self._spent: list = []
        self.timer = steady_timer(node, period_s, self.poll)

    def _peers(self) -> set:
        me = (self.node.get_namespace(), self.node.get_name())
        out = set()
        for topic in self.topics:
            infos = self.node.get_subscriptions_info_by_topic(topic) + \
                self.node.get_publishers_info_by_topic(topic)
            out.update((i.node_namespace, i.node_name) for i in infos)
        out.discard(me)
        return out

    def poll(self) -> None:
        """One pass: ask every peer not asked yet (answers arrive asynchronously)."""
        from rcl_interfaces.srv import GetParameters

        while self._spent:   # clients of answered calls (not destroyed inside their callback)
            self.node.destroy_client(self._spent.pop())
        for peer in self._peers() - self.done - set(self.pending):
            ns, name = peer
            self.tries[peer] = self.tries.get(peer, 0) + 1
            if self.tries[peer] > self.TRIES:
                self.done.add(peer)
                continue
            service = f"{ns.rstrip('/')}/{name}/get_parameters"
            client = self.node.create_client(GetParameters, service)
            if not client.service_is_ready():
                self.node.destroy_client(client)
                continue
            future = client.call_async(GetParameters.Request(names=["use_sim_time"]))
            self.pending[peer] = client
            future.add_done_callback(lambda f, p=peer: self._answer(p, f))

    def _answer(self, peer, future) -> None:
        client = self.pending.pop(peer, None)
        self.done.add(peer)
        try:
            values = future.result().values
        except Exception:  # noqa: BLE001 - the peer went away
            values = []
        if client is not None:
            self._spent.append(client)
        if not values or values[0].type != 1:   # ParameterType.PARAMETER_BOOL
            return
        theirs = bool(values[0].bool_value)
        if theirs != self.own:
            fqn = f"{peer[0].rstrip('/')}/{peer[1]}"
            self.mismatches[fqn] = theirs
            self.node.get_logger().warning(
                f"use_sim_time conflict: this node has use_sim_time={self.own}, {fqn} has "
                f"use_sim_time={theirs}; give every node of the graph the same value "
                "(bringup --use-sim-time, the launch file's use_sim_time:=)")
