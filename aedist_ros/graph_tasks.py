"""Task specs as the graph's parameters write them: ``family:key=value,key=value``.

ROS parameters cannot hold a list of mappings, so ``sim_node`` takes parallel string arrays
``task_ids`` and ``task_specs``. The grammar and its one parser live in
:mod:`aedist_ros.sim.grammar`; these are its names on the graph side.
"""
from __future__ import annotations

from aedist_ros.sim.grammar import format_task, parse_task, split_top_level

#: ``'tensegrity_incline:incline=10,heading=0'`` -> Task (the grammar's one parser)
parse_task_spec = parse_task
#: Task -> ``'family:key=value,...'`` (:func:`aedist_ros.sim.grammar.format_task`)
format_task_spec = format_task

__all__ = ["parse_task_spec", "format_task_spec", "split_top_level"]
