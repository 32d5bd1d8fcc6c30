"""watch_scores: a live terminal table of the AEDist scores published on ``/aedist/scores``.

``/aedist/scores`` is a ``diagnostic_msgs/DiagnosticArray`` with one ``DiagnosticStatus`` per
target task: ``name`` = task id, ``values`` = ``KeyValue`` pairs. The keys shown are
:data:`KEYS` (``distance``, ``n_samples``, ``status``, ``source``, ``metric``); other keys are
ignored, missing ones are shown as ``-``. When ``status`` is absent the status's ``message``
(or its level name) is shown.

Usage::

    watch_scores [--once] [--timeout S] [--period S] [--topic NAME] [--ros-args ...]

On a terminal the table is redrawn in place every ``--period`` seconds (ANSI clear); when
stdout is not a terminal a plain table is appended each time new scores arrive. ``--once``
prints the first table received and exits 0; ``--timeout S`` gives up after ``S`` seconds
without any scores (exit 1 with a message on stderr).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Optional

from aedist_ros.ros import topics as T

#: the KeyValue keys agreed with aedist_node
KEYS = ("distance", "n_samples", "source", "metric", "status")
#: DiagnosticStatus level -> name (diagnostic_msgs constants OK/WARN/ERROR/STALE)
LEVELS = {0: "OK", 1: "WARN", 2: "ERROR", 3: "STALE"}
COLUMNS = ("task", "distance", "samples", "status", "source", "metric", "age_s")
CLEAR = "\x1b[H\x1b[2J"


@dataclass
class ScoreEntry:
    """The latest score of one task and when (monotonic seconds) it was received."""

    task: str
    values: dict = field(default_factory=dict)
    level: int = 0
    message: str = ""
    updated: float = 0.0


def _level_int(level: Any) -> int:
    if isinstance(level, (bytes, bytearray)):
        return level[0] if level else 0
    try:
        return int(level)
    except (TypeError, ValueError):
        return 0


def entries_from_msg(msg: Any, now: float) -> list:
    """The :class:`ScoreEntry` list of one DiagnosticArray-like message (received at ``now``).

    Works on rclpy messages and on any object with ``status[i].name/level/message/values``.
    """
    out = []
    for st in getattr(msg, "status", []):
        values = {str(kv.key): str(kv.value) for kv in getattr(st, "values", [])}
        out.append(ScoreEntry(task=str(st.name), values=values, level=_level_int(st.level),
                              message=str(getattr(st, "message", "")), updated=now))
    return out


def _fmt_distance(text: Optional[str]) -> str:
    if text is None or text == "":
        return "-"
    try:
        value = float(text)
    except ValueError:
        return text
    return "nan" if math.isnan(value) else f"{value:.6g}"


def _fmt_age(age: float) -> str:
    return f"{max(age, 0.0):.1f}"


def table_rows(entries: Iterable[ScoreEntry], now: float) -> list:
    """One row (tuple of cell strings, in :data:`COLUMNS` order) per entry, sorted by task."""
    rows = []
    for e in sorted(entries, key=lambda e: e.task):
        v = e.values
        status = v.get("status") or e.message or LEVELS.get(e.level, str(e.level))
        rows.append((e.task, _fmt_distance(v.get("distance")), v.get("n_samples", "-") or "-",
                     status, v.get("source", "-") or "-", v.get("metric", "-") or "-",
                     _fmt_age(now - e.updated)))
    return rows


def format_table(entries: Iterable[ScoreEntry] | Mapping[str, ScoreEntry], now: float,
                 title: str = "") -> str:
    """The table text (no trailing newline): aligned columns, numbers right-aligned.

    ``entries`` is an iterable of :class:`ScoreEntry` or a mapping task -> entry; ``now`` is
    the time (same clock as ``ScoreEntry.updated``) the ages are computed against.
    """
    if isinstance(entries, Mapping):
        entries = entries.values()
    rows = table_rows(entries, now)
    widths = [len(c) for c in COLUMNS]
    for r in rows:
        widths = [max(w, len(c)) for w, c in zip(widths, r)]
    right = {"distance", "samples", "age_s"}

    def line(cells):
        return "  ".join(c.rjust(w) if name in right else c.ljust(w)
                         for c, w, name in zip(cells, widths, COLUMNS)).rstrip()

    out = [title] if title else []
    out.append(line(COLUMNS))
    out.append("  ".join("-" * w for w in widths))
    out.extend(line(r) for r in rows)
    if not rows:
        out.append("(no tasks in the scores message)")
    return "\n".join(out)


def _parse_args(argv: list) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog="watch_scores", description="Live table of the AEDist scores on " + T.SCORES +
        " (ROS arguments go after --ros-args).")
    parser.add_argument("--once", action="store_true",
                        help="print the first table received and exit 0")
    parser.add_argument("--timeout", type=float, default=0.0,
                        help="exit 1 when no scores arrive within this many seconds "
                             "(0 = wait forever)")
    parser.add_argument("--period", type=float, default=0.5,
                        help="seconds between redraws on a terminal (default 0.5)")
    parser.add_argument("--topic", default=T.SCORES, help=f"scores topic (default {T.SCORES})")
    args = parser.parse_args(argv)
    if not (args.timeout >= 0 and math.isfinite(args.timeout)):
        parser.error(f"--timeout must be a finite number >= 0, got {args.timeout}")
    if not (args.period > 0 and math.isfinite(args.period)):
        parser.error(f"--period must be a positive number, got {args.period}")
    return args


def main(argv: Optional[list] = None) -> int:
    """Console script ``watch_scores`` (see the module docstring)."""
    from aedist_ros.ros.params import split_ros_args

    argv, ros_args = split_ros_args(sys.argv[1:] if argv is None else argv)
    args = _parse_args(argv)

    from diagnostic_msgs.msg import DiagnosticArray

    from aedist_ros.nodes.common import StartupError, check_namespace_args, qos, tool_node

    try:
        check_namespace_args(ros_args)
    except StartupError as exc:
        print(f"watch_scores: {exc}", file=sys.stderr)
        return 2
    try:
        with tool_node("watch_scores", ros_args) as (node, executor, context):
            args.topic = node.resolve_topic_name(args.topic)   # shown resolved (relative)
            entries: dict = {}
            fresh = []

            def on_scores(msg):
                now = time.monotonic()
                for e in entries_from_msg(msg, now):
                    entries[e.task] = e
                fresh.append(now)

            node.create_subscription(DiagnosticArray, args.topic, on_scores,
                                     qos("reliable_latched"))
            return _watch(args, executor, context, entries, fresh)
    except StartupError as exc:
        print(f"watch_scores: error: {exc}", file=sys.stderr)
        return 2


def _watch(args, executor, context, entries: dict, fresh: list) -> int:
    """Spin and draw the table until interrupted, ``--once`` or ``--timeout``."""
    tty = sys.stdout.isatty()
    start = time.monotonic()
    last_draw = 0.0
    code = 0
    try:
        while context.ok():
            executor.spin_once(timeout_sec=min(0.1, args.period))
            now = time.monotonic()
            if not fresh and not entries:
                if args.timeout and now - start > args.timeout:
                    print(f"watch_scores: no scores on {args.topic} within {args.timeout:g} s "
                          f"(is aedist_node running on this ROS_DOMAIN_ID?)", file=sys.stderr)
                    code = 1
                    break
                continue
            title = f"AEDist scores on {args.topic}  ({time.strftime('%H:%M:%S')})"
            if args.once:
                print(format_table(entries, now, title), flush=True)
                break
            if tty and now - last_draw >= args.period:
                sys.stdout.write(CLEAR + format_table(entries, now, title) + "\n")
                sys.stdout.flush()
                last_draw = now
            elif not tty and fresh:
                print(format_table(entries, now, title) + "\n", flush=True)
            fresh.clear()
    except KeyboardInterrupt:
        pass
    return code


if __name__ == "__main__":
    raise SystemExit(main())
