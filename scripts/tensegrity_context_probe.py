"""One inner step restricted to a line between two gaits: a probe before building it in.

The gaits of the curriculum lie on a line that already spans the incline family: from the
searched 10-degree gait (fast up to 10 deg, rolls back from 15) towards the curriculum's
24-degree gait (slow, holds up to 24), ``bias(t) = (1 - t) gait_10 + t gait_24c``. This probe
asks whether one VPG step projected on that line (a one-dimensional context, CAVIA-style)
adapts where the 50-dimensional bias step does not: for each start ``t0``, incline and sampler
seed it samples the inner batch of the bias MAML preset at ``bias(t0)`` (8 episodes, raw
advantages, the preset's sampler settings), takes the bias step of size ``alpha``, projects it
on the line (``dt = d . delta / |d|^2``) and measures the deterministic uphill speed (reset
seeds seed..seed+2, 30 s) at ``t0 + c dt`` for every multiplier ``c``, beside the unprojected
step and ``t0`` itself. Usage (repository root)::

    python scripts/tensegrity_context_probe.py --t0 0.6 0.7 --mult 1 3 10 30 \
        --out results/tensegrity_locomotion/maml/context/probe_t06_t07.json [--jobs 2]
    python scripts/tensegrity_context_probe.py --t0 0.5 0.55 --mult 1 3 \
        --out results/tensegrity_locomotion/maml/context/probe_t05_t055.json
    python scripts/tensegrity_context_probe.py \
        --summary results/tensegrity_locomotion/maml/context/probe_*.json

``--line T ... --out JSON`` only measures the deterministic speed along the line (no step) at
every incline, reset seeds 0-2::

    python scripts/tensegrity_context_probe.py --line 0 0.25 0.5 0.6 0.7 0.75 0.8 1 \
        --out results/tensegrity_locomotion/maml/context/line.json

``--summary`` prints, per start and step, the share of the gap to the experts (table.json's
expert row) that one step closes, per sampler seed (mean speed over the 9 inclines after the
step minus before, over the experts' mean minus before: the table's one-step share).
No training: it tests whether the line is a usable adaptation subspace at all.
"""
from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np
import torch

R = Path(__file__).resolve().parents[1] / "results" / "tensegrity_locomotion"
ENV = "aedist_ros/TensegrityLocomotion-v0"
KW = {"control": "landing", "episode_seconds": 30.0}
INCLINES = (0.0, 5.0, 10.0, 15.0, 17.5, 20.0, 22.0, 24.0, 25.0)


def _setup():
    from aedist_ros.learn.checkpoint import load_checkpoint
    a = load_checkpoint(R / "search/gait_10.safetensors")
    b = load_checkpoint(R / "curriculum/gait_24c.safetensors")
    cfg = load_checkpoint(R / "meta/maml_bias_s0.safetensors").config
    policy = a.make_policy()
    pa = {k: v.detach().clone() for k, v in policy.params().items()}
    pb = b.make_policy().params()
    return policy, pa, pb["mu.bias"].detach().clone(), cfg


def _speed(env, policy, params, seed, episodes=3):
    from aedist_ros.learn.evaluate import mean_row, run_episode
    rows = [run_episode(env, policy, params, True, seed + i, np.random.default_rng(0))
            for i in range(episodes)]
    return mean_row(rows)["speed_bar_lengths_s"]


def job(args):
    t0, incline, seed, alpha, mults, trajs = args
    from aedist_ros.learn.evaluate import make_env
    from aedist_ros.learn.maml import adapt
    from aedist_ros.learn.policy import detach_params
    from aedist_ros.learn.sampler import BatchSampler
    torch.manual_seed(seed)
    policy, pa, bias_b, cfg = _setup()
    d = bias_b - pa["mu.bias"]

    def at(t, extra=None):
        p = dict(pa)
        p["mu.bias"] = pa["mu.bias"] + t * d + (0 if extra is None else extra)
        return p

    env = make_env(ENV, dict(KW), f"tensegrity_incline:incline={incline}", seed)
    sampler = BatchSampler(env.task.family, int(trajs or cfg["trajs_per_task"]),
                           int(cfg["horizon"]),
                           {**cfg["env_kwargs"], **KW}, gamma=float(cfg["gamma"]),
                           gae_lambda=float(cfg["gae_lambda"]),
                           baseline_reg=float(cfg["baseline_reg"]),
                           normalize_advantages=bool(cfg["normalize_advantages"]), seed=seed)
    try:
        start = at(t0)
        eps = sampler.sample(policy, [env.task], params=start)[0]
        new = detach_params(adapt(policy, start, eps, alpha, first_order=True,
                                  inner_params="mu_bias"))
    finally:
        sampler.close()
    delta = new["mu.bias"] - start["mu.bias"]
    dt = float(delta @ d / (d @ d))
    out = {"t0": t0, "incline": incline, "seed": seed, "alpha": alpha, "dt": dt,
           "trajs": int(trajs or cfg["trajs_per_task"]),
           "delta_norm": float(delta.norm()), "speed_0": _speed(env, policy, start, seed),
           "speed_full_step": _speed(env, policy, new, seed),
           "speed_line": {str(c): _speed(env, policy, at(t0 + c * dt), seed) for c in mults}}
    env.close()
    print(json.dumps(out), flush=True)
    return out


def es_job(args):
    """One ES step on the line from ``t0`` (antithetic pairs t0 +- sigma eps, one mean-action
    episode each on reset seeds seed + 500 + i): dt = alpha * sum_i R_i eps_i / (n sigma).
    The package's step is :func:`aedist_ros.learn.es_step.es_adapt` (``--checkpoint`` uses it);
    this float64 copy on t stays so that the committed line probes regenerate bitwise."""
    t0, incline, seed, alpha, mults, trajs, sigma = args
    from aedist_ros.learn.evaluate import make_env, run_episode
    policy, pa, bias_b, _ = _setup()
    d = bias_b - pa["mu.bias"]

    def at(t):
        return {**pa, "mu.bias": pa["mu.bias"] + t * d}

    env = make_env(ENV, dict(KW), f"tensegrity_incline:incline={incline}", seed)
    n = int(trajs or 8)
    half = np.random.default_rng(seed).standard_normal((n + 1) // 2)
    eps = np.concatenate([half, -half])[:n]
    rets = np.array([run_episode(env, policy, at(t0 + sigma * e), True, seed + 500 + i,
                                 np.random.default_rng(0))["return"]
                     for i, e in enumerate(eps)])
    dt = float(alpha * (rets - rets.mean()) @ eps / (n * sigma))
    out = {"t0": t0, "incline": incline, "seed": seed, "alpha": alpha, "dt": dt, "trajs": n,
           "es_sigma": sigma, "es_returns": rets.tolist(),
           "speed_0": _speed(env, policy, at(t0), seed),
           "speed_line": {str(c): _speed(env, policy, at(t0 + c * dt), seed) for c in mults}}
    env.close()
    print(json.dumps(out), flush=True)
    return out


def checkpoint_es_job(args):
    """One ES step of ``evaluate_policy --inner-step es`` from a ``gait_context`` checkpoint
    (its own start, basis and rest; reset and perturbation seeds as :func:`es_job`)."""
    ckpt, incline, seed, alpha, mults, trajs, sigma = args
    from aedist_ros.learn.evaluate import evaluate_steps
    after = {}
    for c in mults:
        res = evaluate_steps(ckpt, ENV, f"tensegrity_incline:incline={incline}", dict(KW), 1,
                             3, seed=seed, es={"sigma": sigma, "step_size": c * alpha,
                                               "episodes": int(trajs or 8)})
        after[str(c)] = res[1]["mean"]["speed_bar_lengths_s"]
    out = {"t0": Path(ckpt).stem, "checkpoint": ckpt, "incline": incline, "seed": seed,
           "alpha": alpha, "trajs": int(trajs or 8), "es_sigma": sigma,
           "speed_0": res[0]["mean"]["speed_bar_lengths_s"], "speed_line": after}
    print(json.dumps(out), flush=True)
    return out


def line_job(args):
    t, incline = args
    from aedist_ros.learn.evaluate import make_env
    policy, pa, bias_b, _ = _setup()
    p = dict(pa)
    p["mu.bias"] = pa["mu.bias"] + t * (bias_b - pa["mu.bias"])
    env = make_env(ENV, dict(KW), f"tensegrity_incline:incline={incline}", 0)
    try:
        return {"t": t, "incline": incline, "speed": _speed(env, policy, p, 0)}
    finally:
        env.close()


def summarise(paths) -> str:
    """Markdown table of the one-step share per (start, step) and sampler seed."""
    table = json.loads((R / "table.json").read_text())
    expert = {r["incline_deg"]: r["expert"]["speed_bar_lengths_s"] for r in table["rows"]}
    rows = [r for path in paths for r in json.loads(Path(path).read_text())["rows"]]
    line = [r for r in rows if "t" in r]
    rows = [r for r in rows if "t" not in r]
    out = []
    if line:
        incs = sorted({r["incline"] for r in line})
        out += ["| t | " + " | ".join(f"{i:g} deg" for i in incs) + " |",
                "|---" * (len(incs) + 1) + "|"]
        for t in sorted({r["t"] for r in line}):
            speed = {r["incline"]: r["speed"] for r in line if r["t"] == t}
            out.append(f"| {t:g} | " + " | ".join(f"{speed[i]:.3f}" for i in incs) + " |")
        out.append("")
    if not rows:
        return "\n".join(out)

    def variant(r):
        es = (f"ES sigma {r['es_sigma']:g} alpha {r['alpha']:g}, " if "es_sigma" in r
              else "VPG, ")
        ck = f", evaluate_policy from {Path(r['checkpoint']).stem}" if "checkpoint" in r else ""
        return es + f"{r.get('trajs', 8)} episodes{ck}", tuple(r["speed_line"])

    groups: dict = {}
    for r in rows:
        groups.setdefault((variant(r), r["t0"], r["seed"]), []).append(r)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from tensegrity_locomotion_table import mean_t_interval
    lines = out + ["| inner batch | start t0 | step | share per seed | mean [95 % interval] | "
                   "mean speed per incline before -> after |", "|---|---|---|---|---|---|"]

    def order(key):
        return tuple(str(x) if i == 1 else x for i, x in enumerate(key))

    items = sorted(groups.items(), key=lambda kv: order(kv[0]))
    for (v, _), t0 in sorted({k[:2] for k in groups}, key=order):
        by_seed = [rs for ((vv, _), t, _), rs in items if (vv, t) == (v, t0)]
        first = by_seed[0][0]
        along = "ES step x" if "es_sigma" in first else "projected x"
        steps = ([] if "es_sigma" in first else [None]) + list(first["speed_line"])

        def after(r, c):
            return r["speed_full_step"] if c is None else r["speed_line"][c]

        for c in steps:
            shares = []
            for rs in by_seed:
                before = np.mean([r["speed_0"] for r in rs])
                gap = np.mean([expert[r["incline"]] for r in rs]) - before
                shares.append((np.mean([after(r, c) for r in rs]) - before) / gap)
            mean, _, (lo, hi) = mean_t_interval(shares)
            flat = [r for rs in by_seed for r in rs]
            per = " ".join(
                f"{i:g}: {np.mean([r['speed_0'] for r in flat if r['incline'] == i]):.3f} -> "
                f"{np.mean([after(r, c) for r in flat if r['incline'] == i]):.3f}"
                for i in sorted({r["incline"] for r in flat}))
            name = "bias step (unprojected)" if c is None else f"{along}{c}"
            lines.append(f"| {v} | {t0} | {name} | {' / '.join(f'{x:.3f}' for x in shares)} | "
                         f"{mean:.3f} [{lo:.3f}, {hi:.3f}] | {per} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--line", type=float, nargs="+", metavar="T",
                   help="only measure the speed at these points of the line (no step)")
    p.add_argument("--summary", nargs="+", metavar="JSON",
                   help="print the one-step shares of finished probes and exit")
    p.add_argument("--t0", type=float, nargs="+", default=[0.6, 0.7])
    p.add_argument("--mult", type=float, nargs="+", default=[1.0, 3.0, 10.0, 30.0])
    p.add_argument("--alpha", type=float, default=0.5)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1000, 2000])
    p.add_argument("--inclines", type=float, nargs="+", default=list(INCLINES))
    p.add_argument("--trajs", type=int, default=0,
                   help="episodes of the inner batch (default the bias preset's, 8)")
    p.add_argument("--es", type=float, metavar="SIGMA",
                   help="an ES step on the line instead of the VPG step: --trajs mean-action "
                        "episodes (default 8) at t0 +- SIGMA eps, step --alpha (no bias step)")
    p.add_argument("--checkpoint", metavar="CKPT",
                   help="with --es: start from this gait_context checkpoint (its context, basis "
                        "and policy) through evaluate_policy's ES step instead of the line")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out")
    a = p.parse_args(argv)
    if a.summary:
        print(summarise(a.summary))
        return 0
    if not a.out:
        p.error("--out is required (or --summary)")
    if a.line:
        with Pool(a.jobs) as pool:
            rows = pool.map(line_job, [(t, inc) for t in a.line for inc in a.inclines])
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps({"command": " ".join(sys.argv), "rows": rows},
                                          indent=1))
        return 0
    if a.checkpoint and not a.es:
        p.error("--checkpoint needs --es SIGMA")
    starts = [a.checkpoint] if a.checkpoint else a.t0
    todo = [(t0, inc, s, a.alpha, a.mult, a.trajs) + ((a.es,) if a.es else ())
            for t0 in starts for s in a.seeds for inc in a.inclines]
    fn = checkpoint_es_job if a.checkpoint else es_job if a.es else job
    with Pool(a.jobs) as pool:
        rows = pool.map(fn, todo, chunksize=1)
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps({"command": " ".join(sys.argv), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
