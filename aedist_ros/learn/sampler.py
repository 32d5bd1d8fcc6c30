"""Batched policy rollouts over many tasks and trajectories at once.

:class:`BatchSampler` owns one vector env (:class:`~aedist_ros.sim.parallel.
ParallelVectorEnv`) of ``num_tasks * trajs_per_task`` environments (or per-task chunks of at
most ``max_envs`` environments) laid out task-major: environment ``i * B + b`` runs
trajectory ``b`` of task ``i``. Every time step does one batched policy forward for all
environments (one batched matrix product per layer even when every task has its own adapted
parameters), so policy inference costs little next to stepping the environments.

With ``num_workers > 1`` the environments are stepped by that many workers (the calling
process and ``num_workers - 1`` worker processes, :class:`~aedist_ros.sim.parallel.
ParallelVectorEnv`); the policy forward stays in the calling process, batched over all
environments, or (``pipeline``, the default with several workers) over each half of the tasks
while the workers step the other half, and the results are bitwise the same for every
``num_workers`` and either way (environment ``i`` always gets reset seed ``seed + i`` and row
``i`` of the actions; the action noise is drawn for the whole batch at once; the halves'
products run on the same memory as the whole batch's). A worker that fails raises
:class:`~aedist_ros.sim.parallel.WorkerError` naming the environment, task and reset seed.

Each task's rollouts come back as an :class:`EpisodeBatch` of time-major tensors ``(T, B, .)``
with the validity mask (the vector env does not auto-reset; steps after an episode ended are
masked out), discounted returns, a per-task linear feature baseline and GAE advantages.
"""
from __future__ import annotations

import inspect
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import torch
from scipy.signal import lfilter

from aedist_ros.learn.baseline import fit_predict
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.seeding import make_rng
from aedist_ros.sim import Task, env_class
from aedist_ros.sim.parallel import (ParallelVectorEnv, WorkerError, available_cores,
                                     check_num_workers)

#: this process's work per time step besides stepping envs (policy forward, noise, buffers)
#: in units of the policy forward alone (measured on the reference Ant batch: 2.3 ms of which
#: the forward 1.0 ms); with the pipeline this process keeps ``(1 - (w - 1) * r) / w`` of the
#: envs, ``r`` that work over the time to step the batch's envs (:meth:`BatchSampler.
#: serial_ratio`), so that its own envs plus that work take as long as another worker's envs
PIPELINE_SERIAL = 2.3

#: ``fill_steps``: at most this many top-up rounds after the first (each adds up to
#: ``trajs_per_task`` episodes per task; only episodes a step or two long need more)
MAX_FILL_ROUNDS = 100

ParamsArg = Union[None, Mapping[str, torch.Tensor], Sequence[Mapping[str, torch.Tensor]]]


def discount_cumsum(x: np.ndarray, discount: float, axis: int = 0) -> np.ndarray:
    """``y[t] = sum_k discount^k x[t + k]`` along ``axis`` (vectorised, scipy lfilter)."""
    x = np.asarray(x, dtype=np.float64)
    rev = np.flip(x, axis=axis)
    return np.flip(lfilter([1.0], [1.0, -float(discount)], rev, axis=axis), axis=axis).copy()


def compute_advantages(obs: np.ndarray, rewards: np.ndarray, mask: np.ndarray, *,
                       gamma: float = 0.99, gae_lambda: float = 1.0,
                       baseline_reg: float = 1e-5, normalize: bool = True):
    """Returns, baseline values and GAE advantages for ``M`` tasks at once.

    ``obs (M, T, B, obs_dim)``, ``rewards``/``mask`` ``(M, T, B)``. The value after an
    episode's last valid step is 0 (time-limit ends are treated as terminal, as in the
    reference implementations). With ``normalize`` advantages are centred and scaled to unit
    variance per task over its valid steps. Returns ``(returns, values, advantages)``.
    """
    mask = np.asarray(mask, dtype=np.float64)
    rewards = np.asarray(rewards, dtype=np.float64) * mask
    returns = discount_cumsum(rewards, gamma, axis=1) * mask
    values = fit_predict(obs, returns, mask, baseline_reg)
    next_values = np.zeros_like(values)
    next_values[:, :-1] = values[:, 1:]
    deltas = (rewards + gamma * next_values - values) * mask
    adv = discount_cumsum(deltas, gamma * gae_lambda, axis=1) * mask
    if normalize:
        count = np.maximum(mask.sum(axis=(1, 2), keepdims=True), 1.0)
        mean = adv.sum(axis=(1, 2), keepdims=True) / count
        var = (((adv - mean) * mask) ** 2).sum(axis=(1, 2), keepdims=True) / count
        adv = (adv - mean) / (np.sqrt(var) + 1e-8) * mask
    return returns, values, adv


@dataclass
class EpisodeBatch:
    """``B`` trajectories of one task, time-major, padded to ``T`` steps.

    Attributes
    ----------
    task:
        The task the trajectories were sampled on (None for hand-built batches).
    obs, next_obs:
        ``(T, B, obs_dim)`` observation before / after each step.
    actions:
        ``(T, B, act_dim)`` actions as sampled from the policy (before any clipping the
        environment applies).
    rewards:
        ``(T, B)`` rewards (0 at invalid steps).
    mask:
        ``(T, B)`` 1.0 at valid steps, 0.0 after the episode ended.
    terminated:
        ``(T, B)`` True at the step where the environment terminated (not truncation).
    returns:
        ``(T, B)`` discounted returns-to-go.
    values:
        ``(T, B)`` linear-baseline value estimates.
    advantages:
        ``(T, B)`` GAE advantages (normalised per task when the sampler normalises).
    gamma, gae_lambda:
        Discount and GAE lambda used for ``returns`` / ``advantages``.
    """

    task: Optional[Task]
    obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    mask: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    returns: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    gamma: float = 0.99
    gae_lambda: float = 1.0

    @classmethod
    def from_arrays(cls, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
                    mask: np.ndarray, next_obs: Optional[np.ndarray] = None,
                    terminated: Optional[np.ndarray] = None, *, task: Optional[Task] = None,
                    gamma: float = 0.99, gae_lambda: float = 1.0, baseline_reg: float = 1e-5,
                    normalize: bool = True, dtype: torch.dtype = torch.float32
                    ) -> "EpisodeBatch":
        """Build a batch from time-major numpy arrays; computes returns and advantages."""
        obs = np.asarray(obs, dtype=np.float64)
        if obs.ndim != 3:
            raise ValueError(f"obs must be (T, B, obs_dim), got shape {obs.shape}")
        t_len, b = obs.shape[:2]
        actions = np.asarray(actions, dtype=np.float64)
        rewards = np.asarray(rewards, dtype=np.float64)
        mask = np.asarray(mask, dtype=np.float64)
        if actions.ndim != 3 or actions.shape[:2] != (t_len, b):
            raise ValueError(f"actions must be ({t_len}, {b}, act_dim), got {actions.shape}")
        for name, arr in (("rewards", rewards), ("mask", mask)):
            if arr.shape != (t_len, b):
                raise ValueError(f"{name} must have shape ({t_len}, {b}), got {arr.shape}")
        if next_obs is None:
            next_obs = np.concatenate([obs[1:], obs[-1:]], axis=0)
        if terminated is None:
            terminated = np.zeros((t_len, b), dtype=bool)
        ret, val, adv = compute_advantages(obs[None], rewards[None], mask[None], gamma=gamma,
                                           gae_lambda=gae_lambda, baseline_reg=baseline_reg,
                                           normalize=normalize)
        return cls._make(task, obs, actions, rewards, mask, np.asarray(next_obs), terminated,
                         ret[0], val[0], adv[0], gamma, gae_lambda, dtype)

    @classmethod
    def _make(cls, task, obs, actions, rewards, mask, next_obs, terminated, ret, val, adv,
              gamma, gae_lambda, dtype) -> "EpisodeBatch":
        def t(x):
            return torch.as_tensor(np.ascontiguousarray(x), dtype=dtype)
        return cls(task=task, obs=t(obs), actions=t(actions), rewards=t(rewards * mask),
                   mask=t(mask), next_obs=t(next_obs),
                   terminated=torch.as_tensor(np.ascontiguousarray(terminated), dtype=torch.bool),
                   returns=t(ret), values=t(val), advantages=t(adv), gamma=float(gamma),
                   gae_lambda=float(gae_lambda))

    # -- shape -------------------------------------------------------------------------------
    @property
    def horizon(self) -> int:
        """Padded length ``T``."""
        return int(self.obs.shape[0])

    @property
    def batch_size(self) -> int:
        """Number of trajectories ``B``."""
        return int(self.obs.shape[1])

    @property
    def lengths(self) -> np.ndarray:
        """Valid steps of each trajectory, ``(B,)`` int."""
        return self.mask.sum(0).round().to(torch.int64).numpy()

    @property
    def num_steps(self) -> int:
        """Total valid steps (environment steps)."""
        return int(round(float(self.mask.sum())))

    # -- returns -----------------------------------------------------------------------------
    def episode_returns(self) -> np.ndarray:
        """Undiscounted return of each trajectory, ``(B,)`` float64."""
        return (self.rewards.double() * self.mask.double()).sum(0).numpy()

    def mean_return(self) -> float:
        """Mean undiscounted episode return."""
        return float(self.episode_returns().mean())

    # -- export ------------------------------------------------------------------------------
    def to_transitions(self) -> dict[str, np.ndarray]:
        """Valid steps as flat numpy arrays, ordered by episode then step.

        Keys: ``s (N, obs_dim)``, ``a (N, act_dim)``, ``s_next (N, obs_dim)``,
        ``episode (N,)`` int (trajectory index ``b``), ``step (N,)`` int (time index ``t``),
        ``reward (N,)``. Float arrays are float64.
        """
        valid = self.mask.numpy().T > 0.5          # (B, T), episode-major order
        ep, st = np.nonzero(valid)

        def take(x):
            return np.asarray(x.numpy().swapaxes(0, 1)[valid], dtype=np.float64)
        return {"s": take(self.obs), "a": take(self.actions), "s_next": take(self.next_obs),
                "episode": ep.astype(np.int64), "step": st.astype(np.int64),
                "reward": take(self.rewards)}


def _is_stacked(policy: GaussianMLPPolicy, params: Mapping[str, torch.Tensor]) -> bool:
    return params["log_std"].dim() == 2


class BatchSampler:
    """Sample ``trajs_per_task`` trajectories on each of many tasks in one vector env.

    Parameters
    ----------
    family:
        Task family (see :data:`aedist_ros.sim.FAMILIES`).
    trajs_per_task:
        Trajectories per task (MAML's ``fast_batch_size``, ``K`` in the paper).
    horizon:
        Maximum steps per trajectory ``T``; also passed to the env as ``horizon=`` when its
        constructor takes that keyword and ``env_kwargs`` does not set it.
    env_kwargs:
        Extra keyword arguments for the environment constructor.
    gamma, gae_lambda:
        Discount and GAE lambda (defaults 0.99 and 1.0).
    baseline_reg:
        Ridge coefficient of the linear feature baseline (default 1e-5).
    normalize_advantages:
        Centre and scale advantages per task (default True).
    max_envs:
        At most this many environments are stepped together; tasks are split into chunks of
        ``max(1, max_envs // trajs_per_task)`` tasks (default None: all tasks at once).
    seed, rng:
        The sampler's random stream (environment reset seeds and action noise): a numpy
        ``Generator`` (``rng``) or a seed for a new one.
    num_workers:
        Workers stepping the environments, 1 .. the machine's cores (default 1: all in this
        process). Results do not depend on it. Out of range: ValueError naming the range.
    pipeline:
        With several workers and at least 2 tasks per chunk (default True): split the tasks
        into two halves and compute one half's actions while the workers step the other
        half, this process keeping a smaller share of the envs (:meth:`serial_ratio`);
        the same episodes bit for bit as without (tested), only the overlap differs.
    fill_steps:
        The batch unit (default False: ``trajs_per_task`` trajectories per task, however
        long they last). True: rllab's convention (its ``VectorizedSampler``, which MAML's
        reference code samples with): a budget of ``trajs_per_task * horizon`` environment
        steps per task, filled with whole episodes, so a task whose episodes end early
        (the Ant falling over) gets more of them instead of fewer steps. The first
        ``trajs_per_task`` episodes run as usual; then each task short of its budget runs
        as many more as its mean episode length says it needs (at most ``trajs_per_task``
        per round, in the same vector env, the other environments sitting the round out),
        until every task has its budget; each task keeps its episodes in the order they
        were sampled up to the one that reaches the budget. Tasks then differ in their
        number of trajectories ``B``. (rllab stops all tasks together once the steps of
        the finished episodes reach the whole batch's budget and drops the episodes still
        running, so a task gets its budget less part of one episode; here it gets its
        budget plus part of one.)
    """

    def __init__(self, family: str, trajs_per_task: int, horizon: int,
                 env_kwargs: Optional[Mapping[str, Any]] = None, *, gamma: float = 0.99,
                 gae_lambda: float = 1.0, baseline_reg: float = 1e-5,
                 normalize_advantages: bool = True, max_envs: Optional[int] = None,
                 seed: Optional[int] = None, rng: Optional[np.random.Generator] = None,
                 num_workers: int = 1, pipeline: bool = True, fill_steps: bool = False) -> None:
        self.num_workers = check_num_workers(num_workers)
        self.pipeline = bool(pipeline)
        if not isinstance(fill_steps, (bool, np.bool_)):
            raise ValueError(f"fill_steps must be true or false, got {fill_steps!r}")
        self.fill_steps = bool(fill_steps)
        for name, v in (("trajs_per_task", trajs_per_task), ("horizon", horizon)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if max_envs is not None and (isinstance(max_envs, bool) or max_envs < 1):
            raise ValueError(f"max_envs must be a positive integer or None, got {max_envs!r}")
        if not 0.0 <= gamma <= 1.0 or not 0.0 <= gae_lambda <= 1.0:
            raise ValueError(f"gamma and gae_lambda must be in [0, 1], got {gamma}, "
                             f"{gae_lambda}")
        self.family = family
        self.cls = env_class(family)
        kwargs = dict(env_kwargs or {})
        if "horizon" not in kwargs and _accepts(self.cls, "horizon"):
            kwargs["horizon"] = int(horizon)
        self.env_kwargs = kwargs
        self.trajs_per_task = int(trajs_per_task)
        self.horizon = int(horizon)
        self.gamma, self.gae_lambda = float(gamma), float(gae_lambda)
        self.baseline_reg = float(baseline_reg)
        self.normalize_advantages = bool(normalize_advantages)
        self.max_envs = max_envs
        self.rng = rng if rng is not None else make_rng(seed)
        self.env = self._make_env()
        self.obs_dim = int(np.prod(self.env.observation_space.shape))
        self.act_dim = int(np.prod(self.env.action_space.shape))
        self.obs_names = tuple(self.env.obs_names)
        self._venvs: dict[int, ParallelVectorEnv] = {}
        self._serial_ratio: Optional[float] = None

    def _make_env(self):
        return self.cls(family=self.family, **self.env_kwargs)

    def _venv(self, n: int, policy=None) -> ParallelVectorEnv:
        if n not in self._venvs:
            entry = f"{self.cls.__module__}:{self.cls.__qualname__}"
            share = None
            piped = policy is None or _plain_mlp(policy)
            if self.pipeline and self.num_workers > 1 and piped:
                # this process also computes the actions: it keeps fewer envs, so that its
                # own envs plus that work take as long as another worker's envs
                r = self.serial_ratio(policy, n)
                share = max(0.05, 1.0 - (self.num_workers - 1) * r) / self.num_workers
            self._venvs[n] = ParallelVectorEnv(entry, self.family, self.env_kwargs, n,
                                               self.num_workers, own_share=share)
        return self._venvs[n]

    def vector_env(self, num_tasks: int, policy: Optional[GaussianMLPPolicy] = None
                   ) -> ParallelVectorEnv:
        """The vector env used for ``num_tasks`` tasks (``num_tasks * trajs_per_task`` envs);
        ``policy`` (default: a 100 x 100 MLP) sizes the pipeline's split (:meth:`serial_ratio`)."""
        return self._venv(num_tasks * self.trajs_per_task, policy)

    def serial_ratio(self, policy: Optional[GaussianMLPPolicy] = None, n: int = 1600) -> float:
        """This process's own work per time step of ``n`` envs (the policy forward, times
        :data:`PIPELINE_SERIAL` for noise and buffers) over the time to step them, from a
        short timing of this sampler's spare env (a few zero-action steps) and of the forward
        (``policy``, default a 100 x 100 MLP), measured once per sampler, in [0, 0.3]. It only
        sets how many envs this process keeps with the pipeline, never what is sampled."""
        if self._serial_ratio is None:
            import time
            env, clock = self.env, time.perf_counter
            env.reset(seed=0)
            zero = np.zeros(self.act_dim)
            t0 = clock()
            for k in range(8):
                _, _, term, trunc, _ = env.step(zero)
                if term or trunc:
                    env.reset(seed=k + 1)
            t_env = (clock() - t0) / 8
            pol = policy if policy is not None else GaussianMLPPolicy(self.obs_dim, self.act_dim)
            m = max(1, n // self.trajs_per_task)
            x = torch.zeros((m, self.trajs_per_task, self.obs_dim), dtype=pol.dtype)
            with torch.no_grad():
                sp = {k: v.detach() for k, v in pol.expand_params(m).items()}
                best = float("inf")
                for _ in range(3):
                    t0 = clock()
                    pol.mean_log_std_stacked(x, sp)
                    best = min(best, clock() - t0)
            ratio = PIPELINE_SERIAL * best / max(m * self.trajs_per_task * t_env, 1e-9)
            self._serial_ratio = float(min(0.3, max(0.0, ratio)))
        return self._serial_ratio

    def sample_tasks(self, n: int, rng: Optional[np.random.Generator] = None) -> list[Task]:
        """Draw ``n`` tasks of the family (MAML's ``sample_tasks``)."""
        return self.env.sample_tasks(n, rng if rng is not None else self.rng)

    # -- sampling ----------------------------------------------------------------------------
    def sample(self, policy: GaussianMLPPolicy, tasks: Sequence[Task],
               params: ParamsArg = None, deterministic: bool = False) -> list[EpisodeBatch]:
        """Roll out ``trajs_per_task`` trajectories of ``policy`` on every task.

        ``params``: None (the policy's own parameters), one parameter dict shared by all
        tasks, a list of one dict per task, or a stacked dict (leading task axis). Returns one
        :class:`EpisodeBatch` per task, in task order.
        """
        tasks = list(tasks)
        m = len(tasks)
        if m == 0:
            raise ValueError("sample needs at least one task")
        if policy.obs_dim != self.obs_dim or policy.act_dim != self.act_dim:
            raise ValueError(f"policy has obs/act dims {policy.obs_dim}/{policy.act_dim}, "
                             f"the {self.family} env has {self.obs_dim}/{self.act_dim}")
        with torch.no_grad():
            stacked = self._stacked_params(policy, params, m)
        b = self.trajs_per_task
        chunk = m if self.max_envs is None else max(1, min(m, self.max_envs // b))
        parts = []
        with _rollout_threads(self.num_workers):
            for start in range(0, m, chunk):
                sl = slice(start, min(m, start + chunk))
                sp = {k: v[sl] for k, v in stacked.items()}
                try:
                    arrays = self._rollout(policy, tasks[sl], sp, deterministic)
                    if self.fill_steps:
                        arrays = self._fill(policy, tasks[sl], sp, deterministic, arrays)
                    parts.append(arrays)
                except WorkerError:
                    # that vector env has stopped its workers; a later call builds a fresh one
                    self._venvs.pop(len(tasks[sl]) * b, None)
                    raise
        if self.fill_steps:
            return [self._batch(task, arrays, policy.dtype)
                    for task, arrays in zip(tasks, (a for p in parts for a in p))]
        arrays = [np.concatenate([p[i] for p in parts], axis=0) for i in range(6)]
        obs, act, rew, mask, nxt, term = arrays
        ret, val, adv = compute_advantages(obs, rew, mask, gamma=self.gamma,
                                           gae_lambda=self.gae_lambda,
                                           baseline_reg=self.baseline_reg,
                                           normalize=self.normalize_advantages)
        dtype = policy.dtype
        return [EpisodeBatch._make(tasks[i], obs[i], act[i], rew[i], mask[i], nxt[i], term[i],
                                   ret[i], val[i], adv[i], self.gamma, self.gae_lambda, dtype)
                for i in range(m)]

    def _batch(self, task, arrays, dtype) -> EpisodeBatch:
        """One task's :class:`EpisodeBatch` from its ``(T, B, ...)`` arrays."""
        obs, act, rew, mask, nxt, term = arrays
        ret, val, adv = compute_advantages(obs[None], rew[None], mask[None], gamma=self.gamma,
                                           gae_lambda=self.gae_lambda,
                                           baseline_reg=self.baseline_reg,
                                           normalize=self.normalize_advantages)
        return EpisodeBatch._make(task, obs, act, rew, mask, nxt, term, ret[0], val[0],
                                  adv[0], self.gamma, self.gae_lambda, dtype)

    def _fill(self, policy, tasks, sp, deterministic, arrays) -> list:
        """``fill_steps``: top every task up to ``trajs_per_task * horizon`` steps of whole
        episodes (see the class docstring). ``arrays``: the first round's ``(c, T, b, ...)``
        arrays; returns one tuple of ``(T, B_i, ...)`` arrays per task."""
        c, b = len(tasks), self.trajs_per_task
        budget = b * self.horizon
        rounds = [[tuple(x[i] for x in arrays)] for i in range(c)]
        lengths = [list(arrays[3][i].sum(0)) for i in range(c)]
        for _ in range(MAX_FILL_ROUNDS):
            deficit = budget - np.array([sum(lens) for lens in lengths])
            if not (deficit > 0).any():
                break
            mean_len = np.array([max(float(np.mean(lens)), 1.0) for lens in lengths])
            need = np.where(deficit > 0, np.minimum(b, np.ceil(deficit / mean_len)), 0)
            need = need.astype(np.int64)
            start = np.arange(b)[None, :] < need[:, None]               # (c, b)
            more = self._rollout(policy, tasks, sp, deterministic, start=start.reshape(-1))
            for i in np.flatnonzero(need):
                k = int(need[i])
                rounds[i].append(tuple(x[i][:, :k] for x in more))
                lengths[i].extend(more[3][i][:, :k].sum(0))
        out = []
        for i in range(c):
            cat = [np.concatenate([r[j] for r in rounds[i]], axis=1) for j in range(6)]
            cum = np.cumsum(lengths[i])
            keep = int(np.searchsorted(cum, budget)) + 1 if cum[-1] >= budget else len(cum)
            out.append(tuple(x[:, :keep] for x in cat))
        return out

    def _stacked_params(self, policy, params, m):
        if params is None:
            return {k: v.detach() for k, v in policy.expand_params(m).items()}
        if isinstance(params, Mapping):
            if _is_stacked(policy, params):
                if params["log_std"].shape[0] != m:
                    raise ValueError(f"stacked params have {params['log_std'].shape[0]} tasks, "
                                     f"expected {m}")
                return {k: params[k].detach() for k in policy.param_names()}
            return {k: v.detach() for k, v in policy.expand_params(m, params).items()}
        params = list(params)
        if len(params) != m:
            raise ValueError(f"got {len(params)} parameter dicts for {m} tasks; pass one per "
                             "task, one shared dict, or None")
        return {k: v.detach() for k, v in policy.stack_params(params).items()}

    def _rollout(self, policy, tasks, sp, deterministic, start=None):
        """One round: ``trajs_per_task`` episodes of every task (with ``start``, one flag per
        env, only those flagged; the others sit it out with an all-zero mask)."""
        c, b, t_len = len(tasks), self.trajs_per_task, self.horizon
        n = c * b
        d, a_dim = self.obs_dim, self.act_dim
        venv = self._venv(n, policy)
        if self.pipeline and venv.num_workers > 1 and c >= 2 and _plain_mlp(policy):
            try:
                return self._rollout_pipelined(venv, policy, tasks, sp, deterministic, start)
            finally:
                if venv.in_flight:
                    venv.drain()
        venv.set_tasks([task for task in tasks for _ in range(b)])
        obs = venv.reset(seed=int(self.rng.integers(0, 2 ** 31 - 1)), start=start)
        obs_buf, act_buf, rew_buf, mask_buf, nxt_buf, term_buf = bufs = \
            _rollout_buffers(t_len, n, d, a_dim)
        std = np.exp(sp["log_std"].double().numpy())[:, None, :]     # (c, 1, A)
        dtype = policy.dtype
        for t in range(t_len):
            active = venv.active.copy()
            if not active.any():
                break
            mask_buf[t] = active
            obs_buf[t] = obs
            with torch.no_grad():
                x = torch.from_numpy(obs).to(dtype).view(c, b, d)
                mean = policy.mean_log_std_stacked(x, sp)[0].double().numpy()
            if deterministic:
                act = mean.reshape(n, a_dim)
            else:
                act = (mean + std * self.rng.standard_normal((c, b, a_dim))).reshape(n, a_dim)
            act_buf[t] = act
            obs, rew, term, _, _ = venv.step(act)
            rew_buf[t] = rew
            nxt_buf[t] = obs
            term_buf[t] = term & active
        return _task_major(bufs, c, b)

    def _rollout_pipelined(self, venv, policy, tasks, sp, deterministic, start=None):
        """:meth:`_rollout`'s episodes, two halves of the tasks in flight: while the workers
        step one half, this process computes the other half's actions (and steps its own
        share). The same noise draw per time step (one ``(c, b, A)`` draw, drawn exactly when
        the plain loop draws it), the same per-task forward, the same buffers."""
        c, b, t_len = len(tasks), self.trajs_per_task, self.horizon
        n = c * b
        d, a_dim = self.obs_dim, self.act_dim
        venv.set_tasks([task for task in tasks for _ in range(b)])
        cur = venv.reset(seed=int(self.rng.integers(0, 2 ** 31 - 1)), start=start)
        obs_buf, act_buf, rew_buf, mask_buf, nxt_buf, term_buf = bufs = \
            _rollout_buffers(t_len, n, d, a_dim)
        std = np.exp(sp["log_std"].double().numpy())[:, None, :]     # (c, 1, A)
        dtype = policy.dtype
        half = c // 2
        tasks_of = ((0, half), (half, c))
        rows = tuple((t0 * b, t1 * b) for t0, t1 in tasks_of)
        noise = [None]
        active_at = [None, None]
        # the forward of each half runs on slices of full-batch buffers: the same memory
        # offsets (alignment) for every matrix product as the plain loop's full-batch forward,
        # so the same kernels and the same bits (a product's rounding can depend on them)
        x_full = torch.empty((c, b, d), dtype=dtype)
        hidden = [torch.empty((c, b, h), dtype=dtype) for h in policy.hidden]
        mean_full = torch.empty((c, b, a_dim), dtype=dtype)
        act_fn = policy._act

        def forward(p: int) -> np.ndarray:
            (t0, t1), (lo, hi) = tasks_of[p], rows[p]
            sl = slice(t0, t1)
            x = x_full[sl]
            x.view(hi - lo, d).copy_(torch.from_numpy(cur[lo:hi]))
            for (wn, bn), buf in zip(policy._layer_names, hidden):
                out = buf[sl]
                torch.baddbmm(sp[bn][sl].unsqueeze(1), x, sp[wn][sl].transpose(1, 2), out=out)
                x = out.copy_(act_fn(out))
            out = mean_full[sl]
            torch.baddbmm(sp["mu.bias"][sl].unsqueeze(1), x, sp["mu.weight"][sl].transpose(1, 2),
                          out=out)
            return out.double().numpy()

        def draw():
            if not deterministic:
                noise[0] = self.rng.standard_normal((c, b, a_dim))

        def send(p: int, t: int) -> None:
            (t0, t1), (lo, hi) = tasks_of[p], rows[p]
            active = venv.active[lo:hi]
            active_at[p] = active
            mask_buf[t, lo:hi] = active
            obs_buf[t, lo:hi] = cur[lo:hi]
            with torch.no_grad():
                mean = forward(p)
            if deterministic:
                act = mean.reshape(hi - lo, a_dim)
            else:
                act = (mean + std[t0:t1] * noise[0][t0:t1]).reshape(hi - lo, a_dim)
            act_buf[t, lo:hi] = act
            venv.step_send(act, lo, hi)

        def finish(p: int, t: int) -> bool:
            lo, hi = rows[p]
            o, rew, term, _ = venv.step_finish()
            cur[lo:hi] = o
            rew_buf[t, lo:hi] = rew
            nxt_buf[t, lo:hi] = o
            term_buf[t, lo:hi] = term & active_at[p]
            return t + 1 < t_len and bool(venv.active[lo:hi].any())

        draw()                              # after a reset every env is active
        send(0, 0)
        send(1, 0)
        t = 0
        while True:
            more = finish(0, t)
            if more:                        # some env runs on: the plain loop draws now
                draw()
                send(0, t + 1)
            more_1 = finish(1, t)
            if not more:
                if not more_1:
                    break                   # no env runs on: the plain loop stops here
                draw()
                send(0, t + 1)
            send(1, t + 1)
            t += 1
        return _task_major(bufs, c, b)

    def close(self) -> None:
        """Close every environment the sampler created."""
        for venv in self._venvs.values():
            venv.close()
        self._venvs.clear()
        self.env.close()


@contextmanager
def _rollout_threads(num_workers: int):
    """With worker processes, torch in this process uses at most the cores they leave free
    (at least 1) while they step: torch's extra intra-op threads (the policy forward) would
    otherwise compete with the workers for their cores, and their spin-waits after every
    forward cost more than the threads save. Measured on the 2-core machine, reference Ant
    batch of 10 x 40 x 200: 2 workers with torch's 2 threads 0.87x the 1-worker sampler,
    with 1 thread 1.4-1.6x. Restored afterwards (the outer step keeps its threads)."""
    old = torch.get_num_threads()
    n = max(1, available_cores() - (num_workers - 1))
    if num_workers <= 1 or n >= old:
        yield
        return
    torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def _rollout_buffers(t_len: int, n: int, d: int, a_dim: int) -> tuple:
    """Zeroed time-major buffers of a rollout: obs, actions, rewards, mask, next obs,
    terminations (the order :meth:`BatchSampler._rollout` returns them in)."""
    return (np.zeros((t_len, n, d)), np.zeros((t_len, n, a_dim)), np.zeros((t_len, n)),
            np.zeros((t_len, n)), np.zeros((t_len, n, d)), np.zeros((t_len, n), dtype=bool))


def _task_major(bufs, c: int, b: int) -> tuple:
    """``(T, c * b, ...)`` buffers as ``(c, T, b, ...)`` views (task-major)."""
    return tuple(np.moveaxis(x.reshape((x.shape[0], c, b) + x.shape[2:]), 1, 0)
                 for x in bufs)


def _plain_mlp(policy) -> bool:
    """Whether ``policy``'s stacked forward is :class:`GaussianMLPPolicy`'s own (the pipelined
    rollout replays it layer by layer into its buffers)."""
    return isinstance(policy, GaussianMLPPolicy) and \
        type(policy).mean_log_std_stacked is GaussianMLPPolicy.mean_log_std_stacked


def _accepts(cls: type, name: str) -> bool:
    try:
        sig = inspect.signature(cls.__init__)
    except (TypeError, ValueError):  # pragma: no cover - builtins
        return False
    return name in sig.parameters


def total_steps(episodes: Sequence[EpisodeBatch]) -> int:
    """Sum of valid environment steps over a list of batches."""
    return int(sum(e.num_steps for e in episodes))
