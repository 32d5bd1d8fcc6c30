"""Per-task transfer scores from streams of transitions: the one algorithm behind both the live
``aedist_node`` and the offline ``score_bag`` (so a replayed bag scores exactly like the bag).

:class:`TaskBuffers` collects transitions per task (the first transition of a task fixes its
dimensions; mismatches are rejected, not silently mixed). :func:`score_tasks` trains the
configured metric on the source and scores every task:

* ``source`` is a task id, or ``'meta'``: the meta-policy's (unadapted) transitions of every
  task, the seed paper's D.
* The source's most recent ``holdout_fraction`` of episodes is held out of training; the
  source's own score uses only those held-out episodes, so AEDist(A -> A) is not measured on
  training data. Other targets use every transition of their task that was not trained on.
* Training is a fresh, seeded fit on the data in arrival order: a function of the data alone.

:class:`Intake` is the one ingestion path in front of the buffers (aedist_node's subscription
callback and score_bag's bag reader both use it): it decodes, rejects (and counts) malformed,
mis-shaped and out-of-range transitions, holds transitions of tasks that no sim announced, counts
sequence gaps, and gives scoring a consistent snapshot (buffers and counters under one lock).

Any finite input is survivable: a transition with a value beyond :data:`MAX_ABS_VALUE` is
rejected at intake (``out_of_range``); a target row whose source-standardised value exceeds
:data:`Z_LIMIT` is left out of that target's score (``n_rejected``); a training loss or score
that still overflows becomes a status (``training_diverged`` / ``overflow``), never an exception.
"""
from __future__ import annotations

import json
import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional

import numpy as np

from aedist_ros.metric import make_metric
from aedist_ros.metric.base import FitInterrupted
from aedist_ros.metric.data import TransitionSet
from aedist_ros.ros import codec
from aedist_ros.ros.codec import TaskList, Transition

#: largest |value| of s, a or s_next accepted at intake; beyond it a transition is rejected
#: (``out_of_range``). Far above any physical state of the hosted worlds, and low enough that
#: the source statistics (squares summed over 10^5 rows and more) stay finite in float64.
MAX_ABS_VALUE = 1e12
#: largest |(x - source mean) / source std| of a target row that is scored; rows beyond it are
#: left out of the target's score and counted (``n_rejected``): the float32 models would
#: overflow on them.
Z_LIMIT = 1e6


class DimensionMismatch(ValueError):
    """A transition whose dimensions differ from the first one of its task."""


class OutOfRange(ValueError):
    """A transition with a value beyond :data:`MAX_ABS_VALUE`."""


@dataclass
class _Buf:
    ds: int
    da: int
    rows: deque = field(default_factory=deque)


class TaskBuffers:
    """Transitions per task, bounded to the most recent ``max_per_task`` of each."""

    def __init__(self, max_per_task: int = 20000) -> None:
        if max_per_task < 1:
            raise ValueError(f"max_per_task must be >= 1, got {max_per_task}")
        self.max_per_task = int(max_per_task)
        self._bufs: dict[str, _Buf] = {}

    def declare(self, task: str, ds: int, da: int) -> None:
        """Make ``task`` known with dimensions (s=ds, a=da) before any of its transitions
        (a task already buffered keeps its dimensions)."""
        if task not in self._bufs:
            self._bufs[task] = _Buf(int(ds), int(da), deque(maxlen=self.max_per_task))

    def add(self, t: Transition) -> None:
        """Append one decoded transition (DimensionMismatch if its shape is off)."""
        buf = self._bufs.get(t.task)
        if buf is None:
            buf = _Buf(t.s.size, t.a.size, deque(maxlen=self.max_per_task))
        if (t.s.size, t.a.size, t.s_next.size) != (buf.ds, buf.da, buf.ds):
            raise DimensionMismatch(
                f"task {t.task!r}: transition has s={t.s.size}, a={t.a.size}, "
                f"s_next={t.s_next.size}; this task's transitions have s={buf.ds}, a={buf.da}")
        self._bufs.setdefault(t.task, buf)
        buf.rows.append(t)

    def pop(self, task: str) -> list[Transition]:
        """Remove ``task`` and return its transitions (oldest first)."""
        buf = self._bufs.pop(task, None)
        return list(buf.rows) if buf is not None else []

    def copy(self, order: Iterable[str] = ()) -> "TaskBuffers":
        """A copy (rows are shared, lists are not) with the tasks in ``order`` first, then the
        others in order of first appearance."""
        order = [t for t in order if t in self._bufs]
        first = set(order)
        out = TaskBuffers(self.max_per_task)
        for task in order + [t for t in self._bufs if t not in first]:
            b = self._bufs[task]
            out._bufs[task] = _Buf(b.ds, b.da, deque(b.rows, maxlen=self.max_per_task))
        return out

    def extend(self, items: Iterable[Transition]) -> None:
        """Add many transitions."""
        for t in items:
            self.add(t)

    @property
    def tasks(self) -> list[str]:
        """Task ids in order of first appearance."""
        return list(self._bufs)

    def count(self, task: str) -> int:
        """Number of buffered transitions of ``task``."""
        return len(self._bufs[task].rows) if task in self._bufs else 0

    def total(self) -> int:
        """Number of buffered transitions over all tasks."""
        return sum(len(b.rows) for b in self._bufs.values())

    def rows(self, task: str) -> list[Transition]:
        """The buffered transitions of ``task`` (oldest first)."""
        return list(self._bufs[task].rows) if task in self._bufs else []


#: the counters of :class:`Intake` (published by aedist_node, reported by score_bag)
INTAKE_COUNTERS = ("received", "dropped", "malformed", "dimension_mismatch", "out_of_range",
                   "unannounced", "sequence_gaps")


class Intake:
    """Transitions in, per-task buffers and counters out; thread-safe (one lock).

    Counters: ``received`` transitions buffered for scoring; ``dropped`` the rejected ones, the
    sum of ``malformed`` (not a transition payload), ``dimension_mismatch`` and
    ``out_of_range`` (a value beyond :data:`MAX_ABS_VALUE`); ``unannounced`` transitions held,
    not scored, because no task list named their task (they are scored from the moment one
    does; only while ``score_unannounced`` is False and at most ``max_per_task`` per task);
    ``sequence_gaps`` arrivals whose (episode, step) does not follow the previous one of their
    task (a lost or reordered message upstream; an episode number going down is a sim reset,
    not a gap).
    """

    def __init__(self, max_per_task: int = 20000, score_unannounced: bool = False) -> None:
        self.buffers = TaskBuffers(max_per_task)
        self._held = TaskBuffers(max_per_task)
        self.score_unannounced = bool(score_unannounced)
        self.announced: list[str] = []
        self.counts = dict.fromkeys(INTAKE_COUNTERS, 0)
        self._last: dict[str, tuple] = {}
        self._cond = threading.Condition()
        self._interrupted = False

    # -- input ------------------------------------------------------------------------------
    def add_message(self, msg: Any) -> Optional[str]:
        """Decode and add one transition message; returns why it was rejected, or None."""
        try:
            t = codec.decode_transition(msg)
        except codec.CodecError as exc:
            with self._cond:
                self.counts["malformed"] += 1
                self.counts["dropped"] += 1
            return str(exc)
        return self.add(t)

    def add(self, t: Transition) -> Optional[str]:
        """Add one decoded transition; returns why it was rejected, or None."""
        peak = max((float(np.abs(v).max()) for v in (t.s, t.a, t.s_next) if v.size),
                   default=0.0)
        with self._cond:
            if not peak <= MAX_ABS_VALUE:
                return self._reject("out_of_range", f"task {t.task!r}: a value of magnitude "
                                    f"{peak:.3g} exceeds {MAX_ABS_VALUE:g}")
            scored = self.score_unannounced or t.task in self.announced
            try:
                (self.buffers if scored else self._held).add(t)
            except DimensionMismatch as exc:
                return self._reject("dimension_mismatch", str(exc))
            self._sequence(t)
            self.counts["received" if scored else "unannounced"] += 1
            self._cond.notify_all()
        return None

    def _reject(self, why: str, text: str) -> str:
        self.counts[why] += 1
        self.counts["dropped"] += 1
        return text

    def _sequence(self, t: Transition) -> None:
        last = self._last.get(t.task)
        self._last[t.task] = (t.episode, t.step, t.done)
        if last is None:
            return
        ep, step, done = last
        follows = (t.episode, t.step) == (ep, step + 1) or (done and t.episode == ep + 1
                                                            and t.step == 0)
        if not follows and t.episode >= ep:
            self.counts["sequence_gaps"] += 1

    def announce(self, tasks: TaskList) -> None:
        """Tasks a sim hosts: from now on their transitions are scored (and those held so far,
        in arrival order); tasks are ordered by announcement in every snapshot."""
        with self._cond:
            for task, (ds, da) in zip(tasks.ids, tasks.dims):
                if task in self.announced:
                    continue
                self.announced.append(task)
                self.buffers.declare(task, ds, da)
                held = self._held.pop(task)
                self.counts["unannounced"] -= len(held)
                for t in held:
                    try:
                        self.buffers.add(t)
                        self.counts["received"] += 1
                    except DimensionMismatch:
                        self._reject("dimension_mismatch", "")
            self._cond.notify_all()

    def release_held(self) -> None:
        """Score every held transition from now on, as if ``score_unannounced`` had been set
        from the start (score_bag on a bag without a task list)."""
        with self._cond:
            self.score_unannounced = True
            for task in self._held.tasks:
                for t in self._held.pop(task):
                    self.buffers.add(t)
                    self.counts["received"] += 1
                    self.counts["unannounced"] -= 1
            self._cond.notify_all()

    # -- output -----------------------------------------------------------------------------
    @property
    def received(self) -> int:
        """Transitions buffered for scoring so far."""
        return self.counts["received"]

    def counters(self) -> dict:
        """A copy of the counters."""
        with self._cond:
            return dict(self.counts)

    def interrupt(self) -> None:
        """End every :meth:`wait_snapshot` now (a node shutting down)."""
        with self._cond:
            self._interrupted = True
            self._cond.notify_all()

    def snapshot(self) -> tuple[TaskBuffers, dict]:
        """(buffers, counters) at one instant: the counters describe exactly the buffers."""
        with self._cond:
            return self.buffers.copy(self.announced), dict(self.counts)

    def wait_snapshot(self, received: int, timeout: float) -> tuple[bool, TaskBuffers, dict]:
        """Wait up to ``timeout`` s until ``received`` transitions were buffered, then
        snapshot under the same lock: (reached, buffers, counters)."""
        with self._cond:
            self._cond.wait_for(lambda: self.counts["received"] >= received
                                or self._interrupted, timeout)
            ok = self.counts["received"] >= received
            return ok, self.buffers.copy(self.announced), dict(self.counts)


def _to_set(rows: list[Transition], task: str) -> TransitionSet:
    return TransitionSet(
        s=np.stack([r.s for r in rows]), a=np.stack([r.a for r in rows]),
        s_next=np.stack([r.s_next for r in rows]), task_id=task,
        episode=np.array([r.episode for r in rows], dtype=np.int64),
        step=np.array([r.step for r in rows], dtype=np.int64),
        reward=np.array([r.reward for r in rows]))


@dataclass
class TaskScore:
    """The score of one target task."""

    task: str
    distance: Optional[float]
    n_samples: int
    status: str
    message: str = ""
    n_rejected: int = 0


@dataclass
class ScoreTable:
    """Scores of every task against one source."""

    source: str
    metric: str
    n_source: int
    scores: list[TaskScore]
    status: str = "ok"
    message: str = ""

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict."""
        return {"source": self.source, "metric": self.metric, "n_source": self.n_source,
                "status": self.status, "message": self.message,
                "scores": [s.__dict__ for s in self.scores]}

    def to_json(self) -> str:
        """JSON text."""
        return json.dumps(self.to_dict(), indent=2)

    def to_markdown(self) -> str:
        """Markdown table (task, distance, samples, status)."""
        lines = [f"source: `{self.source}` ({self.n_source} tuples), metric: `{self.metric}`",
                 "", "| target task | distance | samples | status |", "|---|---|---|---|"]
        for s in self.scores:
            d = "n/a" if s.distance is None else f"{s.distance:.4f}"
            lines.append(f"| {s.task} | {d} | {s.n_samples} | {s.status} |")
        return "\n".join(lines)


def _holdout_episodes(episodes: np.ndarray, fraction: float) -> set:
    uniq = list(dict.fromkeys(episodes.tolist()))
    if len(uniq) < 2 or fraction <= 0:
        return set()
    k = max(1, int(math.floor(len(uniq) * fraction)))
    return set(uniq[-k:])


def score_tasks(buffers: TaskBuffers, source: str, metric: str = "ae",
                metric_config: Optional[dict] = None, *, seed: int = 0,
                min_source_samples: int = 200, min_target_samples: int = 64,
                holdout_fraction: float = 0.25, stop=None) -> ScoreTable:
    """Train ``metric`` on ``source`` and score every task in ``buffers`` (see module doc).
    ``stop``: a callable checked before every training epoch; True abandons the round
    (status ``interrupted``)."""
    cfg = dict(metric_config or {})
    cfg.setdefault("seed", seed)
    cfg.setdefault("min_samples", min_target_samples)
    tasks = buffers.tasks
    # source rows with a flag telling whether each row is trained on
    train_keys: set = set()
    train_rows: list[Transition] = []
    own_holdout: dict[str, list[Transition]] = {}
    if source == "meta":
        for task in tasks:
            rows = [r for r in buffers.rows(task) if r.policy == "meta"]
            held = _holdout_episodes(np.array([r.episode for r in rows]), holdout_fraction)
            for r in rows:
                if r.episode not in held:
                    train_rows.append(r)
                    train_keys.add((task, r.episode, r.step))
    elif source in tasks:
        rows = buffers.rows(source)
        held = _holdout_episodes(np.array([r.episode for r in rows]), holdout_fraction)
        own_holdout[source] = [r for r in rows if r.episode in held]
        for r in rows:
            if r.episode not in held:
                train_rows.append(r)
                train_keys.add((source, r.episode, r.step))
    if len(train_rows) < min_source_samples:
        have = "no transitions" if not train_rows else f"{len(train_rows)} training tuples"
        return ScoreTable(source, metric, len(train_rows), [
            TaskScore(t, None, buffers.count(t), "insufficient_data", "source not trained")
            for t in tasks], "insufficient_data",
            f"source {source!r} has {have}; need {min_source_samples}")
    dims = {(r.s.size, r.a.size) for r in train_rows}
    if len(dims) != 1:
        raise DimensionMismatch(f"source {source!r} mixes tuple dimensions {sorted(dims)}")
    model = make_metric(metric, **cfg)
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            model.fit(_to_set(train_rows, source), seed=seed, stop=stop)
    except FitInterrupted as exc:
        return ScoreTable(source, metric, len(train_rows), [], "interrupted", str(exc))
    except FloatingPointError as exc:   # TrainingDivergedError included
        return ScoreTable(source, metric, len(train_rows), [
            TaskScore(t, None, buffers.count(t), "insufficient_data", "source not trained")
            for t in tasks], "training_diverged", f"training on {source!r} failed: {exc}")
    ds, da = dims.pop()
    scores = []
    for task in tasks:
        rows = own_holdout.get(task)
        if rows is None:
            rows = [r for r in buffers.rows(task) if (task, r.episode, r.step) not in train_keys]
        if rows and (rows[0].s.size, rows[0].a.size) != (ds, da):
            scores.append(TaskScore(task, None, len(rows), "dimension_mismatch",
                                    f"tuples have s={rows[0].s.size}, a={rows[0].a.size}; "
                                    f"the source's have s={ds}, a={da}"))
            continue
        rows, rejected = _within_z_limit(rows, model.standardizer)
        note = f"; {rejected} tuples beyond {Z_LIMIT:g} source std left out" if rejected \
            else ""
        if len(rows) < min_target_samples:
            scores.append(TaskScore(task, None, len(rows), "insufficient_data",
                                    f"{len(rows)} tuples < min_target_samples "
                                    f"{min_target_samples}{note}", rejected))
            continue
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                res = model.score(_to_set(rows, task))
        except FloatingPointError as exc:
            scores.append(TaskScore(task, None, len(rows), "overflow", str(exc), rejected))
            continue
        scores.append(TaskScore(task, res.value, res.n, res.status, res.message + note,
                                rejected))
    return ScoreTable(source, metric, len(train_rows), scores)


def _within_z_limit(rows: list[Transition], standardizer) -> tuple[list[Transition], int]:
    """The rows whose every standardised value is within :data:`Z_LIMIT`, and how many were
    not."""
    if not rows:
        return rows, 0
    x = np.stack([np.concatenate((r.s, r.a, r.s_next)) for r in rows])
    with np.errstate(over="ignore", invalid="ignore"):
        z = np.abs((x - standardizer.mean) / standardizer.scale).max(axis=1)
    keep = z <= Z_LIMIT
    if keep.all():
        return rows, 0
    return [r for r, k in zip(rows, keep) if k], int((~keep).sum())


def score_configured(buffers: TaskBuffers, cfg: dict, stop=None) -> ScoreTable:
    """:func:`score_tasks` with the settings of an ``aedist_node`` parameter dict (what both
    aedist_node and score_bag call)."""
    return score_tasks(buffers, cfg["source"], cfg["metric"],
                       json.loads(cfg["metric_config"] or "{}"), seed=int(cfg["seed"]),
                       min_source_samples=int(cfg["min_source_samples"]),
                       min_target_samples=int(cfg["min_target_samples"]),
                       holdout_fraction=float(cfg["holdout_fraction"]), stop=stop)
