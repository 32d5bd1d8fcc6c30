"""Does ONE inner step adapt the tensegrity gait? A cheap diagnosis before meta-training.

From a starting gait-residual checkpoint (default: the warm start of the tensegrity MAML runs,
``results/tensegrity_locomotion/search/gait_10.safetensors``), on each incline and for each
repeat (a fresh sampler seed), sample a batch of episodes with the policy's own noise, take one
inner step of each kind below on that batch, and measure the deterministic mean-action uphill
speed (bar lengths/s, 30 s episodes, reset seeds 0..``--eval-seeds``-1) before and after:

* ``vpg`` steps (the MAML inner step, :func:`aedist_ros.learn.maml.adapt`'s REINFORCE loss with
  the trainer's sampler settings: gamma 0.95, linear baseline, normalised advantages) on a
  parameter subset: ``all`` (every parameter, the current inner step; log-std moves too but
  does not change the mean action), ``mu_bias`` (only the output bias: the 50 gait numbers the
  gait search moves), for each step size in ``--step-sizes`` and each batch size in
  ``--episodes``;
* ``es`` steps (episode-level exploration, the gait search's kind of noise): ``N`` episodes
  with antithetic parameter noise ``+-sd * eps`` on ``mu.bias`` held for the whole episode,
  ``mu.bias += lr * sd * mean_i(z_i * eps_i)`` with ``z`` the episode returns standardised
  (``--es-step-sizes``, ``--es-sd``).

Also recorded: the cosine between the ``mu.bias`` part of the VPG gradient (the ascent
direction) and the direction from the start's ``mu.bias`` to the curriculum's searched gait
for that incline (``--targets``), which says whether the gradient points at the gait that
climbs. Writes one JSON (``--out``) with every measurement and a summary per incline.

Usage::

    .venv/bin/python scripts/tensegrity_maml_diagnose.py --out results/tensegrity_locomotion/\
maml/diagnosis/diagnosis.json [--inclines 5 15 20 24] [--repeats 3] [--jobs 2]
"""
import argparse
import json
import math
import sys
import time
from collections import OrderedDict
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
RES = "results/tensegrity_locomotion"
TARGETS = {"0": f"{RES}/search/gait_0.safetensors", "10": f"{RES}/search/gait_10.safetensors",
           "15": f"{RES}/curriculum/gait_15.safetensors",
           "17.5": f"{RES}/curriculum/gait_17.5.safetensors",
           "20": f"{RES}/curriculum/gait_20e.safetensors",
           "22": f"{RES}/curriculum/gait_22.safetensors",
           "24": f"{RES}/curriculum/gait_24c.safetensors"}
ENV_KWARGS = {"control": "landing", "episode_seconds": 30.0}
SUBSETS = {"all": None, "mu_bias": ("mu.bias",)}


def det_speed(policy, params, incline, seeds):
    """Mean deterministic uphill speed (bar lengths/s) over reset seeds 0..seeds-1."""
    from aedist_ros.learn.evaluate import run_episode
    from aedist_ros.sim.tensegrity import make_task
    from aedist_ros.sim.tensegrity_locomotion import TensegrityLocomotionEnv
    env = TensegrityLocomotionEnv(task=make_task(incline), seed=0, **ENV_KWARGS)
    try:
        rows = [run_episode(env, policy, params, True, s, np.random.default_rng(0))
                for s in range(seeds)]
    finally:
        env.close()
    return float(np.mean([r["speed_bar_lengths_s"] for r in rows]))


def vpg_step(policy, params, eps, lr, subset):
    from aedist_ros.learn.maml import inner_loss
    p = OrderedDict((n, v.detach().clone().requires_grad_()) for n, v in params.items())
    loss = inner_loss(policy, p, eps)
    grads = torch.autograd.grad(loss, list(p.values()))
    out = OrderedDict()
    for (n, v), g in zip(p.items(), grads):
        move = subset is None or n in subset
        out[n] = (v - lr * g).detach() if move else v.detach()
    return out, OrderedDict((n, g) for n, g in zip(p.keys(), grads))


def unit(args):
    """One (incline, repeat): sample, step, evaluate. Returns a list of result rows."""
    (incline, rep, start, episodes, step_sizes, es_sizes, es_sd, seeds, target, subsets,
     normalize) = args
    torch.set_num_threads(1)
    from aedist_ros.learn.checkpoint import load_checkpoint
    from aedist_ros.learn.sampler import BatchSampler
    from aedist_ros.sim.tensegrity import make_task
    ckpt = load_checkpoint(start)
    policy = ckpt.make_policy()
    params = OrderedDict((n, v.detach()) for n, v in policy.params().items())
    task = make_task(incline)
    base = det_speed(policy, params, incline, seeds)
    rows = [{"incline": incline, "repeat": rep, "kind": "start", "speed": base}]
    direction = None
    if target:
        tb = load_checkpoint(target).params["mu.bias"].to(params["mu.bias"].dtype)
        direction = tb - params["mu.bias"]
        rows.append({"incline": incline, "repeat": rep, "kind": "target",
                     "speed": det_speed(policy, OrderedDict(params, **{"mu.bias": tb}),
                                        incline, seeds), "target": target})
    decisions = 0
    for n_eps in episodes:
        sampler = BatchSampler("tensegrity_incline", n_eps, 60, ENV_KWARGS, gamma=0.95,
                               normalize_advantages=normalize, seed=1000 * rep + n_eps)
        try:
            eps = sampler.sample(policy, [task], params=params)[0]
        finally:
            sampler.close()
        decisions += eps.num_steps
        sampled = float(np.mean(eps.episode_returns()))
        m = eps.mask > 0
        adv_std = float(eps.advantages[m].std())
        for subset_name in subsets:
            subset = SUBSETS[subset_name]
            for lr in step_sizes:
                new, grads = vpg_step(policy, params, eps, lr, subset)
                gb = -grads["mu.bias"]
                cos = None if direction is None else float(
                    torch.dot(gb, direction) / (gb.norm() * direction.norm() + 1e-12))
                moved = float(sum((new[n] - params[n]).norm() ** 2
                                  for n in params if n != "log_std") ** 0.5)
                rows.append({"incline": incline, "repeat": rep, "kind": "vpg",
                             "subset": subset_name, "episodes": n_eps, "step_size": lr,
                             "speed": det_speed(policy, new, incline, seeds),
                             "gain": None, "cos_to_target": cos, "mean_moved": moved,
                             "sampled_return": sampled, "advantage_std": adv_std,
                             "normalize_advantages": normalize})
    # ES: antithetic episode-level noise on mu.bias
    rng = np.random.default_rng(7919 + rep)
    for n_eps in (episodes if es_sizes else ()):
        half = max(1, n_eps // 2)
        e = torch.as_tensor(rng.standard_normal((half, params["mu.bias"].numel())),
                            dtype=params["mu.bias"].dtype)
        e = torch.cat([e, -e])
        stacked = policy.expand_params(2 * half, params)
        stacked = OrderedDict((n, v.detach().clone()) for n, v in stacked.items())
        stacked["mu.bias"] = stacked["mu.bias"] + es_sd * e
        sampler = BatchSampler("tensegrity_incline", 1, 60, ENV_KWARGS, gamma=0.95,
                               seed=2000 * rep + n_eps)
        try:
            batch = sampler.sample(policy, [task] * (2 * half), params=stacked)
        finally:
            sampler.close()
        rets = torch.as_tensor([float(b.episode_returns().mean()) for b in batch],
                               dtype=e.dtype)
        decisions += sum(b.num_steps for b in batch)
        z = (rets - rets.mean()) / (rets.std() + 1e-8)
        g = (z[:, None] * e).mean(0)
        cos = None if direction is None else float(
            torch.dot(g, direction) / (g.norm() * direction.norm() + 1e-12))
        for lr in es_sizes:
            new = OrderedDict(params, **{"mu.bias": params["mu.bias"] + lr * es_sd * g})
            rows.append({"incline": incline, "repeat": rep, "kind": "es", "subset": "mu_bias",
                         "episodes": 2 * half, "step_size": lr, "es_sd": es_sd,
                         "speed": det_speed(policy, new, incline, seeds),
                         "cos_to_target": cos,
                         "mean_moved": float((lr * es_sd * g).norm())})
    for r in rows:
        if "gain" in r:
            r["gain"] = r["speed"] - base
    rows.append({"incline": incline, "repeat": rep, "kind": "budget",
                 "sampled_decisions": decisions})
    return rows


def summarise(rows):
    out = {}
    keyed = {}
    for r in rows:
        if r["kind"] in ("vpg", "es"):
            k = (r["incline"], r["kind"], r["subset"], r["episodes"], r["step_size"])
            keyed.setdefault(k, []).append(r)
    starts = {}
    for r in rows:
        if r["kind"] in ("start", "target"):
            starts.setdefault((r["incline"], r["kind"]), []).append(r["speed"])
    for (inc, kind, subset, n, lr), rs in sorted(keyed.items()):
        s0 = float(np.mean(starts[(inc, "start")]))
        tgt = starts.get((inc, "target"))
        gap = None if not tgt else float(np.mean(tgt)) - s0
        gains = [r["speed"] - s0 for r in rs]
        cos = [r["cos_to_target"] for r in rs if r["cos_to_target"] is not None]
        row = {"incline": inc, "kind": kind, "subset": subset, "episodes": n, "step_size": lr,
               "start_speed": round(s0, 4),
               "target_speed": None if not tgt else round(float(np.mean(tgt)), 4),
               "mean_gain": round(float(np.mean(gains)), 4),
               "min_gain": round(float(np.min(gains)), 4),
               "max_gain": round(float(np.max(gains)), 4),
               "share_of_gap": None if not gap or abs(gap) < 1e-6
               else round(float(np.mean(gains)) / gap, 4),
               "mean_cos_to_target": None if not cos else round(float(np.mean(cos)), 4),
               "mean_advantage_std": None if kind != "vpg" else round(float(np.mean(
                   [r["advantage_std"] for r in rs])), 4),
               "repeats": len(rs)}
        out.setdefault(str(inc), []).append(row)
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--start", default=f"{RES}/search/gait_10.safetensors")
    p.add_argument("--inclines", type=float, nargs="+", default=[5.0, 15.0, 20.0, 24.0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--episodes", type=int, nargs="+", default=[8, 32])
    p.add_argument("--step-sizes", type=float, nargs="+", default=[0.05, 0.2, 0.5, 1.0])
    p.add_argument("--es-step-sizes", type=float, nargs="*", default=[1.0, 3.0],
                   help="ES step sizes (none: no ES rows)")
    p.add_argument("--subsets", nargs="+", choices=sorted(SUBSETS), default=list(SUBSETS))
    p.add_argument("--no-normalize", action="store_true",
                   help="raw advantages in the VPG step (the sampler's normalize_advantages "
                        "off): the step then scales with the incline's return spread")
    p.add_argument("--es-sd", type=float, default=0.2)
    p.add_argument("--eval-seeds", type=int, default=2)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    if a.repeats < 1 or a.eval_seeds < 1 or a.jobs < 1:
        print("tensegrity_maml_diagnose: error: --repeats, --eval-seeds and --jobs must be "
              ">= 1", file=sys.stderr)
        return 2
    for inc in a.inclines:
        if not 0.0 <= inc <= 30.0:
            print(f"tensegrity_maml_diagnose: error: incline {inc:g} outside [0, 30]",
                  file=sys.stderr)
            return 2
    units = []
    for inc in a.inclines:
        target = TARGETS.get(f"{inc:g}")
        for rep in range(a.repeats):
            units.append((inc, rep, a.start, a.episodes, a.step_sizes, a.es_step_sizes,
                          a.es_sd, a.eval_seeds, target, a.subsets, not a.no_normalize))
    t0 = time.perf_counter()
    with Pool(a.jobs) as pool:
        rows = [r for part in pool.imap(unit, units) for r in part]
    wall = time.perf_counter() - t0
    try:
        import os
        load = os.getloadavg()[0]
    except OSError:
        load = None
    out = {"settings": {k: v for k, v in vars(a).items() if k != "out"},
           "env_kwargs": ENV_KWARGS, "sampler": {"gamma": 0.95, "gae_lambda": 1.0,
                                                 "normalize_advantages": not a.no_normalize,
                                                 "horizon": 60},
           "wall_s": round(wall, 1), "load_1min_end": load,
           "sampled_decisions": sum(r.get("sampled_decisions", 0) for r in rows),
           "summary": summarise(rows), "rows": rows}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out, indent=1, default=lambda x: None if (
        isinstance(x, float) and math.isnan(x)) else x) + "\n")
    for inc, rs in out["summary"].items():
        for r in rs:
            print(f"{inc:>5} {r['kind']:3} {r['subset']:7} N={r['episodes']:<3} "
                  f"lr={r['step_size']:<5g} start {r['start_speed']:+.3f} target "
                  f"{r['target_speed']} gain {r['mean_gain']:+.3f} [{r['min_gain']:+.3f}, "
                  f"{r['max_gain']:+.3f}] share {r['share_of_gap']} cos "
                  f"{r['mean_cos_to_target']} adv std {r['mean_advantage_std']}")
    print(f"wall {wall:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
