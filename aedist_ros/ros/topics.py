"""Topic and service names, message types and QoS: defined once, imported everywhere.

Every graph name is relative (``aedist/observation``, ...), so it resolves against the node's
namespace: in the root namespace to ``/aedist/observation``, and under
``--ros-args -r __ns:=/robot1`` (or bringup's ``--namespace``, the launch file's
``namespace:=``) to ``/robot1/aedist/observation``. Several graphs can share one DDS domain
in different namespaces. ``/clock`` and ``/diagnostics`` stay absolute (ROS conventions: one
clock and one diagnostics stream per domain, read by ROS tools). :func:`full_name` gives the
absolute name a bag records. The README's interface table is generated from :data:`TOPICS`
(``python -m aedist_ros.ros.topics``).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

#: the graph's name prefix, relative to the node namespace
NAMESPACE = "aedist"


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the graph: name, ROS type, QoS name, nominal rate and meaning."""

    name: str
    type: str
    qos: str
    rate: str
    meaning: str


#: QoS profiles by name: (reliability, durability, history depth); publishers keep_last
#: ``depth``, subscribers too unless the name is in :data:`SUBSCRIBER_KEEP_ALL`
QOS = {
    # every sample matters (transitions feed the metric, actions close the loop). The depth
    # bounds the publisher's burst: a lockstep sim publishes one sample per task per step and
    # waits for the policy, replay_bag waits for acknowledgements every half depth
    "reliable_deep": ("reliable", "volatile", 1000),
    # latest value is what matters (scores, status)
    "reliable_latched": ("reliable", "transient_local", 1),
    # every publisher's last value matters (the task lists of several sims)
    "task_list": ("reliable", "transient_local", 1),
    "sensor": ("best_effort", "volatile", 10),
    "clock": ("best_effort", "volatile", 1),
}
#: QoS names whose subscribers keep every sample until taken (reliable keep_all): a reader that
#: falls behind stops acknowledging and the publisher holds the rest, so nothing is overwritten
#: between our own nodes (a keep_last reader silently drops the oldest samples)
SUBSCRIBER_KEEP_ALL = frozenset({"reliable_deep", "task_list"})

#: interface packages whose message types may be resolved (imported) by name: the interface
#: dependencies in package.xml but rcl_interfaces (a test checks they agree); see
#: :func:`check_type_name`
INTERFACE_PACKAGES = ("builtin_interfaces", "diagnostic_msgs", "rosgraph_msgs", "std_msgs",
                      "std_srvs")
_TYPE_NAME = re.compile(r"^([a-z][a-z0-9_]*)/msg/([A-Z][A-Za-z0-9]*)$")

OBSERVATION = f"{NAMESPACE}/observation"
ACTION = f"{NAMESPACE}/action"
TRANSITION = f"{NAMESPACE}/transition"
REWARD = f"{NAMESPACE}/reward"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"
SIM_STATUS = f"{NAMESPACE}/sim/status"
SIM_TASKS = f"{NAMESPACE}/sim/tasks"
POLICY_STATUS = f"{NAMESPACE}/policy/status"
METRIC_STATUS = f"{NAMESPACE}/metric/status"
RECORDER_STATUS = f"{NAMESPACE}/recorder/status"
SCORES = f"{NAMESPACE}/scores"
SCORE_PREFIX = f"{NAMESPACE}/score"
POLICY_EVENTS = f"{NAMESPACE}/policy/events"
EPISODE_RETURN = f"{NAMESPACE}/episode_return"

SRV_SIM_RESET = f"{NAMESPACE}/sim/reset"
SRV_SIM_PAUSE = f"{NAMESPACE}/sim/pause"
SRV_POLICY_ADAPT = f"{NAMESPACE}/policy/adapt"
SRV_POLICY_RESET = f"{NAMESPACE}/policy/reset_adaptation"
SRV_SCORE_NOW = f"{NAMESPACE}/score_now"

F64_ARRAY = "std_msgs/msg/Float64MultiArray"
F64 = "std_msgs/msg/Float64"
STRING = "std_msgs/msg/String"
DIAG_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"
CLOCK_T = "rosgraph_msgs/msg/Clock"


def _per_step(name: str, meaning: str) -> TopicSpec:
    """A per-task, per-control-step stream of the lockstep loop: every sample matters."""
    return TopicSpec(name, F64_ARRAY, "reliable_deep", "per task per control step", meaning)


def _counters(name: str, meaning: str) -> TopicSpec:
    """A node's counters, published once a second and latched for late readers."""
    return TopicSpec(name, DIAG_ARRAY, "reliable_latched", "1 Hz", meaning)


TOPICS: tuple[TopicSpec, ...] = (
    _per_step(OBSERVATION, "state of one task at one step, the reward that led there and a "
              "done flag (every episode's final state too)"),
    _per_step(ACTION, "action for (task, step); the label carries the policy tag, meta or "
              "adapted"),
    _per_step(TRANSITION, "(s, a, s') tuple with task, step, episode, sim time, reward, done"),
    _per_step(REWARD, "reward of each named reward term (label lists the term names)"),
    TopicSpec(CLOCK, CLOCK_T, "clock", "per control step", "simulated time"),
    _counters(SIM_STATUS, "sim counters: steps, episodes, lockstep timeouts, dropped messages"),
    TopicSpec(SIM_TASKS, F64_ARRAY, "task_list", "once (latched)",
              "the hosted task ids with their state and action dimensions (aedist_node scores "
              "only announced tasks unless score_unannounced)"),
    _counters(POLICY_STATUS, "policy counters: actions served, dropped observations"),
    _counters(METRIC_STATUS, "aedist_node intake counters: received, dropped (malformed, "
              "dimension mismatch, out of range), unannounced, sequence gaps"),
    _counters(RECORDER_STATUS, "recorder counters: messages written per topic, write errors, "
              "skipped topics"),
    TopicSpec(SCORES, DIAG_ARRAY, "reliable_latched", "every score period and on request",
              "one status per target task: AEDist value, samples, source, metric"),
    TopicSpec(SCORE_PREFIX + "/<task>", F64, "reliable_latched", "with aedist/scores",
              "the distance of one target task as a plain number (for plotting tools)"),
    TopicSpec(POLICY_EVENTS, STRING, "reliable_latched", "on adaptation events",
              "JSON: adaptation started/done/reset per task"),
    TopicSpec(EPISODE_RETURN, F64_ARRAY, "reliable_deep", "per finished episode",
              "episode return (label: task, episode, policy tag)"),
    TopicSpec(DIAGNOSTICS, DIAG_ARRAY, "reliable_deep", "1 Hz",
              "diagnostic_msgs convention: one status per node and task named 'node: task' "
              "(sim_node, aedist_node), for rqt_robot_monitor and the diagnostic aggregator"),
)

_TASK_ID = re.compile(r"^[A-Za-z][A-Za-z0-9_]{0,62}$")


def check_task_id(task_id: str) -> str:
    """A task id must be a valid ROS name token: letter, then letters, digits or '_'."""
    if not isinstance(task_id, str) or not _TASK_ID.match(task_id):
        raise ValueError(f"task id {task_id!r} is invalid: it must start with a letter and "
                         "contain only letters, digits and '_' (at most 63 characters)")
    return task_id


def check_type_name(type_name: str) -> tuple[str, str]:
    """``(package, Name)`` of a message type name ``<pkg>/msg/<Name>`` whose package is in
    :data:`INTERFACE_PACKAGES`; ValueError naming the type and what is allowed otherwise.
    Nothing is imported for a type that fails this check."""
    m = _TYPE_NAME.match(type_name) if isinstance(type_name, str) else None
    if m is None:
        raise ValueError(f"type name {type_name!r} is not of the form '<pkg>/msg/<Name>'")
    if m.group(1) not in INTERFACE_PACKAGES:
        raise ValueError(f"type {type_name!r}: package {m.group(1)!r} is not an interface "
                         f"package of aedist_ros (allowed: {', '.join(INTERFACE_PACKAGES)})")
    return m.group(1), m.group(2)


_NS_TOKEN = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
#: longest namespace rmw accepts (RMW_NAMESPACE_MAX_LENGTH)
NAMESPACE_MAX_LENGTH = 245


def check_namespace(namespace: str) -> str:
    """An absolute ROS namespace (``/robot1``; a relative ``robot1`` gets its leading '/'), or
    ValueError naming what is wrong and what is allowed (rmw's rules: '/'-separated tokens of
    letters, digits and '_' not starting with a digit, no trailing or repeated '/')."""
    if not isinstance(namespace, str):
        raise ValueError(f"invalid namespace {namespace!r}: it must be a string")
    ns = namespace if namespace.startswith("/") else "/" + namespace
    allowed = ("a namespace is '/' or '/name[/name...]', each name of letters, digits and "
               "'_', not starting with a digit")
    if ns != "/":
        why = None
        if ns.endswith("/"):
            why = "it ends with '/'"
        elif len(ns) > NAMESPACE_MAX_LENGTH:
            why = f"it is longer than {NAMESPACE_MAX_LENGTH} characters"
        else:
            for token in ns[1:].split("/"):
                if not token:
                    why = "it contains '//'"
                elif token[0].isdigit():
                    why = f"its name {token!r} starts with a digit"
                elif not _NS_TOKEN.match(token):
                    why = f"its name {token!r} has characters other than letters, digits, '_'"
                if why:
                    break
        if why:
            raise ValueError(f"invalid namespace {namespace!r} ({why}); {allowed}")
    return ns


def score_topic(task_id: str) -> str:
    """The plain numeric score topic of one task (relative, like every graph name)."""
    return f"{SCORE_PREFIX}/{check_task_id(task_id)}"


def full_name(name: str, namespace: str = "/") -> str:
    """The absolute name of graph name ``name`` in ``namespace`` (what a bag records):
    ``full_name(TRANSITION)`` is ``/aedist/transition``, ``full_name(TRANSITION, '/robot1')``
    ``/robot1/aedist/transition``; absolute names (``/clock``) stay as they are."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def markdown_table() -> str:
    """The README's interface table."""
    rows = ["| topic | type | QoS | rate | meaning |", "|---|---|---|---|---|"]
    for t in TOPICS:
        rel, dur, depth = QOS[t.qos]
        sub = "; subscribers keep_all" if t.qos in SUBSCRIBER_KEEP_ALL else ""
        rows.append(f"| `{t.name}` | `{t.type}` | {rel}, {dur}, depth {depth}{sub} | {t.rate} "
                    f"| {t.meaning} |")
    return "\n".join(rows)


if __name__ == "__main__":  # pragma: no cover
    print(markdown_table())
