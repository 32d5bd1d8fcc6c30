"""Sanity properties of AEDist on the project's real environments (ROS-free).

What is checked (the seed paper's AEDist, sections 2.1-2.4: an autoencoder trained on the
``<s, a, s'>`` tuples of a source task A; its mean reconstruction error on a target task B's
tuples, standardised with A's statistics, is ``AEDist(A -> B)``):

* **Tensegrity inclines** (seed paper, section 4): ``AEDist(0 deg -> 0 deg) < AEDist(0 deg -> 30
  deg)``, and along the sweep ``0 -> {0, 10, 20, 30}`` the distance grows with the incline
  difference. Two behaviours are collected on every incline: uniform random actions and the
  scripted open-loop rolling gait of :mod:`aedist_ros.sim.gait`. Both are open loop (the
  action distribution is the same on every incline), so any difference between the tuple sets
  comes from the dynamics alone.
* **Ant forward / backward**: the Ant's dynamics are identical for ``direction = +1`` and
  ``-1`` (the direction only enters the reward, which is not part of the tuple), so the tuples
  only differ through the behaviour of the policy. :class:`AntGaitPolicy` is a scripted
  open-loop trot whose travel direction flips with the sign of the hip-to-ankle phase offset;
  the measured torso speeds are reported. AEDist on Ant fwd/bwd therefore measures a
  *behaviour* difference, not a dynamics difference. Cached TRPO experts
  (:mod:`aedist_ros.learn.experts`) can be used instead when they exist (``--ant-experts``).
* **Order independence**: scoring a row-shuffled copy of a target gives the identical value;
  fitting on a row-shuffled copy of the source after :func:`canonical_order` gives the identical
  model and value (without it the training minibatches follow the row order, so the value
  differs by a seed-like amount, which is reported too).

Honest self-distance: every task is collected twice, a *train* set (the metric is fitted on it)
and an independent *eval* set (other reset seeds and policy noise), and every cell
``M[i, j]`` scores the eval set of task ``j`` with the metric fitted on the train set of task
``i``. The diagonal is therefore measured on held-out episodes, never on training samples, and
every cell of a row sees the same amount of data.

Command line::

    python -m aedist_ros.experiments.sanity --out results/ [--quick] [--seed 0]

writes ``aedist_sanity.json``, ``aedist_sanity.md`` and the heatmaps
``aedist_sanity_tensegrity.png`` (uniform random actions) and
``aedist_sanity_tensegrity_gait.png`` into ``--out``.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import sys
import time
import zlib
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np

from aedist_ros.experiments.markdown import fmt as _fmt
from aedist_ros.metric import TransitionSet, make_metric, metric_kinds
from aedist_ros.metric.matrix import plot_matrix, to_markdown
from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.sim import FAMILIES, make_vector_env
from aedist_ros.sim.base import Task, VectorTaskEnv
from aedist_ros.spec import jsonable as _jsonable

__all__ = ["collect", "UniformPolicy", "TensegrityGaitPolicy", "AntGaitPolicy", "ExpertPolicy",
           "SanityBudget", "DEFAULT_METRIC_CONFIGS", "QUICK_METRIC_CONFIGS", "derive_seed",
           "canonical_order", "drop_obs_dims", "fit_metric", "cross_matrix",
           "order_independence", "source_order_independence", "mean_speed", "is_increasing",
           "tensegrity_task", "ant_task", "run_sanity", "write_outputs", "render_markdown",
           "main"]

SCHEMA = "aedist_ros.sanity/1"
PolicyFn = Callable[[np.ndarray, np.random.Generator], np.ndarray]


# --------------------------------------------------------------------------- seeds
def derive_seed(seed: int, *labels: Any) -> int:
    """A 31-bit seed derived from ``seed`` and any labels (task names, split names ...).

    Different labels give independent seeds (numpy SeedSequence over ``seed`` and the CRC32 of
    each label), so every collection of a run has its own reproducible stream.
    """
    make_rng(seed)  # validates: non-negative integer
    entropy = [int(seed)] + [zlib.crc32(str(lab).encode("utf-8")) for lab in labels]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] & 0x7FFFFFFF)


# --------------------------------------------------------------------------- policies
class UniformPolicy:
    """I.i.d. uniform actions over the action space (``low``/``high`` default to its bounds).

    Parameters
    ----------
    low, high:
        Bounds of the uniform distribution; None takes the action space's (finite) bounds.
    """

    name = "uniform"

    def __init__(self, low: Optional[float] = None, high: Optional[float] = None) -> None:
        self.low, self.high = low, high
        self._lo = self._hi = None

    def reset(self, venv: VectorTaskEnv) -> None:
        """Read the action bounds of ``venv``."""
        space = venv.single_action_space
        lo = np.asarray(space.low, dtype=np.float64) if self.low is None else \
            np.full(venv.act_dim, float(self.low))
        hi = np.asarray(space.high, dtype=np.float64) if self.high is None else \
            np.full(venv.act_dim, float(self.high))
        if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or (lo > hi).any():
            raise ValueError(f"UniformPolicy needs finite bounds with low <= high; got low {lo}, "
                             f"high {hi} (give low= and high= for an unbounded action space)")
        self._lo, self._hi = lo, hi

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, act_dim) for observations (B, obs_dim)."""
        if self._lo is None:
            raise RuntimeError("UniformPolicy.reset(venv) must be called before use "
                               "(collect() does it)")
        return rng.uniform(self._lo, self._hi, size=(obs.shape[0], self._lo.shape[0]))

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "low": self.low, "high": self.high}


class TensegrityGaitPolicy:
    """The scripted open-loop rolling gait of :class:`aedist_ros.sim.gait.OpenLoopGait`.

    Every environment of the batch gets the gait's action for the current step (the gait
    assumes each episode starts from the resting pose, as ``TensegrityEnv.reset`` does), plus
    optional i.i.d. Gaussian action noise.

    Parameters
    ----------
    noise:
        Standard deviation of the Gaussian noise added to every action entry (0.0: the pure
        gait; the episodes then differ only by the environments' reset noise).
    contract_s, release_s:
        Gait timing (seconds a phase holds its cable pattern, then neutral actions); the
        defaults are :class:`OpenLoopGait`'s 1.5 s and 1.0 s.
    """

    name = "gait"

    def __init__(self, noise: float = 0.0, contract_s: float = 1.5,
                 release_s: float = 1.0) -> None:
        if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
            raise ValueError(f"noise must be a finite number >= 0, got {noise!r}")
        self.noise = float(noise)
        self.contract_s, self.release_s = float(contract_s), float(release_s)
        self._gait = None
        self._t = 0

    def reset(self, venv: VectorTaskEnv) -> None:
        """Build the gait for ``venv``'s cable layout and step length; restart at step 0."""
        from aedist_ros.sim.gait import OpenLoopGait
        env = venv.envs[0]
        if not hasattr(env, "layout"):
            raise ValueError(f"TensegrityGaitPolicy drives the tensegrity_incline family, got "
                             f"environments of family {env.family!r}")
        self._gait = OpenLoopGait(env.layout.cables, env.dt, contract_s=self.contract_s,
                                  release_s=self.release_s)
        self._t = 0

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, 24) for the current step; advances the gait by one step."""
        if self._gait is None:
            raise RuntimeError("TensegrityGaitPolicy.reset(venv) must be called before use "
                               "(collect() does it)")
        a = np.tile(self._gait.action(self._t), (obs.shape[0], 1))
        self._t += 1
        if self.noise > 0:
            a = a + self.noise * rng.standard_normal(a.shape)
        return a

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "noise": self.noise, "contract_s": self.contract_s,
                "release_s": self.release_s}


#: Ant legs in actuator order (fl, fr, bl, br): sign that makes a positive hip torque swing the
#: foot towards +x. A leg at azimuth theta moves its foot by r * (-sin theta, cos theta) per
#: radian of counter-clockwise hip rotation, so the x component is positive where sin theta < 0
#: (fr at -45 deg, br at -135 deg) and negative for fl (45 deg) and bl (135 deg).
ANT_HIP_SIGN = np.array([-1.0, 1.0, -1.0, 1.0])
#: Gait phase of each leg (fl, fr, bl, br): a diagonal trot, fl with br and fr with bl.
ANT_LEG_PHASE = np.array([0.0, math.pi, math.pi, 0.0])


class AntGaitPolicy:
    """Scripted open-loop trot for the Ant whose travel direction is set by ``direction``.

    At environment step ``t`` (phase ``p = 2 pi t dt / period_s + ANT_LEG_PHASE[leg]``)::

        hip_leg   = hip_amplitude   * ANT_HIP_SIGN[leg] * sin(p)
        ankle_leg = ankle_amplitude * sin(p - direction * phase_offset)

    (normalised torques; then i.i.d. Gaussian noise of std ``noise``). With ``direction = +1``
    the ankle presses the foot down while the hip sweeps it backwards and lifts it while it
    swings forwards, so the feet push the torso towards +x; ``direction = -1`` flips the sign of
    the hip-to-ankle phase offset, the feet push while swinging forwards and the torso travels
    towards -x. The defaults were chosen by a small grid search over period and amplitudes
    (the ant is light and its motors strong: larger torques make it hop out of the healthy
    height range) and give about +0.4 m/s and -0.4 m/s on every reset seed tried; the run
    measures and reports the speeds of the data it actually uses.

    Parameters
    ----------
    direction:
        +1 (forward, +x) or -1 (backward, -x).
    period_s:
        Gait period in seconds (1.5).
    hip_amplitude:
        Hip torque amplitude, normalised units (0.1 = 15 N m).
    ankle_amplitude:
        Ankle torque amplitude, normalised units (0.05 = 7.5 N m).
    phase_offset:
        Magnitude of the hip-to-ankle phase offset in radians (pi / 2).
    noise:
        Standard deviation of the Gaussian action noise (0.02), which makes the episodes differ
        beyond the reset noise, like a stochastic policy.
    """

    name = "ant_gait"

    def __init__(self, direction: int = 1, period_s: float = 1.5, hip_amplitude: float = 0.1,
                 ankle_amplitude: float = 0.05, phase_offset: float = math.pi / 2,
                 noise: float = 0.02) -> None:
        if direction not in (1, -1):
            raise ValueError(f"direction must be +1 (forward) or -1 (backward), "
                             f"got {direction!r}")
        for key, val, lo_open in (("period_s", period_s, True), ("hip_amplitude", hip_amplitude,
                                                                 False),
                                  ("ankle_amplitude", ankle_amplitude, False),
                                  ("phase_offset", phase_offset, False), ("noise", noise, False)):
            ok = isinstance(val, (int, float)) and not isinstance(val, bool) and \
                math.isfinite(val) and (val > 0 if lo_open else val >= 0)
            if not ok:
                raise ValueError(f"{key} must be a finite number {'>' if lo_open else '>='} 0, "
                                 f"got {val!r}")
        self.direction = int(direction)
        self.period_s = float(period_s)
        self.hip_amplitude = float(hip_amplitude)
        self.ankle_amplitude = float(ankle_amplitude)
        self.phase_offset = float(phase_offset)
        self.noise = float(noise)
        self._dt: Optional[float] = None
        self._t = 0

    def reset(self, venv: VectorTaskEnv) -> None:
        """Read the step length of ``venv`` (an Ant family) and restart at step 0."""
        if venv.act_dim != 8:
            raise ValueError(f"AntGaitPolicy drives the 8-motor Ant, got an action dimension "
                             f"of {venv.act_dim}")
        self._dt = float(venv.envs[0].dt)
        self._t = 0

    def action(self, step: int) -> np.ndarray:
        """The noise-free action (8,) at environment step ``step``."""
        if self._dt is None:
            raise RuntimeError("AntGaitPolicy.reset(venv) must be called before use")
        p = 2.0 * math.pi * step * self._dt / self.period_s + ANT_LEG_PHASE
        a = np.empty(8)
        a[0::2] = self.hip_amplitude * ANT_HIP_SIGN * np.sin(p)
        a[1::2] = self.ankle_amplitude * np.sin(p - self.direction * self.phase_offset)
        return a

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, 8) for the current step; advances the gait by one step."""
        a = np.tile(self.action(self._t), (obs.shape[0], 1))
        self._t += 1
        if self.noise > 0:
            a = a + self.noise * rng.standard_normal(a.shape)
        return a

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "direction": self.direction, "period_s": self.period_s,
                "hip_amplitude": self.hip_amplitude, "ankle_amplitude": self.ankle_amplitude,
                "phase_offset": self.phase_offset, "noise": self.noise}


class ExpertPolicy:
    """A :class:`~aedist_ros.learn.policy.GaussianMLPPolicy` (e.g. a cached TRPO expert).

    Parameters
    ----------
    policy:
        The policy; its ``act(obs, generator=rng, deterministic=...)`` gives the actions.
    label:
        Name used in reports.
    deterministic:
        Use the mean action instead of sampling.
    """

    def __init__(self, policy: Any, label: str = "expert", deterministic: bool = False) -> None:
        if not hasattr(policy, "act"):
            raise TypeError(f"policy must have an act(obs, ...) method, got {type(policy)!r}")
        self.policy, self.name, self.deterministic = policy, str(label), bool(deterministic)

    def __call__(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Actions (B, act_dim) sampled from the policy with ``rng``."""
        return self.policy.act(obs, deterministic=self.deterministic, generator=rng)

    def describe(self) -> dict:
        """JSON-ready description."""
        return {"name": self.name, "deterministic": self.deterministic}


def _describe(policy_fn: Any) -> dict:
    if hasattr(policy_fn, "describe"):
        return policy_fn.describe()
    return {"name": getattr(policy_fn, "__name__", type(policy_fn).__name__)}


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
        obs = np.empty((horizon + 1, n, venv.obs_dim))
        acts = np.empty((horizon, n, venv.act_dim))
        rew = np.zeros((horizon, n))
        mask = np.zeros((horizon, n), dtype=bool)
        obs[0] = venv.reset(seed=reset_base)
        rng = make_rng(policy_seed)
        if hasattr(policy_fn, "reset"):
            policy_fn.reset(venv)
        lo = np.asarray(venv.single_action_space.low, dtype=np.float64)
        hi = np.asarray(venv.single_action_space.high, dtype=np.float64)
        n_term = n_div = steps = 0
        tensegrity = family == "tensegrity_incline"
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
            if tensegrity:
                keep &= ~ended
                n_div += int(ended.sum())
            else:
                n_term += int(ended.sum())
            mask[t] = keep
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


# --------------------------------------------------------------------------- metrics
#: Metric hyperparameters of the full run, per kind (everything else: the kind's defaults).
#: ae/vae: up to 80 epochs with early stopping (patience 10) on held-out source episodes;
#: recurrent: windows of 8 steps taken every 4 steps, 25 epochs; rbm: 30 CD-1 epochs.
DEFAULT_METRIC_CONFIGS: dict = {
    "ae": {"epochs": 80, "patience": 10},
    "vae": {"epochs": 80, "patience": 10},
    "recurrent": {"epochs": 25, "window": 8, "stride": 4, "patience": 5},
    "rbm": {"epochs": 30},
}
#: Metric hyperparameters of ``--quick`` and of the CI tests (fewer epochs).
QUICK_METRIC_CONFIGS: dict = {
    "ae": {"epochs": 40, "patience": 10},
    "vae": {"epochs": 40, "patience": 10},
    "recurrent": {"epochs": 8, "window": 8, "stride": 4, "patience": 3},
    "rbm": {"epochs": 15},
}


def fit_metric(kind: str, source: TransitionSet, config: Optional[Mapping[str, Any]] = None,
               seed: int = 0):
    """A ``kind`` metric fitted on ``canonical_order(source)`` with ``seed``."""
    if kind not in metric_kinds():
        raise ValueError(f"unknown metric kind {kind!r}; allowed: {metric_kinds()}")
    return make_metric(kind, **dict(config or {})).fit(canonical_order(source), seed=seed)


def cross_matrix(train_sets: Mapping[str, TransitionSet], eval_sets: Mapping[str, TransitionSet],
                 kind: str = "ae", config: Optional[Mapping[str, Any]] = None, seed: int = 0,
                 sources: Optional[Sequence[str]] = None) -> tuple:
    """``(sources, targets, M, results, fit_seconds)`` with ``M[i, j]`` = metric fitted on
    ``train_sets[sources[i]]`` scored on ``eval_sets[targets[j]]``.

    ``train_sets`` and ``eval_sets`` must hold independent episodes of the same tasks (keys);
    the diagonal is then a held-out self-distance. ``sources`` restricts the rows (default all
    keys); the targets are always every key of ``eval_sets``. Every metric uses the same
    ``seed``, so differences between rows come from the data.
    """
    if not isinstance(eval_sets, Mapping) or not eval_sets:
        raise ValueError("eval_sets must be a non-empty dict {task_name: TransitionSet}")
    targets = list(eval_sets)
    sources = list(train_sets) if sources is None else list(sources)
    missing = [s for s in sources if s not in train_sets]
    if missing:
        raise ValueError(f"sources {missing} have no train set; train sets: {list(train_sets)}")
    m = np.full((len(sources), len(targets)), np.nan)
    results: dict = {}
    fit_seconds: dict = {}
    for i, src in enumerate(sources):
        t0 = time.perf_counter()
        metric = fit_metric(kind, train_sets[src], config, seed)
        fit_seconds[src] = time.perf_counter() - t0
        results[src] = {}
        for j, tgt in enumerate(targets):
            res = metric.score(eval_sets[tgt])
            results[src][tgt] = res
            if res.ok:
                m[i, j] = res.value
    return sources, targets, m, results, fit_seconds


def order_independence(metric: Any, target: TransitionSet, seed: int = 0) -> dict:
    """Score ``target`` and a row-shuffled copy with the fitted ``metric``.

    Returns ``{"value", "shuffled_value", "identical", "abs_diff"}``; ``identical`` is exact
    float equality.
    """
    perm = make_rng(seed).permutation(len(target))
    a = metric.score(target).value
    b = metric.score(target.subset(perm)).value
    return {"value": a, "shuffled_value": b, "identical": bool(a == b),
            "abs_diff": None if a is None or b is None else abs(a - b)}


def source_order_independence(kind: str, source: TransitionSet, target: TransitionSet,
                              config: Optional[Mapping[str, Any]] = None,
                              seed: int = 0) -> dict:
    """Fit on ``source`` and on a row-shuffled copy of it; score ``target`` with both.

    With :func:`fit_metric` (which trains on :func:`canonical_order`) the two values must be
    identical; ``raw_shuffled_value`` is what a fit on the shuffled rows *without*
    canonicalisation gives (the training minibatches follow the row order).
    """
    perm = make_rng(seed).permutation(len(source))
    shuffled = source.subset(perm)
    a = fit_metric(kind, source, config, seed).score(target).value
    b = fit_metric(kind, shuffled, config, seed).score(target).value
    raw = make_metric(kind, **dict(config or {})).fit(shuffled, seed=seed).score(target).value
    return {"value": a, "shuffled_value": b, "identical": bool(a == b),
            "raw_shuffled_value": raw, "raw_abs_diff": abs(raw - a)}


def is_increasing(values: Sequence[float]) -> bool:
    """True when ``values`` is strictly increasing (and finite)."""
    v = [float(x) for x in values]
    return all(math.isfinite(x) for x in v) and all(b > a for a, b in zip(v, v[1:]))


def _spearman(x: Sequence[float], y: Sequence[float]) -> Optional[float]:
    from scipy.stats import spearmanr
    if len(x) < 3:
        return None
    r = spearmanr(x, y).statistic
    return None if not np.isfinite(r) else float(r)


# --------------------------------------------------------------------------- budgets
@dataclass
class SanityBudget:
    """Data and metric budget of a sanity run (the full run's defaults; see :meth:`quick`)."""

    inclines: tuple = (-30.0, -20.0, -10.0, 0.0, 10.0, 20.0, 30.0)
    """Tensegrity inclines (degrees) of the sweep matrix; must contain 0 and 30."""
    tensegrity_policies: tuple = ("uniform", "gait")
    """Behaviours collected on every incline: 'uniform' random actions, the scripted 'gait'."""
    tensegrity_train_episodes: int = 12
    """Tensegrity episodes per incline the metric is trained on."""
    tensegrity_eval_episodes: int = 6
    """Independent tensegrity episodes per incline that are scored (held out)."""
    tensegrity_horizon: int = 150
    """Steps per tensegrity episode (150 x 50 ms = 7.5 s, three gait flips)."""
    gait_noise: float = 0.05
    """Std of the Gaussian action noise added to the tensegrity gait."""
    ant_train_episodes: int = 16
    """Ant episodes per direction the metric is trained on."""
    ant_eval_episodes: int = 8
    """Independent Ant episodes per direction that are scored."""
    ant_horizon: int = 200
    """Steps per Ant episode (200 x 50 ms = 10 s, MAML's Ant horizon)."""
    matrix_kinds: tuple = ("ae",)
    """Metric kinds computed on the full incline source x target matrix."""
    row_kinds: tuple = ("ae", "vae", "recurrent", "rbm")
    """Metric kinds computed on the 0-degree source row and on the Ant 2x2 matrices."""
    extra_metric_seeds: int = 2
    """Extra metric seeds for the ae 0-degree row (its spread over seeds is reported)."""
    metric_configs: dict = field(default_factory=lambda: {k: dict(v) for k, v in
                                                          DEFAULT_METRIC_CONFIGS.items()})
    """Hyperparameters per metric kind (see :data:`DEFAULT_METRIC_CONFIGS`)."""

    @classmethod
    def quick(cls) -> "SanityBudget":
        """The ``--quick`` budget: inclines 0..30, fewer and shorter episodes, fewer epochs."""
        return cls(inclines=(0.0, 10.0, 20.0, 30.0), tensegrity_train_episodes=8,
                   tensegrity_eval_episodes=4, tensegrity_horizon=100, ant_train_episodes=8,
                   ant_eval_episodes=4, ant_horizon=150,
                   metric_configs={k: dict(v) for k, v in QUICK_METRIC_CONFIGS.items()})

    def __post_init__(self) -> None:
        self.inclines = tuple(float(v) for v in self.inclines)
        if 0.0 not in self.inclines or 30.0 not in self.inclines:
            raise ValueError(f"inclines must contain 0 and 30 (the sanity pair), got "
                             f"{list(self.inclines)}")
        bad = [p for p in self.tensegrity_policies if p not in ("uniform", "gait")]
        if bad or not self.tensegrity_policies:
            raise ValueError(f"tensegrity_policies must be a non-empty subset of "
                             f"['uniform', 'gait'], got {list(self.tensegrity_policies)}")
        if isinstance(self.extra_metric_seeds, bool) or not isinstance(
                self.extra_metric_seeds, (int, np.integer)) or self.extra_metric_seeds < 0:
            raise ValueError(f"extra_metric_seeds must be an integer >= 0, got "
                             f"{self.extra_metric_seeds!r}")
        for name in ("tensegrity_train_episodes", "tensegrity_eval_episodes",
                     "tensegrity_horizon", "ant_train_episodes", "ant_eval_episodes",
                     "ant_horizon"):
            _check_pos_int(name, getattr(self, name))
        for name in ("matrix_kinds", "row_kinds"):
            bad = [k for k in getattr(self, name) if k not in metric_kinds()]
            if bad:
                raise ValueError(f"{name} has unknown metric kinds {bad}; allowed: "
                                 f"{metric_kinds()}")
        if "ae" not in self.matrix_kinds or "ae" not in self.row_kinds:
            raise ValueError("matrix_kinds and row_kinds must include 'ae'")


def _label(incline: float) -> str:
    return f"{incline:g}deg"


def _tensegrity_policy(name: str, budget: SanityBudget):
    return UniformPolicy() if name == "uniform" else TensegrityGaitPolicy(noise=budget.gait_noise)


# --------------------------------------------------------------------------- the run
def _machine() -> dict:
    import mujoco
    import torch
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {"machine": platform.machine(), "system": platform.system(),
            "processor": platform.processor() or None, "cpu_count": os.cpu_count(),
            "python": platform.python_version(), "numpy": np.__version__,
            "torch": torch.__version__, "mujoco": mujoco.__version__,
            "torch_threads": torch.get_num_threads(),
            "loadavg_start": None if load is None else [round(v, 2) for v in load]}


def _result_summary(res: Any, k: int = 5) -> dict:
    return {"value": res.value, "std": res.std, "n": res.n, "status": res.status,
            "top_dims": [[nm, round(v, 6)] for nm, v in res.top_dims(k)]}


def _matrix_entry(sources, targets, m, results, fit_seconds) -> dict:
    return {"sources": sources, "targets": targets,
            "matrix": [[None if not np.isfinite(v) else float(v) for v in row] for row in m],
            "cells": {s: {t: _result_summary(results[s][t]) for t in targets} for s in sources},
            "fit_seconds": {s: round(v, 3) for s, v in fit_seconds.items()}}


def _collect_stats(ts: TransitionSet, velocity_name: str) -> dict:
    md = ts.metadata
    return {"task": md["task_name"], "policy": md["policy"], "seed": md["seed"],
            "n_episodes": md["n_episodes"], "horizon": md["horizon"],
            "n_transitions": len(ts), "env_steps": md["env_steps"],
            "n_terminated": md["n_terminated"], "n_diverged": md["n_diverged"],
            "reset_seeds": md["reset_seeds"], "speed": mean_speed(ts, velocity_name)}


def _log(verbose: bool, msg: str) -> None:
    if verbose:
        print(msg, file=sys.stderr, flush=True)


def run_sanity(budget: Optional[SanityBudget] = None, seed: int = 0,
               ant_experts: Optional[str] = None, verbose: bool = False) -> dict:
    """Collect the data, compute every sanity figure and return the JSON-ready report.

    Args:
      budget: data/metric budget (default :class:`SanityBudget` (), the full run).
      seed: base seed; every collection and metric seed is derived from it (recorded).
      ant_experts: optional expert cache directory (:mod:`aedist_ros.learn.experts`); when it
        holds both ``ant_direction`` experts an extra Ant matrix with expert behaviour is added.
      verbose: progress lines on stderr.
    """
    import torch
    budget = SanityBudget() if budget is None else budget
    make_rng(seed)
    t_run = time.perf_counter()
    cpu_run = time.process_time()
    report: dict = {"schema": SCHEMA, "seed": int(seed),
                    "budget": _jsonable(dataclasses.asdict(budget)), "machine": _machine(),
                    "timing": {}, "collections": {}, "checks": []}
    metric_seed = derive_seed(seed, "metric")
    report["metric_seed"] = metric_seed
    cfgs = budget.metric_configs
    checks = report["checks"]

    def check(name: str, claim: str, passed: bool, required: bool = True,
              **values: Any) -> None:
        checks.append({"name": name, "claim": claim, "passed": bool(passed),
                       "required": bool(required), "values": _jsonable(values)})

    # ---------------- tensegrity
    report["tensegrity"] = {}
    ten_sets: dict = {}
    for pname in budget.tensegrity_policies:
        t0 = time.perf_counter()
        train, evals = {}, {}
        for inc in budget.inclines:
            lab = _label(inc)
            for split, n_ep, store in (("train", budget.tensegrity_train_episodes, train),
                                       ("eval", budget.tensegrity_eval_episodes, evals)):
                s = derive_seed(seed, "tensegrity", pname, lab, split)
                ts = collect("tensegrity_incline", tensegrity_task(inc),
                             _tensegrity_policy(pname, budget), n_ep,
                             budget.tensegrity_horizon, s, task_id=lab)
                store[lab] = ts
                report["collections"][f"tensegrity/{pname}/{lab}/{split}"] = \
                    _collect_stats(ts, "com_vx")
        t_collect = time.perf_counter() - t0
        ten_sets[pname] = (train, evals)
        _log(verbose, f"tensegrity/{pname}: collected in {t_collect:.1f} s")
        src = _label(0.0)
        labels = [_label(v) for v in budget.inclines]
        entry: dict = {"labels": labels, "inclines": list(budget.inclines), "source": src,
                       "policy": _describe(_tensegrity_policy(pname, budget)), "matrix": {},
                       "row0": {}}
        t1 = time.perf_counter()
        for kind in budget.matrix_kinds:
            out = cross_matrix(train, evals, kind, cfgs.get(kind), metric_seed)
            entry["matrix"][kind] = _matrix_entry(*out)
            _log(verbose, f"tensegrity/{pname}: {kind} matrix done")
        for kind in budget.row_kinds:
            if kind in entry["matrix"]:
                mat = entry["matrix"][kind]
                i = mat["sources"].index(src)
                row = dict(zip(mat["targets"], mat["matrix"][i]))
                cells = mat["cells"][src]
            else:
                out = cross_matrix(train, evals, kind, cfgs.get(kind), metric_seed,
                                   sources=[src])
                e = _matrix_entry(*out)
                row = dict(zip(e["targets"], e["matrix"][0]))
                cells = e["cells"][src]
            entry["row0"][kind] = {"values": row, "cells": cells}
            _log(verbose, f"tensegrity/{pname}: {kind} row done")
        # spread over metric seeds (initialisation, split, minibatches) of the ae 0-degree row
        spread = {}
        for k in range(1, budget.extra_metric_seeds + 1):
            ms = derive_seed(seed, "metric", k)
            out = cross_matrix(train, evals, "ae", cfgs.get("ae"), ms, sources=[src])
            spread[str(ms)] = dict(zip(out[1], [float(v) for v in out[2][0]]))
        spread[str(metric_seed)] = dict(entry["row0"]["ae"]["values"])
        entry["ae_row0_metric_seeds"] = spread
        entry["seconds"] = {"collect": round(t_collect, 2),
                            "metrics": round(time.perf_counter() - t1, 2)}
        report["tensegrity"][pname] = entry
        # checks on the 0-degree row
        sweep = [_label(v) for v in sorted(v for v in budget.inclines if v >= 0)]
        down = [_label(v) for v in sorted((v for v in budget.inclines if v <= 0), reverse=True)]
        for ms, vals in spread.items():
            check(f"tensegrity/{pname}/ae/sweep_increasing/metric_seed_{ms}",
                  f"ae: AEDist(0->{{{', '.join(s[:-3] for s in sweep)}}}) strictly increasing "
                  f"with metric seed {ms}, {pname} behaviour",
                  is_increasing([vals[s] for s in sweep]), values=[vals[s] for s in sweep])
        for kind, r in entry["row0"].items():
            vals = r["values"]
            check(f"tensegrity/{pname}/{kind}/self_below_30",
                  f"{kind}: AEDist(0->0, held out) < AEDist(0->30), {pname} behaviour",
                  vals[src] < vals[_label(30.0)], self=vals[src], cross_30=vals[_label(30.0)])
            check(f"tensegrity/{pname}/{kind}/sweep_increasing",
                  f"{kind}: AEDist(0->{{{', '.join(s[:-3] for s in sweep)}}}) strictly "
                  f"increasing, {pname} behaviour",
                  is_increasing([vals[s] for s in sweep]), values=[vals[s] for s in sweep])
            if len(down) > 1:
                check(f"tensegrity/{pname}/{kind}/sweep_increasing_downhill",
                      f"{kind}: AEDist(0->{{{', '.join(s[:-3] for s in down)}}}) strictly "
                      f"increasing, {pname} behaviour",
                      is_increasing([vals[s] for s in down]), values=[vals[s] for s in down])
        # whole-matrix observation: distance against |incline difference| per source
        mat = entry["matrix"]["ae"]
        m = np.array(mat["matrix"], dtype=float)
        incl = np.array(budget.inclines)
        per_row = {}
        for i, s_lab in enumerate(mat["sources"]):
            d = np.abs(incl - incl[i])
            up = [m[i, j] for j in np.argsort(incl) if incl[j] >= incl[i]]
            down = [m[i, j] for j in np.argsort(-incl) if incl[j] <= incl[i]]
            per_row[s_lab] = {"spearman_abs_diff": _spearman(d, m[i]),
                              "monotone_both_sides": is_increasing(up) and is_increasing(down),
                              "diagonal_is_row_min": bool(np.argmin(m[i]) == i)}
        entry["matrix_rows"] = per_row
        check(f"tensegrity/{pname}/ae/all_rows_monotone",
              f"ae: in every source row AEDist increases strictly with the incline difference "
              f"on both sides of the source ({pname} behaviour; an observation, not a "
              f"requirement)", all(v["monotone_both_sides"] for v in per_row.values()),
              required=False, rows={k: v["monotone_both_sides"] for k, v in per_row.items()})
        check(f"tensegrity/{pname}/ae/diagonal_is_row_min",
              f"ae: every source's held-out self distance is the smallest in its row "
              f"({pname} behaviour; an observation, not a requirement)",
              all(v["diagonal_is_row_min"] for v in per_row.values()), required=False,
              rows={k: v["diagonal_is_row_min"] for k, v in per_row.items()})

    # ---------------- ant forward / backward
    t0 = time.perf_counter()
    report["ant"] = {}
    behaviours = {"scripted_gait": {d: AntGaitPolicy(direction=d) for d in (1, -1)}}
    if ant_experts:
        from aedist_ros.learn.experts import ExpertLibrary
        try:
            lib = ExpertLibrary.open(ant_experts, "ant_direction", train_missing=False)
            if all(lib.is_cached(ant_task(d)) for d in (1, -1)):
                behaviours["experts"] = {d: ExpertPolicy(lib.get(ant_task(d)),
                                                         label=f"expert_{d:+d}")
                                         for d in (1, -1)}
                report["ant_experts"] = {"cache": os.fspath(ant_experts),
                                         "config_hash": lib.config_hash}
            else:
                report["ant_experts"] = {"cache": os.fspath(ant_experts),
                                         "skipped": "not both experts are cached"}
        except (FileNotFoundError, ValueError) as exc:
            report["ant_experts"] = {"cache": os.fspath(ant_experts), "skipped": str(exc)}
    names = {1: "fwd", -1: "bwd"}
    for bname, pols in behaviours.items():
        train, evals = {}, {}
        for d, pol in pols.items():
            for split, n_ep, store in (("train", budget.ant_train_episodes, train),
                                       ("eval", budget.ant_eval_episodes, evals)):
                s = derive_seed(seed, "ant", bname, names[d], split)
                ts = collect("ant_direction", ant_task(d), pol, n_ep, budget.ant_horizon, s,
                             task_id=names[d])
                store[names[d]] = ts
                report["collections"][f"ant/{bname}/{names[d]}/{split}"] = \
                    _collect_stats(ts, "torso_vx")
        entry = {"behaviour": {names[d]: _describe(p) for d, p in pols.items()},
                 "speed": {k: mean_speed(evals[k], "torso_vx") for k in ("fwd", "bwd")},
                 "matrix": {}, "no_position": {}}
        for kind in budget.row_kinds:
            entry["matrix"][kind] = _matrix_entry(*cross_matrix(train, evals, kind,
                                                                cfgs.get(kind), metric_seed))
            _log(verbose, f"ant/{bname}: {kind} matrix done")
        # the same without the absolute torso position, which drifts in opposite directions
        drop = ("torso_x", "torso_y")
        tr_np = {k: drop_obs_dims(v, drop) for k, v in train.items()}
        ev_np = {k: drop_obs_dims(v, drop) for k, v in evals.items()}
        entry["no_position"]["ae"] = _matrix_entry(*cross_matrix(tr_np, ev_np, "ae",
                                                                 cfgs.get("ae"), metric_seed))
        entry["no_position"]["dropped"] = list(drop)
        report["ant"][bname] = entry
        sp = entry["speed"]
        if bname == "scripted_gait":
            check("ant/scripted_gait/travels",
                  "the scripted gait moves the torso forward (+x) with direction +1 and "
                  "backward (-x) with direction -1, in every eval episode",
                  sp["fwd"]["episode_min"] > 0 and sp["bwd"]["episode_max"] < 0,
                  fwd=sp["fwd"], bwd=sp["bwd"])
        for kind, mat in list(entry["matrix"].items()) + [("ae_no_position",
                                                           entry["no_position"]["ae"])]:
            m = np.array(mat["matrix"], dtype=float)
            i_f, i_b = mat["sources"].index("fwd"), mat["targets"].index("bwd")
            check(f"ant/{bname}/{kind}/fwd_self_below_cross",
                  f"{kind}: AEDist(fwd->fwd, held out) < AEDist(fwd->bwd) ({bname})",
                  m[i_f, mat["targets"].index("fwd")] < m[i_f, i_b],
                  self=m[i_f, mat["targets"].index("fwd")], cross=m[i_f, i_b])
            j_b = mat["sources"].index("bwd")
            check(f"ant/{bname}/{kind}/bwd_self_below_cross",
                  f"{kind}: AEDist(bwd->bwd, held out) < AEDist(bwd->fwd) ({bname})",
                  m[j_b, i_b] < m[j_b, mat["targets"].index("fwd")],
                  self=m[j_b, i_b], cross=m[j_b, mat["targets"].index("fwd")])
        if bname == "scripted_gait":
            ant_sets = (train, evals)
    report["timing"]["ant_s"] = round(time.perf_counter() - t0, 2)

    # ---------------- order independence (real data)
    t0 = time.perf_counter()
    order: dict = {}
    ten_pol = budget.tensegrity_policies[0]
    src0 = ten_sets[ten_pol][0][_label(0.0)]
    tgt30 = ten_sets[ten_pol][1][_label(30.0)]
    for kind in budget.row_kinds:
        metric = fit_metric(kind, src0, cfgs.get(kind), metric_seed)
        order[f"tensegrity/{ten_pol}/0->30/{kind}"] = order_independence(
            metric, tgt30, derive_seed(seed, "shuffle", kind))
        # refitting gives the value of the sweep (fit_metric is deterministic for a seed)
        ref = report["tensegrity"][ten_pol]["row0"][kind]["values"][_label(30.0)]
        check(f"determinism/tensegrity/{ten_pol}/0->30/{kind}",
              f"{kind}: a refit with the same data and seed reproduces the sweep value",
              order[f"tensegrity/{ten_pol}/0->30/{kind}"]["value"] == ref, sweep=ref,
              refit=order[f"tensegrity/{ten_pol}/0->30/{kind}"]["value"])
    ant_train, ant_eval = ant_sets
    metric = fit_metric("ae", ant_train["fwd"], cfgs.get("ae"), metric_seed)
    order["ant/scripted_gait/fwd->bwd/ae"] = order_independence(
        metric, ant_eval["bwd"], derive_seed(seed, "shuffle", "ant"))
    order["source_order/tensegrity/0->30/ae"] = source_order_independence(
        "ae", src0, tgt30, cfgs.get("ae"), metric_seed)
    report["order_independence"] = order
    for key, v in order.items():
        check(f"order/{key}", "shuffling the rows gives the identical value"
              + (" (source rows, canonical_order before fitting)" if key.startswith("source")
                 else " (target rows)"), v["identical"], value=v["value"],
              shuffled=v["shuffled_value"])
    report["timing"]["order_s"] = round(time.perf_counter() - t0, 2)

    # ---------------- totals
    steps = {"tensegrity": 0, "ant": 0}
    for key, c in report["collections"].items():
        steps[key.split("/")[0]] += c["env_steps"]
    report["env_steps"] = {**steps, "total": steps["tensegrity"] + steps["ant"]}
    # reset seeds of the collections never overlap (train and eval are independent episodes)
    spans = sorted(tuple(c["reset_seeds"]) for c in report["collections"].values())
    overlap = any(b[0] < a[1] for a, b in zip(spans, spans[1:]))
    check("data/independent_episodes", "no two collections share a reset seed (held-out "
          "episodes are independent of the training episodes)", not overlap,
          n_collections=len(spans))
    for pname, e in report["tensegrity"].items():
        report["timing"][f"tensegrity_{pname}_s"] = e["seconds"]
    report["timing"]["wall_s"] = round(time.perf_counter() - t_run, 2)
    report["timing"]["cpu_s"] = round(time.process_time() - cpu_run, 2)
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    report["machine"]["loadavg_end"] = None if load is None else [round(v, 2) for v in load]
    report["machine"]["torch_threads"] = torch.get_num_threads()
    report["all_passed"] = all(c["passed"] for c in checks if c["required"])
    return report


# --------------------------------------------------------------------------- outputs
def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def render_markdown(report: Mapping[str, Any], command: Optional[str] = None) -> str:
    """The Markdown report (tables of every measured value) of a :func:`run_sanity` report."""
    b = report["budget"]
    mach = report["machine"]
    out = ["# AEDist sanity on the project's environments\n",
           "Generated by `aedist_ros/experiments/sanity.py` from `aedist_sanity.json` (every "
           "number below is read from it).\n"]
    if command:
        out.append(f"Command: `{command}`\n")
    req = [c for c in report["checks"] if c.get("required", True)]
    n_pass = sum(c["passed"] for c in req)
    out.append(f"Seed {report['seed']} (metric seed {report['metric_seed']}); "
               f"{report['env_steps']['total']} env steps "
               f"({report['env_steps']['tensegrity']} tensegrity, "
               f"{report['env_steps']['ant']} Ant); wall time {report['timing']['wall_s']} s, "
               f"CPU time {report['timing']['cpu_s']} s on {mach['machine']} with "
               f"{mach['cpu_count']} CPUs (torch threads {mach['torch_threads']}; load average "
               f"{mach['loadavg_start']} at start, {mach['loadavg_end']} at end: the machine was "
               f"shared with other jobs). Required checks passed: **{n_pass} / "
               f"{len(req)}**.\n")
    out.append("## Summary (`ae`, rows = source train set, columns = target eval set)\n")
    for pname, e in report["tensegrity"].items():
        v = e["row0"]["ae"]["values"]
        pos = [lab for lab, inc in zip(e["labels"], e["inclines"]) if inc >= 0]
        out.append(f"* Tensegrity, `{pname}`: AEDist(0 -> 0, held out) = {v[_label(0.0)]:.4g} "
                   f"< AEDist(0 -> 30) = {v[_label(30.0)]:.4g} (ratio "
                   f"{v[_label(30.0)] / v[_label(0.0)]:.3g}); sweep 0 -> "
                   + ", ".join(f"{lab[:-3]}: {v[lab]:.4g}" for lab in pos)
                   + (" (strictly increasing)" if is_increasing([v[lab] for lab in pos])
                      else " (NOT strictly increasing)") + ".\n")
    for bname, e in report["ant"].items():
        m = e["matrix"]["ae"]["matrix"]
        out.append(f"* Ant `{bname}` (behaviour, not dynamics): fwd->fwd {m[0][0]:.4g} < "
                   f"fwd->bwd {m[0][1]:.4g}; bwd->bwd {m[1][1]:.4g} < bwd->fwd {m[1][0]:.4g}; "
                   f"torso speeds {e['speed']['fwd']['mean']:+.3g} m/s (fwd) and "
                   f"{e['speed']['bwd']['mean']:+.3g} m/s (bwd).\n")
    same = all(v["identical"] for v in report["order_independence"].values())
    verdict = ("every shuffled case gives the bit-identical value" if same
               else "NOT every shuffled case is identical")
    out.append(f"* Order independence: {verdict} ({len(report['order_independence'])} "
               "cases).\n")
    out.append("## Protocol\n")
    out.append(
        "* AEDist(A -> B) = mean per-tuple reconstruction MSE of B's `<s, a, s'>` tuples, "
        "standardised with A's statistics, by an autoencoder trained on A's tuples (seed "
        "paper 2.1-2.4). The other kinds (`vae`, `recurrent`, `rbm`) replace the autoencoder.\n"
        "* Every task is collected twice with independent reset seeds and policy noise: a "
        "*train* set (the metric is fitted on it) and an *eval* set (scored). Cell "
        "`M[i, j]` = metric fitted on train(i), scored on eval(j): the diagonal is a "
        "**held-out** self-distance and every cell of a row scores the same amount of data.\n"
        f"* Tensegrity: {b['tensegrity_train_episodes']} train + "
        f"{b['tensegrity_eval_episodes']} eval episodes of {b['tensegrity_horizon']} steps "
        f"(50 ms each) per incline and behaviour. Behaviours: `uniform` = i.i.d. uniform "
        f"actions in [-1, 1]^24; `gait` = the scripted open-loop rolling gait of "
        f"`aedist_ros/sim/gait.py` plus N(0, {b['gait_noise']}^2) action noise. Both are open "
        "loop, so the action distribution is the same on every incline and any difference "
        "between tasks comes from the dynamics.\n"
        f"* Ant: {b['ant_train_episodes']} train + {b['ant_eval_episodes']} eval episodes of "
        f"{b['ant_horizon']} steps per direction. **The Ant's dynamics are identical for "
        "forward and backward** (the direction only enters the reward, which is not in the "
        "tuple), so AEDist fwd/bwd measures a **behaviour** difference, not a dynamics "
        "difference. Behaviour: a scripted open-loop trot (`AntGaitPolicy`) whose travel "
        "direction flips with the sign of the hip-to-ankle phase offset; its measured speeds "
        "are below.\n"
        "* Metric hyperparameters (everything else at the kind's defaults): "
        + "; ".join(f"`{k}` {v}" for k, v in b["metric_configs"].items()) + ".\n")

    for pname, e in report["tensegrity"].items():
        out.append(f"## Tensegrity incline sweep, `{pname}` behaviour\n")
        labels = e["labels"]
        speeds = [report["collections"][f"tensegrity/{pname}/{lab}/eval"]["speed"]["mean"]
                  for lab in labels]
        spreads = [report["collections"][f"tensegrity/{pname}/{lab}/eval"]["speed"]["std"]
                   for lab in labels]
        out.append("Centre-of-mass velocity along the heading over the eval sets' steps (m/s; "
                   "positive = uphill):\n")
        out.append(_table(["incline"] + labels, [["com_vx mean"] + speeds,
                                                 ["com_vx std"] + spreads]))
        mat = e["matrix"]["ae"]
        out.append("\n`ae` matrix, rows = source (train set), columns = target (eval set):\n")
        out.append(to_markdown(np.array(mat["matrix"], dtype=float), labels))
        out.append("\nPer source row: Spearman correlation of AEDist with |incline difference|, "
                   "whether it increases strictly on both sides of the source, and whether the "
                   "held-out diagonal is the row minimum:\n")
        out.append(_table(["source", "Spearman", "monotone both sides", "diagonal = row min"],
                          [[k, v["spearman_abs_diff"], v["monotone_both_sides"],
                            v["diagonal_is_row_min"]] for k, v in e["matrix_rows"].items()]))
        beaten = []
        m = np.array(mat["matrix"], dtype=float)
        for i, s_lab in enumerate(mat["sources"]):
            j = int(np.argmin(m[i]))
            if j != i:
                beaten.append(f"{s_lab} -> {labels[j]} {m[i, j]:.4g} < {s_lab} -> {s_lab} "
                              f"{m[i, i]:.4g}")
        if beaten:
            out.append("\nObservation (not a requirement): in some rows another target scores "
                       "below the held-out self distance: " + "; ".join(beaten) + ". AEDist is "
                       "not symmetric: a source whose tuples spread wider (see the com_vx std "
                       "above: on steep inclines the robot slides and rolls downhill over a "
                       "wide range of speeds) can reconstruct a narrower target about as well "
                       "as its own held-out episodes, while the narrow source does not "
                       "reconstruct the wide target (compare the two cells across the "
                       "diagonal); these cells are consistent with that asymmetry.\n")
        pos = [lab for lab, inc in zip(labels, e["inclines"]) if inc >= 0]
        out.append(f"\nSource {e['source']}, every metric kind (targets = eval sets):\n")
        rows = []
        for kind, r in e["row0"].items():
            vals = [r["values"][lab] for lab in labels]
            rows.append([kind] + vals + [is_increasing([r["values"][lab] for lab in pos])])
        out.append(_table(["kind"] + labels + ["0->0..30 increasing"], rows))
        spread = e.get("ae_row0_metric_seeds") or {}
        if len(spread) > 1:
            out.append(f"\n`ae` on the {e['source']} row with {len(spread)} metric seeds "
                       "(initialisation, held-out split, minibatch order; same data):\n")
            out.append(_table(["metric seed"] + labels + ["0->0..30 increasing"],
                              [[k] + [v[lab] for lab in labels]
                               + [is_increasing([v[lab] for lab in pos])]
                               for k, v in spread.items()]))
        cell = e["row0"]["ae"]["cells"][_label(30.0)]
        out.append("\nLargest per-dimension errors of `ae` 0 -> 30: "
                   + ", ".join(f"`{nm}` {v:.3g}" for nm, v in cell["top_dims"]) + ".\n")

    for bname, e in report["ant"].items():
        out.append(f"## Ant forward vs backward, `{bname}`\n")
        sp = e["speed"]
        out.append("Torso forward velocity `torso_vx` of the eval sets (m/s; mean, and the "
                   "range of the per-episode means):\n")
        out.append(_table(["behaviour", "mean", "episode min", "episode max"],
                          [[k, v["mean"], v["episode_min"], v["episode_max"]]
                           for k, v in sp.items()]))
        out.append("\nAEDist 2x2 matrices (rows = source train set, columns = target eval set; "
                   "`ae_no_position` drops `torso_x`, `torso_y`, the absolute position that "
                   "drifts in opposite directions, from s and s'):\n")
        rows = []
        mats = list(e["matrix"].items()) + [("ae_no_position", e["no_position"]["ae"])]
        for kind, mat in mats:
            m = mat["matrix"]
            rows.append([kind, m[0][0], m[0][1], m[1][0], m[1][1],
                         m[0][1] / m[0][0], m[1][0] / m[1][1]])
        out.append(_table(["kind", "fwd->fwd", "fwd->bwd", "bwd->fwd", "bwd->bwd",
                           "fwd row ratio", "bwd row ratio"], rows))
        cell = e["matrix"]["ae"]["cells"]["fwd"]["bwd"]
        out.append("\nLargest per-dimension errors of `ae` fwd -> bwd: "
                   + ", ".join(f"`{nm}` {v:.3g}" for nm, v in cell["top_dims"]) + ".\n")
    if "ant_experts" in report:
        out.append(f"\nAnt experts: {report['ant_experts']}\n")

    out.append("## Order independence (real data)\n")
    rows = []
    for k, v in report["order_independence"].items():
        rows.append([k, repr(v["value"]), repr(v["shuffled_value"]), v["identical"]])
    out.append(_table(["case", "value", "shuffled", "identical"], rows))
    so = report["order_independence"].get("source_order/tensegrity/0->30/ae")
    if so:
        out.append(f"\nWithout `canonical_order` a fit on the shuffled source rows gives "
                   f"{so['raw_shuffled_value']:.6g} instead of {so['value']:.6g} (difference "
                   f"{so['raw_abs_diff']:.3g}): the metric's training minibatches follow the "
                   "row order, so `fit_metric` sorts the source by (task, episode, step) "
                   "first. Scoring is order independent by construction (exactly rounded "
                   "mean).\n")

    out.append("## Checks\n")
    out.append(_table(["check", "claim", "required", "passed"],
                      [[c["name"], c["claim"], c.get("required", True), c["passed"]]
                       for c in report["checks"]]))
    out.append("\n## Data and budget\n")
    out.append(_table(["collection", "episodes", "transitions", "env steps", "diverged",
                       "terminated", "mean speed (m/s)"],
                      [[k, c["n_episodes"], c["n_transitions"], c["env_steps"],
                        c["n_diverged"], c["n_terminated"], c["speed"]["mean"]]
                       for k, c in report["collections"].items()]))
    t = report["timing"]
    out.append("\nTiming (s): " + ", ".join(f"{k} {v}" for k, v in t.items()) + ".\n")
    out.append(f"\nSoftware: python {mach['python']}, numpy {mach['numpy']}, torch "
               f"{mach['torch']}, mujoco {mach['mujoco']}.\n")
    return "\n".join(out)


def write_outputs(report: Mapping[str, Any], out_dir: Union[str, os.PathLike],
                  command: Optional[str] = None) -> dict:
    """Write ``aedist_sanity.json``, ``aedist_sanity.md`` and the heatmaps into ``out_dir``.

    Returns ``{kind_of_file: path}``.
    """
    import json
    out_dir = os.fspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    paths = {}
    rep = dict(report)
    if command:
        rep["command"] = command
    paths["json"] = os.path.join(out_dir, "aedist_sanity.json")
    with open(paths["json"], "w", encoding="utf-8") as fh:
        json.dump(_jsonable(rep), fh, indent=1)
        fh.write("\n")
    for pname, e in report["tensegrity"].items():
        mat = e["matrix"]["ae"]
        suffix = "" if pname == "uniform" else f"_{pname}"
        key = f"png_{pname}"
        paths[key] = plot_matrix(
            np.array(mat["matrix"], dtype=float), e["labels"],
            os.path.join(out_dir, f"aedist_sanity_tensegrity{suffix}.png"),
            title=f"AEDist (ae), tensegrity, {pname}: train(src) -> eval(tgt)")
    paths["md"] = os.path.join(out_dir, "aedist_sanity.md")
    with open(paths["md"], "w", encoding="utf-8") as fh:
        fh.write(render_markdown(rep, command))
    return paths


# --------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """The command-line parser of ``python -m aedist_ros.experiments.sanity``."""
    p = argparse.ArgumentParser(
        prog="aedist_sanity",
        description="AEDist sanity properties on the tensegrity incline sweep and Ant "
                    "forward/backward; writes aedist_sanity.json/.md and heatmaps.")
    p.add_argument("--out", default="results", help="output directory (default results/)")
    p.add_argument("--quick", action="store_true",
                   help="small budget (inclines 0..30, few episodes and epochs)")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    p.add_argument("--threads", type=int, default=1,
                   help="torch CPU threads (default 1; the machine is shared)")
    p.add_argument("--ant-experts", default=None, metavar="DIR",
                   help="expert cache (train_experts --cache DIR); adds an Ant matrix with "
                        "the cached ant_direction experts when both exist")
    p.add_argument("--strict", action="store_true", help="exit 1 if any check fails")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """CLI entry point; prints a one-line JSON summary on stdout."""
    import json
    import torch
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.seed < 0:
        parser.error(f"--seed must be a non-negative integer, got {args.seed}")
    if args.threads < 1:
        parser.error(f"--threads must be >= 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    budget = SanityBudget.quick() if args.quick else SanityBudget()
    report = run_sanity(budget, seed=args.seed, ant_experts=args.ant_experts,
                        verbose=not args.quiet)
    cmd = "python -m aedist_ros.experiments.sanity --out " + args.out + \
        (" --quick" if args.quick else "") + (f" --seed {args.seed}" if args.seed else "")
    paths = write_outputs(report, args.out, command=cmd)
    failed = [c["name"] for c in report["checks"] if c["required"] and not c["passed"]]
    observed = [c["name"] for c in report["checks"] if not c["required"] and not c["passed"]]
    print(json.dumps({"all_passed": report["all_passed"], "failed": failed,
                      "observations_not_holding": observed,
                      "wall_s": report["timing"]["wall_s"],
                      "env_steps": report["env_steps"]["total"], "files": paths}))
    return 1 if (args.strict and failed) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
