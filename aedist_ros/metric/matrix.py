"""Pairwise distance matrices between tasks, clustering, plots and table export.

``pairwise_matrix`` trains one metric per source task and scores every task with it:
``M[i, j] = distance(source i -> target j)``. The matrix is not symmetric, and its diagonal is
the source's own reconstruction error (not 0).

Symmetrisation for clustering (``cluster_tasks``, ``plot_dendrogram``), ``symmetrize=``:
  * ``'excess'`` (default): ``D_ij = max(0, (M_ij + M_ji)/2 - (M_ii + M_jj)/2)``, the mean of
    the two cross errors minus the mean of the two self errors, i.e. how much worse each model
    does on the other task than on its own. Removes the per-source baseline (a model with a
    large self error would otherwise look far from everything).
  * ``'mean'``: ``D_ij = (M_ij + M_ji) / 2``.
  * ``'max'``: ``D_ij = max(M_ij, M_ji)``.
In all cases the diagonal is set to 0. The result feeds ``scipy.cluster.hierarchy.linkage``.

Plots use matplotlib's Agg canvas directly (no pyplot, no global backend change).
"""
from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any, Dict, Mapping, Optional, Sequence, Union

import numpy as np

from aedist_ros.metric.base import DistanceResult, make_metric
from aedist_ros.metric.data import TransitionSet

__all__ = ["pairwise_matrix", "pairwise_scores", "symmetrize_matrix", "cluster_tasks",
           "linkage_matrix", "plot_matrix", "plot_dendrogram", "to_markdown", "to_json"]

SYMMETRIZE = ("excess", "mean", "max")
LINKAGE_METHODS = ("average", "single", "complete", "weighted")


def pairwise_scores(datasets: Mapping[str, TransitionSet], kind: str = "ae",
                    config: Optional[dict] = None, seed: int = 0,
                    diagonal: str = "in_sample") -> tuple:
    """Like :func:`pairwise_matrix` but also returns ``results[source][target]``
    (:class:`DistanceResult`). Returns ``(names, M, results)``."""
    if not isinstance(datasets, Mapping) or len(datasets) < 1:
        raise ValueError("datasets must be a non-empty dict {task_name: TransitionSet}")
    if diagonal not in ("in_sample", "held_out"):
        raise ValueError(f"diagonal must be 'in_sample' or 'held_out', got {diagonal!r}")
    for name, ts in datasets.items():
        if not isinstance(ts, TransitionSet):
            raise TypeError(f"datasets[{name!r}] is {type(ts)!r}, expected TransitionSet")
    names = [str(k) for k in datasets]
    sets = list(datasets.values())
    n = len(names)
    mat = np.full((n, n), np.nan)
    results: Dict[str, Dict[str, DistanceResult]] = {}
    for i, src in enumerate(sets):
        metric = make_metric(kind, **dict(config or {})).fit(src, seed=seed)
        results[names[i]] = {}
        for j, tgt in enumerate(sets):
            if i == j and diagonal == "held_out":
                if metric.val_rows_ is None or len(metric.val_rows_) == 0:
                    raise ValueError("diagonal='held_out' needs val_fraction > 0 in config")
                tgt = src.subset(metric.val_rows_)
            res = metric.score(tgt)
            results[names[i]][names[j]] = res
            if res.ok:
                mat[i, j] = res.value
    bad = [(names[i], names[j]) for i in range(n) for j in range(n) if np.isnan(mat[i, j])]
    if bad:
        warnings.warn(f"{len(bad)} matrix cell(s) have insufficient data and are NaN: {bad}",
                      UserWarning, stacklevel=2)
    return names, mat, results


def pairwise_matrix(datasets: Mapping[str, TransitionSet], kind: str = "ae",
                    config: Optional[dict] = None, seed: int = 0,
                    diagonal: str = "in_sample") -> tuple:
    """``(task_names, M)`` with ``M[i, j] = distance(source i -> target j)``.

    One metric of ``kind`` with ``config`` is trained per source, all with the same ``seed``
    (same initialisation, so differences come from the data). ``diagonal='in_sample'`` scores a
    source on all its tuples; ``'held_out'`` only on the episodes the metric held out for early
    stopping (needs ``val_fraction > 0``). Cells whose target has too few samples are NaN and
    a warning names them.
    """
    names, mat, _ = pairwise_scores(datasets, kind, config, seed, diagonal)
    return names, mat


def _check_square(m: Any, names: Optional[Sequence[str]] = None) -> np.ndarray:
    m = np.asarray(m, dtype=np.float64)
    if m.ndim != 2 or m.shape[0] != m.shape[1]:
        raise ValueError(f"distance matrix must be square (n, n), got shape {m.shape}")
    if names is not None and len(names) != m.shape[0]:
        raise ValueError(f"{len(names)} names given for a {m.shape[0]}x{m.shape[1]} matrix")
    return m


def symmetrize_matrix(m: Any, symmetrize: str = "excess") -> np.ndarray:
    """Symmetric, non-negative, zero-diagonal matrix from ``M`` (see the module docstring)."""
    m = _check_square(m)
    if symmetrize not in SYMMETRIZE:
        raise ValueError(f"symmetrize must be one of {list(SYMMETRIZE)}, got {symmetrize!r}")
    if not np.isfinite(m).all():
        raise ValueError(f"distance matrix has {int((~np.isfinite(m)).sum())} NaN/inf "
                         f"cell(s); clustering needs every cell (collect more data)")
    if symmetrize == "mean":
        d = 0.5 * (m + m.T)
    elif symmetrize == "max":
        d = np.maximum(m, m.T)
    else:
        diag = np.diag(m)
        d = 0.5 * (m + m.T) - 0.5 * (diag[:, None] + diag[None, :])
    d = np.maximum(d, 0.0)
    np.fill_diagonal(d, 0.0)
    return d


def linkage_matrix(m: Any, method: str = "average", symmetrize: str = "excess") -> np.ndarray:
    """scipy linkage of the symmetrised matrix (needs at least 2 tasks)."""
    from scipy.cluster.hierarchy import linkage
    from scipy.spatial.distance import squareform
    if method not in LINKAGE_METHODS:
        raise ValueError(f"method must be one of {list(LINKAGE_METHODS)}, got {method!r}")
    d = symmetrize_matrix(m, symmetrize)
    if d.shape[0] < 2:
        raise ValueError("clustering needs at least 2 tasks")
    return linkage(squareform(d, checks=False), method=method)


def cluster_tasks(m: Any, names: Sequence[str], n_clusters: Optional[int] = None,
                  threshold: Optional[float] = None, method: str = "average",
                  symmetrize: str = "excess") -> dict:
    """Hierarchical clustering of tasks: ``{task_name: cluster_label}`` (labels from 1).

    Give exactly one of ``n_clusters`` (cut into that many clusters, 1..n) or ``threshold``
    (cut at this cophenetic distance of the symmetrised matrix).
    """
    from scipy.cluster.hierarchy import fcluster
    m = _check_square(m, names)
    if (n_clusters is None) == (threshold is None):
        raise ValueError("give exactly one of n_clusters or threshold")
    n = m.shape[0]
    if n == 1:
        return {str(names[0]): 1}
    z = linkage_matrix(m, method, symmetrize)
    if n_clusters is not None:
        if isinstance(n_clusters, bool) or not isinstance(n_clusters, (int, np.integer)) \
                or not 1 <= n_clusters <= n:
            raise ValueError(f"n_clusters must be an integer in [1, {n}], got {n_clusters!r}")
        labels = fcluster(z, t=int(n_clusters), criterion="maxclust")
    else:
        if not isinstance(threshold, (int, float)) or not math.isfinite(threshold) \
                or threshold < 0:
            raise ValueError(f"threshold must be a finite number >= 0, got {threshold!r}")
        labels = fcluster(z, t=float(threshold), criterion="distance")
    return {str(k): int(v) for k, v in zip(names, labels)}


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def plot_matrix(m: Any, names: Sequence[str], path: Union[str, os.PathLike],
                title: str = "distance(source -> target)", fmt: str = ".3g",
                cmap: str = "viridis") -> str:
    """Heatmap PNG of ``M`` (rows = sources, columns = targets), values annotated."""
    m = _check_square(m, names)
    n = m.shape[0]
    size = max(3.0, 0.7 * n + 2.0)
    fig = _figure(size + 1.0, size)
    ax = fig.add_subplot(1, 1, 1)
    masked = np.ma.masked_invalid(m)
    im = ax.imshow(masked, cmap=cmap)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    ax.set_xticks(range(n))
    ax.set_yticks(range(n))
    ax.set_xticklabels(names, rotation=45, ha="right")
    ax.set_yticklabels(names)
    ax.set_xlabel("target")
    ax.set_ylabel("source")
    ax.set_title(title)
    finite = m[np.isfinite(m)]
    mid = 0.5 * (finite.min() + finite.max()) if finite.size else 0.0
    for i in range(n):
        for j in range(n):
            v = m[i, j]
            text = "n/a" if not np.isfinite(v) else format(v, fmt)
            color = "black" if np.isfinite(v) and v > mid else "white"
            ax.text(j, i, text, ha="center", va="center", color=color, fontsize=8)
    fig.tight_layout()
    path = os.fspath(path)
    fig.savefig(path, format="png")
    return path


def plot_dendrogram(m: Any, names: Sequence[str], path: Union[str, os.PathLike],
                    method: str = "average", symmetrize: str = "excess",
                    title: Optional[str] = None) -> str:
    """Dendrogram PNG of the hierarchical clustering of the symmetrised ``M``."""
    from scipy.cluster.hierarchy import dendrogram
    m = _check_square(m, names)
    z = linkage_matrix(m, method, symmetrize)
    fig = _figure(max(4.0, 0.6 * len(names) + 2.0), 4.0)
    ax = fig.add_subplot(1, 1, 1)
    dendrogram(z, labels=list(names), ax=ax, leaf_rotation=45)
    ax.set_ylabel(f"{symmetrize} distance")
    ax.set_title(title or f"tasks, {method} linkage")
    fig.tight_layout()
    path = os.fspath(path)
    fig.savefig(path, format="png")
    return path


def _cell(v: Any, fmt: str) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, DistanceResult):
        return _cell(v.value, fmt)
    if isinstance(v, (float, int, np.floating, np.integer)) and not isinstance(v, bool):
        return "n/a" if not np.isfinite(v) else format(float(v), fmt)
    return str(v)


def _is_matrix(data: Any) -> bool:
    if isinstance(data, np.ndarray):
        return True
    return isinstance(data, (list, tuple)) and len(data) > 0 and isinstance(
        data[0], (list, tuple, np.ndarray))


def to_markdown(data: Any, names: Optional[Sequence[str]] = None, fmt: str = ".4g",
                corner: str = "source \\ target") -> str:
    """Markdown table of a matrix (``data`` (n, n) array + ``names``) or a per-task table.

    A per-task table is a dict ``{task: value}`` (value a number, a DistanceResult or None) or
    ``{task: {column: value}}``; missing or None values print as ``n/a``.
    """
    if _is_matrix(data):
        m = _check_square(data, names)
        if names is None:
            names = [str(i) for i in range(m.shape[0])]
        lines = ["| " + " | ".join([corner] + list(names)) + " |",
                 "|" + "---|" * (len(names) + 1)]
        for i, r in enumerate(names):
            lines.append("| " + " | ".join([str(r)] + [_cell(v, fmt) for v in m[i]]) + " |")
        return "\n".join(lines) + "\n"
    if not isinstance(data, Mapping):
        raise TypeError("to_markdown takes an (n, n) matrix with names, or a dict per task")
    rows = list(data.items())
    if rows and all(isinstance(v, Mapping) for _, v in rows):
        cols: list = []
        for _, v in rows:
            cols.extend(c for c in v if c not in cols)
        lines = ["| " + " | ".join(["task"] + [str(c) for c in cols]) + " |",
                 "|" + "---|" * (len(cols) + 1)]
        for k, v in rows:
            lines.append("| " + " | ".join([str(k)] + [_cell(v.get(c), fmt) for c in cols])
                         + " |")
        return "\n".join(lines) + "\n"
    lines = ["| task | value |", "|---|---|"]
    for k, v in rows:
        lines.append(f"| {k} | {_cell(v, fmt)} |")
    return "\n".join(lines) + "\n"


def _jsonable(v: Any) -> Any:
    if isinstance(v, DistanceResult):
        return v.to_dict()
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    return v


def to_json(data: Any, names: Optional[Sequence[str]] = None,
            path: Optional[Union[str, os.PathLike]] = None, **extra: Any) -> str:
    """JSON text of a matrix (``{"names", "matrix"}``, NaN as null) or a per-task table;
    ``extra`` keys are added at the top level. Written to ``path`` when given."""
    if _is_matrix(data):
        m = _check_square(data, names)
        obj: dict = {"names": list(names) if names is not None else list(range(m.shape[0])),
                     "matrix": _jsonable(m)}
    elif isinstance(data, Mapping):
        obj = {"tasks": _jsonable(data)}
    else:
        raise TypeError("to_json takes an (n, n) matrix with names, or a dict per task")
    obj.update(_jsonable(extra))
    text = json.dumps(obj, indent=1)
    if path is not None:
        with open(os.fspath(path), "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return text
