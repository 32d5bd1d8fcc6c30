"""RecurrentAEDist: a GRU sequence autoencoder over windows of consecutive transitions.

A window is ``k = config.window`` consecutive tuples of one episode: rows of the same
``(task_id, episode)`` whose ``step`` values increase by exactly 1 (a gap, e.g. rows removed by
``drop_nonfinite``, ends a run; windows never cross episodes or gaps). Windows start every
``config.stride`` steps within a run. The encoder GRU reads the window's standardised tuples and
its last hidden state is mapped to a latent code ``z``; the decoder GRU gets ``z`` at every step
(initial state ``tanh(W z)``) and emits the window back.

Per-sample error = mean squared error over the window's ``k * D`` values; distance = mean over the
target's windows. A target with fewer than ``min_samples`` windows is ``insufficient_data``.
``per_sample`` returns one error per window, in the order of :func:`build_windows`.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch
from torch import nn

from aedist_ros.metric.base import MetricConfig, TransferMetric, check_int, register_metric
from aedist_ros.metric.data import TransitionSet

__all__ = ["RecurrentConfig", "RecurrentAEDist", "GRUAutoEncoder", "build_windows"]


def build_windows(ts: TransitionSet, k: int, stride: int = 1) -> np.ndarray:
    """Row indices (M, k) of the windows of ``k`` consecutive steps of one episode.

    Windows are ordered by task id, episode and first step, so the result does not depend on
    the row order of ``ts``.
    """
    check_int("window", k, 1)
    check_int("stride", stride, 1)
    n = len(ts)
    if n < k:
        return np.zeros((0, k), dtype=np.int64)
    _, task_codes = np.unique(ts.task_id, return_inverse=True)
    order = np.lexsort((ts.step, ts.episode, task_codes))
    t, e, st = task_codes[order], ts.episode[order], ts.step[order]
    brk = np.ones(n, dtype=bool)
    brk[1:] = (t[1:] != t[:-1]) | (e[1:] != e[:-1]) | (st[1:] != st[:-1] + 1)
    run_id = np.cumsum(brk) - 1
    run_start = np.flatnonzero(brk)
    run_len = np.diff(np.append(run_start, n))
    pos = np.arange(n) - run_start[run_id]
    remaining = run_len[run_id] - pos
    starts = np.flatnonzero((remaining >= k) & (pos % stride == 0))
    return order[starts[:, None] + np.arange(k)]


@dataclass
class RecurrentConfig(MetricConfig):
    """RecurrentAEDist hyperparameters (plus the shared ones of :class:`MetricConfig`)."""

    window: int = 8
    """k: consecutive transitions per window."""
    stride: int = 1
    """Steps between consecutive window starts (1 = every overlapping window), for training
    and scoring."""
    hidden: int = 64
    """GRU hidden size (encoder and decoder)."""
    num_layers: int = 1
    """Stacked GRU layers in the encoder and the decoder."""
    latent: Optional[int] = None
    """Window code size; None -> ``max(2, round(D / 2))`` (must be < k * D)."""
    batch_size: int = 64
    """Training minibatch size in windows."""
    score_batch_size: int = 2048
    """Windows per forward pass when scoring."""

    def check(self, where: str = "") -> None:
        """Check every field (ValueError naming the field and what is allowed)."""
        super().check(where)
        check_int("window", self.window, 1)
        check_int("stride", self.stride, 1)
        check_int("hidden", self.hidden, 1)
        check_int("num_layers", self.num_layers, 1)
        check_int("latent", self.latent, 1, allow_none=True)


class GRUAutoEncoder(nn.Module):
    """GRU encoder -> latent code -> GRU decoder fed the code at every step."""

    def __init__(self, input_dim: int, hidden: int, latent: int, num_layers: int) -> None:
        super().__init__()
        self.num_layers = num_layers
        self.enc = nn.GRU(input_dim, hidden, num_layers=num_layers, batch_first=True)
        self.to_latent = nn.Linear(hidden, latent)
        self.to_h0 = nn.Linear(latent, hidden * num_layers)
        self.dec = nn.GRU(latent, hidden, num_layers=num_layers, batch_first=True)
        self.out = nn.Linear(hidden, input_dim)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """Latent code (B, latent) of windows x (B, k, D)."""
        _, h = self.enc(x)
        return self.to_latent(h[-1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Reconstruction (B, k, D) of windows x (B, k, D)."""
        b, k, _ = x.shape
        z = self.encode(x)
        h0 = torch.tanh(self.to_h0(z)).view(b, self.num_layers, -1).transpose(0, 1)
        y, _ = self.dec(z.unsqueeze(1).expand(b, k, z.shape[1]).contiguous(), h0.contiguous())
        return self.out(y)


@register_metric
class RecurrentAEDist(TransferMetric):
    """Sequence-autoencoder distance over windows of ``k`` consecutive transitions."""

    kind = "recurrent"
    Config = RecurrentConfig
    unit_name = "window"
    _flat_units = False

    def _resolve_arch(self, input_dim: int) -> dict:
        cfg = self._config
        latent = max(2, round(input_dim / 2)) if cfg.latent is None else int(cfg.latent)
        if latent >= cfg.window * input_dim:
            raise ValueError(f"latent ({latent}) must be smaller than window * D "
                             f"({cfg.window} * {input_dim})")
        return {"latent": int(latent), "hidden": cfg.hidden, "num_layers": cfg.num_layers,
                "window": cfg.window}

    def _build_model(self, input_dim: int) -> nn.Module:
        a = self._arch
        return GRUAutoEncoder(input_dim, int(a["hidden"]), int(a["latent"]), int(a["num_layers"]))

    def windows(self, ts: TransitionSet) -> np.ndarray:
        """Row indices (M, k) of the target's windows, in ``per_sample`` order."""
        return build_windows(ts, self._config.window, self._config.stride)

    def _make_units(self, ts: TransitionSet, x: np.ndarray) -> tuple:
        idx = self.windows(ts)
        return x[idx], idx

    def _count_units(self, ts: TransitionSet) -> int:
        return int(self.windows(ts).shape[0])

    def _sample_losses(self, xb: torch.Tensor) -> torch.Tensor:
        return (self.model(xb) - xb).pow(2).mean(dim=(1, 2))

    def _batch_errors(self, xb: torch.Tensor) -> tuple:
        se = (self.model(xb) - xb).pow(2)
        return (se.mean(dim=(1, 2)), se.sum(dim=(0, 1)).double(),
                xb.shape[0] * xb.shape[1])
