"""Task and environment contracts shared by every simulated world.

* :class:`Task` names one member of a task family (for example the tensegrity on a 10 degree
  incline, or the Ant running backwards). Tasks are immutable, hashable and round-trip through
  plain dicts (YAML, JSON, ROS parameters).
* :class:`TaskEnv` is a Gymnasium environment that hosts one task family. MAML-style
  ``sample_tasks(n, rng)`` draws tasks, ``set_task(task)`` switches the current task (it takes
  effect from the next ``reset``). Observations have one documented name per dimension
  (``obs_names``); every reward term is a small named function and is returned in ``info``
  (``info["reward_terms"]`` and ``info["reward_<term>"]``); the terms sum to the reward.
* :class:`VectorTaskEnv` steps many environments (one task each) at once for rollouts. It does
  not auto-reset: an environment whose episode ended stays inactive (zero reward, frozen
  observation) until the next :meth:`VectorTaskEnv.reset`, which is what fixed-horizon
  policy-gradient sampling wants.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Sequence

import gymnasium as gym
import numpy as np


def _freeze(params: Mapping[str, Any]) -> tuple:
    items = []
    for key, value in sorted(params.items()):
        if isinstance(value, (list, tuple, np.ndarray)):
            value = tuple(float(v) for v in value)
        elif isinstance(value, (int, float, np.integer, np.floating)):
            value = float(value)
        items.append((str(key), value))
    return tuple(items)


def _fmt(value: Any) -> str:
    if isinstance(value, tuple):
        return "(" + ",".join(_fmt(v) for v in value) + ")"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


@dataclass(frozen=True)
class Task:
    """One task of a family: ``family`` plus its parameters (floats or tuples of floats)."""

    family: str
    params: tuple = field(default_factory=tuple)

    @classmethod
    def make(cls, family: str, **params: Any) -> "Task":
        """Build a task from keywords, e.g. ``Task.make('ant_direction', direction=1)``."""
        return cls(family=family, params=_freeze(params))

    @property
    def p(self) -> dict[str, Any]:
        """Parameters as a dict."""
        return dict(self.params)

    @property
    def name(self) -> str:
        """Stable human-readable id, e.g. ``tensegrity_incline[heading=0,incline=10]``."""
        inner = ",".join(f"{k}={_fmt(v)}" for k, v in self.params)
        return f"{self.family}[{inner}]"

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (YAML/JSON friendly)."""
        return {"family": self.family,
                "params": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.params}}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "Task":
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, Mapping) or "family" not in d:
            raise ValueError(f"a task dict needs a 'family' key and optional 'params', got {d!r}")
        params = d.get("params") or {}
        if not isinstance(params, Mapping):
            raise ValueError(f"task 'params' must be a mapping, got {type(params).__name__}")
        return cls.make(str(d["family"]), **params)


def check_range(name: str, value: float, low: float, high: float) -> float:
    """Return ``value`` as float if ``low <= value <= high``, else raise a ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number in [{low:g}, {high:g}], "
                         f"got {value!r}") from None
    if not math.isfinite(v) or v < low or v > high:
        raise ValueError(f"{name} must be in [{low:g}, {high:g}], got {value!r}")
    return v


def check_positive_int(name: str, value: Any) -> int:
    """Return ``value`` as int if it is an integer >= 1 (a horizon, a frame skip), else raise
    a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_weight(name: str, value: Any) -> float:
    """Return ``value`` as float if it is a finite number >= 0 (a cost weight, a noise scale),
    else raise a ValueError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if isinstance(value, bool) or not math.isfinite(v) or v < 0:
        raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
    return v


class TaskEnv(gym.Env):
    """Base class of the project's Gymnasium environments (one task family per instance).

    Subclasses set ``families`` (allowed family names), ``obs_names``, ``action_names``,
    ``observation_space``/``action_space`` and implement ``_sample_task``, ``_apply_task``,
    ``_reset_sim`` and ``_step_sim``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}
    families: tuple[str, ...] = ()
    obs_names: tuple[str, ...] = ()
    action_names: tuple[str, ...] = ()

    def __init__(self, family: Optional[str] = None, task: Optional[Task] = None) -> None:
        super().__init__()
        if not self.families:
            raise TypeError(f"{type(self).__name__} must define 'families'")
        family = family or (task.family if task is not None else self.families[0])
        if family not in self.families:
            raise ValueError(f"unknown task family {family!r} for {type(self).__name__}; "
                             f"allowed: {', '.join(self.families)}")
        self.family = family
        self._task_rng = np.random.default_rng()
        self._task: Optional[Task] = None
        self.set_task(task if task is not None else self.default_task())

    # -- tasks -------------------------------------------------------------------------------
    def default_task(self) -> Task:
        """The family's default task (used when none is given)."""
        return self._sample_task(np.random.default_rng(0))

    def sample_tasks(self, n: int, rng: Optional[np.random.Generator] = None) -> list[Task]:
        """Draw ``n`` tasks of this family (MAML's ``sample_tasks``)."""
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n must be a positive integer, got {n!r}")
        rng = rng if rng is not None else self._task_rng
        return [self._sample_task(rng) for _ in range(int(n))]

    @property
    def task(self) -> Task:
        """The current task."""
        assert self._task is not None
        return self._task

    def set_task(self, task: Task | Mapping[str, Any]) -> None:
        """Switch to ``task`` (a :class:`Task` or its dict); takes effect at the next reset."""
        if isinstance(task, Mapping):
            task = Task.from_dict(task)
        if not isinstance(task, Task):
            raise TypeError(f"set_task needs a Task or a task dict, got {type(task).__name__}")
        if task.family not in self.families:
            raise ValueError(f"unknown task family {task.family!r} for {type(self).__name__}; "
                             f"allowed: {', '.join(self.families)}")
        self._apply_task(task)  # validates parameters, raises ValueError when out of range
        self._task = task
        self.family = task.family

    def apply_reset_options(self, options: Optional[Mapping[str, Any]]) -> None:
        """Handle ``reset(options=...)``: ``{"task": task}`` switches task first; any other
        key is a ValueError naming the allowed ones."""
        if not options:
            return
        unknown = sorted(set(options) - {"task"})
        if unknown:
            raise ValueError(f"unknown reset options {unknown}; allowed: ['task']")
        if options.get("task") is not None:
            self.set_task(options["task"])

    @classmethod
    def check_render_mode(cls, render_mode: Optional[str]) -> Optional[str]:
        """Return ``render_mode`` if it is None or one of ``metadata['render_modes']``, else
        raise a ValueError naming the allowed ones."""
        if render_mode is not None and render_mode not in cls.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of "
                             f"{cls.metadata['render_modes']}, got {render_mode!r}")
        return render_mode

    # -- actions -----------------------------------------------------------------------------
    def check_action(self, action: Any) -> np.ndarray:
        """Validate an action: right shape, finite. Returns it as a float64 array."""
        a = np.asarray(action, dtype=np.float64)
        shape = self.action_space.shape
        if a.shape != shape:
            raise ValueError(f"action must have shape {shape}, got {a.shape}")
        bad = ~np.isfinite(a)
        if bad.any():
            raise ValueError(f"action has {int(bad.sum())} NaN or infinite entries; "
                             "all entries must be finite")
        return a

    # -- batched stepping --------------------------------------------------------------------
    def step_into(self, action: np.ndarray, obs_out: np.ndarray) -> tuple[float, bool, bool]:
        """:meth:`step` for vector envs: writes the observation into ``obs_out`` (a float64
        row of the batch's buffer) and returns ``(reward, terminated, truncated)`` without the
        info dict. The same values as :meth:`step`, bit for bit; envs may override it with a
        faster path that skips building the info (:class:`~aedist_ros.sim.ant.AntEnv`)."""
        obs, reward, terminated, truncated, _ = self.step(action)
        obs_out[:] = obs
        return reward, terminated, truncated

    # -- hooks -------------------------------------------------------------------------------
    def _sample_task(self, rng: np.random.Generator) -> Task:  # pragma: no cover - abstract
        raise NotImplementedError

    def _apply_task(self, task: Task) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def load_family_yaml(path, default_path, default_config: Mapping[str, Any],
                     validate: Callable[[Any], dict], what: str) -> dict:
    """Read a task-family YAML (``yaml.safe_load``) and validate it.

    ``path=None`` reads ``default_path`` (or validates ``default_config`` when that file is not
    installed). A missing explicit path raises FileNotFoundError; bad YAML raises ValueError;
    ``validate`` raises ValueError for unknown keys or out-of-range values.
    """
    import os
    from pathlib import Path

    import yaml

    if path is None:
        if not os.path.isfile(default_path):
            return validate(default_config)
        path = default_path
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"malformed YAML in {what} {path}: {exc}") from None
    return validate(raw)


def family_config_arg(task_config: Any, validate: Callable[[Any], Any],
                      load: Callable[[Any], Any], default: Any = None) -> Any:
    """An env's ``task_config`` argument as a validated family config: None gives ``default``
    (if given; else ``load(None)``, the shipped file), a mapping is validated, anything else
    is a YAML path that ``load`` reads."""
    if task_config is None and default is not None:
        return default
    if isinstance(task_config, Mapping):
        return validate(task_config)
    return load(task_config)


def reward_info(terms: Mapping[str, float]) -> tuple[float, dict[str, Any]]:
    """Sum named reward terms; return ``(reward, info)`` with every term in ``info``."""
    terms = {k: float(v) for k, v in terms.items()}
    info: dict[str, Any] = {"reward_terms": terms}
    info.update({f"reward_{k}": v for k, v in terms.items()})
    return float(sum(terms.values())), info


class VectorTaskEnv:
    """Step ``num_envs`` :class:`TaskEnv` instances, one task each, as one batch.

    Parameters
    ----------
    env_fn:
        Zero-argument factory returning a fresh :class:`TaskEnv`.
    num_envs:
        Batch size (number of environments stepped together).
    """

    def __init__(self, env_fn: Callable[[], TaskEnv], num_envs: int) -> None:
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.envs = [env_fn() for _ in range(int(num_envs))]
        self.num_envs = int(num_envs)
        first = self.envs[0]
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.obs_dim = int(np.prod(first.observation_space.shape))
        self.act_dim = int(np.prod(first.action_space.shape))
        self.obs_names = first.obs_names
        self.action_names = first.action_names
        self._obs = np.zeros((self.num_envs, self.obs_dim))
        self.active = np.zeros(self.num_envs, dtype=bool)

    @property
    def tasks(self) -> list[Task]:
        """The task of each environment."""
        return [e.task for e in self.envs]

    def set_tasks(self, tasks: Sequence[Task]) -> None:
        """Give environment ``i`` task ``tasks[i]`` (exactly ``num_envs`` tasks)."""
        if len(tasks) != self.num_envs:
            raise ValueError(f"set_tasks needs exactly {self.num_envs} tasks, got {len(tasks)}")
        for env, task in zip(self.envs, tasks):
            env.set_task(task)

    def reset(self, seed: Optional[int] = None) -> np.ndarray:
        """Reset every environment (env ``i`` gets seed ``seed + i``); returns (n, obs_dim)."""
        for i, env in enumerate(self.envs):
            obs, _ = env.reset(seed=None if seed is None else int(seed) + i)
            self._obs[i] = obs
        self.active[:] = True
        return self._obs.copy()

    def step(self, actions: np.ndarray):
        """Step active environments with ``actions`` (n, act_dim).

        Returns ``obs (n, obs_dim), rewards (n,), terminated (n,), truncated (n,), infos`` where
        ``infos`` maps each reward-term name to an (n,) array. Inactive environments return
        their frozen observation, reward 0 and ``terminated | truncated`` True.
        """
        actions = np.asarray(actions, dtype=np.float64)
        expect = (self.num_envs, self.act_dim)
        if actions.shape != expect:
            raise ValueError(f"actions must have shape {expect}, got {actions.shape}")
        rewards = np.zeros(self.num_envs)
        terminated = ~self.active.copy()
        truncated = np.zeros(self.num_envs, dtype=bool)
        terms: dict[str, np.ndarray] = {}
        for i, env in enumerate(self.envs):
            if not self.active[i]:
                continue
            obs, r, term, trunc, info = env.step(actions[i])
            self._obs[i] = obs
            rewards[i] = r
            terminated[i] = term
            truncated[i] = trunc
            for k, v in info.get("reward_terms", {}).items():
                arr = terms.get(k)
                if arr is None:
                    arr = terms[k] = np.zeros(self.num_envs)
                arr[i] = v
            if term or trunc:
                self.active[i] = False
        return self._obs.copy(), rewards, terminated, truncated, terms

    def close(self) -> None:
        """Close every environment."""
        for env in self.envs:
            env.close()
