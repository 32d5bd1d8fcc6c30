"""The Gymnasium ids of this package's environments and their registration (light: imports
nothing but ``gymnasium.envs.registration``, and that only when :func:`register_envs` runs).

``import aedist_ros`` registers them (:mod:`aedist_ros` calls :func:`register_when_imported`),
so ``gym.make("aedist_ros/Ant-v0")`` works in either import order, without ``import
aedist_ros`` importing gymnasium, numpy, torch or MuJoCo itself.
"""
from __future__ import annotations

import importlib.abc
import importlib.util
import sys

#: Gymnasium id -> entry point
GYM_IDS: dict[str, str] = {
    "aedist_ros/Tensegrity-v0": "aedist_ros.sim.tensegrity:TensegrityEnv",
    "aedist_ros/TensegrityLocomotion-v0":
        "aedist_ros.sim.tensegrity_locomotion:TensegrityLocomotionEnv",
    "aedist_ros/Ant-v0": "aedist_ros.sim.ant:AntEnv",
    "aedist_ros/AntRllab-v0": "aedist_ros.sim.ant_rllab:AntRllabEnv",
    "aedist_ros/PointGoal-v0": "aedist_ros.sim.point:PointEnv",
}


def register_envs() -> None:
    """Register the Gymnasium ids (idempotent)."""
    from gymnasium.envs.registration import register, registry

    for env_id, entry in GYM_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry)


class _RegisteringLoader(importlib.abc.Loader):
    """Runs gymnasium's own loader, then :func:`register_envs`."""

    def __init__(self, inner):
        self.inner = inner

    def create_module(self, spec):
        return self.inner.create_module(spec)

    def exec_module(self, module):
        self.inner.exec_module(module)
        register_envs()

    def __getattr__(self, name):   # resource readers etc. of the wrapped loader
        return getattr(self.inner, name)


class _GymnasiumHook(importlib.abc.MetaPathFinder):
    """A one-shot finder: when ``gymnasium`` is first imported, register the ids after it."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "gymnasium":
            return None
        _remove_hook()
        spec = importlib.util.find_spec(fullname)   # the other finders, this one removed
        if spec is not None and spec.loader is not None:
            spec.loader = _RegisteringLoader(spec.loader)
        return spec


_HOOK = _GymnasiumHook()


def _remove_hook() -> None:
    if _HOOK in sys.meta_path:
        sys.meta_path.remove(_HOOK)


def register_when_imported() -> None:
    """Register now if gymnasium is imported already, else right after its first import."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif _HOOK not in sys.meta_path:
        sys.meta_path.insert(0, _HOOK)
