"""Probes of a trained rllab-Ant meta-policy against the reference's conventions (issue 14).

``fill``: one inner step of the meta-policy, its data sampled in both batch units.

The reference's sampler fills a budget of ``trajs x horizon`` env steps per task with whole
episodes (``fill_steps``); the port first took ``trajs`` episodes however short. This probe
asks how much that matters for the inner step alone, on a meta-policy trained the old way:
on the same held-out tasks, the pre-step batch is sampled both ways from one stream (the
step-budget batch is the trajectory batch plus the episodes that top it up), the VPG step
(first order, the step size given) is taken from each, and both adapted policies are
scored on the same post-step episodes (the same reset seeds and action noise: common random
numbers), ``trajs`` episodes per task. Reports the mean post-step return of each, the paired
difference with its standard error over tasks, and the pre-step steps per task.

``hvp``: what the reference's TRPO meta-step computes, beside ours, on one meta-batch.

cbfinn/maml_rl's ``ConjugateGradientOptimizer`` (sandbox/rocky/tf/optimizers/
conjugate_gradient_optimizer.py) defaults to ``FiniteDifferenceHvp(base_eps=1e-8)``: ``Hv ~
(grad KL(theta + eps v) - grad KL(theta - eps v)) / (2 eps)`` with ``eps = 1e-8 / |theta|``,
on float32 parameters, plus ``reg_coeff * v`` (1e-5). This probe samples one meta-batch of
the checkpoint's MAML objective (pre-update episodes, the inner step, post-update episodes)
and computes, on the same data:

* how many entries of ``theta + eps v`` differ from ``theta`` in float32 (``v``: the meta-
  gradient, CG's first vector), and the finite-difference product beside the exact one
  (``J^T F J v``, ours);
* the reference's step: 10 CG iterations on the finite-difference product, the step scaled
  to KL 0.01 by its own curvature estimate, rllab's backtracking (0.8, 15 tries, accept when
  the loss falls and KL <= 0.01): which try is accepted, its KL, surrogate improvement and
  parameter-space length;
* our step (10 CG iterations on the exact product, the same line search) the same way;
* ``g^T F g / |g|^2``, the exact curvature along the plain gradient;
* each accepted step's surrogate improvement on a second, independent meta-batch of the
  same tasks (out of sample: the first batch's gradient is mostly noise at this size).

    python scripts/ant_rllab_probe.py fill --checkpoint CKPT --out results/.../fill_probe/X.json
    python scripts/ant_rllab_probe.py hvp --checkpoint CKPT --out results/.../hvp_probe/X.json

Each writes one JSON file (never over an existing one) with the command that made it.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections import OrderedDict
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]


def fill_probe(checkpoint: Path, tasks_n: int, trajs: int, step: float, seed: int) -> dict:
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


def _cg(avp, b, iters):
    """rllab's ``krylov.cg`` (not :func:`aedist_ros.learn.trpo.conjugate_gradient`, which also
    stops on non-positive curvature: the finite-difference product can show that, and rllab
    goes on); both steps use it, so they differ only in the product."""
    x = torch.zeros_like(b)
    r, p = b.clone(), b.clone()
    rr = torch.dot(r, r)
    for _ in range(iters):
        z = avp(p)
        pz = torch.dot(p, z)
        v = rr / pz
        x = x + v * p
        r = r - v * z
        new = torch.dot(r, r)
        if new < 1e-10:
            break
        p = r + (new / rr) * p
        rr = new
    return x


def hvp_probe(checkpoint: Path, tasks_n: int, trajs: int, seed: int) -> dict:
    from aedist_ros.learn.checkpoint import load_checkpoint
    from aedist_ros.learn.maml import MAMLTRPO
    from aedist_ros.learn.sampler import BatchSampler
    from aedist_ros.learn.trpo import flat_grad, get_flat_params, line_search, set_flat_params
    ck = load_checkpoint(checkpoint)
    policy, cfg = ck.make_policy(), ck.typed_config()
    ck.load_into(policy)
    maml = MAMLTRPO.from_config(policy, cfg)
    sampler = BatchSampler(cfg.family, trajs, cfg.horizon, cfg.env_kwargs, gamma=cfg.gamma,
                           gae_lambda=cfg.gae_lambda, baseline_reg=cfg.baseline_reg,
                           normalize_advantages=cfg.normalize_advantages, seed=seed,
                           fill_steps=cfg.fill_steps)
    t0 = time.perf_counter()
    tasks = sampler.sample_tasks(tasks_n, np.random.default_rng(seed))
    train = sampler.sample(policy, tasks)
    with torch.enable_grad():
        ad = maml.adapt_tasks(train, None, True, len(tasks))
    ad = OrderedDict((k, v.detach()) for k, v in ad.items())
    valid = sampler.sample(policy, tasks, params=ad)
    # an independent meta-batch of the same tasks: where each step's improvement is measured
    # out of sample (a step fitted to one batch's noise gains on that batch only)
    train2 = sampler.sample(policy, tasks)
    with torch.enable_grad():
        ad2 = maml.adapt_tasks(train2, None, True, len(tasks))
    ad2 = OrderedDict((k, v.detach()) for k, v in ad2.items())
    valid2 = sampler.sample(policy, tasks, params=ad2)
    sample_s = time.perf_counter() - t0
    params = maml.meta_parameters()
    theta0 = get_flat_params(params).detach().clone()

    def objective(first_order=False, old=None):
        adapted = maml.adapt_tasks(train, None, first_order, len(tasks))
        loss, kl, _, old_, _ = maml._objective(adapted, valid, old, None)
        return adapted, loss, kl, old_

    with torch.enable_grad():
        adapted, loss, _, old = objective()
        g = flat_grad(loss, params, retain_graph=True).detach()
        exact = maml.kl_hvp(adapted, valid, params)       # includes cg_damping

    def kl_grad_at(theta):
        set_flat_params(params, theta)
        with torch.enable_grad():
            _, _, kl, _ = objective(False, old)
            out = flat_grad(kl, params).detach()
        set_flat_params(params, theta0)
        return out

    norm = float(theta0.norm())
    eps = np.float32(1e-8 / (norm + 1e-8))
    reg = 1e-5

    def fd_hvp(v):
        vv = v.to(theta0.dtype)
        hx = (kl_grad_at(theta0 + float(eps) * vv) - kl_grad_at(theta0 - float(eps) * vv)) \
            / (2.0 * float(eps))
        return hx + reg * v

    changed = int(((theta0 + float(eps) * g) != theta0).sum())
    with torch.enable_grad():
        hg_exact = exact(g)
    hg_fd = fd_hvp(g)
    curv_g = float(torch.dot(g, hg_exact - maml.cg_damping * g)) / float(torch.dot(g, g))

    with torch.no_grad():
        base2, _, _, old2 = maml.surrogate(ad2, valid2, None, None)
    base2 = float(base2)

    def held_out(step):
        set_flat_params(params, theta0 - step)
        with torch.enable_grad():
            a = maml.adapt_tasks(train2, None, True, len(tasks))
        with torch.no_grad():
            a = OrderedDict((n, v.detach()) for n, v in a.items())
            new_loss, new_kl, _, _ = maml.surrogate(a, valid2, old2, None)
        set_flat_params(params, theta0)
        return {"held_out_improvement": base2 - float(new_loss), "held_out_kl": float(new_kl)}

    def evaluate():                 # the trainer's line-search evaluation (MAMLTRPO.step)
        with torch.enable_grad():
            a = maml.adapt_tasks(train, None, True, len(tasks))
        with torch.no_grad():
            a = OrderedDict((n, v.detach()) for n, v in a.items())
            new_loss, new_kl, _, _ = maml.surrogate(a, valid, old, None)
        return float(new_loss), float(new_kl)

    def search(step):
        base = float(loss.detach())
        ls = line_search(evaluate, params, theta0, step, base, cfg.max_kl,
                         cfg.ls_backtrack_ratio, cfg.ls_max_steps)
        set_flat_params(params, theta0)
        if not ls["accepted"]:
            return {"accepted": False, "surrogate_improvement": 0.0, "step_norm": 0.0,
                    "held_out_improvement": 0.0}
        frac = ls["step_fraction"]
        return {"accepted": True, "try": ls["ls_steps"], "fraction": frac, "kl": ls["kl"],
                "surrogate_improvement": base - ls["loss"],
                "step_norm": float((frac * step).norm()), **held_out(frac * step)}

    res = {}
    for name, avp in (("reference_fd", fd_hvp), ("ours_exact", None)):
        if avp is None:     # a fresh graph: the finite differences wrote into the parameters
            with torch.enable_grad():
                adapted, _, _, _ = objective()
                exact = maml.kl_hvp(adapted, valid, params)

            def avp(v):
                with torch.enable_grad():
                    return exact(v).detach()
        d = _cg(avp, g, cfg.cg_iters)
        dhd = float(torch.dot(d, avp(d)))
        q = 2.0 * cfg.max_kl / (dhd + 1e-8)
        scale = math.sqrt(q) if q >= 0 else 1.0     # rllab: a NaN step size becomes 1
        step = scale * d
        cos_g = float(torch.dot(d, g) / (d.norm() * g.norm()))
        res[name] = {"initial_step_norm": float(step.norm()), "cos_with_gradient": cos_g,
                     "curvature_estimate_dHd": dhd,
                     **search(step)}
    return {"checkpoint": str(checkpoint), "family": cfg.family, "num_tasks": len(tasks),
            "trajs_per_task": trajs, "fill_steps": cfg.fill_steps, "seed": seed,
            "sample_s": round(sample_s, 1), "param_norm": norm, "eps": float(eps),
            "n_params": int(theta0.numel()), "dtype": str(theta0.dtype),
            "entries_changed_by_eps_g": changed, "grad_norm": float(g.norm()),
            "exact_Hg_norm": float((hg_exact - maml.cg_damping * g).norm()),
            "fd_Hg_norm_without_reg": float((hg_fd - reg * g).norm()),
            "curvature_along_gradient": curv_g,
            "plain_gradient_kl_limited_norm": math.sqrt(2 * cfg.max_kl / max(curv_g, 1e-30)),
            "steps": res, "wall_s": round(time.perf_counter() - t0, 1)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="probe", required=True)
    for name in ("fill", "hvp"):
        p = sub.add_parser(name)
        p.add_argument("--checkpoint", required=True)
        p.add_argument("--tasks", type=int, default=40)
        p.add_argument("--trajs", type=int, default=20)
        p.add_argument("--seed", type=int, default=0)
        p.add_argument("--out", required=True, help="JSON file to write (not overwritten)")
        if name == "fill":
            p.add_argument("--step-size", type=float, default=0.1)
    args = ap.parse_args(argv)
    out, ckpt = Path(args.out), Path(args.checkpoint)
    step = getattr(args, "step_size", 0.1)
    err = (f"{str(out)!r} exists; choose another --out" if out.exists() else
           f"no checkpoint {str(ckpt)!r}" if not ckpt.is_file() else
           "--tasks must be >= 2 and --trajs >= 1" if args.tasks < 2 or args.trajs < 1 else
           "--step-size must be > 0" if not step > 0 else None)
    if err:
        print(f"ant_rllab_probe: {err}", file=sys.stderr)
        return 2
    torch.set_num_threads(1)
    if args.probe == "fill":
        doc = fill_probe(ckpt, args.tasks, args.trajs, step, args.seed)
    else:
        doc = hvp_probe(ckpt, args.tasks, args.trajs, args.seed)
    try:
        doc["checkpoint"] = str(ckpt.resolve().relative_to(ROOT))
    except ValueError:
        doc["checkpoint"] = ckpt.name
    extra = f" --step-size {step:g}" if args.probe == "fill" else ""
    doc["command"] = (f"python scripts/ant_rllab_probe.py {args.probe} --checkpoint "
                      f"{doc['checkpoint']} --tasks {args.tasks} --trajs {args.trajs}{extra} "
                      f"--seed {args.seed} --out {out.name}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    tmp.replace(out)
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
