"""Gait search: cross-entropy search over a gait-residual policy's state-independent mean.

Why. Under landing control (:mod:`aedist_ros.sim.tensegrity_locomotion`) one action is one
flip's cable pattern, release pattern and timing. TRPO from the scripted gait (params/experts/
tensegrity_locomotion.yaml, 12 x 30 s episodes a batch, std 0.3 on 50 actions) did not move the
sampled return in 10-12 iterations on 0, 10 and 20 degrees: per-flip Gaussian noise on 50
cables wrecks most flips (sampled 30 s returns 3-20 m below the mean action's), and that noise
drowns the gradient of the few actions that matter (the two timing actions). Published
tensegrity work finds search over a low-dimensional gait parameterisation converges in CPU
minutes; here the parameterisation is the policy's own output bias ``mu.bias`` (its output
weights stay 0, so the mean action is the same in every state: a parametrised gait, one decision
per flip in the support-face frame), searched with parameter-space noise held for a whole
episode. The result is a :class:`~aedist_ros.learn.gait_policy.GaitResidualPolicy` checkpoint:
a warm start for the TRPO experts (``init_checkpoint`` of the expert config) and, from one
incline's result, for the next incline's search (``--init``, the incline curriculum).

Objective: mean over ``seeds`` reset seeds of the distance (m) the centre of mass moves along
the heading in one episode under the mean action (deterministic), plus ``worst_weight`` times
the worst seed's (robustness). Each generation draws ``popsize`` candidates
``clip(mu + sd * N(0, 1), -1, 1)``, keeps the ``elite`` best, sets mu/sd to their mean/std
(plus ``sd_floor``). The checkpoint's ``state`` holds the curve (objective of mu per generation)
and the env steps (decisions) and simulated seconds spent.

Command line::

    python -m aedist_ros.learn.gait_search --incline DEG --out CKPT [--init CKPT]
        [--start zero|hold|quick] [--init-sd 0.4] [--generations 12] [--popsize 16]
        [--elite 4] [--seeds 2] [--seed 0] [--std 0.1]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Optional, Sequence

import numpy as np
import torch

from aedist_ros.learn.checkpoint import load_checkpoint, save_checkpoint
from aedist_ros.learn.gait_policy import GaitResidualPolicy, make_policy
from aedist_ros.sim.tensegrity import make_task
from aedist_ros.sim.tensegrity_locomotion import TensegrityLocomotionEnv

KIND = "gait_search"
#: command-line settings recorded in the checkpoint
SETTINGS = ("generations", "popsize", "elite", "seeds", "seed", "std", "init_sd", "start")
ENV_KWARGS = {"control": "landing", "episode_seconds": 30.0}


def hold_start() -> np.ndarray:
    """The ``--start hold`` mean: contraction residual +1, release pattern +1 (every cable
    paid out: the robot settles low and wide), release time x2.2. On 20 degrees it stays
    within about 1 m in 20 s (measured) where the zero action rolls 50 m back down: a start
    from which the search looks for uphill progress instead of for a way to stop falling."""
    a = np.ones(50)
    a[48] = 0.0
    return a


def quick_start() -> np.ndarray:
    """The ``--start quick`` mean: the scripted pattern with quicker timing (contraction x0.62,
    release x0.53: timing actions -0.6, -0.8), the best of a hand-run handful of timings on 0
    and 10 degrees (0.70 and 0.53 m/s over 30 s, seed 0)."""
    a = np.zeros(50)
    a[48], a[49] = -0.6, -0.8
    return a


#: named starting means of the search (``--start``)
STARTS = {"zero": lambda: np.zeros(50), "hold": hold_start, "quick": quick_start}


def episode_distance(env: TensegrityLocomotionEnv, action: np.ndarray, seed: int
                     ) -> tuple[float, int]:
    """Distance along the heading (m) of one episode of constant ``action``; and decisions."""
    env.reset(seed=seed)
    x0 = env.com_forward()
    n = 0
    while True:
        _, _, term, trunc, info = env.step(action)
        n += 1
        if info.get("nan"):
            return -1e3, n
        if term or trunc:
            return env.com_forward() - x0, n


def search(incline: float, init: Optional[np.ndarray] = None, generations: int = 12,
           popsize: int = 16, elite: int = 4, seeds: int = 2, seed: int = 0,
           init_sd: float = 0.4, sd_floor: float = 0.03, worst_weight: float = 0.5,
           progress: bool = False) -> dict:
    """Run the search; returns ``mu`` (best), ``sd``, ``curve``, ``env_steps``, ``best``."""
    env = TensegrityLocomotionEnv(task=make_task(incline), seed=seed, **ENV_KWARGS)
    dim = int(env.action_space.shape[0])
    rng = np.random.default_rng(seed)
    mu = np.zeros(dim) if init is None else np.asarray(init, dtype=float).copy()
    sd = np.full(dim, init_sd)
    steps = 0
    curve, step_curve = [], []

    def score(a):
        nonlocal steps
        ds = []
        for s in range(seeds):
            d, n = episode_distance(env, a, s)
            ds.append(d)
            steps += n
        return float(np.mean(ds) + worst_weight * min(ds))

    best_mu, best = mu.copy(), score(mu)
    curve.append(best)
    step_curve.append(steps)
    t0 = time.perf_counter()
    for g in range(generations):
        pop = np.clip(mu + sd * rng.standard_normal((popsize, dim)), -1.0, 1.0)
        sc = np.array([score(p) for p in pop])
        el = pop[np.argsort(sc)[-elite:]]
        mu, sd = el.mean(0), el.std(0) + sd_floor
        s_mu = score(mu)
        curve.append(s_mu)
        step_curve.append(steps)
        if s_mu > best:
            best, best_mu = s_mu, mu.copy()
        if progress:
            print(f"incline {incline:g} gen {g}: mu {s_mu:.2f} best candidate {sc.max():.2f} "
                  f"({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    env.close()
    return {"mu": best_mu, "sd": sd, "curve": curve, "env_steps": step_curve, "best": best,
            "seconds": time.perf_counter() - t0}


def to_policy(mu: np.ndarray, std: float = 0.1, seed: int = 0) -> GaitResidualPolicy:
    """A gait-residual policy (64x64 tanh, as the expert preset) whose mean action is ``mu``."""
    torch.manual_seed(seed)
    pol = make_policy("gait_residual", 45, len(mu), (64, 64), "tanh", std, ENV_KWARGS)
    with torch.no_grad():
        pol.mu.bias.copy_(torch.as_tensor(mu, dtype=pol.dtype))
    return pol


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="gait_search", description=__doc__.splitlines()[0])
    p.add_argument("--incline", type=float, required=True)
    p.add_argument("--out", required=True, help="checkpoint to write (.safetensors)")
    p.add_argument("--init", help="start from this gait-residual checkpoint's mean")
    p.add_argument("--start", choices=sorted(STARTS), default="zero",
                   help="named starting mean when --init is not given (default zero: the "
                        "scripted gait; hold: see hold_start)")
    p.add_argument("--generations", type=int, default=12)
    p.add_argument("--popsize", type=int, default=16)
    p.add_argument("--elite", type=int, default=4)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--std", type=float, default=0.1, help="std written into the policy")
    p.add_argument("--init-sd", type=float, default=0.4, help="initial search std (0.4)")
    args = p.parse_args(argv)
    try:
        make_task(args.incline)
        init = STARTS[args.start]()
        if args.init:
            init = load_checkpoint(args.init).params["mu.bias"].double().numpy()
    except (ValueError, OSError) as exc:
        print(f"gait_search: error: {exc}", file=sys.stderr)
        return 2
    res = search(args.incline, init, args.generations, args.popsize, args.elite, args.seeds,
                 args.seed, init_sd=args.init_sd, progress=True)
    pol = to_policy(res["mu"], args.std, args.seed)
    state = {"kind": KIND, "task": make_task(args.incline).to_dict(),
             "curve": res["curve"], "env_steps": res["env_steps"], "best": res["best"],
             "init": args.init or args.start, "seconds": round(res["seconds"], 1),
             "settings": {k: getattr(args, k) for k in SETTINGS}}
    save_checkpoint(args.out, pol, {"env_kwargs": ENV_KWARGS, "family": "tensegrity_incline",
                                    "policy_class": "gait_residual"}, state)
    print(json.dumps({"out": args.out, "best": res["best"], "env_steps": res["env_steps"][-1],
                      "mu_score_curve": [round(c, 3) for c in res["curve"]]}))
    return 0 if math.isfinite(res["best"]) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
