"""The statistics of the pre-registered transfer study (``docs/study_design.md``); numpy, scipy.

Every function is deterministic given its ``seed`` (one :func:`aedist_ros.seeding.make_rng`
stream per call) and vectorised over resamples / permutations.

* :func:`spearman` -- Spearman's rho (Pearson of average ranks; equals ``scipy.stats.spearmanr``);
* :func:`bootstrap_rho` -- percentile bootstrap interval over targets;
* :func:`permutation_p` -- two-sided permutation p-value of rho = 0;
* :func:`holm` -- Holm's step-down adjusted p-values;
* :func:`tost` -- equivalence at +-margin from the (1 - 2 alpha) bootstrap interval;
* :func:`partial_spearman` -- rho of x and y given baselines (ranks residualised on the
  baselines' ranks), with a permutation p-value (x permuted);
* :func:`incremental_r2` -- the R^2 that x's ranks add to y's ranks over the baselines' ranks,
  with a permutation p-value;
* :func:`mantel` / :func:`bootstrap_labels` -- pair matrices: the statistic over off-diagonal
  cells, labels permuted (rows and columns together) / resampled (not pairs);
* :func:`evaluate_predictor`, :func:`decide_arm` -- one predictor's numbers and the design's
  decision rule over an arm's metric kinds (Holm over kinds).

p-values of permutation tests are ``(1 + #{|stat_perm| >= |stat|}) / (1 + n_perm)``.
"""
from __future__ import annotations

import math
from typing import Mapping, Optional, Sequence

import numpy as np
from scipy.stats import rankdata

from aedist_ros.seeding import make_rng

#: the decision rule's verdicts, in the design's order
PREDICTS = "predicts"
ADDS_NOTHING = "predicts, but adds nothing to the baselines"
WRONG_SIGN = "wrong sign"
NO_USEFUL = "does not usefully predict"
INCONCLUSIVE = "inconclusive"
VERDICTS = (PREDICTS, ADDS_NOTHING, WRONG_SIGN, NO_USEFUL, INCONCLUSIVE)

#: the design's fixed settings
ALPHA = 0.05
MARGIN = 0.3
N_BOOT = 10_000
N_PERM = 10_000
EXPECTED_SIGN = -1


def _vec(name: str, x) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D sequence of numbers, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} holds {int((~np.isfinite(a)).sum())} non-finite values; "
                         "only finite numbers are allowed")
    return a


def _pair(x, y, min_n: int = 3):
    x, y = _vec("x", x), _vec("y", y)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have the same length, got {x.size} and {y.size}")
    if x.size < min_n:
        raise ValueError(f"need at least {min_n} paired values, got {x.size}")
    return x, y


def _pearson_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pearson correlation of matching rows of ``a`` and ``b`` (``(R, n)``); NaN if constant."""
    a = a - a.mean(axis=-1, keepdims=True)
    b = b - b.mean(axis=-1, keepdims=True)
    den = np.sqrt((a * a).sum(-1) * (b * b).sum(-1))
    num = (a * b).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), np.nan)


def spearman(x, y) -> float:
    """Spearman's rho of ``x`` and ``y`` (ties get average ranks); NaN when one is constant."""
    x, y = _pair(x, y, 2)
    return float(_pearson_rows(rankdata(x)[None], rankdata(y)[None])[0])


def _p_two_sided(stat: float, null: np.ndarray) -> float:
    null = null[np.isfinite(null)]
    if not math.isfinite(stat) or null.size == 0:
        return float("nan")
    extreme = np.abs(null) >= abs(stat) - 1e-12
    return float((1 + extreme.sum()) / (1 + null.size))


def bootstrap_rho(x, y, n_boot: int = N_BOOT, seed: int = 0,
                  levels: Sequence[float] = (0.95, 0.90)) -> dict:
    """Percentile bootstrap of Spearman's rho over targets (pairs resampled with replacement).

    Returns ``{"rho", "n", "ci": {level: [lo, hi]}, "half_width": {level: (hi - lo) / 2}}``
    (levels as strings, e.g. ``"0.95"``). Resamples where x or y is constant are dropped.
    """
    x, y = _pair(x, y)
    n = x.size
    rng = make_rng(seed)
    idx = rng.integers(0, n, size=(int(n_boot), n))
    boot = _pearson_rows(rankdata(x[idx], axis=1), rankdata(y[idx], axis=1))
    boot = boot[np.isfinite(boot)]
    out = {"rho": spearman(x, y), "n": int(n), "n_boot": int(boot.size), "ci": {},
           "half_width": {}}
    for level in levels:
        lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
        out["ci"][f"{level:.2f}"] = [float(lo), float(hi)]
        out["half_width"][f"{level:.2f}"] = float((hi - lo) / 2)
    return out


def permutation_p(x, y, n_perm: int = N_PERM, seed: int = 0) -> float:
    """Two-sided permutation p-value of Spearman rho = 0 (x permuted, ranks kept)."""
    x, y = _pair(x, y)
    rx, ry = rankdata(x), rankdata(y)
    rng = make_rng(seed)
    perm = rng.permuted(np.tile(rx, (int(n_perm), 1)), axis=1)
    null = _pearson_rows(perm, np.broadcast_to(ry, perm.shape))
    return _p_two_sided(spearman(x, y), null)


def holm(pvalues: Sequence[float]) -> list:
    """Holm's step-down adjusted p-values, in the input order (NaN stays NaN, not counted)."""
    p = np.asarray(pvalues, dtype=np.float64)
    out = np.full(p.shape, np.nan)
    ok = np.flatnonzero(np.isfinite(p))
    m = ok.size
    order = ok[np.argsort(p[ok], kind="stable")]
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        out[i] = running
    return [float(v) for v in out]


def tost(ci90: Sequence[float], margin: float = MARGIN) -> bool:
    """Equivalence (two one-sided tests at 0.05): the 90 % interval lies within +-margin."""
    lo, hi = float(ci90[0]), float(ci90[1])
    return bool(math.isfinite(lo) and math.isfinite(hi) and -margin < lo and hi < margin)


def _design(baselines) -> np.ndarray:
    """Intercept plus the baselines' ranks, ``(n, 1 + k)``."""
    cols = [rankdata(_vec("baseline", b)) for b in baselines]
    n = cols[0].size if cols else 0
    return np.column_stack([np.ones(n)] + cols)


def _residual_maker(design: np.ndarray) -> np.ndarray:
    """``I - H`` for the least-squares projection on ``design``'s columns."""
    q, _ = np.linalg.qr(design)
    return np.eye(design.shape[0]) - q @ q.T


def partial_spearman(x, y, baselines, n_perm: int = N_PERM, seed: int = 0) -> dict:
    """Partial Spearman rho of x and y given the baselines, with a permutation p-value.

    Ranks of x and y are residualised on an intercept and the baselines' ranks; the statistic
    is the Pearson correlation of the residuals. The null permutes x's values (10 000 times by
    default) and residualises again. ``baselines``: one sequence or a list of sequences.
    """
    x, y = _pair(x, y, 4)
    if np.ndim(baselines) == 1:
        baselines = [baselines]
    baselines = [_vec("baseline", b) for b in baselines]
    for b in baselines:
        if b.size != x.size:
            raise ValueError(f"a baseline has {b.size} values, x has {x.size}")
    m = _residual_maker(_design(baselines))
    rx, ry = rankdata(x), rankdata(y)
    ey = m @ ry
    stat = float(_pearson_rows((m @ rx)[None], ey[None])[0])
    rng = make_rng(seed)
    perm = rng.permuted(np.tile(rx, (int(n_perm), 1)), axis=1)
    null = _pearson_rows(perm @ m.T, np.broadcast_to(ey, perm.shape))
    return {"rho": stat, "p": _p_two_sided(stat, null), "n_perm": int(n_perm)}


def incremental_r2(x, y, baselines, n_perm: int = N_PERM, seed: int = 0) -> dict:
    """R^2 of y's ranks on the baselines' ranks, and what x's ranks add, with a permutation p.

    ``delta = R2(base + x) - R2(base)``; by Frisch-Waugh ``delta = (e_y . e_x)^2 /
    (e_x . e_x) / SST`` with ``e`` the residuals on the baselines. The null permutes x.
    """
    x, y = _pair(x, y, 4)
    if np.ndim(baselines) == 1:
        baselines = [baselines]
    baselines = [_vec("baseline", b) for b in baselines]
    design = _design(baselines)
    m = _residual_maker(design)
    rx, ry = rankdata(x), rankdata(y)
    sst = float(((ry - ry.mean()) ** 2).sum())
    ey = m @ ry
    r2_base = 1.0 - float(ey @ ey) / sst if sst > 0 else float("nan")

    def delta(ex):
        exx = (ex * ex).sum(-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(exx > 1e-12, (ex @ ey) ** 2 / np.where(exx > 1e-12, exx, 1.0)
                            / sst, 0.0)
    stat = float(delta((m @ rx)[None])[0])
    rng = make_rng(seed)
    perm = rng.permuted(np.tile(rx, (int(n_perm), 1)), axis=1)
    null = delta(perm @ m.T)
    p = float((1 + (null >= stat - 1e-12).sum()) / (1 + null.size))
    return {"r2_baselines": r2_base, "delta_r2": stat, "p": p, "n_perm": int(n_perm)}


# -- pair matrices ---------------------------------------------------------------------------
def _square(name: str, a) -> np.ndarray:
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or a.shape[0] < 3:
        raise ValueError(f"{name} must be a square matrix of at least 3 x 3, got {a.shape}")
    off = ~np.eye(a.shape[0], dtype=bool)
    if not np.all(np.isfinite(a[off])):
        raise ValueError(f"{name} has non-finite off-diagonal cells; only finite values are "
                         "allowed")
    return a


def _offdiag(a: np.ndarray) -> np.ndarray:
    return a[~np.eye(a.shape[0], dtype=bool)]


def mantel(a, b, n_perm: int = N_PERM, seed: int = 0) -> dict:
    """Mantel-type test of two pair matrices: Spearman over off-diagonal cells.

    The null permutes the labels of ``a`` (its rows and columns together), so cells that share
    a label stay dependent as in the data. Returns ``{"rho", "p", "n_perm", "n_cells"}``.
    """
    a, b = _square("a", a), _square("b", b)
    if a.shape != b.shape:
        raise ValueError(f"the matrices must have the same shape, got {a.shape} and {b.shape}")
    k = a.shape[0]
    rb = rankdata(_offdiag(b))
    stat = float(_pearson_rows(rankdata(_offdiag(a))[None], rb[None])[0])
    rng = make_rng(seed)
    off = ~np.eye(k, dtype=bool)
    perms = np.argsort(rng.random((int(n_perm), k)), axis=1)
    cells = a[perms[:, :, None], perms[:, None, :]][:, off]       # (P, k(k-1))
    null = _pearson_rows(rankdata(cells, axis=1), np.broadcast_to(rb, cells.shape))
    return {"rho": stat, "p": _p_two_sided(stat, null), "n_perm": int(n_perm),
            "n_cells": int(off.sum())}


def partial_mantel(a, b, c, n_perm: int = N_PERM, seed: int = 0) -> dict:
    """Partial Mantel-type test: Spearman of ``a`` and ``b`` over off-diagonal cells given the
    baseline matrix ``c``.

    The ranks of ``a``'s and ``b``'s cells are residualised on an intercept and ``c``'s cell
    ranks; the statistic is the Pearson correlation of the residuals (as
    :func:`partial_spearman`). The null permutes ``a``'s labels (rows and columns together)
    and residualises again, so cells that share a label stay dependent. Returns ``{"rho",
    "p", "n_perm", "n_cells"}``.
    """
    a, b, c = _square("a", a), _square("b", b), _square("c", c)
    if not a.shape == b.shape == c.shape:
        raise ValueError(f"the matrices must have the same shape, got {a.shape}, {b.shape} "
                         f"and {c.shape}")
    k = a.shape[0]
    off = ~np.eye(k, dtype=bool)
    m = _residual_maker(_design([_offdiag(c)]))
    eb = m @ rankdata(_offdiag(b))
    stat = float(_pearson_rows((m @ rankdata(_offdiag(a)))[None], eb[None])[0])
    rng = make_rng(seed)
    perms = np.argsort(rng.random((int(n_perm), k)), axis=1)
    cells = a[perms[:, :, None], perms[:, None, :]][:, off]
    null = _pearson_rows(rankdata(cells, axis=1) @ m.T, np.broadcast_to(eb, cells.shape))
    return {"rho": stat, "p": _p_two_sided(stat, null), "n_perm": int(n_perm),
            "n_cells": int(off.sum())}


def bootstrap_labels(a, b, n_boot: int = N_BOOT, seed: int = 0,
                     levels: Sequence[float] = (0.95, 0.90)) -> dict:
    """Percentile bootstrap of the off-diagonal Spearman rho, resampling labels (not pairs).

    Each resample draws ``k`` labels with replacement and keeps the cells ``(i, j)`` of two
    distinct original labels. Returns the same layout as :func:`bootstrap_rho`.
    """
    a, b = _square("a", a), _square("b", b)
    k = a.shape[0]
    rng = make_rng(seed)
    vals = []
    for _ in range(int(n_boot)):
        idx = rng.integers(0, k, size=k)
        keep = idx[:, None] != idx[None, :]
        xa = a[idx[:, None], idx[None, :]][keep]
        xb = b[idx[:, None], idx[None, :]][keep]
        if xa.size >= 3:
            vals.append(float(_pearson_rows(rankdata(xa)[None], rankdata(xb)[None])[0]))
    boot = np.asarray(vals)
    boot = boot[np.isfinite(boot)]
    out = {"rho": float(_pearson_rows(rankdata(_offdiag(a))[None],
                                      rankdata(_offdiag(b))[None])[0]),
           "n": int(k), "n_boot": int(boot.size), "ci": {}, "half_width": {}}
    for level in levels:
        lo, hi = np.quantile(boot, [(1 - level) / 2, (1 + level) / 2])
        out["ci"][f"{level:.2f}"] = [float(lo), float(hi)]
        out["half_width"][f"{level:.2f}"] = float((hi - lo) / 2)
    return out


# -- one predictor, one arm --------------------------------------------------------------------
def evaluate_predictor(x, y, baselines: Mapping[str, Sequence[float]], *,
                       n_boot: int = N_BOOT, n_perm: int = N_PERM, seed: int = 0) -> dict:
    """Every number the design asks of one predictor ``x`` of the outcome ``y`` (task lists).

    ``baselines``: name -> values (same targets). Returns rho, the 95 % / 90 % bootstrap
    intervals and half-widths, the permutation p, each baseline's own rho, the partial rho
    given each baseline and given the better one (largest |rho| with y), and the incremental
    R^2 over all baselines.
    """
    x, y = _pair(x, y, 4)
    boot = bootstrap_rho(x, y, n_boot, seed)
    out = {"n": int(x.size), "rho": boot["rho"], "ci95": boot["ci"]["0.95"],
           "half_width95": boot["half_width"]["0.95"], "ci90": boot["ci"]["0.90"],
           "p": permutation_p(x, y, n_perm, seed + 1), "baselines": {}, "partial": {}}
    best, best_abs = None, -1.0
    for i, (name, b) in enumerate(sorted(baselines.items())):
        rb = spearman(b, y)
        out["baselines"][name] = {"rho": rb, "p": permutation_p(b, y, n_perm, seed + 10 + i)}
        out["partial"][name] = partial_spearman(x, y, b, n_perm, seed + 20 + i)
        if math.isfinite(rb) and abs(rb) > best_abs:
            best, best_abs = name, abs(rb)
    out["better_baseline"] = best
    if baselines:
        out["incremental_r2"] = incremental_r2(x, y, [baselines[k] for k in sorted(baselines)],
                                               n_perm, seed + 30)
    return out


def decide(rho: float, p_holm: float, partial_rho: Optional[float],
           partial_p: Optional[float], ci90: Sequence[float], *,
           expected_sign: int = EXPECTED_SIGN, alpha: float = ALPHA,
           margin: float = MARGIN) -> str:
    """The design's decision rule for one arm and metric kind (see ``docs/study_design.md``)."""
    finite = all(v is not None and math.isfinite(v) for v in (rho, p_holm))
    if finite and p_holm < alpha and rho != 0:
        if np.sign(rho) == expected_sign:
            ok = (partial_rho is not None and partial_p is not None
                  and math.isfinite(partial_rho) and math.isfinite(partial_p)
                  and partial_p < alpha and np.sign(partial_rho) == expected_sign)
            return PREDICTS if ok else ADDS_NOTHING
        return WRONG_SIGN
    if tost(ci90, margin):
        return NO_USEFUL
    return INCONCLUSIVE


def decide_arm(per_kind: Mapping[str, Optional[dict]], *, expected_sign: int = EXPECTED_SIGN,
               alpha: float = ALPHA, margin: float = MARGIN) -> dict:
    """Holm over the metric kinds of one arm, then :func:`decide` per kind.

    ``per_kind``: kind -> :func:`evaluate_predictor` output, or None when missing (a failed
    job): that kind is 'inconclusive' with ``missing: true`` and is not counted by Holm.
    Returns kind -> ``{"p_holm", "verdict", "missing"}``.
    """
    kinds = list(per_kind)
    raw = [per_kind[k]["p"] if per_kind[k] is not None else float("nan") for k in kinds]
    adj = holm(raw)
    out = {}
    for k, p_adj in zip(kinds, adj):
        res = per_kind[k]
        if res is None:
            out[k] = {"p_holm": None, "verdict": INCONCLUSIVE, "missing": True}
            continue
        best = res.get("better_baseline")
        part = res["partial"].get(best) if best else None
        verdict = decide(res["rho"], p_adj, part["rho"] if part else None,
                         part["p"] if part else None, res["ci90"],
                         expected_sign=expected_sign, alpha=alpha, margin=margin)
        out[k] = {"p_holm": p_adj, "verdict": verdict, "missing": False}
    return out
