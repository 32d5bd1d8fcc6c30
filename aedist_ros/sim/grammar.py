"""The one task grammar: ``family:key=value,key=value`` (a tuple value as ``(0.1,-0.2)``).

Every text form of a task is read by :func:`parse_task`: the graph's parameters
(``sim_node.task_specs``), the experts' ``--tasks`` names, the protocol and the study. Two
spellings of the same grammar are accepted:

* ``tensegrity_incline:incline=10,heading=0`` -- the spec form :func:`format_task` writes;
* ``tensegrity_incline[heading=0,incline=10]`` -- :attr:`Task.name`, the stable key that
  expert seeds, cache file names and reports use (parameters sorted by name).

The derived short id (a codec task id such as ``incline_10``) and the human label (``incline
10``) come from the family's record: :func:`aedist_ros.sim.families.task_id` and
:func:`aedist_ros.sim.families.task_label`. ROS-free and cheap to import (no MuJoCo).
"""
from __future__ import annotations

import re

from aedist_ros.sim.base import Task

_NAME_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\[(.*)\]\s*$")
_SPEC_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*:(.*)$", re.S)
_BARE_RE = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*()$")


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


def is_task_text(text: str) -> bool:
    """True when ``text`` looks like a task in either spelling (``f[k=v]``, or ``f:k=v`` with
    ``f`` a known family, so that YAML such as ``velocity: 1.5`` is not taken for one)."""
    from aedist_ros.sim.families import FAMILIES
    if not isinstance(text, str):
        return False
    m = _SPEC_RE.match(text)
    return bool(_NAME_RE.match(text) or (m and m.group(1) in FAMILIES))


def parse_task(text: str) -> Task:
    """``'tensegrity_incline:incline=10,heading=0'`` or ``'ant_velocity[velocity=1.5]'`` ->
    Task; ValueError naming what is wrong (unknown family, a part that is not key=value, a
    value that is not a number or a tuple of numbers). An Ant spec may name its convention
    (:mod:`aedist_ros.sim.conventions`): ``ant_direction:direction=1,convention=rllab`` is
    ``ant_direction_rllab:direction=1``."""
    from aedist_ros.sim.conventions import with_convention
    from aedist_ros.sim.families import FAMILIES
    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"task spec must be 'family:key=value,...', got {text!r}")
    m = _NAME_RE.match(text) or _SPEC_RE.match(text) or _BARE_RE.match(text)
    if not m:
        raise ValueError(f"{text!r} is not a task name like 'ant_velocity[velocity=1.5]' or a "
                         "task spec like 'ant_velocity:velocity=1.5'")
    family, body = m.group(1).strip(), m.group(2)
    if family not in FAMILIES:
        raise ValueError(f"task spec {text!r}: unknown task family {family!r}; allowed: "
                         f"{', '.join(sorted(FAMILIES))}")
    params = {}
    for item in (x.strip() for x in split_top_level(body)):
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"task spec {text!r}: {item!r} is not key=value")
        value = value.strip()
        if key.strip() == "convention":
            try:
                family = with_convention(family, value)
            except ValueError as exc:
                raise ValueError(f"task spec {text!r}: {exc}") from None
            continue
        try:
            if value.startswith("(") and value.endswith(")"):
                params[key.strip()] = tuple(float(v) for v in value[1:-1].split(","))
            else:
                params[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"task spec {text!r}: value of {key.strip()!r} must be a number or "
                             f"a tuple of numbers like (0.1,-0.2), got {value!r}") from None
    return Task.make(family, **params)


def format_task(task: Task) -> str:
    """The spec form of ``task`` (inverse of :func:`parse_task`)."""
    def fmt(v):
        return "(" + ",".join(f"{x:g}" for x in v) + ")" if isinstance(v, tuple) else f"{v:g}"
    return task.family + ":" + ",".join(f"{k}={fmt(v)}" for k, v in task.params)
