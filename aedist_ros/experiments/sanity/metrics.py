"""Fitting the distance metrics and the cross matrices the checks read, order independence.
"""
from __future__ import annotations

import math
import time
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from aedist_ros.metric import TransitionSet, make_metric, metric_kinds
from aedist_ros.seeding import make_rng
from aedist_ros.experiments.sanity.collect import canonical_order

# --------------------------------------------------------------------------- metrics
#: Metric hyperparameters of the full run, per kind (everything else: the kind's defaults).
#: ae/vae: up to 80 epochs with early stopping (patience 10) on held-out source episodes;
#: recurrent: windows of 8 steps taken every 4 steps, 25 epochs; rbm: 30 CD-1 epochs.
DEFAULT_METRIC_CONFIGS: dict = {
    "ae": {"epochs": 80, "patience": 10},
    "vae": {"epochs": 80, "patience": 10},
    "recurrent": {"epochs": 25, "window": 8, "stride": 4, "patience": 5},
    "rbm": {"epochs": 30},
}


#: Metric hyperparameters of ``--quick`` and of the CI tests (fewer epochs).
QUICK_METRIC_CONFIGS: dict = {
    "ae": {"epochs": 40, "patience": 10},
    "vae": {"epochs": 40, "patience": 10},
    "recurrent": {"epochs": 8, "window": 8, "stride": 4, "patience": 3},
    "rbm": {"epochs": 15},
}


def fit_metric(kind: str, source: TransitionSet, config: Optional[Mapping[str, Any]] = None,
               seed: int = 0):
    """A ``kind`` metric fitted on ``canonical_order(source)`` with ``seed``."""
    if kind not in metric_kinds():
        raise ValueError(f"unknown metric kind {kind!r}; allowed: {metric_kinds()}")
    return make_metric(kind, **dict(config or {})).fit(canonical_order(source), seed=seed)


def cross_matrix(train_sets: Mapping[str, TransitionSet], eval_sets: Mapping[str, TransitionSet],
                 kind: str = "ae", config: Optional[Mapping[str, Any]] = None, seed: int = 0,
                 sources: Optional[Sequence[str]] = None) -> tuple:
    """``(sources, targets, M, results, fit_seconds)`` with ``M[i, j]`` = metric fitted on
    ``train_sets[sources[i]]`` scored on ``eval_sets[targets[j]]``.

    ``train_sets`` and ``eval_sets`` must hold independent episodes of the same tasks (keys);
    the diagonal is then a held-out self-distance. ``sources`` restricts the rows (default all
    keys); the targets are always every key of ``eval_sets``. Every metric uses the same
    ``seed``, so differences between rows come from the data.
    """
    if not isinstance(eval_sets, Mapping) or not eval_sets:
        raise ValueError("eval_sets must be a non-empty dict {task_name: TransitionSet}")
    targets = list(eval_sets)
    sources = list(train_sets) if sources is None else list(sources)
    missing = [s for s in sources if s not in train_sets]
    if missing:
        raise ValueError(f"sources {missing} have no train set; train sets: {list(train_sets)}")
    m = np.full((len(sources), len(targets)), np.nan)
    results: dict = {}
    fit_seconds: dict = {}
    for i, src in enumerate(sources):
        t0 = time.perf_counter()
        metric = fit_metric(kind, train_sets[src], config, seed)
        fit_seconds[src] = time.perf_counter() - t0
        results[src] = {}
        for j, tgt in enumerate(targets):
            res = metric.score(eval_sets[tgt])
            results[src][tgt] = res
            if res.ok:
                m[i, j] = res.value
    return sources, targets, m, results, fit_seconds


def order_independence(metric: Any, target: TransitionSet, seed: int = 0) -> dict:
    """Score ``target`` and a row-shuffled copy with the fitted ``metric``.

    Returns ``{"value", "shuffled_value", "identical", "abs_diff"}``; ``identical`` is exact
    float equality.
    """
    perm = make_rng(seed).permutation(len(target))
    a = metric.score(target).value
    b = metric.score(target.subset(perm)).value
    return {"value": a, "shuffled_value": b, "identical": bool(a == b),
            "abs_diff": None if a is None or b is None else abs(a - b)}


def source_order_independence(kind: str, source: TransitionSet, target: TransitionSet,
                              config: Optional[Mapping[str, Any]] = None,
                              seed: int = 0) -> dict:
    """Fit on ``source`` and on a row-shuffled copy of it; score ``target`` with both.

    With :func:`fit_metric` (which trains on :func:`canonical_order`) the two values must be
    identical; ``raw_shuffled_value`` is what a fit on the shuffled rows *without*
    canonicalisation gives (the training minibatches follow the row order).
    """
    perm = make_rng(seed).permutation(len(source))
    shuffled = source.subset(perm)
    a = fit_metric(kind, source, config, seed).score(target).value
    b = fit_metric(kind, shuffled, config, seed).score(target).value
    raw = make_metric(kind, **dict(config or {})).fit(shuffled, seed=seed).score(target).value
    return {"value": a, "shuffled_value": b, "identical": bool(a == b),
            "raw_shuffled_value": raw, "raw_abs_diff": abs(raw - a)}


def is_increasing(values: Sequence[float]) -> bool:
    """True when ``values`` is strictly increasing (and finite)."""
    v = [float(x) for x in values]
    return all(math.isfinite(x) for x in v) and all(b > a for a, b in zip(v, v[1:]))


def _spearman(x: Sequence[float], y: Sequence[float]) -> Optional[float]:
    from scipy.stats import spearmanr
    if len(x) < 3:
        return None
    r = spearmanr(x, y).statistic
    return None if not np.isfinite(r) else float(r)
