"""The parts beyond the paper: AEDist and its variants against transfer over many target tasks,
and the tensegrity incline study (transfer matrix against AEDist matrix, clusters).
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from aedist_ros.experiments.reproduce.presets import (TRANSFER_METRICS, _jsonable, _many_targets,
                                                      section_tasks)
from aedist_ros.experiments.reproduce.runstate import Run, _label, _obs_names, derive_seed, task_id
from aedist_ros.experiments.reproduce.statistics import (_correlations, _pooled, _seed_mean,
                                                         _transfer_columns, _verdict,
                                                         spearman_bootstrap)
from aedist_ros.experiments.reproduce.plots import plot_scatter
from aedist_ros.experiments.reproduce.parts import (_record_block, _target_sets, transfer_block,
                                                    transfer_reports, vanilla_scores)


def part_many_tasks(run: Run) -> dict:
    """Part 4a: distance metrics vs transfer metrics over many targets, several seeds."""
    cfg = run.cfg
    mt = cfg.many_tasks
    steps = mt.steps or cfg.transfer.steps
    trajs = mt.trajs_per_task or cfg.transfer.trajs_per_task
    groups = _many_targets(cfg)
    mconfs = {k: dict(v or {}) for k, v in mt.metric_configs.items()}
    out: dict = {"steps": steps, "trajs_per_task": trajs,
                 "metrics": list(mt.metrics), "transfer_metrics": list(TRANSFER_METRICS),
                 "expected_sign": dict(TRANSFER_METRICS), "bootstrap": mt.bootstrap,
                 "ci": mt.ci, "seeds": list(cfg.seeds), "groups": OrderedDict()}
    for gname, targets in groups.items():
        per_seed = []
        for si, seed in enumerate(cfg.seeds):
            meta = run.meta(gname, si)
            horizon = cfg.transfer.horizon or meta.config.horizon
            rec = run.bag(f"many_tasks_{gname}_s{seed}")
            rows_by_task: dict = {}
            blocks = {}
            fams = list(OrderedDict.fromkeys(t.family for t in targets))
            for fam in fams:
                ft = [t for t in targets if t.family == fam]
                run.log(f"{gname} seed {seed}: transfer curves on {len(ft)} {fam} task(s)")
                blocks[fam] = transfer_block(run, f"many_{gname}", seed, meta, fam, ft, steps,
                                             trajs, horizon)
                _record_block(rec, run, blocks[fam])
                for row in transfer_reports(run, blocks[fam]):
                    rows_by_task[row["task"]] = row
            obs_names = _obs_names(meta.config.family, meta.config.env_kwargs)
            d_sets = {}
            for fam in fams:
                ft = [t for t in targets if t.family == fam]
                d_sets.update(_target_sets(run, blocks[fam], ft, obs_names))
            run.log(f"{gname} seed {seed}: distances ({', '.join(mt.metrics)}) meta -> targets")
            dist = vanilla_scores(run, f"many_{gname}", seed, meta, targets, d_sets, mt.metrics,
                                  mconfs, rec)
            run.close_bag(rec, f"many_tasks/{gname}")
            distances = {k: list(r.values) for k, r in dist.items()}
            transfer = _transfer_columns([rows_by_task[t.name] for t in targets])
            corr = _correlations(distances, transfer, mt,
                                 derive_seed(seed, "boot", gname))
            per_seed.append({"seed": seed, "meta_policy": meta.source,
                             "distance": distances, "transfer": transfer,
                             "correlations": corr,
                             "rows": [{k: v for k, v in rows_by_task[t.name].items()
                                       if k not in ("report", "curve_with", "curve_without")}
                                      for t in targets]})
        mean = _seed_mean(per_seed, mt.metrics)
        mean["correlations"] = _correlations(mean["distance"], mean["transfer"], mt,
                                             derive_seed(cfg.seeds[0], "boot", gname, "mean"))
        across = {}
        for k in mt.metrics:
            across[k] = {}
            for m in TRANSFER_METRICS:
                rhos = [s["correlations"][k][m]["rho"] for s in per_seed
                        if s["correlations"][k][m]["rho"] is not None]
                across[k][m] = {"mean": float(np.mean(rhos)) if rhos else None,
                                "std": float(np.std(rhos)) if rhos else None, "n_seeds": len(rhos)}
        out["groups"][gname] = {"tasks": [t.name for t in targets],
                                "labels": [_label(t) for t in targets],
                                "per_seed": per_seed, "mean": mean, "rho_across_seeds": across}
    out["pooled"] = _pooled(out["groups"], mt, derive_seed(cfg.seeds[0], "boot", "pooled"))
    out["pooled_by_family"] = _pooled(out["groups"], mt,
                                      derive_seed(cfg.seeds[0], "boot", "pooled", "family"),
                                      by="family")
    if out["groups"]:
        out["figure"] = run.rel(plot_scatter(out["groups"], mt.metrics[0], "jumpstart",
                                             run.out / "many_tasks_scatter.png"))
    return out


def _incline_pair_returns(run: Run, rec: Any, tasks: Sequence[Any], experts: list, seed: int,
                          horizon: int) -> tuple:
    """Every expert_a fine-tuned on every incline b: (returns after 0 steps, after k), both
    (n, n); the fine-tuning rollouts go into ``rec``."""
    from aedist_ros.learn.adapt import adaptation_returns
    from aedist_ros.seeding import make_rng
    cfg, ic, n = run.cfg, run.cfg.incline_study, len(tasks)
    tap = run.tap("tensegrity_incline", run.library("tensegrity_incline").config,
                  ic.trajs_per_task, horizon)
    try:
        pair_tasks = [b for _a in tasks for b in tasks]
        pair_params = [experts[a][1] for a in range(n) for _b in range(n)]
        tap.inner.rng = make_rng(derive_seed(seed, "incline", "pairs"))
        tap.record(None if cfg.bags.learner_steps == "all" else [0, ic.eval_steps])
        run.log(f"seed {seed}: {n}x{n} expert transfers, {ic.eval_steps} VPG step(s) each")
        r, _sd, _st = adaptation_returns(experts[0][0], tap, pair_tasks, ic.eval_steps,
                                         cfg.transfer.step_sizes, params=pair_params)
        calls = tap.stop()
        dt = float(getattr(tap.inner.env, "dt", 0.05))
    finally:
        tap.inner.close()
    if rec is not None:
        rec.dt = dt
        ks = sorted({0, len(calls) - 1}) if cfg.bags.learner_steps != "all" else \
            range(len(calls))
        if cfg.bags.learner_steps != "none":
            for k in ks:
                for idx, e in enumerate(calls[k] or []):
                    a, b = divmod(idx, n)
                    rec.add(f"from_{task_id(tasks[a])}_to_{task_id(tasks[b])}_k{k}", e,
                            "meta" if k == 0 else "adapted")
    return r[0].reshape(n, n), r[-1].reshape(n, n)


def _incline_distances(run: Run, rec: Any, tasks: Sequence[Any], names: Sequence[str],
                       seed: int, horizon: int, mconf: Mapping[str, Any]) -> np.ndarray:
    """The distance matrix of one seed: a metric trained on expert_a's rollouts on a, scored
    on held-out expert_b rollouts on b (rollouts into ``rec``)."""
    from aedist_ros.experiments.sanity import cross_matrix
    from aedist_ros.learn.algorithm1 import episodes_to_transitions
    ic, lib = run.cfg.incline_study, run.library("tensegrity_incline")
    train_sets, eval_sets = OrderedDict(), OrderedDict()
    meta_names = {"obs_names": _obs_names("tensegrity_incline", lib.config.env_kwargs)}
    for t, name in zip(tasks, names):
        e_tr = lib.rollouts(t, ic.train_episodes, derive_seed(seed, "incline", "train",
                                                              t.name), horizon=horizon)
        e_ev = lib.rollouts(t, ic.eval_episodes, derive_seed(seed, "incline", "eval",
                                                             t.name), horizon=horizon)
        run.count(e_tr.num_steps + e_ev.num_steps)
        train_sets[name] = episodes_to_transitions(e_tr, name, meta_names)
        eval_sets[name] = episodes_to_transitions(e_ev, name, meta_names)
        if rec is not None:
            rec.add(task_id(t), e_tr, "expert")
            rec.add(task_id(t), e_ev, "expert")
    run.log(f"seed {seed}: {ic.metric} matrix (train on a, score held-out b)")
    _s, _t, dmat, _res, _fit = cross_matrix(train_sets, eval_sets, ic.metric, mconf,
                                            derive_seed(seed, "incline", "metric"))
    return dmat


def _incline_correlation(run: Run, dmat: np.ndarray, rel: np.ndarray, *labels: Any) -> dict:
    """Spearman rho of distance and relative return over the off-diagonal pairs."""
    mt = run.cfg.many_tasks
    off = ~np.eye(len(dmat), dtype=bool)
    corr = spearman_bootstrap(dmat[off].tolist(), rel[off].tolist(), mt.bootstrap,
                              derive_seed(*labels), mt.ci)
    corr["verdict"] = _verdict(corr, -1)
    return corr


def _incline_seed(run: Run, tasks: Sequence[Any], names: Sequence[str], experts: list,
                  seed: int, horizon: int, mconf: Mapping[str, Any]) -> dict:
    """One seed of the incline study: the transfer and distance matrices, correlations."""
    rec = run.bag(f"incline_study_s{seed}")
    raw0, rawk = _incline_pair_returns(run, rec, tasks, experts, seed, horizon)
    rel0 = raw0 - np.diag(raw0)[None, :]
    relk = rawk - np.diag(rawk)[None, :]
    dmat = _incline_distances(run, rec, tasks, names, seed, horizon, mconf)
    run.close_bag(rec, "incline_study", source=task_id(tasks[0]))
    return {"seed": seed, "return_0": raw0, "return_k": rawk,
            "relative_0": rel0, "relative_k": relk, "aedist": dmat,
            "correlation_k": _incline_correlation(run, dmat, relk, seed, "incline", "boot"),
            "correlation_0": _incline_correlation(run, dmat, rel0, seed, "incline", "boot0")}


def _incline_clusters(run: Run, mean_d: np.ndarray, mean_rel: np.ndarray,
                      names: Sequence[str]) -> tuple:
    """Clusters of both mean matrices and the study's figures: ``(clusters, figures)``."""
    from aedist_ros.metric.matrix import cluster_tasks, plot_dendrogram, plot_matrix
    ic = run.cfg.incline_study
    clusters, figs = {}, []
    if np.isfinite(mean_d).all():
        clusters["aedist"] = cluster_tasks(mean_d, names, n_clusters=ic.n_clusters)
        if len(names) >= 2:
            figs.append(run.rel(plot_dendrogram(mean_d, names,
                                                run.out / "incline_dendrogram.png",
                                                title="tensegrity inclines, AEDist (excess)")))
    # transfer "distance": how much worse a's expert does on b than b's own (>= 0 is worse)
    clusters["transfer"] = cluster_tasks(np.maximum(-mean_rel, 0.0), names,
                                         n_clusters=ic.n_clusters)
    clusters["same_partition"] = _same_partition(clusters.get("aedist"), clusters["transfer"])
    figs.append(run.rel(plot_matrix(mean_d, names, run.out / "incline_aedist_matrix.png",
                                    title=f"{ic.metric} distance (source a -> target b)")))
    figs.append(run.rel(plot_matrix(mean_rel, names, run.out / "incline_transfer_matrix.png",
                                    title=f"return on b of expert a after {ic.eval_steps} "
                                          "step(s), minus b's own", cmap="viridis_r")))
    return clusters, figs


def part_incline_study(run: Run) -> dict:
    """Part 4b: incline transfer matrix vs AEDist matrix, correlation and clusters."""
    cfg = run.cfg
    ic = cfg.incline_study
    fam = "tensegrity_incline"
    tasks = section_tasks(cfg, "incline_study")
    names = [f"{i:g}" for i in ic.inclines]
    horizon = ic.horizon or run.library(fam).config.horizon
    mconf = dict(ic.metric_config)
    if ic.metric == "ae" and not mconf:
        mconf = dict(cfg.aedist.algorithm1.get("metric_config") or {})
    experts = [run.expert_params(fam, t) for t in tasks]
    per_seed = [_incline_seed(run, tasks, names, experts, seed, horizon, mconf)
                for seed in cfg.seeds]
    mean_d = np.nanmean([s["aedist"] for s in per_seed], axis=0)
    mean_rel = np.mean([s["relative_k"] for s in per_seed], axis=0)
    mean_corr = _incline_correlation(run, mean_d, mean_rel, cfg.seeds[0], "incline", "boot",
                                     "mean")
    clusters, figs = _incline_clusters(run, mean_d, mean_rel, names)
    return {"inclines": list(ic.inclines), "eval_steps": ic.eval_steps,
            "n_clusters": ic.n_clusters,
            "trajs_per_task": ic.trajs_per_task, "horizon": horizon, "metric": ic.metric,
            "experts": run.expert_info(fam),
            "definition": "relative_k[a][b] = R_k(expert_a fine-tuned k steps on b) - "
                          "R_k(expert_b fine-tuned k steps on b); aedist[a][b] = AE trained "
                          "on expert_a rollouts on a, scored on held-out expert_b rollouts "
                          "on b; correlations over the off-diagonal pairs (expected sign: "
                          "negative)",
            "per_seed": _jsonable(per_seed), "mean_aedist": _jsonable(mean_d),
            "mean_relative_k": _jsonable(mean_rel), "mean_correlation": mean_corr,
            "clusters": clusters, "figures": figs}


def _same_partition(a: Optional[Mapping[str, int]], b: Mapping[str, int]) -> Optional[bool]:
    if a is None:
        return None
    keys = list(a)
    pa = {frozenset(k for k in keys if a[k] == c) for c in set(a.values())}
    pb = {frozenset(k for k in keys if b[k] == c) for c in set(b.values())}
    return pa == pb
