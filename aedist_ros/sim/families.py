"""One record per task family: where its env lives, its parameters and their ranges, its
held-out test tasks, its default expert grid, and how a task of it is named.

Every per-family fact the project needs outside the env itself is here, so code elsewhere asks
the record instead of branching on the family name. Adding a family: one :class:`Family` in
:data:`RECORDS` (and its env class). ROS-free and cheap to import: an env module is imported
only when a record's env or ranges are asked for.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional

import numpy as np

from aedist_ros.sim.base import Task

#: entropy word of the held-out test-task generator (ASCII "TEST")
TEST_TASK_STREAM = 0x54455354


def _num(v: float) -> str:
    """A number as id text: ``-1.5`` -> ``m1p5``."""
    return f"{float(v):g}".replace("-", "m").replace(".", "p").replace("+", "")


def _direction_id(p: Mapping[str, Any]) -> str:
    return "dir_p1" if float(p["direction"]) > 0 else "dir_m1"


def _incline_id(p: Mapping[str, Any]) -> str:
    head = float(p.get("heading", 0.0))
    return f"incline_{_num(p['incline'])}" + (f"_h{_num(head)}" if head else "")


def _goal_id(prefix: str) -> Callable[[Mapping[str, Any]], str]:
    return lambda p: f"{prefix}_{_num(p['goal'][0])}_{_num(p['goal'][1])}"


def _alternating_directions(family: str = "ant_direction") -> Callable[[int], list]:
    def held_out(n: int) -> list[Task]:
        if n % 2:
            raise ValueError(f"{family} needs an even number of test tasks so that both "
                             f"directions (+1, -1) are balanced, got {n}")
        return [Task.make(family, direction=(1.0 if i % 2 == 0 else -1.0)) for i in range(n)]
    return held_out


@dataclass(frozen=True)
class Family:
    """What the project knows about one task family besides its env's dynamics."""

    name: str
    """The family name (``Task.family``)."""
    env: str
    """``module:Class`` of the environment hosting it."""
    ranges: Mapping[str, str]
    """Parameter -> name of the ``(low, high)`` constant in the env module (read lazily by
    :meth:`param_ranges`; a tuple parameter's range holds for each component)."""
    make_id: Callable[[Mapping[str, Any]], str]
    """Parameters -> codec task id (a letter, then letters, digits, '_')."""
    make_label: Optional[Callable[[Mapping[str, Any]], str]] = None
    """Parameters -> short label for tables and plots (None: :attr:`Task.name`)."""
    expert_grid: Mapping[str, Any] = field(default_factory=dict)
    """Default grid of the per-task experts (syntax: ``ExpertConfig.grid``)."""
    held_out: Optional[Callable[[int], list]] = None
    """A fixed rule for ``n`` held-out test tasks (None: draw them from the env's sampler on
    the dedicated test stream)."""

    def env_class(self) -> type:
        """The environment class (imports its module)."""
        module, cls = self.env.split(":")
        return getattr(importlib.import_module(module), cls)

    def param_ranges(self) -> dict[str, tuple[float, float]]:
        """Parameter -> ``(low, high)``, from the env module's constants."""
        module = importlib.import_module(self.env.split(":")[0])
        return {k: tuple(float(x) for x in getattr(module, const))
                for k, const in self.ranges.items()}

    def task_id(self, task: Task) -> str:
        """The codec task id of ``task``."""
        return self.make_id(task.p)

    def label(self, task: Task) -> str:
        """The short human label of ``task``."""
        return self.make_label(task.p) if self.make_label else task.name


RECORDS: dict[str, Family] = {r.name: r for r in (
    Family("point_goal", "aedist_ros.sim.point:PointEnv", {}, _goal_id("pgoal"),
           expert_grid={"goal": {"product": [[-0.4, -0.2, 0.0, 0.2, 0.4]] * 2}}),
    Family("ant_direction", "aedist_ros.sim.ant:AntEnv", {}, _direction_id,
           lambda p: "forward (+1)" if float(p["direction"]) > 0 else "backward (-1)",
           expert_grid={"direction": [-1.0, 1.0]}, held_out=_alternating_directions()),
    Family("ant_velocity", "aedist_ros.sim.ant:AntEnv", {"velocity": "VELOCITY_RANGE"},
           lambda p: f"vel_{_num(p['velocity'])}",
           lambda p: f"velocity {float(p['velocity']):g}",
           expert_grid={"velocity": [0.25 * i for i in range(13)]}),
    Family("ant_goal", "aedist_ros.sim.ant:AntEnv", {"goal": "GOAL_RANGE"}, _goal_id("goal"),
           expert_grid={"goal": {"product": [[-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]] * 2}}),
    # rllab's Ant (the reference's conventions, aedist_ros.sim.conventions): the same task spaces
    Family("ant_direction_rllab", "aedist_ros.sim.ant_rllab:AntRllabEnv", {}, _direction_id,
           lambda p: "forward (+1)" if float(p["direction"]) > 0 else "backward (-1)",
           expert_grid={"direction": [-1.0, 1.0]},
           held_out=_alternating_directions("ant_direction_rllab")),
    Family("ant_velocity_rllab", "aedist_ros.sim.ant_rllab:AntRllabEnv",
           {"velocity": "VELOCITY_RANGE"}, lambda p: f"vel_{_num(p['velocity'])}",
           lambda p: f"velocity {float(p['velocity']):g}",
           expert_grid={"velocity": [0.25 * i for i in range(13)]}),
    Family("ant_goal_rllab", "aedist_ros.sim.ant_rllab:AntRllabEnv", {"goal": "GOAL_RANGE"},
           _goal_id("goal"),
           expert_grid={"goal": {"product": [[-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0]] * 2}}),
    # the locomotion env hosts the family (its default control, 'cable', is the plain env)
    Family("tensegrity_incline",
           "aedist_ros.sim.tensegrity_locomotion:TensegrityLocomotionEnv",
           {"incline": "INCLINE_RANGE", "heading": "HEADING_RANGE"}, _incline_id,
           lambda p: f"incline {float(p['incline']):g}",
           expert_grid={"incline": [-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0],
                        "heading": [0.0]}),
)}

#: task family -> "module:Class" of the environment that hosts it
FAMILIES: dict[str, str] = {name: r.env for name, r in RECORDS.items()}


def family(name: str) -> Family:
    """The record of family ``name`` (ValueError naming the allowed families)."""
    if name not in RECORDS:
        raise ValueError(f"unknown task family {name!r}; allowed: {', '.join(sorted(RECORDS))}")
    return RECORDS[name]


def task_id(task: Task) -> str:
    """The codec task id naming ``task`` in bags and score topics (``incline_10``)."""
    return family(task.family).task_id(task)


def task_label(task: Task) -> str:
    """The short label of ``task`` for tables and plots (``incline 10``)."""
    return family(task.family).label(task)


def held_out_tasks(name: str, num_tasks: int, seed: int = 0, env: Any = None) -> list[Task]:
    """``num_tasks`` test tasks of family ``name`` from the dedicated test-task generator.

    ``env`` (a :class:`~aedist_ros.sim.base.TaskEnv` of the family, e.g. built with the run's
    env kwargs) draws them; default: a fresh env of the family. A family with a fixed rule
    (``ant_direction``: alternating +1 / -1, an even ``num_tasks``) uses it instead.
    """
    rec = family(name)
    n = _check_int("num_tasks", num_tasks, 1)
    _check_int("seed", seed, 0)
    if rec.held_out is not None:
        return rec.held_out(n)
    own = env is None
    if own:
        env = rec.env_class()(family=name)
    try:
        rng = np.random.default_rng(np.random.SeedSequence([TEST_TASK_STREAM, int(seed)]))
        return env.sample_tasks(n, rng)
    finally:
        if own:
            env.close()


def _check_int(name: str, v: Any, low: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")
    return int(v)
