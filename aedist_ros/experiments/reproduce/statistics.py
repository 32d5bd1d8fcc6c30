"""Statistics of the study: Spearman correlations with seeded bootstrap intervals, their
verdicts, seed means and the pooled (z-scored) correlation.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from aedist_ros.experiments.reproduce.presets import ManyTasksSection, TRANSFER_METRICS
from aedist_ros.experiments.reproduce.runstate import derive_seed


def spearman_bootstrap(x: Sequence[Any], y: Sequence[Any], n_boot: int, seed: int,
                       ci: float = 0.95) -> dict:
    """Spearman's rho of ``x`` and ``y`` (pairs with a None dropped) with a bootstrap
    percentile interval over the pairs (``n_boot`` resamples with replacement, seeded).

    Returns ``{rho, p_value, low, high, n, n_boot_valid}``; rho is None with fewer than 3
    pairs or constant data; resamples whose ranks are constant are skipped (counted out of
    ``n_boot_valid``). The resampled rho is the Pearson correlation of the average ranks,
    exactly what ``scipy.stats.spearmanr`` computes.
    """
    from scipy.stats import rankdata, spearmanr
    pairs = [(float(a), float(b)) for a, b in zip(x, y)
             if a is not None and b is not None and math.isfinite(float(a))
             and math.isfinite(float(b))]
    out = {"rho": None, "p_value": None, "low": None, "high": None, "n": len(pairs),
           "n_boot_valid": 0}
    if len(pairs) < 3:
        return out
    xa = np.array([p[0] for p in pairs])
    ya = np.array([p[1] for p in pairs])
    if np.ptp(xa) == 0 or np.ptp(ya) == 0:
        return out
    res = spearmanr(xa, ya)
    out["rho"] = float(res.statistic)
    out["p_value"] = float(res.pvalue) if np.isfinite(res.pvalue) else None
    if n_boot > 0:
        from aedist_ros.seeding import make_rng
        rng = make_rng(seed)
        idx = rng.integers(0, len(xa), size=(int(n_boot), len(xa)))
        rx = rankdata(xa[idx], axis=1)
        ry = rankdata(ya[idx], axis=1)
        rx -= rx.mean(axis=1, keepdims=True)
        ry -= ry.mean(axis=1, keepdims=True)
        den = np.sqrt((rx ** 2).sum(1) * (ry ** 2).sum(1))
        ok = den > 0
        rho = (rx * ry).sum(1)[ok] / den[ok]
        out["n_boot_valid"] = int(ok.sum())
        if rho.size:
            a = (1.0 - ci) / 2.0
            out["low"], out["high"] = (float(np.quantile(rho, a)),
                                       float(np.quantile(rho, 1.0 - a)))
    return out


def _verdict(c: Mapping[str, Any], sign: int) -> str:
    """Whether a correlation supports the seed's hypothesis (its sign ``sign``)."""
    if c.get("rho") is None:
        return "undefined"
    lo, hi = c.get("low"), c.get("high")
    if lo is not None and hi is not None:
        if (sign < 0 and hi < 0) or (sign > 0 and lo > 0):
            return "supports"
        if (sign < 0 and lo > 0) or (sign > 0 and hi < 0):
            return "contradicts"
    return "inconclusive"


def _transfer_columns(rows: Sequence[Mapping[str, Any]]) -> dict:
    cols: dict = {m: [] for m in TRANSFER_METRICS}
    for r in rows:
        m = r["metrics"]
        cols["jumpstart"].append(m["jumpstart"])
        cols["asymptotic_performance"].append(m["asymptotic_performance"])
        cols["total_reward_difference"].append(m["total_reward_difference"])
        cols["transfer_ratio"].append(m["transfer_ratio"])
        cols["transfer_loss"].append(r["transfer_loss_1"])
    return cols


def _correlations(distances: Mapping[str, list], transfer: Mapping[str, list],
                  mt: ManyTasksSection, seed: int) -> dict:
    out = {}
    for k, xs in distances.items():
        out[k] = {}
        for m, sign in TRANSFER_METRICS.items():
            c = spearman_bootstrap(xs, transfer[m], mt.bootstrap, derive_seed(seed, k, m), mt.ci)
            c["verdict"] = _verdict(c, sign)
            out[k][m] = c
    return out


def _seed_mean(per_seed: Sequence[Mapping[str, Any]], kinds: Sequence[str]) -> dict:
    def avg(cols: list) -> list:
        out = []
        for vals in zip(*cols):
            ok = [v for v in vals if v is not None]
            out.append(float(np.mean(ok)) if ok else None)
        return out
    dist = {k: avg([s["distance"][k] for s in per_seed]) for k in kinds}
    tr = {m: avg([s["transfer"][m] for s in per_seed]) for m in TRANSFER_METRICS}
    return {"distance": dist, "transfer": tr}


def _zscore(v: Sequence[Optional[float]]) -> list:
    ok = np.array([x for x in v if x is not None], dtype=float)
    if ok.size < 2 or ok.std() == 0:
        return [None for _ in v]
    mu, sd = ok.mean(), ok.std()
    return [None if x is None else float((x - mu) / sd) for x in v]


def _pooled(groups: Mapping[str, Any], mt: ManyTasksSection, seed: int,
            by: str = "group") -> dict:
    """Correlations over every target task of every group, on values z-scored within each
    stratum: ``by`` 'group' (the distances of different groups come from different AEs on
    different tuples) or 'family' (also the transfer metrics of different reward functions
    within a group, e.g. Ant directions and velocities, are put on one scale)."""
    strata: "OrderedDict[tuple, list]" = OrderedDict()
    for gname, g in groups.items():
        for i, name in enumerate(g["tasks"]):
            key = (gname,) if by == "group" else (gname, str(name).split("[")[0])
            strata.setdefault(key, []).append(i)
    if len(strata) < 2:
        return {"note": f"only one {by}: the pooled correlation is the group's"}
    dist = {k: [] for k in mt.metrics}
    tr = {m: [] for m in TRANSFER_METRICS}
    for key, idx in strata.items():
        g = groups[key[0]]
        for k in mt.metrics:
            dist[k] += _zscore([g["mean"]["distance"][k][i] for i in idx])
        for m in TRANSFER_METRICS:
            tr[m] += _zscore([g["mean"]["transfer"][m][i] for i in idx])
    return {"n_tasks": sum(len(idx) for idx in strata.values()),
            "strata": ["/".join(k) for k in strata],
            "note": f"seed-averaged values z-scored within each {by}, then pooled",
            "correlations": _correlations(dist, tr, mt, seed)}
