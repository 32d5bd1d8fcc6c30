"""The report's figures (matplotlib's Agg canvas, no display).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _finish(fig: Any, ax: Any, path: Path, xlabel: str, ylabel: str, title: str = "",
            legend_size: int = 8) -> str:
    """Labels, grid, legend; the figure saved as PNG to ``path`` (returned as text)."""
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=legend_size)
    fig.tight_layout()
    fig.savefig(os.fspath(path), format="png")
    return str(path)


def plot_transfer_curves(tables: Mapping[str, Any], path: Path, title: str) -> str:
    """Learning curves with (solid) and without (dashed) transfer, one colour per task."""
    fig = _figure(7.0, 4.5)
    ax = fig.add_subplot(1, 1, 1)
    colours = ["#c2185b", "#f9a825", "#1565c0", "#2e7d32", "#6a1b9a", "#ef6c00"]
    for i, row in enumerate(tables["rows"]):
        c = colours[i % len(colours)]
        w, wo = row["curve_with"], row["curve_without"]
        ae = row["aedist"]
        tag = f"AEDist {ae:.3g}" if ae is not None else "AEDist n/a"
        ax.plot(w["x"], w["y"], "-o", color=c, ms=3, label=f"{row['label']}: transfer ({tag})")
        ax.plot(wo["x"], wo["y"], "--", color=c, alpha=0.7,
                label=f"{row['label']}: no transfer (random init)")
    return _finish(fig, ax, path, "fine-tuning step (VPG, fresh rollouts each)", "mean return",
                   title, legend_size=7)


def plot_guided_curves(runs: Mapping[str, Sequence[Mapping[str, Any]]], modes: Sequence[str],
                       path: Path, title: str) -> str:
    """One-shot (1-step) post-adaptation return against meta-iteration."""
    fig = _figure(7.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    colours = {"vanilla": "#1565c0", "aedist_guided_maml": "#2e7d32", "mutual": "#2e7d32",
               "guided_ae": "#6a1b9a"}
    for m in modes:
        rows = runs.get(m) or []
        ax.plot([r["iteration"] for r in rows], [r["post_return"] for r in rows], "-o", ms=2,
                color=colours.get(m, None), label=m)
    return _finish(fig, ax, path, "meta-iteration", "mean 1-step post-adaptation return", title)


def plot_scatter(groups: Mapping[str, Any], kind: str, metric: str, path: Path) -> str:
    """Seed-averaged ``kind`` distance against ``metric``, one marker per task."""
    fig = _figure(6.0, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    for (name, g), mk in zip(groups.items(), "os^v"):
        xs = g["mean"]["distance"].get(kind, [])
        ys = g["mean"]["transfer"].get(metric, [])
        pts = [(a, b) for a, b in zip(xs, ys) if a is not None and b is not None]
        if pts:
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], marker=mk, label=name)
            for (a, b), lab in zip(pts, g["labels"]):
                ax.annotate(lab, (a, b), fontsize=6)
    return _finish(fig, ax, path, f"{kind} distance (meta-policy -> task, seed mean)",
                   f"{metric} (seed mean)")
