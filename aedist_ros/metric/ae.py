"""AEDist: an MLP autoencoder trained on source tuples; distance = reconstruction MSE on targets.

``AEDist(A -> B)`` is the mean over B's tuples of the per-tuple mean squared reconstruction error
(averaged over the ``2*ds + da`` tuple dimensions), with B standardised by A's statistics
(seed paper, section 2.1; AEDist_{T_A -> T_B} := L_AE_{D_{T_A}}(D_{T_B})). Training: Adam on the
(optionally sample-weighted) MSE, early stopping on held-out source episodes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
from torch import nn

from aedist_ros.metric.base import (ACTIVATIONS, MetricConfig, TransferMetric, check_choice,
                                    check_int, mlp, register_metric)
from aedist_ros.metric.data import TransitionSet

__all__ = ["AEConfig", "AEDist", "AutoEncoder", "default_latent"]


def default_latent(input_dim: int) -> int:
    """Latent size used when ``latent=None``: ``max(2, round(input_dim / 4))``, below D."""
    return int(min(max(2, round(input_dim / 4)), max(1, input_dim - 1)))


@dataclass
class AEConfig(MetricConfig):
    """AEDist hyperparameters (plus the shared ones of :class:`MetricConfig`)."""

    hidden: tuple = (128, 64)
    """Encoder hidden layer sizes; the decoder mirrors them (latent -> 64 -> 128 -> D)."""
    latent: Optional[int] = None
    """Bottleneck size; None -> ``max(2, round(D / 4))``. Must be smaller than the tuple
    dimension D, otherwise the autoencoder can learn the identity and the metric collapses."""
    activation: str = "relu"
    """Hidden activation: one of 'relu', 'tanh', 'elu', 'gelu', 'silu', 'leaky_relu'."""

    def check(self, where: str = "") -> None:
        """Check every field (ValueError naming the field and what is allowed)."""
        super().check(where)
        if isinstance(self.hidden, (int, np.integer)):
            self.hidden = (int(self.hidden),)
        if not isinstance(self.hidden, (tuple, list)):
            raise ValueError(f"hidden must be a sequence of positive ints, got {self.hidden!r}")
        self.hidden = tuple(self.hidden)
        for h in self.hidden:
            check_int("each hidden size", h, 1)
        check_int("latent", self.latent, 1, allow_none=True)
        check_choice("activation", self.activation, ACTIVATIONS)


class AutoEncoder(nn.Module):
    """MLP encoder ``D -> hidden... -> latent`` and mirrored decoder ``latent -> ... -> D``."""

    def __init__(self, input_dim: int, hidden: tuple, latent: int, act: str) -> None:
        super().__init__()
        self.encoder = mlp([input_dim, *hidden, latent], act)
        self.decoder = mlp([latent, *reversed(hidden), input_dim], act)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Reconstruction of ``x``."""
        return self.decoder(self.encoder(x))


@register_metric
class AEDist(TransferMetric):
    """Autoencoder reconstruction distance (the seed paper's AEDist)."""

    kind = "ae"
    Config = AEConfig

    def _resolve_arch(self, input_dim: int) -> dict:
        cfg = self._config
        latent = default_latent(input_dim) if cfg.latent is None else int(cfg.latent)
        if latent >= input_dim:
            raise ValueError(f"latent ({latent}) must be smaller than the tuple dimension "
                             f"({input_dim}); otherwise the autoencoder can copy its input")
        return {"latent": latent, "hidden": list(cfg.hidden), "activation": cfg.activation}

    def _build_model(self, input_dim: int) -> nn.Module:
        a = self._arch
        return AutoEncoder(input_dim, tuple(a["hidden"]), int(a["latent"]), a["activation"])

    def _sample_losses(self, xb: torch.Tensor) -> torch.Tensor:
        return (self.model(xb) - xb).pow(2).mean(dim=1)

    def _batch_errors(self, xb: torch.Tensor) -> tuple:
        se = (self.model(xb) - xb).pow(2)
        return se.mean(dim=1), se.sum(dim=0).double(), xb.shape[0]

    # convenience views ----------------------------------------------------------------
    @torch.inference_mode()
    def encode(self, target: TransitionSet) -> np.ndarray:
        """Latent codes (N, latent) of the target's standardised tuples."""
        self._check_ready(target)
        self.model.eval()
        x = torch.from_numpy(self.standardizer.transform(target.tuples())).to(self.device)
        return self.model.encoder(x).double().cpu().numpy()

    @torch.inference_mode()
    def reconstruct(self, target: TransitionSet) -> np.ndarray:
        """Reconstructed tuples (N, D) in raw (unstandardised) units."""
        self._check_ready(target)
        self.model.eval()
        x = torch.from_numpy(self.standardizer.transform(target.tuples())).to(self.device)
        return self.standardizer.inverse_transform(self.model(x).double().cpu().numpy())
