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
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Optional

import numpy as np

from aedist_ros.metric import make_metric
from aedist_ros.metric.data import TransitionSet
from aedist_ros.ros.codec import Transition


class DimensionMismatch(ValueError):
    """A transition whose dimensions differ from the first one of its task."""


@dataclass
class _Buf:
    ds: int
    da: int
    rows: list = field(default_factory=list)


class TaskBuffers:
    """Transitions per task, bounded to the most recent ``max_per_task`` of each."""

    def __init__(self, max_per_task: int = 20000) -> None:
        if max_per_task < 1:
            raise ValueError(f"max_per_task must be >= 1, got {max_per_task}")
        self.max_per_task = int(max_per_task)
        self._bufs: dict[str, _Buf] = {}

    def add(self, t: Transition) -> None:
        """Append one decoded transition (DimensionMismatch if its shape is off)."""
        buf = self._bufs.get(t.task)
        if buf is None:
            buf = self._bufs[t.task] = _Buf(t.s.size, t.a.size)
        if (t.s.size, t.a.size, t.s_next.size) != (buf.ds, buf.da, buf.ds):
            raise DimensionMismatch(
                f"task {t.task!r}: transition has s={t.s.size}, a={t.a.size}, "
                f"s_next={t.s_next.size}; this task's transitions have s={buf.ds}, a={buf.da}")
        buf.rows.append(t)
        if len(buf.rows) > self.max_per_task:
            del buf.rows[0]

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
                holdout_fraction: float = 0.25) -> ScoreTable:
    """Train ``metric`` on ``source`` and score every task in ``buffers`` (see module doc)."""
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
    model.fit(_to_set(train_rows, source), seed=seed)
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
        if len(rows) < min_target_samples:
            scores.append(TaskScore(task, None, len(rows), "insufficient_data",
                                    f"{len(rows)} tuples < min_target_samples "
                                    f"{min_target_samples}"))
            continue
        res = model.score(_to_set(rows, task))
        scores.append(TaskScore(task, res.value, res.n, res.status, res.message))
    return ScoreTable(source, metric, len(train_rows), scores)
