"""Task specs as the graph's parameters write them: ``family:key=value,key=value``.

ROS parameters cannot hold a list of mappings, so ``sim_node`` takes parallel string arrays
``task_ids`` and ``task_specs``; this module turns a spec string into a :class:`Task`.
"""
from __future__ import annotations

from aedist_ros.sim import FAMILIES
from aedist_ros.sim.base import Task
from aedist_ros.sim.conventions import with_convention


def parse_task_spec(spec: str) -> Task:
    """``'tensegrity_incline:incline=10,heading=0'`` -> Task; ValueError naming what is wrong.

    An Ant spec may name its convention (:mod:`aedist_ros.sim.conventions`):
    ``ant_direction:direction=1,convention=rllab`` is ``ant_direction_rllab:direction=1``.
    """
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"task spec must be 'family:key=value,...', got {spec!r}")
    family, _, rest = spec.partition(":")
    family = family.strip()
    if family not in FAMILIES:
        raise ValueError(f"task spec {spec!r}: unknown task family {family!r}; allowed: "
                         f"{', '.join(sorted(FAMILIES))}")
    params = {}
    for item in filter(None, (x.strip() for x in split_top_level(rest))):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"task spec {spec!r}: {item!r} is not key=value")
        value = value.strip()
        if key.strip() == "convention":
            try:
                family = with_convention(family, value)
            except ValueError as exc:
                raise ValueError(f"task spec {spec!r}: {exc}") from None
            continue
        try:
            if value.startswith("(") and value.endswith(")"):
                params[key.strip()] = tuple(float(v) for v in value[1:-1].split(","))
            else:
                params[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"task spec {spec!r}: value of {key!r} must be a number or a "
                             f"tuple of numbers like (0.1,-0.2), got {value!r}") from None
    return Task.make(family, **params)


def split_top_level(text: str) -> list[str]:
    """Split on commas outside parentheses, dropping blank parts:
    ``'a=1,b=(2,3)'`` -> ``['a=1', 'b=(2,3)']``."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return [part for part in out if part.strip()]


def format_task_spec(task: Task) -> str:
    """Inverse of :func:`parse_task_spec`."""
    def fmt(v):
        return "(" + ",".join(f"{x:g}" for x in v) + ")" if isinstance(v, tuple) else f"{v:g}"
    return task.family + ":" + ",".join(f"{k}={fmt(v)}" for k, v in task.params)
