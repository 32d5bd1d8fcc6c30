"""Simulated worlds and task families (ROS-free).

``make_env(family)`` builds the environment that hosts a task family, ``make_vector_env`` a
batch of them. Importing this package registers the Gymnasium ids ``aedist_ros/Tensegrity-v0``,
``aedist_ros/Ant-v0`` and ``aedist_ros/PointGoal-v0``.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym

from aedist_ros.sim.base import Task, TaskEnv, VectorTaskEnv
from aedist_ros.sim.families import FAMILIES, family as family_record

#: Gymnasium id -> entry point
GYM_IDS: dict[str, str] = {
    "aedist_ros/Tensegrity-v0": "aedist_ros.sim.tensegrity:TensegrityEnv",
    "aedist_ros/Ant-v0": "aedist_ros.sim.ant:AntEnv",
    "aedist_ros/PointGoal-v0": "aedist_ros.sim.point:PointEnv",
}


def env_class(family: str) -> type:
    """The environment class hosting ``family`` (ValueError for an unknown family)."""
    return family_record(family).env_class()


def make_env(family: str, **kwargs: Any) -> TaskEnv:
    """Build the environment for ``family`` (keyword arguments go to its constructor)."""
    return env_class(family)(family=family, **kwargs)


def make_vector_env(family: str, num_envs: int, **kwargs: Any) -> VectorTaskEnv:
    """A :class:`VectorTaskEnv` of ``num_envs`` environments for ``family``."""
    cls = env_class(family)
    return VectorTaskEnv(lambda: cls(family=family, **kwargs), num_envs)


def register_envs() -> None:
    """Register the Gymnasium ids (idempotent)."""
    for env_id, entry in GYM_IDS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry)


register_envs()

__all__ = ["FAMILIES", "GYM_IDS", "Task", "TaskEnv", "VectorTaskEnv", "env_class",
           "family_record", "make_env", "make_vector_env", "register_envs"]
