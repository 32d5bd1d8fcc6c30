"""Online few-shot adaptation for a served policy (the policy node's core, ROS-free).

:class:`OnlineAdapter` serves actions per task from the meta-parameters until the task has
``adapt_after`` complete episodes, then takes one inner-loop VPG step (the MAML evaluation
protocol: step size ``step_size`` first, half of it for later steps) on those episodes and
serves the adapted parameters for that task from then on. With ``max_steps > 1`` every further
``adapt_after`` episodes of the adapted policy give another step. The meta-parameters are never
modified (``adapt`` returns new tensors).
"""
from __future__ import annotations

import zlib
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Mapping, Optional

import numpy as np
import torch

from aedist_ros.learn.maml import check_step_size, adapt, inner_param_names
from aedist_ros.learn.policy import GaussianMLPPolicy, detach_params
from aedist_ros.learn.sampler import EpisodeBatch


@dataclass
class _Episode:
    obs: list = field(default_factory=list)
    actions: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    next_obs: list = field(default_factory=list)
    terminated: bool = False


class NumpyGaussianMLP:
    """The policy's mean and std as float64 numpy arrays: a per-step forward for serving one
    observation at a time, several times cheaper than a torch call (equal to
    :meth:`GaussianMLPPolicy.mean_log_std` up to float rounding, tested)."""

    _ACT = {"relu": lambda x: np.maximum(x, 0.0, out=x), "tanh": lambda x: np.tanh(x, out=x)}

    def __init__(self, policy: GaussianMLPPolicy, params: Optional[dict] = None) -> None:
        p = {k: v.detach().double().numpy().copy()
             for k, v in (params if params is not None else policy.params()).items()}
        n = len(policy.hidden)
        self.layers = [(p[f"layers.{i}.weight"], p[f"layers.{i}.bias"]) for i in range(n)]
        self.mu = (p["mu.weight"], p["mu.bias"])
        self.std = np.exp(p["log_std"])
        self.act_fn = self._ACT[policy.activation]

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """Mean action for one observation (obs_dim,)."""
        x = np.asarray(obs, dtype=np.float64)
        for w, b in self.layers:
            x = self.act_fn(w @ x + b)
        return self.mu[0] @ x + self.mu[1]


@dataclass
class _TaskState:
    rng: np.random.Generator
    params: Optional[dict] = None          # None = meta-parameters
    fast: Optional[NumpyGaussianMLP] = None
    steps_taken: int = 0
    done_episodes: list = field(default_factory=list)
    current: dict = field(default_factory=dict)   # episode id -> _Episode
    returns: list = field(default_factory=list)


@dataclass
class AdaptEvent:
    """What an adaptation did (published by the policy node as JSON)."""

    task: str
    event: str
    step: int
    episodes_used: int
    mean_return_before: float
    step_size: float

    def to_dict(self) -> dict:
        return dict(self.__dict__)


class OnlineAdapter:
    """Per-task action serving with few-shot adaptation (see the module docstring).

    Parameters
    ----------
    policy: the meta-policy (its parameters are the meta-parameters).
    adapt_after: complete episodes per adaptation step (0 = only when :meth:`adapt_now`).
    max_steps: inner-loop steps per task at most.
    step_size: alpha of the first step; later steps use ``step_size / 2``.
    gamma, gae_lambda: discount and GAE lambda of the inner-loop advantages.
    seed: action noise of task ``t`` comes from ``seed`` and a hash of ``t`` (order-free).
    deterministic: serve the mean action.
    inner_params: which parameters a step adapts (:data:`aedist_ros.learn.maml.INNER_PARAMS`;
    the meta-policy's training config says which, ``'all'`` by default).
    inner_lr: a learned per-entry step size (Meta-SGD: a checkpoint's ``inner_lr``, name ->
    tensor of the parameter's shape); every step then uses it and ``step_size`` is unused
    (events report its mean entry as ``alpha``). Default None.
    """

    def __init__(self, policy: GaussianMLPPolicy, adapt_after: int = 2, max_steps: int = 1,
                 step_size: float = 0.1, gamma: float = 0.99, gae_lambda: float = 1.0,
                 seed: int = 0, deterministic: bool = False, inner_params: str = "all",
                 inner_lr: Optional[Mapping[str, torch.Tensor]] = None) -> None:
        moved = inner_param_names(policy.param_names(), inner_params)
        self.inner_params = inner_params
        self.inner_lr = None
        if inner_lr:
            check_step_size(dict(inner_lr), moved, policy.params())
            self.inner_lr = OrderedDict((n, inner_lr[n].detach().to(policy.dtype))
                                        for n in moved)
        if adapt_after < 0 or max_steps < 1 or not step_size > 0:
            raise ValueError(f"need adapt_after >= 0, max_steps >= 1 and step_size > 0; got "
                             f"{adapt_after}, {max_steps}, {step_size}")
        self.policy = policy
        self.adapt_after, self.max_steps, self.step_size = adapt_after, max_steps, step_size
        self.gamma, self.gae_lambda = gamma, gae_lambda
        self.seed, self.deterministic = seed, deterministic
        self.tasks: dict[str, _TaskState] = {}
        self._meta_fast = NumpyGaussianMLP(policy)

    def _state(self, task: str) -> _TaskState:
        st = self.tasks.get(task)
        if st is None:
            rng = np.random.default_rng([self.seed, zlib.crc32(task.encode())])
            st = self.tasks[task] = _TaskState(rng)
        return st

    def tag(self, task: str) -> str:
        """'meta' while the task is served the meta-parameters, else 'adapted'."""
        return "meta" if self._state(task).params is None else "adapted"

    def act(self, task: str, obs: np.ndarray) -> np.ndarray:
        """Action for one observation of ``task``: mean + std * N(0, 1) from the task's rng."""
        st = self._state(task)
        obs = np.asarray(obs, dtype=np.float64)
        if obs.shape != (self.policy.obs_dim,) or not np.isfinite(obs).all():
            raise ValueError(f"obs must be {self.policy.obs_dim} finite values, got shape "
                             f"{obs.shape}")
        if st.fast is None:
            st.fast = self._meta_fast if st.params is None else \
                NumpyGaussianMLP(self.policy, st.params)
        mean = st.fast.mean(obs)
        if self.deterministic:
            return mean
        return mean + st.fast.std * st.rng.standard_normal(mean.shape)

    def record(self, task: str, episode: int, s, a, reward: float, s_next, done: bool,
               terminated: bool = False) -> Optional[AdaptEvent]:
        """Store one transition; returns an event when it completed an adaptation."""
        st = self._state(task)
        ep = st.current.setdefault(episode, _Episode())
        ep.obs.append(np.asarray(s, float))
        ep.actions.append(np.asarray(a, float))
        ep.rewards.append(float(reward))
        ep.next_obs.append(np.asarray(s_next, float))
        if not done:
            return None
        ep.terminated = terminated
        st.done_episodes.append(st.current.pop(episode))
        st.returns.append(float(sum(ep.rewards)))
        if self.adapt_after and len(st.done_episodes) >= self.adapt_after \
                and st.steps_taken < self.max_steps:
            return self._adapt(task, st)
        return None

    def adapt_now(self, task: str) -> Optional[AdaptEvent]:
        """Adapt ``task`` on the complete episodes collected so far (None if there are none)."""
        st = self._state(task)
        if not st.done_episodes or st.steps_taken >= self.max_steps:
            return None
        return self._adapt(task, st)

    def reset(self, task: Optional[str] = None) -> None:
        """Forget adaptation (and collected episodes) of one task, or of all."""
        for t in ([task] if task is not None else list(self.tasks)):
            if t in self.tasks:
                rng = self.tasks[t].rng
                self.tasks[t] = _TaskState(rng)

    def _batch(self, episodes: list) -> EpisodeBatch:
        t_len = max(len(e.rewards) for e in episodes)
        b = len(episodes)
        od, ad = episodes[0].obs[0].size, episodes[0].actions[0].size
        obs, nxt = np.zeros((t_len, b, od)), np.zeros((t_len, b, od))
        act, rew, mask = np.zeros((t_len, b, ad)), np.zeros((t_len, b)), np.zeros((t_len, b))
        term = np.zeros((t_len, b), dtype=bool)
        for j, e in enumerate(episodes):
            n = len(e.rewards)
            obs[:n, j], act[:n, j], nxt[:n, j] = e.obs, e.actions, e.next_obs
            rew[:n, j], mask[:n, j] = e.rewards, 1.0
            term[n - 1, j] = e.terminated
        return EpisodeBatch.from_arrays(obs, act, rew, mask, nxt, term, gamma=self.gamma,
                                        gae_lambda=self.gae_lambda, dtype=self.policy.dtype)

    def _adapt(self, task: str, st: _TaskState) -> AdaptEvent:
        episodes, st.done_episodes = st.done_episodes, []
        alpha = self.step_size if st.steps_taken == 0 else self.step_size / 2
        step = alpha
        if self.inner_lr is not None:
            step = self.inner_lr
            alpha = float(torch.cat([a.reshape(-1) for a in step.values()]).mean())
        batch = self._batch(episodes)
        base = st.params if st.params is not None else self.policy.params()
        new = adapt(self.policy, base, batch, step_size=step, first_order=True,
                    inner_params=self.inner_params)
        st.params = detach_params(new)
        st.fast = None
        st.steps_taken += 1
        before = float(np.mean([sum(e.rewards) for e in episodes]))
        return AdaptEvent(task, "adapted", st.steps_taken, len(episodes), before, alpha)
