"""Arm C of the transfer study: tensegrity incline pairs (``docs/study_design.md``).

Sources and targets are the 13 inclines -30..30 degrees in 5-degree steps; the source policy of
the ordered pair (a, b) is the locomotion expert of incline a (issue 15: landing control, gait
residual, 30 s episodes), fine-tuned on incline b. The experts are files of the committed
expert cache (:func:`find_experts`: one per incline, the best of several by its own training
return); their SHA-256 is part of every job's key, so a retrained expert recomputes what
depends on it. The job graph (:func:`build_jobs`), per seed ``s``:

* ``pairs/seed{s}/a{i}``: source expert ``a`` (index ``i``) on every incline ``b``: the
  fine-tuning curve with transfer (K VPG steps of ``trajs`` sampled episodes, step sizes
  ``step_sizes``, all targets sampled together, :func:`protocol`), and the four metric kinds,
  each fitted on expert ``a``'s own rollouts on ``a`` (the source data) and scored on
  (primary, the seed's definition) expert ``b``'s rollouts on ``b`` and on (the expert-free
  variant) expert ``a``'s step-0 rollouts on ``b``, the very rollouts of the zero-shot return.
  Expert rollouts come from one stream per (seed, incline) (:func:`expert_rollouts`), so every
  job sees the same episodes of expert ``b`` on ``b``.
* ``random/seed{s}``: the curve without transfer on every incline: the same protocol from a
  fresh policy of the experts' class and architecture (the gait residual's mean starts at 0,
  so that learner starts from the scripted gait with the experts' exploration std);
  its step-0 return is ``R_random``.
* ``stats``: pair matrices, Mantel-type tests, label bootstrap, Holm, the decision rule.

Tuples: the landing control's observation is already free of absolute positions (heading,
ground normal, centre-of-mass velocity and end caps relative to the centre of mass, in the
support-face frame), so the tuple is ``(s, a, s')`` as observed; the design's variant "with
absolute positions" has nothing to add here and is not computed.
"""
from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
import torch

from aedist_ros.experiments.study.arm_a import METRIC_KINDS, stream_seed, vpg_curves
from aedist_ros.experiments.study.graph import GraphError, Job

HERE = "aedist_ros.experiments.study.arm_c"
FAMILY = "tensegrity_incline"
#: job-function version: bump when what a job computes changes (part of every key)
VERSION = 1
#: the committed expert cache of issue 15 (relative to the repository root)
EXPERT_CACHE = Path("results/tensegrity_locomotion/experts")
#: entropy words of the arm's random streams
STREAM = {"roll": 0x43524F4C, "expert": 0x43455850, "random": 0x4352414E,
          "metric": 0x434D4554}
INCLINES = [float(x) for x in range(-30, 31, 5)]

SIZES = {
    "full": {"inclines": INCLINES, "seeds": [0, 1, 2], "K": 3, "trajs": 20,
             "step_sizes": [0.05], "episode_seconds": 30.0,
             "metric_config": {"epochs": 50}, "kind_config": {"recurrent": {"window": 4}},
             "n_boot": 10_000, "n_perm": 10_000},
    "smoke": {"inclines": [0.0, 10.0, 15.0], "seeds": [0], "K": 1, "trajs": 3,
              "step_sizes": [0.05], "episode_seconds": 20.0,
              "metric_config": {"epochs": 1, "min_samples": 4},
              "kind_config": {"recurrent": {"window": 4}},
              "n_boot": 50, "n_perm": 50},
}


# -- experts -----------------------------------------------------------------------------------
def expert_file_name(incline: float) -> str:
    """The cache file name of the heading-0 expert of ``incline`` (ExpertLibrary layout)."""
    from aedist_ros.learn.experts import task_slug
    from aedist_ros.sim import Task
    return f"{task_slug(Task.make(FAMILY, incline=float(incline), heading=0.0))}.safetensors"


def find_experts(inclines, cache: Path = EXPERT_CACHE) -> dict:
    """incline -> ``{"path", "sha256", "best_return"}`` of its expert in ``cache``; of several
    (several configs trained one incline), the one with the best return of its own training.
    Inclines without an expert are left out; an unreadable file is a GraphError."""
    from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
    from aedist_ros.learn.experts import file_sha256
    out = {}
    for inc in inclines:
        paths = sorted((Path(cache) / FAMILY).glob(f"*/{expert_file_name(inc)}"))
        best = None
        for p in paths:
            try:
                ret = float(load_checkpoint(p).state.get("best_return", float("-inf")))
            except CheckpointError as exc:
                raise GraphError(f"expert {str(p)!r} is unreadable ({exc}); retrain or "
                                 "remove it") from None
            if best is None or ret > best[1]:
                best = (p, ret)
        if best is not None:
            out[float(inc)] = {"path": str(best[0]), "sha256": file_sha256(best[0]),
                               "best_return": best[1]}
    return out


def load_expert(entry: Mapping[str, Any]):
    """The expert policy of a :func:`find_experts` entry, after checking its SHA-256."""
    from aedist_ros.learn.checkpoint import load_checkpoint
    from aedist_ros.learn.experts import file_sha256
    path = Path(entry["path"])
    if not path.is_file():
        raise FileNotFoundError(f"expert {str(path)!r} is missing")
    if file_sha256(path) != entry["sha256"]:
        raise ValueError(f"expert {str(path)!r} changed since the graph was built (SHA-256 "
                         "differs); rebuild the graph")
    ckpt = load_checkpoint(path)
    return ckpt.make_policy(), ckpt.config


# -- sampling ----------------------------------------------------------------------------------
def incline_task(incline: float):
    from aedist_ros.sim import Task
    return Task.make(FAMILY, incline=float(incline), heading=0.0)


def make_sampler(cfg: Mapping[str, Any], trajs: int, episode_seconds: float, seed: int):
    """A sampler with the experts' env and advantage settings, ``episode_seconds`` long
    episodes and its own stream."""
    from aedist_ros.learn.sampler import BatchSampler
    env_kwargs = dict(cfg["env_kwargs"], episode_seconds=float(episode_seconds))
    return BatchSampler(FAMILY, int(trajs), int(cfg["horizon"]), env_kwargs,
                        gamma=float(cfg["gamma"]), gae_lambda=float(cfg["gae_lambda"]),
                        baseline_reg=float(cfg["baseline_reg"]),
                        normalize_advantages=bool(cfg["normalize_advantages"]), seed=seed,
                        fill_steps=bool(cfg.get("fill_steps", False)))


def protocol(policy, cfg, inclines, *, seed: int, stream: int, num_steps: int, trajs: int,
             step_sizes, episode_seconds: float, keep=()) -> tuple:
    """0..num_steps first-order VPG steps from ``policy`` on each of ``inclines``, all sampled
    together on the stream (seed, stream); returns ``(returns (num_steps + 1, n), stds,
    {k: [EpisodeBatch per incline] for k in keep})``."""
    sampler = make_sampler(cfg, trajs, episode_seconds,
                           stream_seed(STREAM["roll"], seed, stream))
    try:
        return vpg_curves(sampler, policy, [incline_task(b) for b in inclines], num_steps,
                          step_sizes, keep)
    finally:
        sampler.close()


def expert_stream(seed: int, incline: float) -> int:
    """The seed of expert rollouts on ``incline`` (entropy words must be non-negative: the
    incline enters in hundredths of a degree above -1000)."""
    return stream_seed(STREAM["expert"], seed, int(round((float(incline) + 1000.0) * 100)))


def expert_rollouts(policy, cfg, incline: float, *, seed: int, trajs: int,
                    episode_seconds: float) -> tuple:
    """The expert's sampled episodes on its own ``incline``: ``(mean return, transitions)``,
    from the one stream of (seed, incline), so every job gets the same episodes."""
    sampler = make_sampler(cfg, trajs, episode_seconds, expert_stream(seed, incline))
    try:
        (eps,) = sampler.sample(policy, [incline_task(incline)])
    finally:
        sampler.close()
    return float(eps.episode_returns().mean()), eps.to_transitions()


def transition_set(tr: Mapping[str, np.ndarray], task_id: str):
    """A :class:`TransitionSet` of ``tr`` (``to_transitions()`` layout)."""
    from aedist_ros.metric import TransitionSet
    return TransitionSet(s=tr["s"], a=tr["a"], s_next=tr["s_next"], task_id=task_id,
                         episode=tr["episode"], step=tr["step"])


# -- job functions -----------------------------------------------------------------------------
def pairs_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """Source expert ``a`` on every incline: the curve with transfer, R_ref of its own
    incline, and the four metrics (primary and expert-free) against every target."""
    from aedist_ros.metric import make_metric
    torch.set_num_threads(1)
    seed, inclines, a = int(inputs["seed"]), [float(x) for x in inputs["inclines"]], \
        float(inputs["source"])
    experts = {float(k): v for k, v in inputs["experts"].items()}
    src, cfg = load_expert(experts[a])
    kw = dict(trajs=int(inputs["trajs"]), episode_seconds=float(inputs["episode_seconds"]))
    with_r, with_s, kept = protocol(src, cfg, inclines, seed=seed, stream=inputs["index"],
                                    num_steps=int(inputs["K"]), step_sizes=inputs["step_sizes"],
                                    keep=(0,), **kw)
    r_ref, source = expert_rollouts(src, cfg, a, seed=seed, **kw)
    mseed = stream_seed(STREAM["metric"], seed, inputs["index"]) % (2 ** 31)
    values: dict = {k: {"oracle": [], "expert_free": []} for k in inputs["kinds"]}
    status: dict = {}
    metrics = {}
    for k in inputs["kinds"]:
        conf = dict(inputs["metric_config"], **inputs["kind_config"].get(k, {}), seed=mseed)
        try:
            metrics[k] = make_metric(k, **conf).fit(transition_set(source, f"a{a:g}"))
        except ValueError as exc:          # too little source data for this kind
            status[f"{k}/fit"] = str(exc)
            values[k] = {v: [None] * len(inclines) for v in values[k]}
    for j, b in enumerate(inclines):
        if b == a:   # expert a on a: the source rollouts (the same stream)
            expert_b = source
        else:
            pol_b, cfg_b = load_expert(experts[b])
            _, expert_b = expert_rollouts(pol_b, cfg_b, b, seed=seed, **kw)
        sets = {"oracle": transition_set(expert_b, f"b{b:g}"),
                "expert_free": transition_set(kept[0][j].to_transitions(), f"b{b:g}")}
        for k, m in metrics.items():
            for v, ts in sets.items():
                res = m.score(ts)
                values[k][v].append(res.value if res.ok else None)
                if not res.ok:
                    status[f"{k}/{v}/b{b:g}"] = res.message
    return {"source": a, "with": with_r.tolist(), "with_std": with_s.tolist(),
            "R_ref_self": r_ref, "values": values, "not_scored": status,
            "source_tuples": int(len(source["s"]))}


def random_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """The curve without transfer on every incline (fresh policy of the experts' class)."""
    from aedist_ros.learn.gait_policy import policy_from_spec
    torch.set_num_threads(1)
    seed = int(inputs["seed"])
    experts = {float(k): v for k, v in inputs["experts"].items()}
    first, cfg = load_expert(experts[min(experts)])
    with torch.random.fork_rng():
        torch.manual_seed(stream_seed(STREAM["random"], seed))
        fresh = policy_from_spec(first.spec())
    rets, stds, _ = protocol(fresh, cfg, [float(x) for x in inputs["inclines"]], seed=seed,
                             stream=10_000, num_steps=int(inputs["K"]),
                             step_sizes=inputs["step_sizes"], trajs=int(inputs["trajs"]),
                             episode_seconds=float(inputs["episode_seconds"]))
    return {"without": rets.tolist(), "without_std": stds.tolist()}


def stats_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """The design's statistics and decision on whatever finished (missing parts listed)."""
    return analyse(inputs, deps)


# -- the graph ---------------------------------------------------------------------------------
def build_jobs(size: str = "full", cache: Path = EXPERT_CACHE) -> list:
    """Arm C's job graph at ``size``; GraphError when an incline has no expert in ``cache``."""
    if size not in SIZES:
        raise GraphError(f"unknown size {size!r}; allowed: {', '.join(SIZES)}")
    z = SIZES[size]
    experts = find_experts(z["inclines"], cache)
    missing = [x for x in z["inclines"] if float(x) not in experts]
    if missing:
        raise GraphError(
            f"arm c needs an expert per incline; none cached under {str(cache)!r} for "
            f"{', '.join(f'{m:g}' for m in missing)} deg (make them with "
            f"scripts/tensegrity_locomotion.sh {' '.join(f'{m:g}' for m in missing)})")
    exp = {f"{k:g}": v for k, v in experts.items()}
    common = {"version": VERSION, "inclines": z["inclines"], "experts": exp, "K": z["K"],
              "trajs": z["trajs"], "step_sizes": z["step_sizes"],
              "episode_seconds": z["episode_seconds"]}
    jobs, deps = [], []
    for s in z["seeds"]:
        for i, a in enumerate(z["inclines"]):
            name = f"pairs/seed{s}/a{i:02d}"
            jobs.append(Job(name, f"{HERE}:pairs_job",
                            dict(common, seed=s, index=i, source=a, kinds=list(METRIC_KINDS),
                                 metric_config=z["metric_config"],
                                 kind_config=z["kind_config"])))
            deps.append(name)
        name = f"random/seed{s}"
        jobs.append(Job(name, f"{HERE}:random_job", dict(common, seed=s)))
        deps.append(name)
    jobs.append(Job("stats", f"{HERE}:stats_job",
                    {"version": VERSION, "size": size, "inclines": z["inclines"],
                     "seeds": z["seeds"], "kinds": list(METRIC_KINDS), "K": z["K"],
                     "n_boot": z["n_boot"], "n_perm": z["n_perm"]},
                    deps=tuple(deps), needs_all=False))
    return jobs


# -- statistics --------------------------------------------------------------------------------
#: variants every pairs job scores; the primary is the seed's definition (design amendment of
#: 2026-12-16 15:20 UTC)
VARIANTS = ("oracle", "expert_free")
PRIMARY = "oracle"
VARIANT_LABELS = {
    "oracle": "seed's definition: target expert rollouts (primary)",
    "expert_free": "expert-free: the source expert's step-0 rollouts on the target",
}
EXCLUDE_FRACTION = 0.05


def _fin(v) -> Optional[float]:
    return float(v) if v is not None and math.isfinite(float(v)) else None


def _matrix_stats(x: np.ndarray, y: np.ndarray, baselines: Mapping[str, np.ndarray],
                  n_boot: int, n_perm: int) -> dict:
    """One predictor matrix ``x`` of the outcome matrix ``y`` (off-diagonal cells)."""
    from aedist_ros.experiments.study import stats as st
    man = st.mantel(x, y, n_perm, seed=0)
    boot = st.bootstrap_labels(x, y, n_boot, seed=1)
    out = {"n_labels": int(x.shape[0]), "n_cells": man["n_cells"], "rho": man["rho"],
           "p": man["p"], "ci95": boot["ci"]["0.95"], "ci90": boot["ci"]["0.90"],
           "half_width95": boot["half_width"]["0.95"], "baselines": {}, "partial": {}}
    best, best_abs = None, -1.0
    for i, (name, b) in enumerate(sorted(baselines.items())):
        mb = st.mantel(b, y, n_perm, seed=10 + i)
        out["baselines"][name] = {"rho": mb["rho"], "p": mb["p"]}
        out["partial"][name] = st.partial_mantel(x, y, b, n_perm, seed=20 + i)
        if math.isfinite(mb["rho"]) and abs(mb["rho"]) > best_abs:
            best, best_abs = name, abs(mb["rho"])
    out["better_baseline"] = best
    return out


def analyse(inputs: Mapping[str, Any], deps: Mapping[str, Any]) -> dict:
    """Every number of arm C's report from the pairs and random job results in ``deps``."""
    from aedist_ros.experiments.study import stats as st
    from aedist_ros.experiments.study.analysis import add_per_seed, variant_entry
    inclines = [float(x) for x in inputs["inclines"]]
    seeds, kinds = list(inputs["seeds"]), list(inputs["kinds"])
    n, ns = len(inclines), len(seeds)
    n_boot, n_perm = int(inputs["n_boot"]), int(inputs["n_perm"])
    g = np.full((ns, n, n), np.nan)
    z0 = np.full((ns, n, n), np.nan)
    span = np.full((ns, n), np.nan)
    values = {k: {v: np.full((ns, n, n), np.nan) for v in VARIANTS} for k in kinds}
    missing = []
    for si, s in enumerate(seeds):
        rnd = deps.get(f"random/seed{s}")
        rows = {i: deps.get(f"pairs/seed{s}/a{i:02d}") for i in range(n)}
        missing += [f"pairs/seed{s}/a{i:02d}" for i, r in rows.items() if r is None]
        if rnd is None:
            missing.append(f"random/seed{s}")
            continue
        without = np.asarray(rnd["without"])              # (K + 1, n)
        for b in range(n):
            if rows.get(b) is not None:
                span[si, b] = rows[b]["R_ref_self"] - without[0, b]
        for a, r in rows.items():
            if r is None:
                continue
            w = np.asarray(r["with"])                        # (K + 1, n)
            for b in range(n):
                d = span[si, b]
                if math.isfinite(d) and d > 0:
                    rw = (w[:, b] - without[0, b]) / d
                    ro = (without[:, b] - without[0, b]) / d
                    g[si, a, b] = float(np.mean(rw - ro))
                    z0[si, a, b] = float(rw[0])
            for k in kinds:
                for v in VARIANTS:
                    values[k][v][si, a] = [np.nan if x is None else x for x in r["values"][k][v]]
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)      # all-NaN cells stay NaN
        mean_span = np.nanmean(span, axis=0)
        G, Z = np.nanmean(g, axis=0), np.nanmean(z0, axis=0)
    med = float(np.nanmedian(mean_span)) if np.isfinite(mean_span).any() else float("nan")
    excluded = [b for b in range(n) if not (math.isfinite(mean_span[b])
                                            and mean_span[b] >= EXCLUDE_FRACTION * med)]
    keep = [b for b in range(n) if b not in excluded]
    dist = np.abs(np.subtract.outer(inclines, inclines))
    out: dict = {"inclines": inclines, "seeds": seeds, "missing_jobs": sorted(missing),
                 "excluded": [{"incline": inclines[b], "span": _fin(mean_span[b])}
                              for b in excluded], "median_span": _fin(med),
                 "span": [_fin(x) for x in mean_span],
                 "G": [[_fin(x) for x in row] for row in G],
                 "zero_shot": [[_fin(x) for x in row] for row in Z]}
    sub = np.ix_(keep, keep)
    off = ~np.eye(len(keep), dtype=bool)

    def usable(m):
        return len(keep) >= 3 and np.isfinite(m[sub][off]).all()
    out["premise"] = {"rho_distance_G": _fin(st.mantel(dist[sub], G[sub], n_perm)["rho"])
                      if usable(G) else None}
    results: dict = {}
    for v in VARIANTS:
        per_kind: dict = {}
        for k in kinds:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                x = np.nanmean(values[k][v], axis=0)
            if not (usable(x) and usable(G) and usable(Z)) or np.std(x[sub][off]) == 0 \
                    or np.std(G[sub][off]) == 0:
                per_kind[k] = None
                continue
            res = _matrix_stats(x[sub], G[sub], {"distance": dist[sub], "zero_shot": Z[sub]},
                                n_boot, n_perm)
            per_seed = []
            for si in range(ns):
                xs, gs = values[k][v][si][sub], g[si][sub]
                if np.isfinite(xs[off]).all() and np.isfinite(gs[off]).all() \
                        and np.std(xs[off]) > 0:
                    per_seed.append(st.spearman(xs[off], gs[off]))
            add_per_seed(res, per_seed)
            res["matrix"] = [[_fin(c) for c in row] for row in x]
            per_kind[k] = res
        results[v] = variant_entry(VARIANT_LABELS[v], per_kind, v == PRIMARY)
    out["variants"] = results
    return out


def _f(v, nd: int = 3) -> str:
    return "-" if v is None or not math.isfinite(float(v)) else f"{float(v):+.{nd}f}"


def markdown(doc: Mapping[str, Any]) -> str:
    """The generated report of arm C (every number from ``doc``, the arm_c.json)."""
    s = doc["stats"]
    lines = [f"# Study arm C: tensegrity incline pairs ({doc['size']})", "",
             f"Generated by `{doc['command']}` from `arm_c.json`; design "
             f"`docs/study_design.md` at {doc.get('design_commit') or 'unknown commit'}.", "",
             f"Inclines: {', '.join(f'{x:g}' for x in s['inclines'])} deg; seeds "
             f"{', '.join(str(x) for x in s['seeds'])}. Outcome: the normalised total-reward "
             "gain G(a, b) of expert a fine-tuned on incline b; predictors over the "
             "off-diagonal cells, Mantel-type permutation p (labels permuted), 95 % interval "
             "from the label bootstrap.", ""]
    if s["missing_jobs"]:
        lines += [f"Missing jobs: {', '.join(s['missing_jobs'])}.", ""]
    if s["excluded"]:
        lines += ["Excluded targets (R_ref - R_random below 5 % of the median): "
                  + ", ".join(f"{e['incline']:g} deg ({_f(e['span'])})" for e in s["excluded"])
                  + ".", ""]
    lines += [f"Premise (rho of |incline_a - incline_b| with G): "
              f"{_f(s['premise']['rho_distance_G'])}.", ""]
    for v, entry in s["variants"].items():
        lines += [f"## {entry['label']}", "",
                  "| kind | rho [95 % CI] | p | partial rho given the better baseline (p) | "
                  "Holm p | verdict |", "|---|---|---|---|---|---|"]
        dec = entry.get("decision", {})
        for k, r in entry["per_kind"].items():
            if r is None:
                lines.append(f"| {k} | - | - | - | - | not computed |")
                continue
            best = r["better_baseline"]
            part = r["partial"].get(best) if best else None
            d = dec.get(k, {})
            lines.append(
                f"| {k} | {_f(r['rho'])} [{_f(r['ci95'][0])}, {_f(r['ci95'][1])}] | "
                f"{r['p']:.4f} | {best}: {_f(part['rho']) if part else '-'} "
                f"({part['p']:.4f}) | "
                + (f"{d['p_holm']:.4f} | {d['verdict']} |" if d.get("p_holm") is not None
                   else "- | - |"))
        lines.append("")
    return "\n".join(lines)
