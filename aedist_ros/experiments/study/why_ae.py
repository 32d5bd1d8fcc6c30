"""Why the plain AE inverts on arm A's seed-definition variant: a diagnosis, not part of the study.

Usage::

    python -m aedist_ros.experiments.study.why_ae --work DIR --out FILE.json
           [--seeds 0] [--targets all|i,j,...] [--arm-json results/study/arm_a/arm_a.json]

Rebuilds, for each seed, exactly what arm A's ``metric/seed{s}/{kind}`` job fits and scores
for the ``oracle`` variant (the seed's definition: the metric fitted on the meta-policy's source
rollouts, scored on the noisy oracle's rollouts on each target, tuples ``(v, a, v')`` without
positions); the meta-policy comes from ``--work``'s cache of the study's own ``train/seed{s}``
job (trained there if missing, so the key and the policy are the study's). Then, on the same
data, it records what the hypotheses of issue 17's arm A need:

* the tuples: the fraction of source and target steps whose sampled action exceeds the bound
  (``a`` is recorded unclipped, the displacement ``v'`` follows the clipped action), the
  fraction of saturated displacements (``|v'| = max_action``), the policy's action std;
* per metric kind and target: the distance and its share per tuple block (``v``, ``a``,
  ``v'``), and (every kind scored per tuple, i.e. all but 'recurrent') the mean per-tuple
  error of the target's tuples with 0, 1 and 2 displacement coordinates at the bound;
* AE variants that each change one thing: the bottleneck (latent 4), 50 epochs, the applied
  (clipped) action in the tuple, no action block, and the VAE without its KL term (beta 0);
* Spearman rho of every predictor with the region distance and (from ``--arm-json``, the
  seed-averaged G of the committed run) with the normalised gain G, over the targets scored.

Writes one JSON (every number of the README section "Why the plain AE inverts").
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np
import torch

from aedist_ros.experiments.study import arm_a
from aedist_ros.experiments.study import stats as st
from aedist_ros.experiments.study.graph import run_graph, load_record, job_keys
from aedist_ros.experiments.study.region import region_distance

FORMAT = "aedist_ros.study.why_ae/1"
#: one-change variants of the metrics on the same data: (name, kind, config changes, tuples)
VARIANTS = (
    ("ae", "ae", {}, "sampled"),
    ("vae", "vae", {}, "sampled"),
    ("recurrent", "recurrent", {}, "sampled"),
    ("rbm", "rbm", {}, "sampled"),
    ("ae_latent4", "ae", {"latent": 4}, "sampled"),
    ("ae_epochs50", "ae", {"epochs": 50}, "sampled"),
    ("ae_applied_action", "ae", {}, "applied"),
    ("ae_no_action", "ae", {}, "no_action"),
    ("vae_beta0", "vae", {"beta": 0.0}, "sampled"),
)
BLOCKS = ("v", "a", "v_next")
#: a displacement within this relative tolerance of the bound counts as saturated (the
#: sampler's positions are float32, so s' - s of a clipped step is the bound +- ~1e-7)
SAT_TOL = 1e-4


def _tuples(tr: dict, how: str, max_action: float):
    """``transition_set`` of ``tr`` without positions, with the action block as recorded
    ('sampled'), replaced by the action the env applied ('applied': clipped to the bound) or
    by zeros ('no_action': a constant block is only centred, so it adds no error)."""
    tr = dict(tr)
    if how == "applied":
        tr["a"] = np.clip(tr["a"], -max_action, max_action)
    elif how == "no_action":
        tr["a"] = np.zeros_like(tr["a"])
    return arm_a.transition_set(tr, "t", False)


def tuple_stats(tr: dict, max_action: float) -> dict:
    """How often the sampled action exceeds the bound and the displacement saturates."""
    a = np.abs(np.asarray(tr["a"]))
    v2 = np.abs(np.asarray(tr["s_next"]) - np.asarray(tr["s"]))
    sat = v2 >= max_action * (1 - SAT_TOL)
    return {"n": int(a.shape[0]),
            "frac_action_clipped": float((a > max_action).mean()),
            "frac_displacement_saturated": float(sat.mean()),
            "frac_tuples_all_saturated": float(sat.all(axis=1).mean()),
            "mean_abs_action": float(a.mean()), "mean_abs_displacement": float(v2.mean())}


def _block_shares(per_dim) -> dict:
    pd = np.asarray(per_dim, dtype=np.float64)
    tot = float(pd.sum()) or 1.0
    return {b: float(pd[2 * i:2 * i + 2].sum() / tot) for i, b in enumerate(BLOCKS)}


def _saturation_split(metric, ts, tr: dict, max_action: float) -> dict:
    """Mean per-tuple error of a target's tuples by how many displacement coordinates are at
    the bound (``'0'``, ``'1'``, ``'2'``), with their counts."""
    per = metric.per_sample(ts)
    v2 = np.abs(np.asarray(tr["s_next"]) - np.asarray(tr["s"]))
    nsat = (v2 >= max_action * (1 - SAT_TOL)).sum(axis=1)
    return {str(k): {"error": float(per[nsat == k].mean()) if (nsat == k).any() else None,
                     "n": int((nsat == k).sum())} for k in range(v2.shape[1] + 1)}


def train_results(seeds, work: Path) -> dict:
    """The study's own ``train/seed{s}`` results (from ``work``'s cache, trained if missing)."""
    jobs = [j for j in arm_a.build_jobs("full") if j.name in {f"train/seed{s}" for s in seeds}]
    run_graph(jobs, work, executor="direct", progress=sys.stderr, label="why_ae")
    keys = job_keys(jobs)
    out = {}
    for j in jobs:
        rec = load_record(work, keys[j.name])
        if rec is None:
            raise SystemExit(f"why_ae: {j.name} did not finish; see the log above")
        out[j.name] = rec["result"] if "result" in rec else rec
    return out


def diagnose_seed(seed: int, train: dict, targets, indices, size: str = "full") -> dict:
    """Every number of one seed (see the module docstring), with arm A's ``size`` settings
    (source goals and trajectories, target trajectories, metric epochs)."""
    torch.set_num_threads(1)
    z = arm_a.SIZES[size]
    cfg = arm_a._config(train)
    meta = arm_a.policy_from_json(train["policy"])
    max_action = float(cfg.env_kwargs.get("max_action", 0.1))
    source = arm_a.source_transitions(meta, cfg, seed, z["source_tasks"], z["source_trajs"])
    oracles = {}
    for i in indices:
        _, oracles[i] = arm_a.oracle_rollouts(
            cfg, targets[i], int(z["trajs"]), arm_a.ORACLE_NOISE,
            arm_a.stream_seed(arm_a.STREAM["oracle"], seed, i))
    mseed = arm_a.stream_seed(arm_a.STREAM["metric"], seed) % (2 ** 31)
    from aedist_ros.metric import make_metric
    out = {"seed": seed, "policy_action_std": [float(v) for v in
                                               torch.exp(meta.log_std.detach()).tolist()],
           "max_action": max_action, "oracle_noise": arm_a.ORACLE_NOISE,
           "source": tuple_stats(source, max_action),
           "targets": {str(i): tuple_stats(oracles[i], max_action) for i in indices},
           "variants": {}}
    for name, kind, changes, how in VARIANTS:
        t0 = time.process_time()
        metric = make_metric(kind, **dict({"epochs": z["metric_epochs"]}, **changes,
                                          seed=mseed))
        metric.fit(_tuples(source, how, max_action))
        rows = {}
        for i in indices:
            ts = _tuples(oracles[i], how, max_action)
            res = metric.score(ts)
            row = {"value": res.value if res.ok else None,
                   "blocks": _block_shares(res.per_dim) if res.ok else None}
            if kind != "recurrent" and res.ok:   # per-tuple errors (recurrent: windows)
                row["by_saturation"] = _saturation_split(metric, ts, oracles[i], max_action)
            rows[str(i)] = row
        src_ts = _tuples(source, how, max_action)
        held = src_ts.subset(metric.val_rows_) if len(metric.val_rows_) else src_ts
        src_res = metric.score(held)
        out["variants"][name] = {"kind": kind, "changes": changes, "tuples": how,
                                 "epochs_run": len(metric.history),
                                 "source_heldout": src_res.value,
                                 "source_heldout_blocks": (_block_shares(src_res.per_dim)
                                                           if src_res.ok else None),
                                 "targets": rows, "cpu_s": time.process_time() - t0}
        if kind != "recurrent" and src_res.ok:
            out["variants"][name]["source_by_saturation"] = _saturation_split(
                metric, held, {k: np.asarray(v)[metric.val_rows_] for k, v in source.items()
                               if k in ("s", "s_next")} if len(metric.val_rows_) else source,
                max_action)
    return out


def correlations(per_seed: list, indices, dist, G) -> dict:
    """Spearman rho of each variant's seed-mean value with distance, with G and with the
    fraction of the target's saturated displacements; and of that fraction with both."""
    sat = np.array([[s["targets"][str(i)]["frac_displacement_saturated"] for i in indices]
                    for s in per_seed]).mean(axis=0)
    okg = np.isfinite(G)
    out = {"saturated_fraction": {"n": len(indices), "rho_distance": st.spearman(sat, dist),
                                  "rho_G": st.spearman(sat[okg], G[okg])}}
    for name, *_ in VARIANTS:
        vals = np.array([[np.nan if s["variants"][name]["targets"][str(i)]["value"] is None
                          else s["variants"][name]["targets"][str(i)]["value"] for i in indices]
                         for s in per_seed]).mean(axis=0)
        ok = np.isfinite(vals)
        d, g = dist[ok], G[ok]
        out[name] = {"n": int(ok.sum()),
                     "rho_distance": st.spearman(vals[ok], d) if ok.sum() >= 3 else None,
                     "rho_G": (st.spearman(vals[ok & okg], G[ok & okg])
                               if np.isfinite(g).sum() >= 3 else None),
                     "rho_saturated_fraction": st.spearman(vals[ok], sat[ok])}
    return out


def _mean_or_none(values):
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def summary(per_seed: list, indices, dist) -> dict:
    """Seed means the README quotes: the source's saturation and action std, the targets'
    saturated fraction inside and outside the region, each variant's block shares (mean over
    targets) and its per-tuple error by saturated coordinates on the held-out source."""
    sat = np.array([[s["targets"][str(i)]["frac_displacement_saturated"] for i in indices]
                    for s in per_seed]).mean(axis=0)
    act = np.array([[s["targets"][str(i)]["mean_abs_action"] for i in indices]
                    for s in per_seed]).mean(axis=0)
    out = {"policy_action_std": float(np.mean([s["policy_action_std"] for s in per_seed])),
           "source": {k: float(np.mean([s["source"][k] for s in per_seed]))
                      for k in per_seed[0]["source"]},
           "target_saturated_fraction": {
               "inside": float(sat[dist == 0].mean()) if (dist == 0).any() else None,
               "outside": float(sat[dist > 0].mean()) if (dist > 0).any() else None,
               "min": float(sat.min()), "max": float(sat.max())},
           "target_mean_abs_action": {"min": float(act.min()), "max": float(act.max())},
           "variants": {}}
    for name, kind, *_ in VARIANTS:
        rows = [s["variants"][name]["targets"][str(i)]["blocks"] for s in per_seed
                for i in indices if s["variants"][name]["targets"][str(i)]["blocks"]]
        v = {"target_block_shares": ({b: float(np.mean([r[b] for r in rows])) for b in BLOCKS}
                                     if rows else None),
             "source_heldout": _mean_or_none(
                 [s["variants"][name]["source_heldout"] for s in per_seed])}
        if kind != "recurrent":
            errs = {p: [s["variants"][name]["source_by_saturation"][p]["error"]
                        for s in per_seed if "source_by_saturation" in s["variants"][name]]
                    for p in "012"}
            v["source_error_by_saturated_coords"] = {p: _mean_or_none(es)
                                                     for p, es in errs.items()}
        out["variants"][name] = v
    return out


#: the handful of targets the README's table shows (4 inside, 5 outside at 0.6 .. 3.0)
SHOWN = (0, 1, 2, 3, 59, 69, 79, 89, 99)


def table(doc: dict) -> str:
    """A markdown table of the shown targets (seed-mean values of ``doc``)."""
    def mean(f):
        vals = [f(s) for s in doc["per_seed"]]
        return None if any(v is None for v in vals) else float(np.mean(vals))

    def fmt(v, nd=3):
        return "n/a" if v is None else f"{v:.{nd}f}"
    rows = ["| target | distance | G | v' coords at the bound | ae | ae error at 0 / 1 / 2 "
            "saturated coords (tuples) | vae | vae at 0 / 1 / 2 | rbm |",
            "|---|---|---|---|---|---|---|---|---|"]
    for i in SHOWN:
        if i not in doc["indices"]:
            continue
        j, k = doc["indices"].index(i), str(i)

        def val(name, part=None, what="error"):
            def f(s):
                r = s["variants"][name]["targets"][k]
                return r["value"] if part is None else r["by_saturation"][part][what]
            return mean(f)

        def split(name):
            return " / ".join(f"{fmt(val(name, p))}" for p in "012")
        counts = " / ".join(f"{fmt(val('ae', p, 'n'), 0)}" for p in "012")
        rows.append(
            f"| t{i:03d} | {doc['distance'][j]:.2f} | {fmt(doc['G_seed_mean'][j])} | "
            f"{fmt(mean(lambda s: s['targets'][k]['frac_displacement_saturated']), 2)} | "
            f"{fmt(val('ae'))} | {split('ae')} ({counts}) | {fmt(val('vae'))} | "
            f"{split('vae')} | {fmt(val('rbm'))} |")
    return "\n".join(rows)


def _rounded(obj, digits: int = 4):
    """``obj`` with every float rounded to ``digits`` significant digits (a smaller file)."""
    if isinstance(obj, float):
        return float(f"{obj:.{digits}g}") if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _rounded(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_rounded(v, digits) for v in obj]
    return obj


def main(argv=None) -> int:
    """Command-line entry (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="why_ae", description=__doc__.splitlines()[0])
    ap.add_argument("--work", required=True, help="the study's work dir (train job cache)")
    ap.add_argument("--out", required=True, help="JSON file to write")
    ap.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    ap.add_argument("--targets", default="all", help="'all' or comma-separated indices")
    ap.add_argument("--arm-json", default="results/study/arm_a/arm_a.json",
                    help="the committed arm A result (its seed-mean G per target)")
    args = ap.parse_args(argv)
    try:
        seeds = [int(x) for x in args.seeds.split(",")]
        targets = arm_a.make_targets(arm_a.SIZES["full"]["n_inside"],
                                     arm_a.SIZES["full"]["n_outside"])
        indices = (list(range(len(targets))) if args.targets == "all"
                   else [int(x) for x in args.targets.split(",")])
        if any(not 0 <= i < len(targets) for i in indices):
            raise ValueError(f"target indices must lie in 0..{len(targets) - 1}")
    except ValueError as exc:
        print(f"why_ae: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    if out.exists():
        try:
            if json.loads(out.read_text()).get("format") != FORMAT:
                raise ValueError
        except ValueError:
            print(f"why_ae: {out} exists and was not written by why_ae", file=sys.stderr)
            return 2
    arm = json.loads(Path(args.arm_json).read_text())
    G = np.array([np.nan if arm["stats"]["per_target"][i]["G"] is None
                  else arm["stats"]["per_target"][i]["G"] for i in indices])
    dist = np.array([region_distance(targets[i]) for i in indices])
    load0 = " ".join(f"{x:.2f}" for x in os.getloadavg())
    trains = train_results(seeds, Path(args.work).resolve())
    per_seed = [diagnose_seed(s, trains[f"train/seed{s}"], targets, indices) for s in seeds]
    doc = {"format": FORMAT,
           "command": "python -m aedist_ros.experiments.study.why_ae " + " ".join(
               a for a in (argv if argv is not None else sys.argv[1:])),
           "load": f"{load0} (start), "
                   + " ".join(f"{x:.2f}" for x in os.getloadavg()) + " (end)",
           "seeds": seeds, "indices": indices,
           "goals": [targets[i] for i in indices], "distance": dist.tolist(),
           "G_seed_mean": [None if not math.isfinite(x) else float(x) for x in G],
           "correlations": correlations(per_seed, indices, dist, G),
           "summary": summary(per_seed, indices, dist), "per_seed": per_seed}
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(_rounded(doc), separators=(",", ":")))
    tmp.replace(out)
    print(table(doc))
    c = doc["correlations"]
    for name in c:
        print(f"{name:18s} rho(dist) {c[name]['rho_distance']:+.3f}  rho(G) "
              f"{c[name]['rho_G']:+.3f}  rho(saturated) "
              f"{c[name].get('rho_saturated_fraction', 1.0):+.3f}  n {c[name]['n']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
