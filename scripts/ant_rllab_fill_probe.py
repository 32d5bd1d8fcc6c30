"""One inner step of a trained rllab-Ant meta-policy, its data sampled in both batch units.

The reference's sampler fills a budget of ``trajs x horizon`` env steps per task with whole
episodes (``fill_steps``); the port first took ``trajs`` episodes however short. This probe
asks how much that matters for the inner step alone, on a meta-policy trained the old way:
on the same held-out tasks, the pre-step batch is sampled both ways from one stream (the
step-budget batch is the trajectory batch plus the episodes that top it up), the VPG step
(first order, the step size given) is taken from each, and both adapted policies are
scored on the same post-step episodes (the same reset seeds and action noise: common random
numbers), ``trajs`` episodes per task. Reports the mean post-step return of each, the paired
difference with its standard error over tasks, and the pre-step steps per task.

    python scripts/ant_rllab_fill_probe.py --checkpoint CKPT --out results/.../fill_probe.json
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def probe(checkpoint: Path, tasks_n: int, trajs: int, step: float, seed: int) -> dict:
    from aedist_ros.learn.adapt import held_out_tasks
    from aedist_ros.learn.checkpoint import load_checkpoint
    from aedist_ros.learn.maml import adapt_stacked
    from aedist_ros.learn.sampler import BatchSampler
    from aedist_ros.seeding import make_rng
    ck = load_checkpoint(checkpoint)
    pol, cfg = ck.make_policy(), ck.typed_config()

    def sampler(fill: bool, s: int) -> BatchSampler:
        return BatchSampler(cfg.family, trajs, cfg.horizon, cfg.env_kwargs, gamma=cfg.gamma,
                            gae_lambda=cfg.gae_lambda, baseline_reg=cfg.baseline_reg,
                            normalize_advantages=cfg.normalize_advantages, seed=s,
                            fill_steps=fill)
    post_s = sampler(False, seed + 1)
    tasks = held_out_tasks(cfg.family, tasks_n, seed, post_s.env)
    p0 = OrderedDict((k, v.detach()) for k, v in pol.expand_params(len(tasks)).items())
    out = {"checkpoint": str(checkpoint), "config_fill_steps": cfg.fill_steps,
           "num_tasks": len(tasks), "trajs": trajs, "step_size": step, "seed": seed}
    post_returns = {}
    for fill in (False, True):
        t0 = time.perf_counter()
        pre = sampler(fill, seed).sample(pol, tasks, params=p0)
        with torch.enable_grad():
            q = adapt_stacked(pol, p0, pre, step, first_order=True)
        q = OrderedDict((k, v.detach()) for k, v in q.items())
        post_s.rng = make_rng(seed + 1)          # the same post-step episodes for both
        post = post_s.sample(pol, tasks, params=q)
        r = np.array([e.episode_returns().mean() for e in post])
        post_returns[fill] = r
        out["steps" if fill else "trajectories"] = {
            "pre_steps_per_task": float(np.mean([e.num_steps for e in pre])),
            "pre_trajs_per_task": float(np.mean([e.batch_size for e in pre])),
            "pre_return": float(np.mean([e.episode_returns().mean() for e in pre])),
            "post_return": float(r.mean()), "wall_s": round(time.perf_counter() - t0, 1)}
    d = post_returns[True] - post_returns[False]
    out["post_difference"] = {"mean": float(d.mean()),
                              "se": float(d.std(ddof=1) / np.sqrt(len(d)))}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--tasks", type=int, default=40)
    ap.add_argument("--trajs", type=int, default=20)
    ap.add_argument("--step-size", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="JSON file to write (not overwritten)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    ckpt = Path(args.checkpoint)
    if out.exists():
        print(f"ant_rllab_fill_probe: {str(out)!r} exists; choose another --out",
              file=sys.stderr)
        return 2
    if not ckpt.is_file():
        print(f"ant_rllab_fill_probe: no checkpoint {str(ckpt)!r}", file=sys.stderr)
        return 2
    if args.tasks < 2 or args.trajs < 1 or not args.step_size > 0:
        print("ant_rllab_fill_probe: --tasks must be >= 2, --trajs >= 1 and --step-size > 0",
              file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    doc = probe(ckpt, args.tasks, args.trajs, args.step_size, args.seed)
    try:
        doc["checkpoint"] = str(ckpt.resolve().relative_to(ROOT))
    except ValueError:
        doc["checkpoint"] = ckpt.name
    doc["command"] = ("python scripts/ant_rllab_fill_probe.py --checkpoint "
                      f"{doc['checkpoint']} --tasks {args.tasks} --trajs {args.trajs} "
                      f"--step-size {args.step_size:g} --seed {args.seed} --out {out.name}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(out)
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
