"""``aedist_score``: score target tasks against a source, or build a pairwise matrix.

Examples::

    aedist_score score --kind ae --source fwd.npz --target bwd.npz vel.npz --format markdown
    aedist_score matrix --kind rbm a.npz b.npz c.npz --out-dir results/ --set epochs=30

Inputs are TransitionSet ``.npz`` files (``TransitionSet.save_npz``). A task's name is its
single task id when the file holds one (other than the default ``task``), else the file stem.
Hyperparameters come from ``--config FILE`` (YAML or JSON mapping) and ``--set key=value``
(value parsed as YAML, so ``--set hidden=[64,32]`` works); ``--set`` wins.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Optional, Sequence

import numpy as np
import yaml

from aedist_ros.metric.base import make_metric, metric_kinds
from aedist_ros.metric.data import TransitionSet
from aedist_ros.metric.matrix import (cluster_tasks, pairwise_scores, plot_dendrogram,
                                      plot_matrix, to_json, to_markdown)

__all__ = ["main", "build_parser"]


def _task_name(path: str, ts: TransitionSet) -> str:
    tasks = ts.tasks
    if len(tasks) == 1 and tasks[0] != "task":
        return tasks[0]
    return os.path.splitext(os.path.basename(path))[0]


def _load_config(args: argparse.Namespace) -> dict:
    cfg: dict = {}
    if args.config:
        if not os.path.isfile(args.config):
            raise FileNotFoundError(f"config file {args.config!r} not found")
        with open(args.config, encoding="utf-8") as fh:
            loaded = yaml.safe_load(fh)
        if loaded is None:
            loaded = {}
        if not isinstance(loaded, dict):
            raise ValueError(f"config file {args.config!r} must hold a mapping of "
                             f"hyperparameters, got {type(loaded).__name__}")
        cfg.update(loaded)
    for item in args.set or []:
        if "=" not in item:
            raise ValueError(f"--set takes key=value, got {item!r}")
        key, value = item.split("=", 1)
        cfg[key.strip()] = yaml.safe_load(value)
    return cfg


def _load_sets(paths: Sequence[str], names: Optional[Sequence[str]] = None) -> dict:
    if names is not None and len(names) != len(paths):
        raise ValueError(f"--names has {len(names)} names for {len(paths)} input files")
    out: dict = {}
    for i, p in enumerate(paths):
        ts = TransitionSet.load_npz(p)
        name = names[i] if names is not None else _task_name(p, ts)
        if name in out:
            raise ValueError(f"two inputs are both named {name!r}; pass --names to tell them "
                             f"apart")
        out[name] = ts
    return out


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (subcommands ``score`` and ``matrix``)."""
    p = argparse.ArgumentParser(prog="aedist_score", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)

    def common(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--kind", default="ae", choices=metric_kinds(),
                        help="metric kind (default ae)")
        sp.add_argument("--config", help="YAML/JSON file with hyperparameters")
        sp.add_argument("--set", action="append", metavar="KEY=VALUE",
                        help="override one hyperparameter (repeatable)")
        sp.add_argument("--seed", type=int, default=0, help="training seed (default 0)")

    sc = sub.add_parser("score", help="train on a source, score targets")
    common(sc)
    sc.add_argument("--source", required=True, help="source TransitionSet .npz")
    sc.add_argument("--target", required=True, nargs="+", help="target .npz file(s)")
    sc.add_argument("--format", default="json", choices=("json", "markdown"))
    sc.add_argument("--save-model", help="also save the fitted metric (safetensors)")
    sc.add_argument("--out", help="write the table to this file instead of stdout")

    mx = sub.add_parser("matrix", help="pairwise matrix over several tasks")
    common(mx)
    mx.add_argument("inputs", nargs="+", help="TransitionSet .npz files (one per task)")
    mx.add_argument("--names", nargs="+", help="task names, one per input")
    mx.add_argument("--out-dir", required=True, help="directory for matrix.json/.md/.png")
    mx.add_argument("--diagonal", default="in_sample", choices=("in_sample", "held_out"))
    mx.add_argument("--clusters", type=int, help="also cluster into this many groups")
    return p


def _cmd_score(args: argparse.Namespace, cfg: dict) -> str:
    source = TransitionSet.load_npz(args.source)
    targets = _load_sets(args.target)
    metric = make_metric(args.kind, **cfg).fit(source, seed=args.seed)
    results = {name: metric.score(ts) for name, ts in targets.items()}
    if args.save_model:
        metric.save(args.save_model)
    if args.format == "markdown":
        table = {k: {"distance": r.value, "n": r.n, "status": r.status}
                 for k, r in results.items()}
        return (f"{args.kind} distance from {_task_name(args.source, source)}\n\n"
                + to_markdown(table))
    return json.dumps({"kind": args.kind, "source": _task_name(args.source, source),
                       "config": cfg, "seed": args.seed,
                       "targets": {k: r.to_dict() for k, r in results.items()}}, indent=1)


def _cmd_matrix(args: argparse.Namespace, cfg: dict) -> str:
    sets = _load_sets(args.inputs, args.names)
    names, mat, _ = pairwise_scores(sets, args.kind, cfg, args.seed, args.diagonal)
    os.makedirs(args.out_dir, exist_ok=True)
    extra = {"kind": args.kind, "config": cfg, "seed": args.seed, "diagonal": args.diagonal}
    clusters = None
    if args.clusters is not None:
        clusters = cluster_tasks(mat, names, n_clusters=args.clusters)
        extra["clusters"] = clusters
    to_json(mat, names, os.path.join(args.out_dir, "matrix.json"), **extra)
    md = to_markdown(mat, names)
    with open(os.path.join(args.out_dir, "matrix.md"), "w", encoding="utf-8") as fh:
        fh.write(f"{args.kind} distance, rows = source, columns = target\n\n" + md)
    plot_matrix(mat, names, os.path.join(args.out_dir, "matrix.png"),
                title=f"{args.kind} distance (source -> target)")
    written = ["matrix.json", "matrix.md", "matrix.png"]
    if len(names) >= 2 and bool(np.isfinite(mat).all()):
        plot_dendrogram(mat, names, os.path.join(args.out_dir, "dendrogram.png"))
        written.append("dendrogram.png")
    lines = [md, "wrote " + ", ".join(os.path.join(args.out_dir, w) for w in written)]
    if clusters is not None:
        lines.append("clusters: " + json.dumps(clusters))
    return "\n".join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point; returns the exit status (0 ok, 2 bad input)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        cfg = _load_config(args)
        text = _cmd_score(args, cfg) if args.command == "score" else _cmd_matrix(args, cfg)
    except (ValueError, TypeError, FileNotFoundError) as exc:
        print(f"aedist_score: error: {exc}", file=sys.stderr)
        return 2
    if getattr(args, "out", None):
        with open(args.out, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    else:
        print(text)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
