"""MAML-TRPO (Finn et al. 2017, as run in cbfinn/maml_rl), batched over tasks.

Inner loop
    ``num_inner_steps`` vanilla policy-gradient steps on the parameters ``inner_params`` names
    (:data:`INNER_PARAMS`; default ``'all'``: every parameter, log-std included; ``'mu_bias'``:
    only the output bias, the gait-residual policy's state-independent gait):
    ``theta' = theta - alpha * P grad L_in(theta)`` (``P`` keeps the named parameters' entries)
    with the REINFORCE surrogate ``L_in = -mean_valid(log pi(a|s) * A)``. :func:`adapt`
    returns new parameter tensors and never writes into the policy; with
    ``first_order=False`` the update keeps its graph (``create_graph=True``) so the
    meta-gradient differentiates through it. With ``learn_inner_lr`` (Meta-SGD, Li et al.
    2017) ``alpha`` is not one number but a meta-parameter of the adapted parameters' shape
    (``theta' = theta - alpha (.) P grad L_in``, elementwise), initialised to ``fast_lr`` and
    trained by the outer step together with the policy (:attr:`MAMLTRPO.inner_lr`).

Outer loop
    TRPO on the post-adaptation surrogate
    ``L(theta) = (1/M) sum_i w_i * L_i``,
    ``L_i = -mean_valid(pi_theta'_i(a|s) / pi_old_i(a|s) * A)`` on the validation episodes
    ``D'_i`` sampled with the adapted policy ``theta'_i``; ``w_i`` are optional per-task weights
    (default 1; the seed paper's Algorithm 1 line 16 uses ``b * (1 - AEDist_i)``). The trust
    region is the unweighted mean over tasks of the mean KL(pi_old_i || pi_theta'_i); its
    Hessian-vector products are exact and go through the inner step (second order), then
    conjugate gradient, step scaling to ``max_kl`` and a backtracking line search that checks
    surrogate improvement and the KL bound. For the Gaussian MLP policy the meta-gradient and
    the Hessian-vector products are explicit batched matrix products from activations cached
    once per meta-update (:mod:`aedist_ros.learn.curvature`); other policies (or
    ``hvp_method='fisher_autograd'``) differentiate autograd's graph of the inner step.

All tasks are handled in one graph: the meta-parameters are expanded along a task axis, so
the per-task inner gradients come from a single backward pass and every forward pass is one
batched matrix product per layer.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import torch

from aedist_ros.learn.config import HVP_METHOD_NAMES, OUTER_DIRECTION_NAMES
from aedist_ros.learn.curvature import MLPCurvature, supports
from aedist_ros.learn.policy import GaussianMLPPolicy, gaussian_kl, gaussian_log_prob
from aedist_ros.learn.sampler import BatchSampler, EpisodeBatch
from aedist_ros.learn.trpo import (flat_grad, get_flat_params, gradient_step, line_search,
                                   natural_step)


@dataclass
class StackedEpisodes:
    """Episodes of ``M`` tasks flattened to ``N = T * B`` rows per task.

    ``obs (M, N, obs_dim)``, ``actions (M, N, act_dim)``, ``advantages``/``mask`` ``(M, N)``,
    ``count (M,)`` valid steps per task (at least 1).
    """

    obs: torch.Tensor
    actions: torch.Tensor
    advantages: torch.Tensor
    mask: torch.Tensor
    count: torch.Tensor

    @classmethod
    def from_list(cls, episodes: Sequence[EpisodeBatch],
                  dtype: torch.dtype = torch.float32) -> "StackedEpisodes":
        """Stack per-task batches (they must share ``T``; their numbers of trajectories ``B``
        may differ, as with a sampler's ``fill_steps``)."""
        episodes = list(episodes)
        if not episodes:
            raise ValueError("need at least one EpisodeBatch")
        horizons = {int(e.obs.shape[0]) for e in episodes}
        if len(horizons) != 1:
            raise ValueError(f"all episode batches must share T; got {sorted(horizons)}")
        # each task's steps flattened in (t, b) order, padded to the longest with masked rows
        # (packing below moves them behind the valid ones)
        rows = max(int(e.obs.shape[0] * e.obs.shape[1]) for e in episodes)

        def st(name):
            flat = [getattr(e, name).to(dtype).reshape(-1, *getattr(e, name).shape[2:])
                    for e in episodes]
            out = torch.zeros((len(flat), rows) + tuple(flat[0].shape[1:]), dtype=dtype)
            for i, x in enumerate(flat):
                out[i, :x.shape[0]] = x
            return out
        mask = st("mask")
        obs, actions, adv = st("obs"), st("actions"), st("advantages")
        # pack: move each task's valid rows to the front and drop the columns no task uses
        # (episodes that ended early leave many masked rows; losses only sum valid rows)
        valid = mask > 0
        counts = valid.sum(1)
        n_max = max(int(counts.max()), 1)
        if n_max < mask.shape[1]:
            order = torch.argsort((~valid).to(torch.int8), dim=1, stable=True)[:, :n_max]
            mask = torch.gather(mask, 1, order)
            adv = torch.gather(adv, 1, order)
            obs = torch.gather(obs, 1, order[..., None].expand(-1, -1, obs.shape[-1]))
            actions = torch.gather(actions, 1,
                                   order[..., None].expand(-1, -1, actions.shape[-1]))
        return cls(obs=obs, actions=actions, advantages=adv, mask=mask,
                   count=mask.sum(1).clamp_min(1.0))

    @property
    def num_tasks(self) -> int:
        """Number of tasks ``M``."""
        return int(self.obs.shape[0])


def _as_stacked(episodes, dtype) -> StackedEpisodes:
    if isinstance(episodes, StackedEpisodes):
        return episodes
    return StackedEpisodes.from_list(episodes, dtype)


#: directions of the TRPO step (see :class:`MAMLTRPO`; the config's names)
OUTER_DIRECTIONS = OUTER_DIRECTION_NAMES

#: ways to compute the KL Hessian-vector product (all exact; see :class:`MAMLTRPO`)
HVP_METHODS = HVP_METHOD_NAMES

#: which parameters the inner step adapts (name -> parameter names; None: all of them).
#: ``mu_bias``: the output bias only; for the gait-residual policy, whose output weights are 0,
#: that is the gait itself (the 50 numbers the gait search moves), the same in every state.
#: ``mu_bias_log_std``: the output bias and the log-std. The other parameters pass through the
#: inner step unchanged (and, second order, still shape its gradient). ``context``: the
#: context of :class:`~aedist_ros.learn.gait_policy.GaitContextPolicy` only (CAVIA-style).
INNER_PARAMS: "OrderedDict[str, Optional[tuple]]" = OrderedDict(
    [("all", None), ("mu_bias", ("mu.bias",)), ("mu_bias_log_std", ("mu.bias", "log_std")),
     ("context", ("context",))])


def check_inner_params(inner_params: str) -> str:
    """``inner_params`` if it names an entry of :data:`INNER_PARAMS`, else ValueError."""
    if not isinstance(inner_params, str) or inner_params not in INNER_PARAMS:
        raise ValueError(f"unknown inner_params {inner_params!r}; allowed: "
                         f"{', '.join(INNER_PARAMS)}")
    return inner_params


def inner_param_names(names, inner_params: str = "all") -> tuple:
    """The parameter names among ``names`` that the inner step ``inner_params`` moves."""
    subset = INNER_PARAMS[check_inner_params(inner_params)]
    names = list(names)
    if subset is None:
        return tuple(names)
    missing = [n for n in subset if n not in names]
    if missing:
        raise ValueError(f"inner_params {inner_params!r} needs parameter(s) "
                         f"{', '.join(missing)}, the policy has {', '.join(names)}")
    return tuple(n for n in names if n in subset)


def _inner_step(params, loss, step_size, first_order, inner_params):
    """``params`` with the named subset moved by ``-step_size * grad loss`` (new tensors for
    the moved ones; the others are the same tensors). ``step_size``: a number, or a mapping
    from each moved parameter's name to a tensor of its shape (a per-entry step size,
    Meta-SGD; it broadcasts over a leading task axis)."""
    moved = inner_param_names(params.keys(), inner_params)
    grads = torch.autograd.grad(loss, [params[n] for n in moved],
                                create_graph=not first_order)
    g = dict(zip(moved, grads))
    if isinstance(step_size, Mapping):
        return OrderedDict((n, p - step_size[n] * g[n] if n in g else p)
                           for n, p in params.items())
    return OrderedDict((n, p - step_size * g[n] if n in g else p) for n, p in params.items())


# -- inner loop ------------------------------------------------------------------------------
def inner_loss(policy: GaussianMLPPolicy, params: Optional[Mapping[str, torch.Tensor]],
               episodes: EpisodeBatch) -> torch.Tensor:
    """REINFORCE surrogate ``-mean_valid(log pi(a|s) * A)`` of one task (a scalar)."""
    dtype = policy.dtype
    lp = policy.log_prob(episodes.obs.to(dtype), episodes.actions.to(dtype), params)
    mask = episodes.mask.to(dtype)
    return -(lp * episodes.advantages.to(dtype) * mask).sum() / mask.sum().clamp_min(1.0)


def inner_losses_stacked(policy: GaussianMLPPolicy, stacked: Mapping[str, torch.Tensor],
                         episodes: StackedEpisodes) -> torch.Tensor:
    """Per-task REINFORCE losses ``(M,)`` for stacked parameters and episodes."""
    mean, log_std = policy.mean_log_std_stacked(episodes.obs, stacked)
    lp = gaussian_log_prob(episodes.actions, mean, log_std)
    return -(lp * episodes.advantages * episodes.mask).sum(1) / episodes.count


def _require_grad(params: Mapping[str, torch.Tensor]) -> "OrderedDict[str, torch.Tensor]":
    return OrderedDict((n, v if v.requires_grad else v.detach().requires_grad_())
                       for n, v in params.items())


def adapt(policy: GaussianMLPPolicy, params: Optional[Mapping[str, torch.Tensor]],
          episodes: EpisodeBatch, step_size: float = 0.1, first_order: bool = False,
          inner_params: str = "all") -> "OrderedDict[str, torch.Tensor]":
    """One VPG step on one task: ``theta - step_size * P grad inner_loss(theta)``, ``P`` the
    parameters ``inner_params`` names (:data:`INNER_PARAMS`; the others are passed through).
    ``step_size``: a number >= 0, or (Meta-SGD) a mapping from every moved parameter's name
    to a finite tensor of that parameter's shape, applied elementwise.

    Returns NEW tensors (``params`` and the policy are untouched). ``first_order=False`` keeps
    the graph of the gradient (``create_graph=True``) so the result can be differentiated
    through; ``first_order=True`` treats the gradient as a constant.
    """
    check_inner_params(inner_params)
    params = _require_grad(policy._check(params))
    check_step_size(step_size, inner_param_names(params.keys(), inner_params), params)
    loss = inner_loss(policy, params, episodes)
    return _inner_step(params, loss, step_size, first_order, inner_params)


def adapt_stacked(policy: GaussianMLPPolicy, stacked: Mapping[str, torch.Tensor],
                  episodes: Union[StackedEpisodes, Sequence[EpisodeBatch]], step_size: float,
                  first_order: bool = False, inner_params: str = "all"
                  ) -> "OrderedDict[str, torch.Tensor]":
    """One VPG step on each of ``M`` tasks at once (stacked parameters in and out; the
    parameters ``inner_params`` names move, see :func:`adapt`)."""
    check_inner_params(inner_params)
    st = _as_stacked(episodes, policy.dtype)
    stacked = _require_grad(stacked)
    check_step_size(step_size, inner_param_names(stacked.keys(), inner_params), stacked,
                    stacked_params=True)
    losses = inner_losses_stacked(policy, stacked, st)
    return _inner_step(stacked, losses.sum(), step_size, first_order, inner_params)


def check_step_size(step_size, moved: Sequence[str] = (), params=None,
                    stacked_params: bool = False) -> None:
    """A step size is a finite number >= 0 or, per entry, a mapping from each moved
    parameter's name to a finite tensor of that parameter's shape; else ValueError."""
    if isinstance(step_size, Mapping):
        names = sorted(step_size)
        if names != sorted(moved):
            raise ValueError(f"a per-entry step size needs one tensor for each adapted "
                             f"parameter ({', '.join(moved)}), got {', '.join(names)}")
        for n in moved:
            a = step_size[n]
            if not isinstance(a, torch.Tensor) or not bool(torch.isfinite(a).all()):
                raise ValueError(f"step size of {n!r} must be a finite tensor, got {a!r}")
            if params is not None:
                shape = tuple(params[n].shape[1:] if stacked_params else params[n].shape)
                if tuple(a.shape) != shape:
                    raise ValueError(f"step size of {n!r} has shape {tuple(a.shape)}, the "
                                     f"parameter {shape}")
        return
    if isinstance(step_size, bool) or not (isinstance(step_size, (int, float))
                                           and math.isfinite(step_size) and step_size >= 0):
        raise ValueError(f"step_size must be a finite number >= 0 (or a per-entry mapping), "
                         f"got {step_size!r}")


def initial_inner_lr(policy: GaussianMLPPolicy, inner_params: str, fast_lr: float
                     ) -> "OrderedDict[str, torch.Tensor]":
    """Meta-SGD's initial step size: ``fast_lr`` in every entry of every parameter the inner
    step moves (leaf tensors that require grad, in the policy's parameter order)."""
    check_step_size(fast_lr)
    own = policy.params()
    return OrderedDict((n, torch.full_like(own[n].detach(), float(fast_lr)).requires_grad_())
                       for n in inner_param_names(own.keys(), inner_params))


def _normalize_train(train_episodes) -> list[list[EpisodeBatch]]:
    """Accept ``[ep_task0, ep_task1, ...]`` (one inner step) or a list of such lists."""
    train = list(train_episodes or [])
    if train and isinstance(train[0], EpisodeBatch):
        return [train]
    return [list(t) for t in train]


def _damped(fvp, damping: float):
    """``v -> fvp(v) + damping * v``."""
    def hvp(v: torch.Tensor) -> torch.Tensor:
        return fvp(v) + damping * v
    return hvp


# -- outer loop ------------------------------------------------------------------------------
class MAMLTRPO:
    """MAML with a TRPO meta-update.

    Parameters
    ----------
    policy:
        The meta-policy; :meth:`step` updates its parameters in place.
    fast_lr:
        Inner step size ``alpha`` (default 0.1).
    num_inner_steps:
        Inner VPG steps (default 1; 0 turns the update into plain multi-task TRPO on the
        pre-adaptation loss, the 'pretrained' baseline). :meth:`step` expects one list of
        per-task train episodes per inner step (``[]`` for 0 steps).
    first_order:
        First-order MAML: inner gradients are constants, the meta-gradient is the gradient
        of the post-adaptation loss wrt the adapted parameters applied at the meta-parameters.
    max_kl:
        Trust-region bound on the mean KL (default 0.01).
    cg_iters, cg_damping:
        Conjugate-gradient iterations (10) and damping added to the Hessian (1e-5).
    ls_backtrack_ratio, ls_max_steps:
        Line-search shrink factor (0.8) and maximum number of candidates (15).
    hvp_method:
        How the meta-gradient and the KL Hessian-vector products are computed (all exact, the
        same values up to rounding): ``'fisher'`` (default, fastest): the ``J^T F J`` form by
        hand-written batched products through the inner steps
        (:class:`~aedist_ros.learn.curvature.MLPCurvature`, which handles every
        ``inner_params`` exactly) where the policy is supported, else as
        ``'fisher_autograd'``: the ``J^T F J`` form through autograd's graph of the inner step
        (see :meth:`kl_hvp`); ``'autograd'``: the KL gradient differentiated again.
    inner_params:
        Which parameters the inner step adapts (:data:`INNER_PARAMS`: ``'all'`` default,
        ``'mu_bias'``, ``'mu_bias_log_std'``, ``'context'``); the outer step updates every
        parameter.
    learn_inner_lr:
        Meta-SGD (Li et al. 2017; default False): the inner step size is a meta-parameter
        :attr:`inner_lr`, one entry per entry of the adapted parameters, initialised to
        ``fast_lr`` (or given as ``inner_lr``) and updated by the TRPO step together with the
        policy (its trust region covers both; the exact ``'fisher'`` curvature includes it).
        Ignored without inner steps.
    inner_lr:
        The learned step size to start from (a mapping name -> tensor of the parameter's
        shape, e.g. a checkpoint's :attr:`~aedist_ros.learn.checkpoint.Checkpoint.inner_lr`);
        only with ``learn_inner_lr``.
    outer_direction:
        ``'natural'`` (default, TRPO's): conjugate gradient on the KL Hessian; ``'gradient'``:
        the plain meta-gradient scaled to ``max_kl`` by the curvature along it
        (:func:`~aedist_ros.learn.trpo.gradient_step`), then the same line search: the step
        the reference's rllab optimizer takes in effect (see that function).
    """

    def __init__(self, policy: GaussianMLPPolicy, fast_lr: float = 0.1,
                 num_inner_steps: int = 1, first_order: bool = False, max_kl: float = 0.01,
                 cg_iters: int = 10, cg_damping: float = 1e-5, ls_backtrack_ratio: float = 0.8,
                 ls_max_steps: int = 15, hvp_method: str = "fisher",
                 inner_params: str = "all", learn_inner_lr: bool = False,
                 inner_lr: Optional[Mapping[str, torch.Tensor]] = None,
                 outer_direction: str = "natural") -> None:
        check_step_size(fast_lr)
        if outer_direction not in OUTER_DIRECTIONS:
            raise ValueError(f"unknown outer_direction {outer_direction!r}; allowed: "
                             f"{', '.join(OUTER_DIRECTIONS)}")
        self.outer_direction = outer_direction
        check_inner_params(inner_params)
        inner_param_names(policy.param_names(), inner_params)
        if isinstance(num_inner_steps, bool) or not isinstance(num_inner_steps, int) \
                or num_inner_steps < 0:
            raise ValueError(f"num_inner_steps must be an integer >= 0, got {num_inner_steps!r}")
        if not max_kl > 0:
            raise ValueError(f"max_kl must be > 0, got {max_kl!r}")
        if not 0 < ls_backtrack_ratio < 1:
            raise ValueError(f"ls_backtrack_ratio must be in (0, 1), got {ls_backtrack_ratio!r}")
        if int(cg_iters) < 1 or int(ls_max_steps) < 1:
            raise ValueError("cg_iters and ls_max_steps must be positive integers")
        if hvp_method not in HVP_METHODS:
            raise ValueError(f"unknown hvp_method {hvp_method!r}; allowed: "
                             f"{', '.join(HVP_METHODS)}")
        self.policy = policy
        self.fast_lr = float(fast_lr)
        self.num_inner_steps = int(num_inner_steps)
        self.first_order = bool(first_order)
        self.max_kl = float(max_kl)
        self.cg_iters = int(cg_iters)
        self.cg_damping = float(cg_damping)
        self.ls_backtrack_ratio = float(ls_backtrack_ratio)
        self.ls_max_steps = int(ls_max_steps)
        self.hvp_method = hvp_method
        self.inner_params = inner_params
        if not isinstance(learn_inner_lr, bool):
            raise ValueError(f"learn_inner_lr must be true or false, got {learn_inner_lr!r}")
        if inner_lr is not None and not learn_inner_lr:
            raise ValueError("inner_lr (a learned step size) needs learn_inner_lr=True")
        #: Meta-SGD's learned per-entry inner step size (name -> tensor of the adapted
        #: parameter's shape, leaf tensors that the TRPO step updates), or None: ``fast_lr``
        self.inner_lr: Optional[OrderedDict[str, torch.Tensor]] = None
        if learn_inner_lr and self.num_inner_steps > 0:
            self.inner_lr = initial_inner_lr(policy, inner_params, fast_lr)
            if inner_lr is not None:
                own = policy.params()
                moved = inner_param_names(own.keys(), inner_params)
                check_step_size(dict(inner_lr), moved, own)
                with torch.no_grad():
                    for n, a in self.inner_lr.items():
                        a.copy_(inner_lr[n].to(a.dtype))

    @property
    def step_size(self):
        """The inner step size: :attr:`inner_lr` when learned, else ``fast_lr``."""
        return self.fast_lr if self.inner_lr is None else self.inner_lr

    def meta_parameters(self) -> list:
        """What the TRPO step updates, in flat-vector order: the policy's parameters, then
        :attr:`inner_lr`'s tensors when learned."""
        extra = [] if self.inner_lr is None else list(self.inner_lr.values())
        return list(self.policy.parameters()) + extra

    @classmethod
    def from_config(cls, policy: GaussianMLPPolicy, config: Any,
                    num_inner_steps: Optional[int] = None) -> "MAMLTRPO":
        """The optimiser a config describes: the TRPO settings of
        :class:`~aedist_ros.learn.config.PolicyTRPOSpec` and, where the config has them, the
        inner step's (``fast_lr``, ``num_inner_steps``, ``first_order``, ``inner_params``; a
        config without them is plain TRPO; ``learn_inner_lr`` too). ``num_inner_steps``
        overrides the config's."""
        steps = getattr(config, "num_inner_steps", 0) if num_inner_steps is None \
            else num_inner_steps
        return cls(policy, getattr(config, "fast_lr", 0.1), steps,
                   getattr(config, "first_order", False), config.max_kl, config.cg_iters,
                   config.cg_damping, config.ls_backtrack_ratio, config.ls_max_steps,
                   config.hvp_method, getattr(config, "inner_params", "all"),
                   bool(getattr(config, "learn_inner_lr", False)),
                   outer_direction=getattr(config, "outer_direction", "natural"))

    @property
    def uses_curvature(self) -> bool:
        """Whether :meth:`step` takes the hand-written curvature path (then the adapted
        parameters it is given need no graph: :meth:`step` uses their values only)."""
        return self.hvp_method == "fisher" and supports(self.policy)

    # -- adaptation --------------------------------------------------------------------------
    def adapt(self, params: Optional[Mapping[str, torch.Tensor]], episodes: EpisodeBatch,
              step_size: Optional[float] = None, first_order: Optional[bool] = None
              ) -> "OrderedDict[str, torch.Tensor]":
        """One inner step on one task (see :func:`adapt`); defaults from the constructor."""
        return adapt(self.policy, params, episodes,
                     self.step_size if step_size is None else step_size,
                     self.first_order if first_order is None else first_order,
                     self.inner_params)

    def adapt_step(self, stacked: Mapping[str, torch.Tensor],
                   episodes: Sequence[EpisodeBatch], first_order: Optional[bool] = None
                   ) -> "OrderedDict[str, torch.Tensor]":
        """One inner step for all tasks from stacked parameters (used between samplings)."""
        fo = self.first_order if first_order is None else first_order
        return adapt_stacked(self.policy, stacked, episodes, self.step_size, fo,
                             self.inner_params)

    def adapt_tasks(self, train_episodes, params: Optional[Mapping[str, torch.Tensor]] = None,
                    first_order: Optional[bool] = None, num_tasks: Optional[int] = None
                    ) -> "OrderedDict[str, torch.Tensor]":
        """All inner steps for all tasks: stacked adapted parameters (leading task axis).

        ``train_episodes`` is one list of per-task batches per inner step (a plain list of
        batches is accepted for one step). With no inner steps the expanded meta-parameters
        are returned (``num_tasks`` is then required).
        """
        steps = _normalize_train(train_episodes)
        m = len(steps[0]) if steps else num_tasks
        if m is None:
            raise ValueError("num_tasks is required when there are no inner steps")
        p = self.policy.expand_params(m, params)
        for eps in steps:
            p = self.adapt_step(p, eps, first_order)
        return p

    # -- outer objective ---------------------------------------------------------------------
    def _weights(self, task_weights, m: int) -> torch.Tensor:
        dtype = self.policy.dtype
        if task_weights is None:
            return torch.ones(m, dtype=dtype)
        w = torch.as_tensor(np.asarray(task_weights, dtype=np.float64), dtype=dtype)
        if w.shape != (m,):
            raise ValueError(f"task_weights must have shape ({m},) (one per task), got "
                             f"{tuple(w.shape)}")
        if not torch.isfinite(w).all():
            raise ValueError("task_weights must be finite")
        return w

    def _post(self, adapted, valid: StackedEpisodes):
        mean, log_std = self.policy.mean_log_std_stacked(valid.obs, adapted)
        return mean, log_std, gaussian_log_prob(valid.actions, mean, log_std)

    def surrogate(self, adapted: Mapping[str, torch.Tensor], valid_episodes,
                  old: Optional[tuple] = None, task_weights=None):
        """Post-adaptation objective for stacked adapted params and validation episodes.

        ``old`` = ``(mean, log_std, log_prob)`` of the sampling policy (default: the current
        adapted policy, detached, so the ratio is 1 in value). Returns
        ``(loss, kl, per_task_loss, old)``: ``loss = (1/M) sum_i w_i L_i`` and ``kl`` the
        mean over tasks of each task's mean KL(old || new).
        """
        loss, kl, per_task, old, _ = self._objective(adapted, valid_episodes, old, task_weights)
        return loss, kl, per_task, old

    def _objective(self, adapted, valid_episodes, old, task_weights):
        valid = _as_stacked(valid_episodes, self.policy.dtype)
        m = valid.num_tasks
        w = self._weights(task_weights, m)
        mean, log_std, lp = self._post(adapted, valid)
        if old is None:
            old = (mean.detach(), log_std.detach(), lp.detach())
        ratio = torch.exp(lp - old[2])
        per_task = -(ratio * valid.advantages * valid.mask).sum(1) / valid.count
        loss = (w * per_task).sum() / m
        kl_steps = gaussian_kl(old[0], old[1], mean, log_std)
        kl = ((kl_steps * valid.mask).sum(1) / valid.count).mean()
        return loss, kl, per_task, old, (mean, log_std)

    def meta_loss(self, train_episodes, valid_episodes, task_weights=None,
                  params: Optional[Mapping[str, torch.Tensor]] = None,
                  first_order: Optional[bool] = None) -> torch.Tensor:
        """Post-adaptation surrogate as a differentiable function of ``params`` (default: the
        meta-parameters), adaptation included. Value equals ``-mean_i w_i mean(A_i)``; its
        gradient is the meta-gradient."""
        valid = _as_stacked(valid_episodes, self.policy.dtype)
        adapted = self.adapt_tasks(train_episodes, params, first_order, valid.num_tasks)
        return self.surrogate(adapted, valid, task_weights=task_weights)[0]

    # -- curvature ---------------------------------------------------------------------------
    def kl_hvp(self, adapted, valid_episodes, params: Sequence[torch.Tensor],
               method: Optional[str] = None, post: Optional[tuple] = None):
        """Hessian-vector product ``v -> (H + damping I) v`` of the mean KL at the current
        parameters, through the inner step (``adapted`` must carry its graph to ``params``).

        ``method='fisher'`` (default) or ``'fisher_autograd'`` (the same here: this function
        works on autograd's graph) uses that at ``theta = theta_old`` the KL Hessian is
        exactly ``J^T F J`` (``J``: Jacobian of the per-step Gaussian mean and log-std wrt
        ``params`` through the adaptation, ``F``: the Gaussian Fisher metric); ``Jv`` comes
        from a double vector-Jacobian product. ``method='autograd'`` differentiates the KL
        gradient again (same values, about twice the cost). ``post``: the ``(mean, log_std)``
        of ``adapted`` on the validation observations, when the caller has them (with graph).
        """
        method = method or self.hvp_method
        valid = _as_stacked(valid_episodes, self.policy.dtype)
        damping = self.cg_damping
        if method == "autograd":
            _, kl, _, _, _ = self._objective(adapted, valid, None, None)
            grad_kl = flat_grad(kl, params, create_graph=True)

            def hvp(v: torch.Tensor) -> torch.Tensor:
                return flat_grad(torch.dot(grad_kl, v), params, retain_graph=True) + damping * v
            return hvp
        if method not in ("fisher", "fisher_autograd"):
            raise ValueError(f"unknown hvp method {method!r}; allowed: "
                             f"{', '.join(HVP_METHODS)}")
        m = valid.num_tasks
        mean, log_std = post if post is not None else \
            self.policy.mean_log_std_stacked(valid.obs, adapted)
        w_mean = (valid.mask / valid.count[:, None] / m)[..., None] \
            * torch.exp(-2.0 * log_std.detach())
        w_ls = (2.0 / m) * (valid.mask.sum(1) / valid.count)[:, None, None] \
            * torch.ones_like(log_std)
        u1 = torch.zeros_like(mean, requires_grad=True)
        u2 = torch.zeros_like(log_std, requires_grad=True)
        jtu = flat_grad((mean * u1).sum() + (log_std * u2).sum(), params, create_graph=True)

        def fvp(v: torch.Tensor) -> torch.Tensor:
            j1, j2 = torch.autograd.grad(torch.dot(jtu, v), [u1, u2], retain_graph=True)
            out = (mean * (j1 * w_mean)).sum() + (log_std * (j2 * w_ls)).sum()
            return flat_grad(out, params, retain_graph=True) + damping * v
        return fvp

    # -- TRPO meta-update --------------------------------------------------------------------
    def step(self, train_episodes, valid_episodes: Sequence[EpisodeBatch], task_weights=None,
             adapted: Optional[Mapping[str, torch.Tensor]] = None) -> dict:
        """One TRPO meta-update of the policy in place; returns statistics.

        ``adapted``: stacked adapted parameters computed earlier from the current
        meta-parameters with the same ``train_episodes`` (reuses that graph; default:
        recomputed). Statistics: ``loss_before``, ``loss_after``,
        ``surrogate_improvement`` (``loss_before - loss_after``, > 0 is better), ``kl``,
        ``accepted``, ``ls_steps``, ``step_fraction``, ``grad_norm``,
        ``expected_improvement``.
        """
        policy = self.policy
        params = self.meta_parameters()
        n_steps = len(_normalize_train(train_episodes))
        if n_steps != self.num_inner_steps:
            raise ValueError(f"train_episodes holds {n_steps} inner step(s) of episodes, this "
                             f"MAMLTRPO takes num_inner_steps={self.num_inner_steps}")
        valid = _as_stacked(valid_episodes, policy.dtype)
        m = valid.num_tasks
        weights = self._weights(task_weights, m)
        if self.uses_curvature:
            train = [_as_stacked(e, policy.dtype) for e in _normalize_train(train_episodes)]
            cur = MLPCurvature(policy, train, valid, self.fast_lr, self.first_order, adapted,
                               moved=inner_param_names(policy.param_names(),
                                                       self.inner_params),
                               inner_lr=self.inner_lr)
            with torch.no_grad():
                loss, _, _, old, _ = self._objective(cur.adapted, valid, None, weights)
            g = cur.grad(weights)
            hvp = _damped(cur.fvp, self.cg_damping)
            post = None
        else:
            if adapted is None:
                adapted = self.adapt_tasks(train_episodes, None, None, m)
            loss, _, _, old, post = self._objective(adapted, valid, None, weights)
            g = flat_grad(loss, params, retain_graph=True)
            hvp = self.kl_hvp(adapted, valid, params, post=post)
            cur = None
        loss_before = float(loss.detach())
        stats = {"loss_before": loss_before, "grad_norm": float(g.norm())}
        if self.outer_direction == "gradient":
            step, expected = gradient_step(g, hvp, self.max_kl)
        else:
            step, expected = natural_step(g, hvp, self.max_kl, self.cg_iters)
        del hvp, loss, adapted, post, cur
        if step is None:
            stats.update(loss_after=loss_before, surrogate_improvement=0.0, kl=0.0,
                         accepted=False, ls_steps=0, step_fraction=0.0,
                         expected_improvement=0.0)
            return stats
        old_flat = get_flat_params(params)

        def evaluate() -> tuple[float, float]:
            with torch.enable_grad():
                ad = self.adapt_tasks(train_episodes, None, True, m)
            with torch.no_grad():
                ad = OrderedDict((n, v.detach()) for n, v in ad.items())
                new_loss, new_kl, _, _ = self.surrogate(ad, valid, old, weights)
            return float(new_loss), float(new_kl)

        ls = line_search(evaluate, params, old_flat, step, loss_before, self.max_kl,
                         self.ls_backtrack_ratio, self.ls_max_steps)
        stats.update(loss_after=ls["loss"], surrogate_improvement=loss_before - ls["loss"],
                     kl=ls["kl"], accepted=ls["accepted"], ls_steps=ls["ls_steps"],
                     step_fraction=ls["step_fraction"], expected_improvement=expected)
        return stats


# -- evaluation ------------------------------------------------------------------------------
def evaluate_adaptation(policy: GaussianMLPPolicy, sampler: BatchSampler, tasks,
                        num_steps: int = 3, step_sizes: Sequence[float] = (0.1, 0.05),
                        params: Optional[Mapping[str, torch.Tensor]] = None,
                        inner_params: str = "all") -> np.ndarray:
    """Few-shot evaluation: mean return after 0..``num_steps`` VPG steps on each task (on the
    parameters ``inner_params`` names, as in training).

    Step ``k`` (0-based) uses ``step_sizes[k]`` (the last entry repeats: 0.1 first, 0.05
    after, as in the reference; an entry may be a learned per-entry step size, see
    :func:`step_size_at`). Each step resamples ``sampler.trajs_per_task`` trajectories
    with the current adapted policy. Returns ``(num_steps + 1, len(tasks))``.
    """
    tasks = list(tasks)
    if isinstance(num_steps, bool) or not isinstance(num_steps, int) or num_steps < 0:
        raise ValueError(f"num_steps must be an integer >= 0, got {num_steps!r}")
    if len(step_sizes) == 0:
        raise ValueError("step_sizes needs at least one step size")
    out = np.zeros((num_steps + 1, len(tasks)))
    expanded = policy.expand_params(len(tasks), params)
    p = OrderedDict((n, v.detach()) for n, v in expanded.items())
    for k in range(num_steps + 1):
        eps = sampler.sample(policy, tasks, params=p)
        out[k] = [e.mean_return() for e in eps]
        if k < num_steps:
            with torch.enable_grad():
                p = adapt_stacked(policy, p, eps, step_size_at(step_sizes, k),
                                  first_order=True, inner_params=inner_params)
            p = OrderedDict((n, v.detach()) for n, v in p.items())
    return out


def step_size_at(step_sizes: Sequence, k: int):
    """Step size of the ``k``-th (0-based) adaptation step: ``step_sizes[k]``, the last entry
    repeating; an entry is a number or a per-entry mapping (a learned Meta-SGD step size,
    passed on detached)."""
    a = step_sizes[min(k, len(step_sizes) - 1)]
    if isinstance(a, Mapping):
        return OrderedDict((n, v.detach()) for n, v in a.items())
    return float(a)
