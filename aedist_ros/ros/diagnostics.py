"""Aggregatable diagnostics for ``/diagnostics`` (ROS-free statuses, one message builder).

diagnostic_msgs conventions (those of diagnostic_updater, which rqt_robot_monitor and the
diagnostic aggregator expect): one ``DiagnosticStatus`` per node and task, named
``"<node>: <task>"``, with a ``hardware_id``, a level from the counters (OK, WARN, ERROR) and
the counters as key/value pairs; a node's statuses go out together about once a second.

* ``<node>`` is the node's name in the root namespace (``sim_node: incline_10``) and its
  fully qualified name without the leading '/' under a namespace
  (``robot1/sim_node: incline_10``), so two graphs on one domain stay apart on the one
  ``/diagnostics`` topic.
* ``hardware_id`` is the node's fully qualified name (``/sim_node``, ``/robot1/sim_node``).
* Each node adds one ``"<node>: summary"`` status for what belongs to no task (dropped
  messages); its level is the worst of the node's statuses.

:func:`sim_statuses` and :func:`score_statuses` compute the statuses from plain data;
:func:`to_msg` is the one place a ``DiagnosticArray`` for ``/diagnostics`` is built.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Optional, Sequence

#: DiagnosticStatus levels (diagnostic_msgs/msg/DiagnosticStatus)
OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}


@dataclass
class Status:
    """One DiagnosticStatus as plain data."""

    name: str
    level: int
    message: str
    hardware_id: str
    values: dict[str, str] = field(default_factory=dict)


def node_label(namespace: str, name: str) -> str:
    """``name`` in the root namespace, else ``<namespace without leading '/'>/<name>``."""
    ns = namespace.strip("/")
    return f"{ns}/{name}" if ns else name


def hardware_id(namespace: str, name: str) -> str:
    """The node's fully qualified name."""
    return "/" + node_label(namespace, name)


def status_name(namespace: str, node: str, task: str) -> str:
    """``"<node>: <task>"`` (see the module docstring for ``<node>``)."""
    return f"{node_label(namespace, node)}: {task}"


def _summary(namespace: str, node: str, statuses: Sequence[Status], level: int, message: str,
             values: Mapping[str, Any]) -> Status:
    worst = max([level, *(s.level for s in statuses)])
    return Status(status_name(namespace, node, "summary"), worst, message,
                  hardware_id(namespace, node), {k: str(v) for k, v in values.items()})


def sim_statuses(namespace: str, node: str, tasks: Iterable[Mapping[str, Any]],
                 counters: Mapping[str, int], state: str) -> list[Status]:
    """The sim's statuses. ``tasks``: one mapping per hosted task with ``id``, ``episode``,
    ``step``, ``sim_time``, ``lockstep_timeouts`` and ``finished``; ``counters``: the node's
    counters (``dropped_actions``, ``stale_actions``, ...); ``state``: running, paused,
    waiting (for subscribers) or finished.

    Level: WARN for a task whose actions timed out (lockstep fallback actions were applied),
    else OK; the summary is WARN also when actions were dropped (malformed or for an unknown
    task)."""
    hw = hardware_id(namespace, node)
    out = []
    for t in tasks:
        timeouts = int(t["lockstep_timeouts"])
        task_state = "finished" if t["finished"] else state
        level = WARN if timeouts else OK
        message = task_state if not timeouts else \
            f"{task_state}; {timeouts} lockstep timeouts (fallback actions applied)"
        out.append(Status(status_name(namespace, node, t["id"]), level, message, hw, {
            "episode": str(t["episode"]), "step": str(t["step"]),
            "sim_time": repr(float(t["sim_time"])), "lockstep_timeouts": str(timeouts)}))
    dropped = int(counters.get("dropped_actions", 0))
    message = state if not dropped else f"{state}; {dropped} dropped actions"
    return out + [_summary(namespace, node, out, WARN if dropped else OK, message, counters)]


#: score status (:mod:`aedist_ros.scoring`) -> level
SCORE_LEVELS = {"ok": OK, "insufficient_data": WARN}


def score_statuses(namespace: str, node: str, table: Optional[Any], received: int,
                   dropped: int) -> list[Status]:
    """aedist_node's statuses from its last score table (``None`` before the first round):
    one per target task, level OK for a score, WARN for insufficient data, ERROR otherwise;
    the summary is WARN also when transitions were dropped."""
    hw = hardware_id(namespace, node)
    out = []
    for s in (table.scores if table is not None else ()):
        out.append(Status(status_name(namespace, node, s.task),
                          SCORE_LEVELS.get(s.status, ERROR), s.message or s.status, hw, {
                              "distance": "" if s.distance is None else repr(s.distance),
                              "n_samples": str(s.n_samples), "source": table.source,
                              "metric": table.metric, "status": s.status}))
    if table is None:
        message = "no score round yet"
    else:
        message = f"{len(out)} tasks scored, source {table.source}, metric {table.metric}"
    if dropped:
        message += f"; {dropped} dropped transitions"
    return out + [_summary(namespace, node, out, WARN if dropped else OK, message,
                           {"received": received, "dropped": dropped})]


def to_msg(statuses: Sequence[Status], stamp=None):
    """The ``diagnostic_msgs/msg/DiagnosticArray`` of ``statuses`` (``stamp``: a
    ``builtin_interfaces/Time``, e.g. ``node.get_clock().now().to_msg()``)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    if stamp is not None:
        arr.header.stamp = stamp
    for s in statuses:
        arr.status.append(DiagnosticStatus(
            level=bytes([s.level]), name=s.name, message=s.message, hardware_id=s.hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in s.values.items()]))
    return arr
