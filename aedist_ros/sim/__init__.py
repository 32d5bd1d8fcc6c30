"""Simulated worlds and task families (ROS-free).

``make_env(family)`` builds the environment that hosts a task family, ``make_vector_env`` a
batch of them. The Gymnasium ids ``aedist_ros/Tensegrity-v0``,
``aedist_ros/TensegrityLocomotion-v0``, ``aedist_ros/Ant-v0``, ``aedist_ros/AntRllab-v0``
(rllab's Ant, the reference's; see :mod:`aedist_ros.sim.conventions`) and
``aedist_ros/PointGoal-v0`` are registered by ``import aedist_ros`` (:mod:`aedist_ros.gym_ids`).
"""
from __future__ import annotations

from typing import Any

from aedist_ros.gym_ids import GYM_IDS, register_envs
from aedist_ros.sim.base import Task, TaskEnv, VectorTaskEnv
from aedist_ros.sim.families import FAMILIES, family as family_record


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


register_envs()

__all__ = ["FAMILIES", "GYM_IDS", "Task", "TaskEnv", "VectorTaskEnv", "env_class",
           "family_record", "make_env", "make_vector_env", "register_envs"]
