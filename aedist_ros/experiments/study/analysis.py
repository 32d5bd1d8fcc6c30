"""Arm A's statistics from its job results (the ``stats`` job) and its markdown report.

Outcome per target and seed: ``Rn = (R - R_random) / (R_ref - R_random)`` and the normalised
total-reward gain ``G = mean_{k=0..K} [Rn_with(k) - Rn_without(k)]``; point estimates use the
seed-averaged G, AEDist and baselines (``docs/study_design.md``). Baselines: the goal's
distance from the meta-training region and the meta-policy's normalised zero-shot (step-0)
return from the very rollouts the expert-free AEDist is scored on.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import numpy as np

from aedist_ros.experiments.study import stats as st

#: variants scored by every metric job
VARIANTS = ("expert_free", "oracle", "positions", "oracle_positions", "adapted1")
#: the primary endpoint's predictor: the seed's definition, by docs/study_design.md's amendment
#: of 2026-12-16 15:20 UTC (the expert-free AEDist is blind by construction on reward-only
#: families); the decision, gate and positive control are read on it
PRIMARY = "oracle"
VARIANT_LABELS = {
    "expert_free": "expert-free, no positions",
    "oracle": "seed's definition: target expert (oracle) rollouts, no positions (primary)",
    "positions": "expert-free, with absolute x, y",
    "oracle_positions": "oracle rollouts, with absolute x, y",
    "adapted1": "after one adaptation step on the target, no positions (amendment)",
}
#: exclusion rule of the design: R_ref - R_random below this fraction of the arm's median
EXCLUDE_FRACTION = 0.05


def _mean_ci(x: np.ndarray, n_boot: int, seed: int) -> dict:
    x = np.asarray(x, dtype=np.float64)
    if x.size == 0:
        return {"mean": None, "ci95": None, "n": 0}
    rng = np.random.default_rng(seed)
    boot = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(1)
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"mean": float(x.mean()), "ci95": [float(lo), float(hi)], "n": int(x.size)}


def analyse_arm_a(inputs: Mapping[str, Any], deps: Mapping[str, Any]) -> dict:
    """Every number of arm A's report from the finetune and metric job results in ``deps``."""
    from aedist_ros.experiments.study.region import region_distance
    return analyse_task_list(inputs, deps, [region_distance(t) for t in inputs["targets"]])


def analyse_task_list(inputs: Mapping[str, Any], deps: Mapping[str, Any], distance,
                      target_key: str = "goal") -> dict:
    """The statistics of an arm whose targets are a task list (arms A and B): the finetune
    and metric job results in ``deps``; ``distance``: each target's distance from the
    meta-training region (the distance baseline; 0 inside); ``target_key``: the name of a
    target's parameter in the per-target rows."""
    targets = inputs["targets"]
    seeds = list(inputs["seeds"])
    kinds = list(inputs["kinds"])
    n_boot, n_perm = int(inputs["n_boot"]), int(inputs["n_perm"])
    nt, ns = len(targets), len(seeds)
    g = np.full((ns, nt), np.nan)
    z0 = np.full((ns, nt), np.nan)
    span = np.full((ns, nt), np.nan)
    jump = np.full((ns, nt), np.nan)
    asym = np.full((ns, nt), np.nan)
    missing = []
    for si, s in enumerate(seeds):
        got = {}
        for c in range(int(math.ceil(nt / int(inputs["chunk_size"])))):
            r = deps.get(f"finetune/seed{s}/c{c:02d}")
            if r is None:
                missing.append(f"finetune/seed{s}/c{c:02d}")
                continue
            got.update({t["index"]: t for t in r["targets"]})
        for i in range(nt):
            r = got.get(i)
            if r is None:
                continue
            d = r["R_ref"] - r["R_random"]
            span[si, i] = d
            if d <= 0:
                continue
            rw = (np.asarray(r["with"]) - r["R_random"]) / d
            ro = (np.asarray(r["without"]) - r["R_random"]) / d
            g[si, i] = float(np.mean(rw - ro))
            z0[si, i] = float(rw[0])
            jump[si, i] = float(rw[0] - ro[0])
            asym[si, i] = float(rw[-1] - ro[-1])
    values = {k: {v: np.full((ns, nt), np.nan) for v in VARIANTS} for k in kinds}
    for si, s in enumerate(seeds):
        for k in kinds:
            r = deps.get(f"metric/seed{s}/{k}")
            if r is None:
                missing.append(f"metric/seed{s}/{k}")
                continue
            for v in VARIANTS:
                values[k][v][si] = [np.nan if x is None else x for x in r["values"][v]]
    # exclusions (fixed by the design) on the seed-mean normalisation span
    mean_span = np.nanmean(span, axis=0) if np.isfinite(span).any() else np.full(nt, np.nan)
    med = float(np.nanmedian(mean_span)) if np.isfinite(mean_span).any() else float("nan")
    excluded = [i for i in range(nt)
                if not (math.isfinite(mean_span[i]) and mean_span[i] >= EXCLUDE_FRACTION * med)]
    dist = np.asarray(distance, dtype=np.float64)

    def seed_mean(a):
        with np.errstate(all="ignore"):
            return np.nanmean(a, axis=0) if a.size else a
    G, Z = seed_mean(g), seed_mean(z0)
    base_ok = np.isfinite(G) & np.isfinite(Z)
    base_ok[excluded] = False
    out: dict = {"n_targets": nt, "seeds": seeds, "excluded": [
        {"target": i, target_key: targets[i],
         "span": None if not math.isfinite(mean_span[i]) else float(mean_span[i])}
        for i in excluded], "missing_jobs": sorted(missing), "median_span": med}
    out["outcome"] = {
        "G": _mean_ci(G[base_ok], n_boot, 1),
        "G_inside": _mean_ci(G[base_ok & (dist == 0)], n_boot, 2),
        "G_outside": _mean_ci(G[base_ok & (dist > 0)], n_boot, 3),
        "jumpstart": _mean_ci(seed_mean(jump)[base_ok], n_boot, 4),
        "asymptotic": _mean_ci(seed_mean(asym)[base_ok], n_boot, 5),
        "zero_shot": _mean_ci(Z[base_ok], n_boot, 6)}
    out["premise"] = {"rho_distance_G": st.spearman(dist[base_ok], G[base_ok])
                      if base_ok.sum() >= 3 else None}
    out["per_target"] = [
        {target_key: targets[i], "distance": float(dist[i]),
         "G": None if not math.isfinite(G[i]) else float(G[i]),
         "zero_shot": None if not math.isfinite(Z[i]) else float(Z[i]),
         "aedist": {k: _fin(seed_mean(values[k][PRIMARY])[i]) for k in kinds}}
        for i in range(nt)]
    results: dict = {}
    for v in VARIANTS:
        per_kind: dict = {}
        for k in kinds:
            x = seed_mean(values[k][v])
            ok = base_ok & np.isfinite(x)
            if ok.sum() < 5 or np.nanstd(x[ok]) == 0:
                per_kind[k] = None
                continue
            res = st.evaluate_predictor(x[ok], G[ok], {"distance": dist[ok], "zero_shot": Z[ok]},
                                        n_boot=n_boot, n_perm=n_perm, seed=0)
            res["n_used"] = int(ok.sum())
            per_seed = []
            for si in range(ns):
                xs, gs = values[k][v][si], g[si]
                oks = ok & np.isfinite(xs) & np.isfinite(gs)
                if oks.sum() >= 3 and np.std(xs[oks]) > 0:
                    per_seed.append(st.spearman(xs[oks], gs[oks]))
            add_per_seed(res, per_seed)
            per_kind[k] = res
        results[v] = variant_entry(VARIANT_LABELS[v], per_kind, v == PRIMARY)
    out["variants"] = results
    dec = results[PRIMARY]["decision"]
    gate = dec.get("ae", {}).get("verdict") in (st.PREDICTS, st.ADDS_NOTHING)
    out["gate"] = {"ae_verdict": dec.get("ae", {}).get("verdict"), "passes": bool(gate)}
    out["positive_control"] = {
        k: bool(results[PRIMARY]["per_kind"].get(k) is not None
                and results[PRIMARY]["per_kind"][k]["rho"] < 0
                and dec[k]["p_holm"] is not None and dec[k]["p_holm"] < st.ALPHA)
        for k in kinds}
    return out


def add_per_seed(res: dict, per_seed: list) -> None:
    """The per-seed rhos of one predictor, their mean and std, into its result ``res``."""
    res["per_seed_rho"] = per_seed
    res["per_seed_mean"] = float(np.mean(per_seed)) if per_seed else None
    res["per_seed_std"] = float(np.std(per_seed)) if per_seed else None


def variant_entry(label: str, per_kind: dict, primary: bool) -> dict:
    """One variant's section of an arm's stats: its label, per-kind results and, for the
    primary predictor only, the decision (Holm over the kinds, the decision rule)."""
    entry = {"label": label, "per_kind": per_kind}
    if primary:
        entry["decision"] = st.decide_arm(per_kind)
    return entry


def _yes_no(v: bool, a: Mapping[str, Any], kind: str) -> str:
    if a["variants"][PRIMARY]["per_kind"].get(kind) is None:
        return ": missing"
    return ": yes" if v else ": no"


def _fin(v) -> Optional[float]:
    return float(v) if v is not None and math.isfinite(v) else None


def _f(v, nd: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float) and not math.isfinite(v):
        return "n/a"
    return f"{v:.{nd}f}"


def _p(v) -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return f"{v:.4f}" if v >= 1e-4 else f"{v:.1e}"


def markdown(doc: Mapping[str, Any], title: str = "Arm A (positive control, point_goal)",
             region: str = "the region") -> str:
    """The generated report of arm A (or, with its ``title`` and ``region`` words, arm B) from
    :func:`aedist_ros.experiments.study.cli`'s JSON."""
    a = doc["stats"]
    arm = doc.get("arm", "a")
    lines = [f"# {title}: generated report", "",
             f"Generated by `{doc['command']}` from `arm_{arm}.json` (this directory). Design: "
             f"`docs/study_design.md` at commit `{doc.get('design_commit') or 'unknown'}`. "
             f"Size `{doc['size']}`: {a['n_targets']} targets, seeds {a['seeds']}.", ""]
    if doc.get("not_run"):
        lines += [f"**Partial report** (`--report-now`): {len(doc['not_run'])} jobs had not "
                  "run when it was made; every number below uses only the finished jobs.", ""]
    if a.get("missing_jobs") or doc["graph"].get("failed"):
        lines += ["**Missing** (failed, skipped or not run; their numbers are absent): "
                  + ", ".join(a.get("missing_jobs", [])), ""]
        for n, f in doc["graph"].get("failed", {}).items():
            lines.append(f"* `{n}` failed after {f['attempts']} attempts: {f['error']}")
        lines.append("")
    pc = a["positive_control"]
    passed = all(pc.values())
    if arm == "a":
        lines += ["## Verdict", "",
                  f"Positive control (expected negative sign, Holm-adjusted p < 0.05 on every "
                  f"metric kind, primary predictor): "
                  f"**{'passes' if passed else 'does not pass'}** "
                  f"({', '.join(k + _yes_no(v, a, k) for k, v in pc.items())}). "
                  f"Gate of the design (ae is 'predicts' or 'predicts, but adds nothing'): "
                  f"**{'passes' if a['gate']['passes'] else 'fails'}** "
                  f"(ae: {a['gate']['ae_verdict']}).", ""]
    else:
        dec = a["variants"][PRIMARY]["decision"]
        lines += ["## Verdict", "", "The decision rule on the primary predictor, per kind: "
                  + "; ".join(f"{k}: **{d['verdict']}**" for k, d in dec.items())
                  + " (arm A's gate applies to ae: see results/REPORT.md).", ""]
    o = a["outcome"]
    lines += ["## Outcome (normalised total-reward gain G, mean over targets, 95 % bootstrap)", "",
              "| set | mean G | 95 % interval | n |", "|---|---|---|---|"]
    for key, lab in (("G", "all"), ("G_inside", f"inside {region}"),
                     ("G_outside", f"outside {region}"), ("jumpstart", "jumpstart"),
                     ("asymptotic", "asymptotic (k = K)"),
                     ("zero_shot", "zero-shot normalised return")):
        m = o[key]
        ci = m["ci95"] or [None, None]
        lines.append(f"| {lab} | {_f(m['mean'])} | [{_f(ci[0])}, {_f(ci[1])}] | {m['n']} |")
    lines += ["", f"Premise (transfer degrades with distance): Spearman(distance, G) = "
              f"{_f(a['premise']['rho_distance_G'])}.", ""]
    if a["excluded"]:
        lines += [f"Excluded by the design's rule (R_ref - R_random below 5 % of the median "
                  f"{_f(a['median_span'], 2)}): " + ", ".join(
                      f"t{e['target']:03d}" for e in a["excluded"]), ""]
    for v, entry in sorted(a["variants"].items(), key=lambda kv: kv[0] != PRIMARY):
        primary = v == PRIMARY
        lines += [f"## {'Primary endpoint' if primary else 'Variant'}: {entry['label']}", "",
                  "| kind | rho | 95 % interval | half-width | 90 % interval | p (perm) | "
                  + ("p (Holm) | verdict | " if primary else "")
                  + "partial rho (distance) p | partial rho (zero-shot) p | delta R^2 p | "
                  "per-seed rho mean +- std |",
                  "|---|---|---|---|---|---|" + ("---|---|" if primary else "")
                  + "---|---|---|---|"]
        for k, r in entry["per_kind"].items():
            if r is None:
                lines.append(f"| {k} | missing or constant | | | | |"
                             + (" | |" if primary else "") + " | | | |")
                continue
            pd, pz = r["partial"]["distance"], r["partial"]["zero_shot"]
            ir = r["incremental_r2"]
            row = (f"| {k} | {_f(r['rho'])} | [{_f(r['ci95'][0])}, {_f(r['ci95'][1])}] | "
                   f"{_f(r['half_width95'])} | [{_f(r['ci90'][0])}, {_f(r['ci90'][1])}] | "
                   f"{_p(r['p'])} | ")
            if primary:
                d = entry["decision"][k]
                row += f"{_p(d['p_holm'])} | {d['verdict']} | "
            row += (f"{_f(pd['rho'])} ({_p(pd['p'])}) | {_f(pz['rho'])} ({_p(pz['p'])}) | "
                    f"{_f(ir['delta_r2'])} ({_p(ir['p'])}) | "
                    f"{_f(r['per_seed_mean'])} +- {_f(r['per_seed_std'])} |")
            lines.append(row)
        first = next((r for r in entry["per_kind"].values() if r is not None), None)
        if primary and first is not None:
            b = first["baselines"]
            lines += ["", "Baselines alone: " + "; ".join(
                f"{n}: rho {_f(x['rho'])} (p {_p(x['p'])})" for n, x in b.items())
                + f"; better baseline: {first['better_baseline']}."]
        lines.append("")
    ov = doc.get("overhead")
    if ov:
        lines += ["## Ray's cost (same jobs called directly vs through Ray)", "",
                  f"Jobs: {ov['jobs']}. Load average during the measurement: {ov['load']}.", "",
                  "| executor | CPUs | wall s | start-up s | job s (sum) | CPU utilisation |",
                  "|---|---|---|---|---|---|"]
        for r in ov["runs"]:
            lines.append(f"| {r['executor']} | {r['num_cpus']:g} | {_f(r['wall_s'], 1)} | "
                         f"{_f(r['startup_s'], 1)} | {_f(r['job_seconds'], 1)} | "
                         f"{_f(r['cpu_utilisation'], 2)} |")
        lines += ["", f"Ray's cost at equal parallelism (1 CPU): "
                  f"{_f(ov.get('ray_cost_fraction'), 3)} of the Ray run's wall time.", ""]
    lines += ["## The runs (this command's, and earlier ones into the same directory)", "",
              "| executor | CPUs | jobs computed | cached | failed | wall s | start-up s | "
              "job s (sum) | CPU utilisation | ideal wall s | Ray + load cost | load average |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc.get("runs") or [doc["graph"]]:
        lines.append(
            f"| {r['executor']} | {r['num_cpus']:g} | {len(r.get('computed', []))} | "
            f"{r['cached']} | {len(r['failed'])} | {_f(r['wall_s'], 1)} | "
            f"{_f(r['startup_s'], 1)} | {_f(r['job_seconds'], 1)} | "
            f"{_f(r['cpu_utilisation'], 2)} | {_f(r.get('ideal_wall_s'), 1)} | "
            f"{_f(r.get('scheduler_cost_fraction'), 3)} | {r.get('load')} |")
    lines += ["", "CPU utilisation: CPU seconds of the jobs (measured in the workers) over wall "
              "time x CPUs. Ideal wall: the same jobs with their measured durations on an "
              "ideal scheduler (greedy list scheduling, no start-up, no transfers); the cost "
              "column is (wall - ideal) / wall: Ray's start-up, scheduling and result "
              "transfers, plus any wait on the machine's other load.", ""]
    return "\n".join(lines)
