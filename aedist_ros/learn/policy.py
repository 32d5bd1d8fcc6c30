"""Gaussian MLP policy with a functional forward over explicit parameter dicts.

The policy is an ``nn.Module`` holding the *meta*-parameters, but every forward pass can run on
an explicit parameter dict (``OrderedDict`` name -> tensor), learn2learn style: adaptation
builds new parameter tensors (functions of the meta-parameters, so gradients flow through the
inner step) and never writes into the module.

Besides the per-sample API (:meth:`GaussianMLPPolicy.forward`, :meth:`GaussianMLPPolicy.act`)
there is a *stacked* API used by the sampler and by MAML's batched losses: parameters with a
leading task axis ``M`` (``stack_params``) and observations shaped ``(M, N, obs_dim)``, one
batched matrix product per layer for all tasks at once.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from typing import Mapping, Optional, Sequence, Union

import numpy as np
import torch
from torch import nn
from torch.distributions import Independent, Normal

#: allowed hidden activations
ACTIVATIONS = {"relu": torch.relu, "tanh": torch.tanh}

LOG_2PI = math.log(2.0 * math.pi)


class GaussianMLPPolicy(nn.Module):
    """Diagonal Gaussian policy ``N(mu_theta(s), diag(exp(log_std))^2)``.

    Parameters
    ----------
    obs_dim, act_dim:
        Observation and action sizes.
    hidden:
        Hidden layer widths (default two layers of 100, as in Finn et al.).
    activation:
        Hidden activation, ``'relu'`` (default, as in the reference) or ``'tanh'``.
    init_std:
        Initial standard deviation of every action dimension (default 1.0). The log-std is a
        learned, state-independent parameter vector named ``log_std``.

    Parameter names are ``layers.{i}.weight`` / ``layers.{i}.bias`` for the hidden layers,
    ``mu.weight`` / ``mu.bias`` for the output layer and ``log_std``. Weights are Xavier-uniform
    initialised, biases zero.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (100, 100),
                 activation: str = "relu", init_std: float = 1.0) -> None:
        super().__init__()
        for name, v in (("obs_dim", obs_dim), ("act_dim", act_dim)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        hidden = tuple(hidden)
        if any(isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1
               for h in hidden):
            raise ValueError(f"hidden sizes must be positive integers, got {hidden!r}")
        if activation not in ACTIVATIONS:
            raise ValueError(f"unknown activation {activation!r}; allowed: "
                             f"{', '.join(ACTIVATIONS)}")
        if not (isinstance(init_std, (int, float)) and math.isfinite(init_std)
                and init_std > 0):
            raise ValueError(f"init_std must be a positive finite number, got {init_std!r}")
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.activation = activation
        self.init_std = float(init_std)
        self._act = ACTIVATIONS[activation]
        sizes = (self.obs_dim,) + self.hidden
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        self.mu = nn.Linear(sizes[-1], self.act_dim)
        self.log_std = nn.Parameter(torch.full((self.act_dim,), math.log(self.init_std)))
        for lin in list(self.layers) + [self.mu]:
            nn.init.xavier_uniform_(lin.weight)
            nn.init.zeros_(lin.bias)
        self._layer_names = [(f"layers.{i}.weight", f"layers.{i}.bias")
                             for i in range(len(self.layers))]

    # -- parameters --------------------------------------------------------------------------
    def spec(self) -> dict:
        """Constructor arguments (JSON friendly): rebuild with ``GaussianMLPPolicy(**spec)``."""
        return {"obs_dim": self.obs_dim, "act_dim": self.act_dim, "hidden": list(self.hidden),
                "activation": self.activation, "init_std": self.init_std}

    def params(self) -> "OrderedDict[str, torch.Tensor]":
        """The meta-parameters as an ``OrderedDict`` (the module's own leaf tensors)."""
        return OrderedDict(self.named_parameters())

    def param_names(self) -> list[str]:
        """Parameter names in canonical order."""
        return [n for n, _ in self.named_parameters()]

    @property
    def dtype(self) -> torch.dtype:
        """Floating dtype of the parameters."""
        return self.log_std.dtype

    def _check(self, params: Optional[Mapping[str, torch.Tensor]]):
        if params is None:
            return self.params()
        missing = [n for n in self.param_names() if n not in params]
        if missing:
            raise KeyError(f"parameter dict lacks {missing}; expected names "
                           f"{self.param_names()}")
        return params

    # -- per-sample API ----------------------------------------------------------------------
    def mean_log_std(self, obs: torch.Tensor,
                     params: Optional[Mapping[str, torch.Tensor]] = None):
        """Mean ``(..., act_dim)`` and log-std ``(act_dim,)`` for observations ``(..., obs)``."""
        p = self._check(params)
        x = obs
        for wn, bn in self._layer_names:
            x = self._act(torch.nn.functional.linear(x, p[wn], p[bn]))
        return torch.nn.functional.linear(x, p["mu.weight"], p["mu.bias"]), p["log_std"]

    def forward(self, obs: torch.Tensor,
                params: Optional[Mapping[str, torch.Tensor]] = None) -> Independent:
        """Action distribution for ``obs`` (..., obs_dim) under ``params`` (default: own).

        Returns ``Independent(Normal(mean, std), 1)``: ``log_prob`` sums over action dims.
        """
        mean, log_std = self.mean_log_std(obs, params)
        return Independent(Normal(mean, torch.exp(log_std).expand_as(mean)), 1)

    def log_prob(self, obs: torch.Tensor, actions: torch.Tensor,
                 params: Optional[Mapping[str, torch.Tensor]] = None) -> torch.Tensor:
        """Log-density of ``actions`` (..., act_dim), summed over action dims -> (...)."""
        mean, log_std = self.mean_log_std(obs, params)
        return gaussian_log_prob(actions, mean, log_std)

    @torch.no_grad()
    def act(self, obs_np: np.ndarray, params: Optional[Mapping[str, torch.Tensor]] = None,
            deterministic: bool = False,
            generator: Union[np.random.Generator, torch.Generator, None] = None) -> np.ndarray:
        """Actions (float64 numpy) for observations ``obs_np`` of shape (obs_dim,) or (n, obs_dim).

        ``deterministic`` returns the mean. The noise comes from ``generator`` (a numpy
        ``Generator`` or a ``torch.Generator``; default: torch's global RNG).
        """
        obs = np.asarray(obs_np, dtype=np.float64)
        if obs.shape[-1:] != (self.obs_dim,) or obs.ndim not in (1, 2):
            raise ValueError(f"obs must have shape ({self.obs_dim},) or (n, {self.obs_dim}), "
                             f"got {obs.shape}")
        if not np.isfinite(obs).all():
            raise ValueError("obs contains NaN or infinite entries; all must be finite")
        mean, log_std = self.mean_log_std(torch.as_tensor(obs, dtype=self.dtype), params)
        mean = mean.double().numpy()
        if deterministic:
            return mean
        std = np.exp(log_std.double().numpy())
        if isinstance(generator, np.random.Generator):
            noise = generator.standard_normal(mean.shape)
        elif generator is None or isinstance(generator, torch.Generator):
            noise = torch.randn(mean.shape, generator=generator, dtype=torch.float64).numpy()
        else:
            raise TypeError("generator must be a numpy Generator, a torch.Generator or None, "
                            f"got {type(generator).__name__}")
        return mean + std * noise

    # -- stacked (multi-task) API ------------------------------------------------------------
    def stack_params(self, params_list: Sequence[Mapping[str, torch.Tensor]]
                     ) -> "OrderedDict[str, torch.Tensor]":
        """Stack ``M`` parameter dicts into one dict of tensors with a leading task axis."""
        if len(params_list) == 0:
            raise ValueError("stack_params needs at least one parameter dict")
        names = self.param_names()
        return OrderedDict((n, torch.stack([self._check(p)[n] for p in params_list]))
                           for n in names)

    def expand_params(self, num_tasks: int, params: Optional[Mapping[str, torch.Tensor]] = None
                      ) -> "OrderedDict[str, torch.Tensor]":
        """``params`` repeated ``num_tasks`` times along a new leading axis (a view).

        Gradients wrt the expanded tensors are per-task gradients; they flow back to
        ``params``.
        """
        p = self._check(params)
        return OrderedDict((n, p[n].unsqueeze(0).expand(num_tasks, *p[n].shape))
                           for n in self.param_names())

    @staticmethod
    def unstack_params(stacked: Mapping[str, torch.Tensor]
                       ) -> "list[OrderedDict[str, torch.Tensor]]":
        """Inverse of :meth:`stack_params`: a list of ``M`` parameter dicts."""
        m = next(iter(stacked.values())).shape[0]
        return [OrderedDict((n, v[i]) for n, v in stacked.items()) for i in range(m)]

    def mean_log_std_stacked(self, obs: torch.Tensor, stacked: Mapping[str, torch.Tensor]):
        """Per-task forward: ``obs (M, N, obs_dim)`` with stacked params -> mean (M, N, act)
        and log-std (M, 1, act)."""
        x = obs
        for wn, bn in self._layer_names:
            x = self._act(torch.baddbmm(stacked[bn].unsqueeze(1), x,
                                        stacked[wn].transpose(1, 2)))
        mean = torch.baddbmm(stacked["mu.bias"].unsqueeze(1), x,
                             stacked["mu.weight"].transpose(1, 2))
        return mean, stacked["log_std"].unsqueeze(1)


def gaussian_log_prob(actions: torch.Tensor, mean: torch.Tensor,
                      log_std: torch.Tensor) -> torch.Tensor:
    """Diagonal Gaussian log-density summed over the last axis."""
    z = (actions - mean) * torch.exp(-log_std)
    return (-0.5 * z.pow(2) - log_std - 0.5 * LOG_2PI).sum(-1)


def gaussian_kl(mean_p: torch.Tensor, log_std_p: torch.Tensor, mean_q: torch.Tensor,
                log_std_q: torch.Tensor) -> torch.Tensor:
    """``KL(p || q)`` of diagonal Gaussians, summed over the last axis."""
    var_p = torch.exp(2.0 * log_std_p)
    var_q = torch.exp(2.0 * log_std_q)
    kl = log_std_q - log_std_p + (var_p + (mean_p - mean_q).pow(2)) / (2.0 * var_q) - 0.5
    return kl.sum(-1)


def detach_params(params: Mapping[str, torch.Tensor]) -> "OrderedDict[str, torch.Tensor]":
    """Detached copies of a parameter dict (no graph back to the meta-parameters)."""
    return OrderedDict((n, v.detach()) for n, v in params.items())
