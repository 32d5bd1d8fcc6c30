"""RBMDist (Ammar et al. 2014): a Gaussian-Bernoulli RBM trained on source tuples.

Energy with unit-variance visible units (the tuples are standardised with the source statistics,
so unit variance is the right scale): ``E(v, h) = ||v - b||^2 / 2 - c.h - v.W h``, hence
``p(h_j = 1 | v) = sigmoid(c_j + v.W[:, j])`` and ``p(v | h) = N(b + W h, I)``.

Training: contrastive divergence CD-k (``cd_k`` Gibbs steps from the data; hidden units sampled,
visible units at their mean unless ``sample_visible``), minibatches, momentum (``initial_momentum``
for the first ``momentum_warmup_epochs`` epochs, then ``momentum``), L2 weight decay on ``W``;
sample weights scale each tuple's contribution to the CD statistics.

Distance: mean reconstruction error of the target tuples after one mean-field pass,
``v_rec = b + W sigmoid(c + W^T v)``, error ``mean_d (v - v_rec)^2``. ``history`` holds, per
epoch, the mean-field reconstruction error of the training tuples (``train_loss``) and of the
held-out source episodes (``val_loss``); :attr:`RBMDist.recon_curve` is the training curve.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
from torch import nn

from aedist_ros.metric.base import (MetricConfig, TransferMetric, check_float, check_int,
                                    register_metric)

__all__ = ["RBMConfig", "RBMDist", "GaussianBernoulliRBM"]


@dataclass
class RBMConfig(MetricConfig):
    """RBMDist hyperparameters (plus the shared ones of :class:`MetricConfig`)."""

    n_hidden: int = 64
    """Number of binary hidden units."""
    cd_k: int = 1
    """Gibbs steps per contrastive-divergence update (CD-k)."""
    lr: float = 5e-3
    """CD learning rate (Gaussian visible units want a small one; Hinton 2010, section 13.2;
    5e-3 with momentum 0.9 converged within 10 epochs on 20k standardised 100-dim tuples)."""
    momentum: float = 0.9
    """Momentum of the parameter updates after the warm-up epochs."""
    initial_momentum: float = 0.5
    """Momentum during the first ``momentum_warmup_epochs`` epochs."""
    momentum_warmup_epochs: int = 5
    """Epochs trained with ``initial_momentum`` (counted over all fits of this metric)."""
    weight_decay: float = 1e-4
    """L2 weight-decay coefficient on W (biases are not decayed)."""
    batch_size: int = 64
    """Tuples per CD minibatch."""
    epochs: int = 50
    """Maximum epochs per fit call."""
    init_std: float = 0.01
    """Standard deviation of the initial N(0, init_std^2) weights (biases start at 0)."""
    sample_visible: bool = False
    """Sample the Gaussian visible units in the negative phase (False: use their mean)."""

    def check(self, where: str = "") -> None:
        """Check every field (ValueError naming the field and what is allowed)."""
        super().check(where)
        check_int("n_hidden", self.n_hidden, 1)
        check_int("cd_k", self.cd_k, 1)
        check_float("momentum", self.momentum, 0.0, 1.0, hi_open=True)
        check_float("initial_momentum", self.initial_momentum, 0.0, 1.0, hi_open=True)
        check_int("momentum_warmup_epochs", self.momentum_warmup_epochs, 0)
        check_float("init_std", self.init_std, 0.0, lo_open=True)
        if not isinstance(self.sample_visible, (bool, np.bool_)):
            raise ValueError(f"sample_visible must be true or false, got "
                             f"{self.sample_visible!r}")


class GaussianBernoulliRBM(nn.Module):
    """Weights W (D, H), visible bias b (D,), hidden bias c (H,); no autograd is used."""

    def __init__(self, n_visible: int, n_hidden: int) -> None:
        super().__init__()
        self.W = nn.Parameter(torch.zeros(n_visible, n_hidden), requires_grad=False)
        self.b = nn.Parameter(torch.zeros(n_visible), requires_grad=False)
        self.c = nn.Parameter(torch.zeros(n_hidden), requires_grad=False)

    def hidden_prob(self, v: torch.Tensor) -> torch.Tensor:
        """p(h = 1 | v), (B, H)."""
        return torch.sigmoid(v @ self.W + self.c)

    def visible_mean(self, h: torch.Tensor) -> torch.Tensor:
        """E[v | h] = b + W h, (B, D)."""
        return h @ self.W.T + self.b

    def forward(self, v: torch.Tensor) -> torch.Tensor:
        """One mean-field reconstruction pass."""
        return self.visible_mean(self.hidden_prob(v))


@register_metric
class RBMDist(TransferMetric):
    """Gaussian-Bernoulli RBM reconstruction distance (RBMDist)."""

    kind = "rbm"
    Config = RBMConfig

    def __init__(self, config=None, **overrides) -> None:
        super().__init__(config, **overrides)
        self._vel: Optional[dict] = None

    @property
    def recon_curve(self) -> np.ndarray:
        """Training-set mean-field reconstruction error after each epoch (all fits)."""
        return np.array([h["train_loss"] for h in self.history], dtype=np.float64)

    def _resolve_arch(self, input_dim: int) -> dict:
        return {"n_hidden": int(self._config.n_hidden)}

    def _build_model(self, input_dim: int) -> nn.Module:
        return GaussianBernoulliRBM(input_dim, int(self._arch["n_hidden"]))

    def _new_model(self) -> nn.Module:
        with torch.random.fork_rng(devices=[]):
            model = self._build_model(self.input_dim)
        with torch.no_grad():
            model.W.normal_(0.0, self._config.init_std, generator=self._gen)
        model = model.to(self.device)
        self._vel = {k: torch.zeros_like(p) for k, p in model.named_parameters()}
        return model

    def _make_optimizer(self):
        return None

    def _extra_state(self) -> dict:
        return {f"vel.{k}": v for k, v in (self._vel or {}).items()}

    def _load_extra_state(self, tensors: dict) -> None:
        self._vel = {k[len("vel."):]: v for k, v in tensors.items() if k.startswith("vel.")}
        if not self._vel:
            self._vel = {k: torch.zeros_like(p) for k, p in self.model.named_parameters()}

    def _rand(self, shape) -> torch.Tensor:
        return torch.rand(shape, generator=self._gen).to(self.device)

    @torch.no_grad()
    def _train_epoch(self, u: torch.Tensor, w: Optional[torch.Tensor]) -> float:
        cfg = self._config
        rbm = self.model
        mom = (cfg.initial_momentum if len(self.history) < cfg.momentum_warmup_epochs
               else cfg.momentum)
        n = u.shape[0]
        perm = torch.randperm(n, generator=self._gen).to(self.device)
        for i in range(0, n, cfg.batch_size):
            idx = perm[i:i + cfg.batch_size]
            v0 = u[idx]
            bsz = v0.shape[0]
            wts = (torch.ones(bsz, device=self.device) if w is None else w[idx]) / bsz
            ph0 = rbm.hidden_prob(v0)
            h = (self._rand(ph0.shape) < ph0).to(v0.dtype)
            for step in range(cfg.cd_k):
                v = rbm.visible_mean(h)
                if cfg.sample_visible:
                    v = v + torch.randn(v.shape, generator=self._gen).to(self.device)
                ph = rbm.hidden_prob(v)
                if step < cfg.cd_k - 1:
                    h = (self._rand(ph.shape) < ph).to(v0.dtype)
            wc = wts[:, None]
            grads = {
                "W": (v0 * wc).T @ ph0 - (v * wc).T @ ph - cfg.weight_decay * rbm.W,
                "b": (wc * (v0 - v)).sum(dim=0),
                "c": (wc * (ph0 - ph)).sum(dim=0),
            }
            for k, p in rbm.named_parameters():
                vel = self._vel[k]
                vel.mul_(mom).add_(grads[k], alpha=cfg.lr)
                p.add_(vel)
        per, _, _ = self._score_tensor(u)
        if w is None:
            return float(per.mean())
        wn = w.double().cpu().numpy()
        return float(np.dot(per, wn) / wn.sum())

    def _batch_errors(self, xb: torch.Tensor) -> tuple:
        se = (self.model(xb) - xb).pow(2)
        return se.mean(dim=1), se.sum(dim=0).double(), xb.shape[0]

    def _sample_losses(self, xb: torch.Tensor) -> torch.Tensor:  # pragma: no cover
        raise NotImplementedError("RBMDist trains by contrastive divergence, not by gradients")
