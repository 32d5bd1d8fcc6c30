"""The weights of the seed paper's Algorithm 1 (lines 14 and 16).

Line 14, AE training guided by returns: ``L_AE = c * t(T -> T_i) * L_AE`` for the samples of
task i, with ``t(T -> T_i) = R(expert on T_i) - R(adapted policy on T_i)`` the return-based
transfer loss. :func:`transfer_loss_weights` turns the per-task ``t`` into per-task factors and
:func:`sample_weights_for` spreads them over a TransitionSet's rows for
``metric.fit(sample_weight=...)``.

Line 16, meta-update guided by AEDist: ``theta <- theta - beta * grad sum_i b(1 - AEDist_i) L_i``.
:func:`aedist_task_weights` returns the factor per task. The literal ``b * (1 - AEDist_i)`` is
negative as soon as ``AEDist_i > 1`` (the paper reports 1.135 and 1.442), which flips the sign of
that task's meta-gradient; the normalisations below keep the weight non-negative and decreasing
in AEDist, as the formula intends.

Note: section 2.6's prose says high-AEDist tasks get MORE meta-loss, the formula of line 16 gives
them LESS. These functions follow the formula (weight decreases as AEDist grows).
"""
from __future__ import annotations

import math
import warnings
from typing import Mapping, Optional

import numpy as np

from aedist_ros.metric.data import TransitionSet

__all__ = ["transfer_loss_weights", "aedist_task_weights", "sample_weights_for",
           "RunningReference", "TRANSFER_RULES", "AEDIST_NORMALISATIONS"]

TRANSFER_RULES = ("clip", "shift")
AEDIST_NORMALISATIONS = ("rank", "ratio", "softmax", "raw")


def _values(d: Mapping, what: str, nonneg: bool = False) -> tuple:
    if not isinstance(d, Mapping) or len(d) == 0:
        raise ValueError(f"{what} must be a non-empty dict {{task: value}}, got {d!r}")
    names = [str(k) for k in d]
    vals = []
    for k, v in d.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(float(v)):
            raise ValueError(f"{what}[{k!r}] = {v!r}; values must be finite numbers")
        if nonneg and v < 0:
            raise ValueError(f"{what}[{k!r}] = {v!r}; values must be >= 0")
        vals.append(float(v))
    return names, np.asarray(vals, dtype=np.float64)


def _positive(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
            or not math.isfinite(float(v)) or v <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


def transfer_loss_weights(t_losses: Mapping[str, float], c: float = 1.0, rule: str = "clip",
                          floor: float = 0.1, normalize: bool = False) -> dict:
    """Per-task loss factors ``c * t(T -> T_i)`` for Algorithm 1 line 14, all >= 0, not all 0.

    ``t_i > 0``: the adapted policy falls short of the expert (transfer lost return);
    ``t_i <= 0``: it matches or beats the expert. Rules for keeping the factors valid:
      * ``'clip'`` (default): ``w_i = c * max(t_i, 0)``; tasks that transferred perfectly get 0
        (their samples stop shaping the AE). If every ``t_i <= 0`` the factors fall back to
        ``c`` for all tasks, with a warning.
      * ``'shift'``: ``w_i = c * (t_i - min_j t_j + floor * (max_j t_j - min_j t_j))``: the
        ordering is kept and the best task keeps ``floor`` times the spread; if all ``t_i`` are
        equal every task gets ``c``.
    ``normalize=True`` rescales the factors to mean ``c`` (t is in return units, so the raw
    factors can be in the hundreds). ``c`` is the paper's constant (stated in [0, 1]); it must
    be > 0.
    """
    names, t = _values(t_losses, "t_losses")
    c = _positive("c", c)
    if rule not in TRANSFER_RULES:
        raise ValueError(f"rule must be one of {list(TRANSFER_RULES)}, got {rule!r}")
    if isinstance(floor, bool) or not isinstance(floor, (int, float)) or not 0 <= floor:
        raise ValueError(f"floor must be a number >= 0, got {floor!r}")
    if rule == "clip":
        w = np.maximum(t, 0.0)
        if not (w > 0).any():
            warnings.warn("no task has a positive transfer loss t; using weight c for every "
                          "task", UserWarning, stacklevel=2)
            w = np.ones_like(t)
    else:
        spread = t.max() - t.min()
        w = np.ones_like(t) if spread <= 0 else (t - t.min() + floor * spread)
    if normalize:
        w = w / w.mean()
    return {k: float(c * v) for k, v in zip(names, w)}


def sample_weights_for(ts: TransitionSet, task_weights: Mapping[str, float]) -> np.ndarray:
    """(N,) per-sample weights: the weight of each row's task (for ``fit(sample_weight=)``)."""
    if not isinstance(ts, TransitionSet):
        raise TypeError(f"ts must be a TransitionSet, got {type(ts)!r}")
    names, vals = _values(task_weights, "task_weights", nonneg=True)
    missing = [t for t in ts.tasks if t not in names]
    if missing:
        raise ValueError(f"task_weights lacks task(s) {missing}; the set holds {ts.tasks}")
    lookup = dict(zip(names, vals))
    uniq, inv = np.unique(ts.task_id, return_inverse=True)
    return np.asarray([lookup[str(u)] for u in uniq], dtype=np.float64)[inv]


class RunningReference:
    """Exponential moving average of the mean AEDist over meta-iterations (for 'ratio').

    ``momentum``: weight of the old value in ``ref <- momentum * ref + (1 - momentum) * mean``;
    the first update sets ``ref`` to the mean.
    """

    def __init__(self, momentum: float = 0.9) -> None:
        if isinstance(momentum, bool) or not isinstance(momentum, (int, float)) \
                or not 0 <= momentum < 1:
            raise ValueError(f"momentum must be a number in [0, 1), got {momentum!r}")
        self.momentum = float(momentum)
        self.value: Optional[float] = None

    def update(self, aedist: Mapping[str, float]) -> float:
        """Fold in this iteration's values; returns the new reference."""
        _, d = _values(aedist, "aedist", nonneg=True)
        mean = float(d.mean())
        self.value = mean if self.value is None else (
            self.momentum * self.value + (1 - self.momentum) * mean)
        return self.value


def aedist_task_weights(aedist: Mapping[str, float], b: float = 1.0,
                        normalisation: str = "rank", *, tau: Optional[float] = None,
                        reference: Optional[float] = None, ratio_cap: float = 2.0) -> dict:
    """Per-task meta-loss factors for Algorithm 1 line 16 (``b * (1 - AEDist_i)`` family).

    ``aedist``: ``{task: AEDist(meta -> task)}``, finite and >= 0. ``b`` > 0 scales all weights.
    Normalisations (all but 'raw' give weights >= 0 that decrease as AEDist grows):
      * ``'rank'`` (default): ``r_i`` = rank of ``AEDist_i`` scaled to [0, 1] (lowest 0,
        highest 1, ties share their mean rank; one task gets r = 0) and ``w_i = b * (1 - r_i)``.
        Scale-free; the task with the highest AEDist gets weight 0.
      * ``'ratio'``: ``w_i = b * (1 - clip(AEDist_i / (ratio_cap * ref), 0, 1))`` with ``ref``
        the ``reference`` (e.g. a :class:`RunningReference` over meta-iterations) or, if None,
        the mean of the current values. A task at the reference gets ``b * (1 - 1/ratio_cap)``,
        a task at ``ratio_cap * ref`` or above gets 0. If every weight would be 0 (all tasks far
        above an external reference) each gets ``b``, with a warning.
      * ``'softmax'``: ``w_i = b * n * exp(-AEDist_i / tau) / sum_j exp(-AEDist_j / tau)``
        (mean ``b``); ``tau`` None -> the std of the values (1.0 if they are all equal).
      * ``'raw'``: the literal ``b * (1 - AEDist_i)``; warns when a weight is <= 0 (a negative
        weight flips that task's meta-gradient, zero drops the task).
    """
    names, d = _values(aedist, "aedist", nonneg=True)
    b = _positive("b", b)
    n = d.size
    if normalisation not in AEDIST_NORMALISATIONS:
        raise ValueError(f"normalisation must be one of {list(AEDIST_NORMALISATIONS)}, "
                         f"got {normalisation!r}")
    if normalisation == "rank":
        from scipy.stats import rankdata
        r = np.zeros(n) if n == 1 else (rankdata(d, method="average") - 1.0) / (n - 1)
        w = b * (1.0 - r)
    elif normalisation == "ratio":
        cap = _positive("ratio_cap", ratio_cap)
        ref = float(d.mean()) if reference is None else _positive("reference", reference)
        if ref <= 0:  # every AEDist is 0: all tasks identical to the source
            w = np.full(n, b)
        else:
            w = b * (1.0 - np.clip(d / (cap * ref), 0.0, 1.0))
            if not (w > 0).any():
                warnings.warn(f"every AEDist is >= ratio_cap * reference ({cap} * {ref:.4g}); "
                              f"using weight b for every task", UserWarning, stacklevel=2)
                w = np.full(n, b)
    elif normalisation == "softmax":
        if tau is None:
            sd = float(d.std())
            tau = sd if sd > 0 else 1.0
        tau = _positive("tau", tau)
        logits = -d / tau
        logits -= logits.max()
        e = np.exp(logits)
        w = b * n * e / e.sum()
    else:
        w = b * (1.0 - d)
        if (w <= 0).any():
            bad = [k for k, v in zip(names, w) if v <= 0]
            warnings.warn(f"raw weights b * (1 - AEDist) are <= 0 for {bad} (AEDist >= 1): a "
                          f"negative weight flips that task's meta-gradient; consider 'rank', "
                          f"'ratio' or 'softmax'", UserWarning, stacklevel=2)
    return {k: float(v) for k, v in zip(names, w)}
