"""Task specs as the graph's parameters write them: ``family:key=value,key=value``.

ROS parameters cannot hold a list of mappings, so ``sim_node`` takes parallel string arrays
``task_ids`` and ``task_specs``; this module turns a spec string into a :class:`Task`.
"""
from __future__ import annotations

from aedist_ros.sim import FAMILIES
from aedist_ros.sim.base import Task


def parse_task_spec(spec: str) -> Task:
    """``'tensegrity_incline:incline=10,heading=0'`` -> Task; ValueError naming what is wrong."""
    if not isinstance(spec, str) or not spec:
        raise ValueError(f"task spec must be 'family:key=value,...', got {spec!r}")
    family, _, rest = spec.partition(":")
    family = family.strip()
    if family not in FAMILIES:
        raise ValueError(f"task spec {spec!r}: unknown task family {family!r}; allowed: "
                         f"{', '.join(sorted(FAMILIES))}")
    params = {}
    for item in filter(None, (x.strip() for x in rest.split(","))):
        key, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"task spec {spec!r}: {item!r} is not key=value")
        try:
            params[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"task spec {spec!r}: value of {key!r} must be a number, "
                             f"got {value!r}") from None
    return Task.make(family, **params)


def format_task_spec(task: Task) -> str:
    """Inverse of :func:`parse_task_spec` for scalar-parameter tasks."""
    return task.family + ":" + ",".join(f"{k}={v:g}" for k, v in task.params)
