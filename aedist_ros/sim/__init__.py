"""Simulated worlds and task families (ROS-free).

``make_env(family)`` builds the environment that hosts a task family, ``make_vector_env`` a
batch of them. The Gymnasium ids ``aedist_ros/Tensegrity-v0``,
``aedist_ros/TensegrityLocomotion-v0``, ``aedist_ros/Ant-v0``, ``aedist_ros/AntRllab-v0``
(rllab's Ant, the reference's; see :mod:`aedist_ros.sim.conventions`) and
``aedist_ros/PointGoal-v0`` are registered by ``import aedist_ros`` (:mod:`aedist_ros.gym_ids`).
"""
from __future__ import annotations

import importlib
from typing import Any

from aedist_ros.gym_ids import GYM_IDS, register_envs
from aedist_ros.sim.base import Task, TaskEnv, VectorTaskEnv

#: task family -> "module:Class" of the environment that hosts it
FAMILIES: dict[str, str] = {
    "point_goal": "aedist_ros.sim.point:PointEnv",
    "ant_direction": "aedist_ros.sim.ant:AntEnv",
    "ant_velocity": "aedist_ros.sim.ant:AntEnv",
    "ant_goal": "aedist_ros.sim.ant:AntEnv",
    "ant_direction_rllab": "aedist_ros.sim.ant_rllab:AntRllabEnv",
    "ant_velocity_rllab": "aedist_ros.sim.ant_rllab:AntRllabEnv",
    "ant_goal_rllab": "aedist_ros.sim.ant_rllab:AntRllabEnv",
    "tensegrity_incline": "aedist_ros.sim.tensegrity_locomotion:TensegrityLocomotionEnv",
}


def env_class(family: str) -> type:
    """The environment class hosting ``family`` (ValueError for an unknown family)."""
    if family not in FAMILIES:
        raise ValueError(f"unknown task family {family!r}; allowed: {', '.join(sorted(FAMILIES))}")
    module, cls = FAMILIES[family].split(":")
    return getattr(importlib.import_module(module), cls)


def make_env(family: str, **kwargs: Any) -> TaskEnv:
    """Build the environment for ``family`` (keyword arguments go to its constructor)."""
    return env_class(family)(family=family, **kwargs)


def make_vector_env(family: str, num_envs: int, **kwargs: Any) -> VectorTaskEnv:
    """A :class:`VectorTaskEnv` of ``num_envs`` environments for ``family``."""
    cls = env_class(family)
    return VectorTaskEnv(lambda: cls(family=family, **kwargs), num_envs)


register_envs()

__all__ = ["FAMILIES", "GYM_IDS", "Task", "TaskEnv", "VectorTaskEnv", "env_class", "make_env",
           "make_vector_env", "register_envs"]
