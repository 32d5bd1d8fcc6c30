#!/usr/bin/env python3
"""How much of a MAML-TRPO meta-gradient on rllab's Ant direction tasks is signal (issue 14).

Usage: python scripts/ant_rllab_gradient_snr.py [--checkpoint CKPT] [--tasks N] [--trajs T]
                                                [--seed S] --out JSON

From one MAML checkpoint, samples ``N`` direction tasks (alternately +1 and -1, each its own
independent rollouts: ``T`` trajectories before and after the inner step, as in training),
and computes every task's own second-order meta-gradient ``g_i`` (the gradient of its
post-adaptation surrogate through the inner VPG step). From them:

* per direction: the mean gradient ``g_d``, its norm, and the within-direction spread
  (rollout noise) ``E ||g_i - g_d||^2``;
* the two directions' agreement ``cos(g_+, g_-)`` (do the tasks pull the shared
  parameters apart?) and the cancellation ``||g|| / mean_d ||g_d||`` of the mean gradient;
* the predicted alignment of a meta-batch of ``M`` tasks with the true meta-gradient,
  ``cos^2 = |g|^2 / (|g|^2 + tr Cov / M)`` (``|g|^2`` unbiased: the sample mean's squared norm
  minus ``tr Cov / N``), for ``M`` = 20 (the runs here) and 40 (the reference's): how much a
  KL-bounded TRPO step moves along the true direction at either meta-batch (null when the
  unbiased ``|g|^2`` is not above 0: the signal is below what ``N`` tasks can resolve;
  ``noise_floor_of_the_mean`` = ``tr Cov / N`` says how far below).

The plain gradient, not TRPO's natural step, is measured; one checkpoint, one sample.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CKPT = ROOT / "results" / "maml_ant_direction_rllab" / "maml_mb20_s0" / "checkpoints" \
    / "last.safetensors"


def per_task_gradients(ckpt: Path, n_tasks: int, trajs: int, seed: int):
    from aedist_ros.learn.checkpoint import load_checkpoint, load_checkpoint_config
    from aedist_ros.learn.train import Trainer
    from aedist_ros.learn.trpo import flat_grad
    from aedist_ros.sim.base import Task
    from aedist_ros.seeding import make_rng

    cfg = load_checkpoint_config(ckpt).replace(trajs_per_task=trajs, seed=seed)
    tr = Trainer(cfg)
    ck = load_checkpoint(ckpt, tr.policy)
    tr.sampler.rng = make_rng(seed)
    dirs = [1.0 if i % 2 == 0 else -1.0 for i in range(n_tasks)]
    tasks = [Task.make(cfg.family, direction=d) for d in dirs]
    t0 = time.perf_counter()
    train = tr.sampler.sample(tr.policy, tasks)
    with torch.enable_grad():
        adapted = tr.maml.adapt_tasks([train], None, False)
    valid = tr.sampler.sample(tr.policy, tasks,
                              params={n: v.detach() for n, v in adapted.items()})
    t_sample = time.perf_counter() - t0
    params = tr.maml.meta_parameters()
    _, _, per_task, _, _ = tr.maml._objective(adapted, valid, None, None)
    grads = np.stack([flat_grad(per_task[i], params, retain_graph=True).detach().numpy()
                      for i in range(n_tasks)])
    pre = [e.mean_return() for e in train]
    post = [e.mean_return() for e in valid]
    meta = {"iteration": ck.state.get("iteration"), "family": cfg.family,
            "sample_s": round(t_sample, 1)}
    return grads, np.array(dirs), pre, post, meta


def analyse(grads: np.ndarray, dirs: np.ndarray, batch_sizes=(20, 40)) -> dict:
    n = len(grads)
    g = grads.mean(axis=0)
    tr_cov = float(((grads - g) ** 2).sum(axis=1).sum() / (n - 1))
    g2 = float(g @ g - tr_cov / n)          # unbiased |E g|^2
    per_dir = {}
    means = {}
    for d in sorted(set(dirs.tolist()), reverse=True):
        gd = grads[dirs == d]
        md = gd.mean(axis=0)
        means[d] = md
        nd = len(gd)
        spread = float(((gd - md) ** 2).sum(axis=1).sum() / (nd - 1))
        per_dir[f"direction={d:+g}"] = {
            "n_tasks": int(nd), "mean_grad_norm": float(np.linalg.norm(md)),
            "mean_grad_norm2_unbiased": float(md @ md - spread / nd),
            "within_spread": spread,
            "signal_to_noise_per_task": float((md @ md - spread / nd) / spread),
            "single_task_grad_norm_mean": float(
                np.linalg.norm(gd, axis=1).mean())}
    a, b = means[1.0], means[-1.0]
    cos_dirs = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    pred = {}
    for m in batch_sizes:      # None: the signal is not measurable at this many tasks
        c2 = g2 / (g2 + tr_cov / m) if g2 > 0 else None
        pred[str(m)] = {"cos2": c2, "cos": None if c2 is None else math.sqrt(c2)}
    return {"n_tasks": n, "n_params": int(grads.shape[1]),
            "mean_grad_norm": float(np.linalg.norm(g)), "mean_grad_norm2_unbiased": g2,
            "total_spread": tr_cov, "signal_to_noise_per_task": g2 / tr_cov,
            "noise_floor_of_the_mean": tr_cov / n, "per_direction": per_dir,
            "cos_between_directions": cos_dirs,
            "cancellation": float(np.linalg.norm(g) / np.mean(
                [np.linalg.norm(a), np.linalg.norm(b)])),
            "predicted_alignment": pred}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", default=str(DEFAULT_CKPT))
    ap.add_argument("--tasks", type=int, default=40)
    ap.add_argument("--trajs", type=int, default=40)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    if args.tasks < 4 or args.tasks % 2:
        print(f"ant_rllab_gradient_snr: --tasks must be even and >= 4, got {args.tasks}",
              file=sys.stderr)
        return 2
    if args.trajs < 2:
        print(f"ant_rllab_gradient_snr: --trajs must be >= 2, got {args.trajs}",
              file=sys.stderr)
        return 2
    ckpt = Path(args.checkpoint)
    if not ckpt.is_file():
        print(f"ant_rllab_gradient_snr: no checkpoint {ckpt}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    grads, dirs, pre, post, meta = per_task_gradients(ckpt, args.tasks, args.trajs, args.seed)
    out = {"command": "python scripts/ant_rllab_gradient_snr.py " + " ".join(sys.argv[1:]),
           "checkpoint": str(ckpt.resolve().relative_to(ROOT)) if ckpt.resolve().is_relative_to(
               ROOT) else ckpt.name, "trajs_per_task": args.trajs, "seed": args.seed, **meta,
           "pre_return": {"+1": float(np.mean([p for p, d in zip(pre, dirs) if d > 0])),
                          "-1": float(np.mean([p for p, d in zip(pre, dirs) if d < 0]))},
           "post_return": {"+1": float(np.mean([p for p, d in zip(post, dirs) if d > 0])),
                           "-1": float(np.mean([p for p, d in zip(post, dirs) if d < 0]))},
           **analyse(grads, dirs), "wall_s": round(time.perf_counter() - t0, 1)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: out[k] for k in ("cos_between_directions", "cancellation",
                                          "predicted_alignment")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
