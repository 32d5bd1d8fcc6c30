"""Policy classes: the registry every trainer, checkpoint and node builds its policy from.

``policy_class`` (a plain config field of the expert and MAML configs, stored in every
checkpoint's ``policy_spec``) names one of :data:`POLICY_CLASSES`:

``gaussian_mlp`` (default)
    :class:`~aedist_ros.learn.policy.GaussianMLPPolicy` as it was: Xavier-initialised output
    layer, the action mean starts at a random function of the state. The plain per-step policy
    (for the tensegrity: ``env_kwargs: {control: cable}``, 24 cables at 20 Hz).

``gait_residual``
    :class:`GaitResidualPolicy`: the same network and parameter names (so MAML-TRPO's inner VPG
    step and outer TRPO step, the stacked sampler and ``policy_node`` act on it unchanged, and
    adaptation returns new parameter dicts learn2learn style), but the output layer starts at
    zero, so the initial mean action is 0 in every state. In the tensegrity's landing control
    (:mod:`aedist_ros.sim.tensegrity_locomotion`) action 0 is the project's scripted gait in the
    support-face frame, so the policy starts as a residual on that gait and explores around it
    (initial std 0.3 in normalised units, as published tensegrity work recommends) instead of
    around "every cable still". ``policy_spec`` also records ``control`` (the env's control mode
    the action space belongs to), checked against the env by :func:`check_policy_env`.

``gait_context``
    :class:`GaitContextPolicy`: the gait-residual policy plus a learned context (CAVIA,
    Zintgraf et al. 2019, with a linear embedding): ``context`` (``context_dim`` numbers) and
    ``context_basis`` (``act_dim x context_dim``) add ``context_basis @ context`` to the action
    mean in every state. With ``inner_params: context`` MAML's inner step moves only the
    context, so one VPG step is a step along the basis (the gradient projected on it, scaled by
    the basis' norm), while the outer TRPO step learns the basis, the start and the rest.
    ``scripts/tensegrity_maml_warmstart.py --toward`` builds one from two gaits: the gait
    residual of the first, the basis their difference and the context the start on the line.

An unknown class, in a config or in a checkpoint, is a ValueError naming the allowed ones.
"""
from __future__ import annotations

from typing import Any, Mapping, Optional, Sequence

import torch
from torch import nn

from aedist_ros.learn.policy import GaussianMLPPolicy

#: Default initial std of the gait-residual policy (normalised action units).
GAIT_RESIDUAL_INIT_STD = 0.3


class GaitResidualPolicy(GaussianMLPPolicy):
    """:class:`GaussianMLPPolicy` whose action mean starts at 0 (a residual on a scripted gait).

    Parameters as :class:`GaussianMLPPolicy`, plus ``control``: the env control mode its action
    space belongs to (``"landing"``, recorded in :meth:`spec`).
    """

    policy_class = "gait_residual"

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64),
                 activation: str = "tanh", init_std: float = GAIT_RESIDUAL_INIT_STD,
                 control: str = "landing") -> None:
        super().__init__(obs_dim, act_dim, hidden, activation, init_std)
        self.control = str(control)
        nn.init.zeros_(self.mu.weight)
        nn.init.zeros_(self.mu.bias)

    def spec(self) -> dict:
        return {**super().spec(), "policy_class": self.policy_class, "control": self.control}


class GaitContextPolicy(GaitResidualPolicy):
    """:class:`GaitResidualPolicy` whose mean adds ``context_basis @ context`` (both learned).

    Parameters as :class:`GaitResidualPolicy`, plus ``context_dim`` (default 1). Both context
    tensors start at zero (a fresh policy is the gait residual exactly); a warm start sets them
    (``scripts/tensegrity_maml_warmstart.py --toward``). Parameter names: those of
    :class:`GaussianMLPPolicy` plus ``context`` and ``context_basis``.
    """

    policy_class = "gait_context"

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64),
                 activation: str = "tanh", init_std: float = GAIT_RESIDUAL_INIT_STD,
                 control: str = "landing", context_dim: int = 1) -> None:
        if isinstance(context_dim, bool) or not isinstance(context_dim, int) or context_dim < 1:
            raise ValueError(f"context_dim must be a positive integer, got {context_dim!r}")
        super().__init__(obs_dim, act_dim, hidden, activation, init_std, control)
        self.context_dim = int(context_dim)
        self.context = nn.Parameter(torch.zeros(self.context_dim))
        self.context_basis = nn.Parameter(torch.zeros(self.act_dim, self.context_dim))

    def spec(self) -> dict:
        return {**super().spec(), "context_dim": self.context_dim}

    def mean_log_std(self, obs: torch.Tensor,
                     params: Optional[Mapping[str, torch.Tensor]] = None):
        p = self._check(params)
        mean, log_std = super().mean_log_std(obs, p)
        return mean + p["context_basis"] @ p["context"], log_std

    def mean_log_std_stacked(self, obs: torch.Tensor, stacked: Mapping[str, torch.Tensor]):
        mean, log_std = super().mean_log_std_stacked(obs, stacked)
        shift = torch.bmm(stacked["context_basis"], stacked["context"].unsqueeze(-1))
        return mean + shift.transpose(1, 2), log_std


#: policy class name -> class
POLICY_CLASSES: dict[str, type] = {"gaussian_mlp": GaussianMLPPolicy,
                                   "gait_residual": GaitResidualPolicy,
                                   "gait_context": GaitContextPolicy}


def policy_class(name: str) -> type:
    """The class named ``name`` (ValueError naming the allowed ones)."""
    if name not in POLICY_CLASSES:
        raise ValueError(f"unknown policy_class {name!r}; allowed: "
                         f"{', '.join(POLICY_CLASSES)}")
    return POLICY_CLASSES[name]


def make_policy(name: str, obs_dim: int, act_dim: int, hidden: Sequence[int],
                activation: str, init_std: float,
                env_kwargs: Optional[Mapping[str, Any]] = None) -> GaussianMLPPolicy:
    """A fresh policy of class ``name`` (the trainers' one constructor)."""
    cls = policy_class(name)
    if issubclass(cls, GaitResidualPolicy):
        control = dict(env_kwargs or {}).get("control", "cable")
        return cls(obs_dim, act_dim, hidden, activation, init_std, control=control)
    return cls(obs_dim, act_dim, hidden, activation, init_std)


def policy_from_spec(spec: Mapping[str, Any]) -> GaussianMLPPolicy:
    """Rebuild a policy from a checkpoint's ``policy_spec`` (no ``policy_class``: gaussian_mlp).

    Raises ValueError for an unknown class, TypeError for arguments the class does not take.
    """
    spec = dict(spec)
    cls = policy_class(spec.pop("policy_class", "gaussian_mlp"))
    return cls(**spec)


def policy_class_name(policy: GaussianMLPPolicy) -> str:
    """The registry name of ``policy``'s class."""
    return getattr(policy, "policy_class", "gaussian_mlp")


def check_policy_env(policy: GaussianMLPPolicy, env: Any, where: str = "the checkpoint") -> None:
    """ValueError unless ``policy``'s observation/action sizes (and control) match ``env``'s."""
    import numpy as np
    dims = (int(np.prod(env.observation_space.shape)), int(np.prod(env.action_space.shape)))
    control = getattr(env, "control", None)
    want = getattr(policy, "control", None)
    if want is not None and control is not None and want != control:
        raise ValueError(f"{where} holds a {policy_class_name(policy)} policy for "
                         f"control={want!r}, the env runs control={control!r}; pass "
                         f"--env-kwargs control={want}")
    if (policy.obs_dim, policy.act_dim) != dims:
        raise ValueError(f"{where}'s action space does not match the env: policy obs/act dims "
                         f"{policy.obs_dim}/{policy.act_dim}, env {dims[0]}/{dims[1]}"
                         + (f" (env control={control!r})" if control else ""))
