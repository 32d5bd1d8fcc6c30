"""Collecting tuple sets on the real envs (seeded, vectorised) and the set helpers
(canonical row order, dropped observation dimensions, mean speed).
"""
from __future__ import annotations

import zlib
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np

from aedist_ros.metric import TransitionSet
from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.sim import FAMILIES, make_vector_env
from aedist_ros.sim.base import Task
from aedist_ros.experiments.sanity.policies import PolicyFn, _describe


# --------------------------------------------------------------------------- seeds
def derive_seed(seed: int, *labels: Any) -> int:
    """A 31-bit seed derived from ``seed`` and any labels (task names, split names ...).

    Different labels give independent seeds (numpy SeedSequence over ``seed`` and the CRC32 of
    each label), so every collection of a run has its own reproducible stream.
    """
    make_rng(seed)  # validates: non-negative integer
    entropy = [int(seed)] + [zlib.crc32(str(lab).encode("utf-8")) for lab in labels]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] & 0x7FFFFFFF)


# --------------------------------------------------------------------------- tasks
def tensegrity_task(incline: float, heading: float = 0.0) -> Task:
    """The ``tensegrity_incline`` task (degrees; validated by the environment)."""
    return Task.make("tensegrity_incline", incline=float(incline), heading=float(heading))


def ant_task(direction: int) -> Task:
    """The ``ant_direction`` task with ``direction`` +1 or -1."""
    return Task.make("ant_direction", direction=float(direction))


def _as_task(family: str, task: Union[Task, Mapping[str, Any], None]) -> Optional[Task]:
    if task is None:
        return None
    if isinstance(task, Task):
        if task.family != family:
            raise ValueError(f"task {task.name} is of family {task.family!r}, but collect() "
                             f"was asked for family {family!r}")
        return task
    if isinstance(task, Mapping):
        if "family" in task:
            return _as_task(family, Task.from_dict(task))
        return Task.make(family, **dict(task))
    raise TypeError(f"task must be a Task, a task dict or a parameter mapping, "
                    f"got {type(task).__name__}")


def _check_pos_int(name: str, v: Any) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ValueError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


# --------------------------------------------------------------------------- collection
def _rollout(venv: Any, policy_fn: PolicyFn, rng: Any, reset_base: int, horizon: int,
             diverged_ends: bool) -> tuple:
    """Step ``venv`` (reset with ``reset_base``) under ``policy_fn`` for ``horizon`` steps:
    ``(obs, acts, rewards, mask, (env steps, terminated, diverged))``. With ``diverged_ends``
    a terminating step counts as diverged and is dropped (the tensegrity never terminates
    otherwise)."""
    n = venv.num_envs
    obs = np.empty((horizon + 1, n, venv.obs_dim))
    acts = np.empty((horizon, n, venv.act_dim))
    rew = np.zeros((horizon, n))
    mask = np.zeros((horizon, n), dtype=bool)
    obs[0] = venv.reset(seed=reset_base)
    if hasattr(policy_fn, "reset"):
        policy_fn.reset(venv)
    lo = np.asarray(venv.single_action_space.low, dtype=np.float64)
    hi = np.asarray(venv.single_action_space.high, dtype=np.float64)
    n_term = n_div = steps = 0
    for t in range(horizon):
        active = venv.active.copy()
        if not active.any():
            obs[t + 1:] = obs[t]
            acts[t:] = 0.0
            break
        a = np.asarray(policy_fn(obs[t].copy(), rng), dtype=np.float64)
        if a.shape != (n, venv.act_dim):
            raise ValueError(f"policy_fn returned actions of shape {a.shape}; expected "
                             f"({n}, {venv.act_dim}) for observations {obs[t].shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"policy_fn returned {int((~np.isfinite(a)).sum())} NaN/inf "
                             f"action entries at step {t}; actions must be finite")
        a = np.clip(a, lo, hi)
        o, r, term, _, _ = venv.step(a)
        obs[t + 1], acts[t], rew[t] = o, a, r
        steps += int(active.sum())
        keep = active.copy()
        ended = active & term
        if diverged_ends:
            keep &= ~ended
            n_div += int(ended.sum())
        else:
            n_term += int(ended.sum())
        mask[t] = keep
    return obs, acts, rew, mask, (steps, n_term, n_div)


def collect(family: str, task: Union[Task, Mapping[str, Any], None], policy_fn: PolicyFn,
            n_episodes: int, horizon: int, seed: int, *,
            env_kwargs: Optional[Mapping[str, Any]] = None, task_id: Optional[str] = None,
            metadata: Optional[Mapping[str, Any]] = None) -> TransitionSet:
    """Roll ``policy_fn`` out on ``task`` for ``n_episodes`` x ``horizon`` steps.

    The episodes run side by side in one :class:`~aedist_ros.sim.base.VectorTaskEnv` (one
    environment per episode, built by :func:`aedist_ros.sim.make_vector_env` with
    ``horizon=horizon``).

    Args:
      family: task family (``aedist_ros.sim.FAMILIES``), e.g. ``'tensegrity_incline'``.
      task: a :class:`Task` of that family, a task dict, a parameter mapping such as
        ``{'incline': 10}``, or None (the family's default task).
      policy_fn: ``policy_fn(obs_batch (B, ds), rng) -> actions (B, da)``. If it has a
        ``reset(venv)`` method it is called once after the environments are reset (open-loop
        gaits restart their clock there and read the step length).
      n_episodes: number of episodes (= environments).
      horizon: steps per episode.
      seed: seeds everything (environment ``i`` is reset with ``base + i``, the policy gets its
        own generator); the same seed gives the same set.
      env_kwargs: extra constructor arguments of the environment.
      task_id: task id of the rows (default: the task's name).
      metadata: extra entries for the set's metadata.

    Actions are clipped to the action space before stepping and stored as applied. A
    transition is kept while its episode is running (an Ant episode that terminates keeps its
    last, terminating transition). A tensegrity step that MuJoCo reports as diverged
    (``terminated``; the tensegrity never terminates otherwise) is dropped, and counted in
    ``metadata['n_diverged']``.

    Returns a :class:`TransitionSet` with ``reward`` and ``metadata`` holding ``obs_names``,
    ``act_names``, the task, the policy, ``seed``, ``reset_seeds`` ([first, last + 1)),
    ``env_steps``, ``n_terminated``, ``n_diverged`` and ``dt``.
    """
    if family not in FAMILIES:
        raise ValueError(f"unknown task family {family!r}; allowed: {', '.join(sorted(FAMILIES))}")
    task = _as_task(family, task)
    if not callable(policy_fn):
        raise TypeError(f"policy_fn must be callable as policy_fn(obs_batch, rng), "
                        f"got {type(policy_fn).__name__}")
    n = _check_pos_int("n_episodes", n_episodes)
    horizon = _check_pos_int("horizon", horizon)
    make_rng(seed)  # validates the seed
    env_seed, reset_base, policy_seed = spawn_seeds(int(seed), 3)
    kwargs = dict(env_kwargs or {})
    for key in ("horizon", "seed", "family"):
        if key in kwargs:
            raise ValueError(f"env_kwargs may not set {key!r}; collect() sets it")
    venv = make_vector_env(family, n, horizon=horizon, seed=env_seed, **kwargs)
    try:
        if task is not None:
            venv.set_tasks([task] * n)
        task = venv.tasks[0]
        obs, acts, rew, mask, (steps, n_term, n_div) = _rollout(
            venv, policy_fn, make_rng(policy_seed), reset_base, horizon,
            family == "tensegrity_incline")
        meta = {"obs_names": list(venv.obs_names), "act_names": list(venv.action_names),
                "family": family, "task": task.to_dict(), "task_name": task.name,
                "policy": _describe(policy_fn), "seed": int(seed), "n_episodes": n,
                "horizon": horizon, "reset_seeds": [int(reset_base), int(reset_base) + n],
                "env_steps": steps, "n_terminated": n_term, "n_diverged": n_div,
                "dt": float(venv.envs[0].dt)}
        meta.update(dict(metadata or {}))
        return TransitionSet.from_rollouts(obs, acts, task_id=task_id or task.name,
                                           rewards=rew, mask=mask, metadata=meta)
    finally:
        venv.close()


def mean_speed(ts: TransitionSet, velocity_name: str) -> dict:
    """Mean and per-episode spread of the observed velocity ``velocity_name`` over ``s_next``.

    E.g. ``'torso_vx'`` (Ant) or ``'com_vx'`` (tensegrity, along the heading). Returns
    ``{"mean", "std" (over all steps), "episode_min", "episode_max", "n_episodes"}`` in m/s.
    """
    names = list(ts.metadata.get("obs_names") or [])
    if velocity_name not in names:
        raise ValueError(f"observation {velocity_name!r} not in this set's obs_names "
                         f"({len(names)} names, e.g. {names[:4]})")
    v = ts.s_next[:, names.index(velocity_name)]
    per_ep = [float(v[ts.episode == e].mean()) for e in np.unique(ts.episode)]
    return {"mean": float(v.mean()), "std": float(v.std()), "episode_min": float(min(per_ep)),
            "episode_max": float(max(per_ep)), "n_episodes": len(per_ep)}


# --------------------------------------------------------------------------- set helpers
def canonical_order(ts: TransitionSet) -> TransitionSet:
    """The rows sorted by (task id, episode, step): the same set in any row order gives the
    same result, so a metric fitted on it does not depend on how the rows were ordered."""
    _, codes = np.unique(ts.task_id, return_inverse=True)
    return ts.subset(np.lexsort((ts.step, ts.episode, codes)))


def drop_obs_dims(ts: TransitionSet, names: Sequence[str]) -> TransitionSet:
    """A copy of ``ts`` without the observation dimensions ``names`` (from both s and s')."""
    obs_names = list(ts.metadata.get("obs_names") or [])
    missing = [nm for nm in names if nm not in obs_names]
    if missing:
        raise ValueError(f"unknown observation names {missing}; this set has {obs_names[:6]}...")
    keep = [i for i, nm in enumerate(obs_names) if nm not in set(names)]
    meta = dict(ts.metadata)
    meta["obs_names"] = [obs_names[i] for i in keep]
    meta["dropped_obs"] = list(names)
    return TransitionSet(s=ts.s[:, keep], a=ts.a, s_next=ts.s_next[:, keep],
                         task_id=ts.task_id, episode=ts.episode, step=ts.step,
                         reward=ts.reward, metadata=meta)
