"""VAEDist: a Gaussian variational autoencoder on source tuples.

Model: encoder ``q(z|x) = N(mu(x), diag(sigma(x)^2))``, prior ``N(0, I)``, decoder mean
``g(z)`` with a unit-variance Gaussian likelihood. Training minimises, per tuple,
``[0.5 * ||x - g(z)||^2 + beta * KL(q(z|x) || p(z))] / D`` with one reparameterised sample ``z``.

Distances (``config.distance``), both deterministic:
  * ``'recon'``: ``mean_d (x - g(mu(x)))^2``, the reconstruction MSE through the posterior mean
    (directly comparable with AEDist);
  * ``'elbo'``: the negative beta-ELBO per dimension,
    ``[0.5 * E_q ||x - g(z)||^2 + beta * KL] / D``
    (the constant ``0.5 * log(2 pi)`` dropped), with ``E_q`` taken at the 2L sigma points
    ``mu +- sqrt(L) * sigma * e_j`` (exact for a quadratic decoder error), not by random sampling.
``per_dim`` is the (expected) squared reconstruction error per tuple dimension in both modes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from aedist_ros.metric.ae import AEConfig, AEDist
from aedist_ros.metric.base import check_choice, check_float, mlp, register_metric

__all__ = ["VAEConfig", "VAEDist", "GaussianVAE"]

LOGVAR_RANGE = (-10.0, 10.0)
"""Clamp of the encoder's log-variance, for numerical stability."""


@dataclass
class VAEConfig(AEConfig):
    """VAEDist hyperparameters (AEDist's plus ``beta`` and ``distance``)."""

    beta: float = 1.0
    """Weight of the KL term (beta-VAE); 1.0 is the plain ELBO."""
    distance: str = "recon"
    """'recon' (MSE through the posterior mean) or 'elbo' (negative beta-ELBO per dimension)."""

    def check(self, where: str = "") -> None:
        """Check every field (ValueError naming the field and what is allowed)."""
        super().check(where)
        check_float("beta", self.beta, 0.0)
        check_choice("distance", self.distance, ("recon", "elbo"))


class GaussianVAE(nn.Module):
    """Encoder body + (mu, logvar) heads; MLP decoder mirroring the encoder."""

    def __init__(self, input_dim: int, hidden: tuple, latent: int, act: str) -> None:
        super().__init__()
        self.body = mlp([input_dim, *hidden], act, out_act=True) if hidden else nn.Identity()
        last = hidden[-1] if hidden else input_dim
        self.mu = nn.Linear(last, latent)
        self.logvar = nn.Linear(last, latent)
        self.decoder = mlp([latent, *reversed(hidden), input_dim], act)

    def encode(self, x: torch.Tensor) -> tuple:
        """``(mu, logvar)`` of q(z|x), logvar clamped to ``LOGVAR_RANGE``."""
        h = self.body(x)
        return self.mu(h), self.logvar(h).clamp(*LOGVAR_RANGE)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Deterministic reconstruction through the posterior mean."""
        return self.decoder(self.encode(x)[0])


def _kl(mu: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    return 0.5 * (mu.pow(2) + logvar.exp() - 1.0 - logvar).sum(dim=1)


@register_metric
class VAEDist(AEDist):
    """Variational-autoencoder reconstruction distance ('recon' or 'elbo')."""

    kind = "vae"
    Config = VAEConfig

    def _build_model(self, input_dim: int) -> nn.Module:
        a = self._arch
        return GaussianVAE(input_dim, tuple(a["hidden"]), int(a["latent"]), a["activation"])

    def _sample_losses(self, xb: torch.Tensor) -> torch.Tensor:
        mu, logvar = self.model.encode(xb)
        eps = torch.randn(mu.shape, generator=self._gen).to(mu.device)
        z = mu + eps * (0.5 * logvar).exp()
        rec = 0.5 * (self.model.decoder(z) - xb).pow(2).sum(dim=1)
        return (rec + self._config.beta * _kl(mu, logvar)) / xb.shape[1]

    def _batch_errors(self, xb: torch.Tensor) -> tuple:
        mu, logvar = self.model.encode(xb)
        if self._config.distance == "recon":
            se = (self.model.decoder(mu) - xb).pow(2)
            return se.mean(dim=1), se.sum(dim=0).double(), xb.shape[0]
        latent = mu.shape[1]
        sigma = (0.5 * logvar).exp() * math.sqrt(latent)
        se = torch.zeros_like(xb)
        for j in range(latent):
            for sign in (1.0, -1.0):
                z = mu.clone()
                z[:, j] += sign * sigma[:, j]
                se += (self.model.decoder(z) - xb).pow(2)
        se /= 2 * latent
        per = (0.5 * se.sum(dim=1) + self._config.beta * _kl(mu, logvar)) / xb.shape[1]
        return per, se.sum(dim=0).double(), xb.shape[0]

    @torch.inference_mode()
    def encode(self, target) -> "object":
        """Posterior means (N, latent) of the target's standardised tuples."""
        self._check_ready(target)
        self.model.eval()
        x = torch.from_numpy(self.standardizer.transform(target.tuples())).to(self.device)
        return self.model.encode(x)[0].double().cpu().numpy()
