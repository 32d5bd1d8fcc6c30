"""The seed paper's parts: the transfer curves every part shares, parts 1-2 (Tables 1-4,
Figures 2-3) and part 3 (AEDist-guided MAML and mutual guidance, Figures 4-5).
"""
from __future__ import annotations

import math
from collections import OrderedDict
from contextlib import nullcontext
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

import numpy as np

from aedist_ros.experiments.reproduce.presets import (_jsonable, a1_config, guided_maml_config,
                                                      section_tasks)
from aedist_ros.experiments.reproduce.runstate import (MetaPolicy, Run, _LastRollouts, _label,
                                                       _obs_names, _same_params, _same_run_config,
                                                       derive_seed, guided_run_dir, run_tag,
                                                       task_id, train_meta)
from aedist_ros.experiments.reproduce.plots import plot_guided_curves, plot_transfer_curves
from aedist_ros.experiments.reproduce.report import SEED_TABLES

if TYPE_CHECKING:  # the bag writer is ROS-side; only its type is named here
    from aedist_ros.ros.episode_bag import BagRecorder


def transfer_block(run: Run, label: str, seed: int, meta: MetaPolicy, family: str,
                   tasks: Sequence[Any], steps: int, trajs: int, horizon: int,
                   with_oracle: bool = True) -> dict:
    """Learning curves of the meta-policy (with transfer), a random initialisation (without)
    and the experts (0 steps) on ``tasks`` of one family, with common random numbers.

    Returns ``{result: ProtocolResult, episodes: {method: [[EpisodeBatch per task] per
    step]}, dt}``; only the first and last steps' batches are kept unless the bags record
    every step (the others are None).
    """
    import torch
    from aedist_ros.learn.adapt import (MethodResult, ProtocolResult, adaptation_returns)
    from aedist_ros.learn.gait_policy import policy_from_spec
    from aedist_ros.seeding import make_rng
    tc = run.cfg.transfer
    tasks = list(tasks)
    tap = run.tap(family, meta.config, trajs, horizon)
    rollout_seed = derive_seed(seed, label, "rollout")
    init_seed = derive_seed(seed, label, "random_init")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(init_seed)
        rnd = policy_from_spec(meta.policy.spec()).to(meta.policy.dtype)
    keep = None if run.cfg.bags.learner_steps == "all" else [0, steps]
    methods: "OrderedDict[str, Any]" = OrderedDict()
    episodes: dict = {}
    try:
        for name, pol, src in (("maml", meta.policy, meta.source),
                               ("random", rnd, f"random init (torch seed {init_seed})")):
            tap.inner.rng = make_rng(rollout_seed)
            tap.record(keep)
            r, sd, st = adaptation_returns(pol, tap, tasks, steps, tc.step_sizes)
            episodes[name] = tap.stop()
            methods[name] = MethodResult(name, src, r, sd, st)
        if with_oracle:
            pols, params = zip(*[run.expert_params(family, t) for t in tasks])
            tap.inner.rng = make_rng(rollout_seed)
            tap.record()
            r, sd, st = adaptation_returns(pols[0], tap, tasks, 0, tc.step_sizes,
                                           params=list(params))
            episodes["oracle"] = tap.stop()
            lib = run.library(family)
            methods["oracle"] = MethodResult(
                "oracle", f"experts {run.rel(lib.root)}", r, sd, st,
                expert_tasks=[lib.resolve(t).name for t in tasks])
        dt = float(getattr(tap.inner.env, "dt", 0.05))
    finally:
        tap.inner.close()
    result = ProtocolResult(family=family, tasks=tasks, num_steps=steps,
                            trajs_per_task=trajs, horizon=horizon,
                            step_sizes=tuple(tc.step_sizes), seed=seed, methods=methods,
                            settings={"rollout_seed": rollout_seed, "random_init_seed": init_seed,
                                      "first_order_steps": True})
    return {"result": result, "episodes": episodes, "dt": dt}


def transfer_reports(run: Run, block: dict) -> list:
    """``compare`` of the with/without curves for every task of a transfer block, plus the
    seed's transfer loss (1-step and K-step) when the oracle row exists."""
    from aedist_ros.learn.transfer import compare
    res = block["result"]
    tc = run.cfg.transfer
    out = []
    for i, t in enumerate(res.tasks):
        cw = res.curve("maml", i)
        cwo = res.curve("random", i)
        k_end = tc.k_end if tc.k_end is None or tc.k_end <= len(cw) else len(cw)
        rep = compare(cw, cwo, k_end=k_end, ratio_rule=tc.ratio_rule)
        row = {"task": t.name, "task_id": task_id(t), "label": _label(t), "report": rep,
               "metrics": _jsonable(rep.to_dict()), "curve_with": cw.to_dict(),
               "curve_without": cwo.to_dict(), "expert_return": None, "transfer_loss_1": None,
               "transfer_loss_K": None}
        if "oracle" in res.methods:
            r_exp = float(res["oracle"].returns[0, i])
            m = res["maml"].returns[:, i]
            row["expert_return"] = r_exp
            row["transfer_loss_1"] = r_exp - float(m[min(1, len(m) - 1)])
            row["transfer_loss_K"] = r_exp - float(m[-1])
        out.append(row)
    return out


def _target_sets(run: Run, block: dict, tasks: Sequence[Any], obs_names: Sequence[str],
                 adapted_from: Optional[dict] = None) -> dict:
    """D_i per task name: the oracle's rollouts ('expert') or the meta-policy's after the K
    fine-tuning steps ('adapted', from ``adapted_from`` or ``block``)."""
    from aedist_ros.learn.algorithm1 import episodes_to_transitions
    meta = {"obs_names": list(obs_names)}
    if run.cfg.aedist.score_on == "expert":
        last = block["episodes"]["oracle"][-1]
    else:
        last = (adapted_from or block)["episodes"]["maml"][-1]
    return {t.name: episodes_to_transitions(e, t.name, meta) for t, e in zip(tasks, last)}


def _record_block(rec: Optional[BagRecorder], run: Run, block: dict) -> None:
    """Write a transfer block's rollouts (learner ends / all steps, expert D_i) to a bag."""
    if rec is None:
        return
    tasks = block["result"].tasks
    mode = run.cfg.bags.learner_steps
    for name, calls in block["episodes"].items():
        if name == "oracle":
            for t, e in zip(tasks, calls[0]):
                rec.add(task_id(t), e, "expert")
            continue
        if mode == "none":
            continue
        ks = range(len(calls)) if mode == "all" else sorted({0, len(calls) - 1})
        for k in ks:
            if calls[k] is None:
                continue
            tag = "random" if name == "random" else ("meta" if k == 0 else "adapted")
            for t, e in zip(tasks, calls[k]):
                rec.add(f"{name}_k{k}_{task_id(t)}", e, tag)


def vanilla_scores(run: Run, label: str, seed: int, meta: MetaPolicy,
                   targets: Sequence[Any], d_sets: Mapping[str, Any], kinds: Sequence[str],
                   metric_configs: Mapping[str, Any], rec: Optional[BagRecorder] = None
                   ) -> dict:
    """Section 2.4's distance from the meta-policy to every target, one metric kind at a time
    (:func:`vanilla_aedist`; every kind trains on the same D: same source tasks, same rollout
    stream). Returns ``{kind: VanillaAEDistResult}``."""
    from aedist_ros.learn.algorithm1 import vanilla_aedist
    from aedist_ros.metric import make_metric
    from aedist_ros.seeding import make_rng
    a1 = a1_config(run.cfg.aedist.algorithm1, {}, "vanilla", derive_seed(seed, label, "a1"))
    tap = run.tap(meta.config.family, meta.config, run.cfg.aedist.source_trajs_per_task,
                  meta.config.horizon)
    d_seed = derive_seed(seed, label, "D")
    out = {}
    try:
        for i, kind in enumerate(kinds):
            tap.inner.rng = make_rng(d_seed)
            if kind == "ae":
                metric = a1.build_metric()
            else:
                mc = dict(metric_configs.get(kind) or {})
                mc.setdefault("seed", int(a1.seed))
                metric = make_metric(kind, **mc)
            if i == 0:
                tap.record()
            res = vanilla_aedist(meta.policy, lambda t: d_sets[t.name], list(targets),
                                 config=a1, sampler=tap, metric=metric)
            if i == 0:
                calls = tap.stop()
                if rec is not None:
                    for e in (calls[0] if calls else []):
                        rec.add(f"meta_{task_id(e.task)}", e, "meta")
            out[kind] = res
    finally:
        tap.inner.close()
    return out


def _table(run: Run, rows: list, aedist: Sequence[Optional[float]]) -> dict:
    """Table 1/3 rows (sorted by AEDist, lower first) and the Table 2/4 pair comparison."""
    from aedist_ros.learn.transfer import compare_pair
    for row, v in zip(rows, aedist):
        row["aedist"] = v
    order = sorted(range(len(rows)), key=lambda i: (rows[i]["aedist"] is None,
                                                    rows[i]["aedist"] or 0.0))
    rows = [rows[i] for i in order]
    pair = None
    if len(rows) == 2:
        a, b = rows[0]["report"], rows[1]["report"]
        pair = {"a": rows[0]["task"], "b": rows[1]["task"],
                "shift": _jsonable(compare_pair(a, b, ratio_rule="shift").to_dict()),
                "raw": _jsonable(compare_pair(a, b, ratio_rule="raw").to_dict())}
    public = [{k: v for k, v in r.items() if k != "report"} for r in rows]
    return {"rows": public, "pair": pair}


def _guided_ae_scores(run: Run, out: dict, meta: MetaPolicy, tasks: Sequence[Any],
                      horizon: int, vblock: dict, rec: Optional[BagRecorder]) -> tuple:
    """Part 2's meta-policy (MAML with the guided_ae hooks) and its AE's scores on each D_i:
    ``(learning-curve block, AEDist per task)``; what it did goes into ``out``."""
    from aedist_ros.learn.algorithm1 import make_hooks
    cfg = run.cfg
    seed = cfg.seeds[0]
    a1 = a1_config(cfg.aedist.algorithm1, cfg.guided.algorithm1, "guided_ae",
                   derive_seed(seed, "guided_ae", "a1"))
    mcfg = guided_maml_config(cfg, seed)
    hooks = make_hooks(a1, expert_return=run.expert_return("ant_direction",
                                                           mcfg.horizon))
    last = _LastRollouts()
    run.log(f"training MAML with guided_ae hooks ({mcfg.num_iterations} iterations)")
    gmeta = train_meta(mcfg, guided_run_dir(run.work, "guided_ae", seed), run,
                       hooks + [last.hook], run_tag("guided_ae", a1.to_dict()), run.workers)
    run.__dict__.setdefault("_guided_runs", {})["guided_ae"] = gmeta
    same = _same_run_config(meta.config, mcfg) and \
        meta.config.num_iterations == mcfg.num_iterations and \
        _same_params(gmeta.policy, meta.policy)
    out["meta_policy"] = {"source": gmeta.source, "iterations": mcfg.num_iterations,
                          "identical_to_vanilla_meta_policy": same,
                          "training_env_steps": gmeta.env_steps,
                          "algorithm1": _jsonable(a1.to_dict())}
    if same:
        block = vblock
        out["notes"] = ["guided_ae leaves the meta-update untouched and its hook does not "
                        "touch the trainer's random streams, so with the same seed and "
                        "config its meta-policy is bitwise the vanilla one: the learning "
                        "curves are those of part 1; only the AE (and so AEDist) differs."]
    else:
        run.log("learning curves of the guided_ae meta-policy")
        block = transfer_block(run, "tables", seed, gmeta, "ant_direction", tasks,
                               cfg.transfer.steps, cfg.transfer.trajs_per_task, horizon)
    obs_names = _obs_names("ant_direction", meta.config.env_kwargs)
    d_sets = _target_sets(run, block, tasks, obs_names)
    ae = hooks[0].metric
    results = [ae.score(d_sets[t.name]) for t in tasks]
    aedist = [r.value if r.ok else None for r in results]
    out["aedist_details"] = {"tasks": [t.name for t in tasks],
                             "aedist": aedist, "results": [r.to_dict() for r in results]}
    hist = gmeta.history or []
    out["ae_training"] = [{"iteration": r.get("iteration"),
                           "a1_aedist_mean": r.get("a1_aedist_mean"),
                           "a1_t_mean": r.get("a1_t_mean"),
                           "a1_ae_train_loss": r.get("a1_ae_train_loss")} for r in hist]
    if rec is not None:
        for e in last.train:
            rec.add(f"guided_meta_{task_id(e.task)}", e, "meta")
        for e in last.valid:
            rec.add(f"guided_adapted_{task_id(e.task)}", e, "adapted")
    return block, aedist


def part_tables(run: Run, mode: str) -> dict:
    """Part 1 (mode 'vanilla') or part 2 (mode 'guided_ae') on ant_direction +1 / -1."""
    cfg = run.cfg
    seed = cfg.seeds[0]
    meta = run.meta("ant", 0)
    tasks = section_tasks(cfg, "tables")
    horizon = cfg.transfer.horizon or meta.config.horizon
    out: dict = {"seed": seed, "tasks": [t.name for t in tasks],
                 "experts": run.expert_info("ant_direction"),
                 "score_on": cfg.aedist.score_on, "steps": cfg.transfer.steps,
                 "trajs_per_task": cfg.transfer.trajs_per_task, "horizon": horizon}
    rec = run.bag(f"{mode}_s{seed}")
    base = run.__dict__.setdefault("_table_blocks", {})
    if "vanilla" not in base:
        run.log("learning curves with / without transfer (meta-policy vs random init)")
        # the vanilla part's job counts these curves when it runs too (a sequential run
        # computed them once, there)
        counted = mode == "vanilla" or not run.vanilla_elsewhere
        with (nullcontext() if counted else run.uncounted()):
            base["vanilla"] = transfer_block(run, "tables", seed, meta, "ant_direction", tasks,
                                             cfg.transfer.steps, cfg.transfer.trajs_per_task,
                                             horizon)
    vblock = base["vanilla"]
    if mode == "vanilla":
        out["meta_policy"] = {"source": meta.source, "iterations": meta.config.num_iterations,
                              "config": _jsonable(meta.config.to_dict()),
                              "training_env_steps": meta.env_steps}
        block = vblock
        obs_names = _obs_names("ant_direction", meta.config.env_kwargs)
        d_sets = _target_sets(run, block, tasks, obs_names)
        run.log("vanilla AEDist: AE on meta-policy rollouts D, scored on each D_i")
        res = vanilla_scores(run, "tables", seed, meta, tasks, d_sets, ["ae"], {}, rec)["ae"]
        aedist = res.values
        out["aedist_details"] = res.to_dict()
        out["n_source"] = res.n_source
    else:
        block, aedist = _guided_ae_scores(run, out, meta, tasks, horizon, vblock, rec)
    if rec is not None:
        _record_block(rec, run, block)
    out.update(_table(run, transfer_reports(run, block), aedist))
    run.close_bag(rec, mode)
    fig = run.out / ("fig2_vanilla_transfer.png" if mode == "vanilla"
                     else "fig3_guided_ae_transfer.png")
    title = ("Figure 2: transfer from the MAML meta-policy, vanilla AEDist" if mode == "vanilla"
             else "Figure 3: transfer from the MAML meta-policy, guided AEDist")
    out["figure"] = run.rel(plot_transfer_curves(out, fig, title))
    out["seed_comparison"] = seed_comparison(out, mode)
    return out


def seed_comparison(tab: Mapping[str, Any], mode: str) -> dict:
    """Our Table 1/2 (vanilla) or 3/4 (guided_ae) next to the seed's, with sign checks."""
    rows_key, pair_key = ("table1", "table2") if mode == "vanilla" else ("table3", "table4")
    seed_rows = SEED_TABLES[rows_key]["rows"]
    seed_pair = SEED_TABLES[pair_key]
    ours = []
    for r in tab["rows"]:
        m = r["metrics"]
        ours.append({"task": r["task"], "aedist": r["aedist"], "jumpstart": m["jumpstart"],
                     "asymptotic": m["asymptotic_performance"],
                     "total_reward": m["total_reward_with"],
                     "total_reward_difference": m["total_reward_difference"],
                     "transfer_ratio": m["transfer_ratio"]})
    checks = {}
    if len(ours) == 2:
        for key in ("jumpstart", "asymptotic", "total_reward"):
            s = seed_rows[0][key] > seed_rows[1][key]
            o = (ours[0][key] is not None and ours[1][key] is not None
                 and ours[0][key] > ours[1][key])
            checks[f"lower_aedist_task_has_higher_{key}"] = {
                "seed": s, "ours": bool(o), "agree": s == bool(o)}
    pair = tab.get("pair") or {}
    our_pair = None
    if pair:
        sh, raw = pair["shift"], pair["raw"]
        our_pair = {"jumpstart_delta": sh["jumpstart_delta"],
                    "asymptotic_delta": sh["asymptotic_delta"],
                    "total_reward_delta": sh["total_reward_delta"],
                    "transfer_ratio_shift": sh["transfer_ratio"],
                    "transfer_ratio_raw": raw["transfer_ratio"],
                    "ratio_note_raw": raw["ratio_note"]}
    return {"seed_rows_table": rows_key, "seed_pair_table": pair_key, "seed_rows": seed_rows,
            "seed_pair": seed_pair, "our_rows": ours, "our_pair": our_pair, "checks": checks}


_CURVE_KEYS = ("iteration", "env_steps", "pre_return", "post_return", "weight_mean",
               "a1_aedist_mean", "a1_t_mean", "wall_time")


def _rows(history: Optional[Sequence[Mapping[str, Any]]], n: int) -> list:
    return [{k: _jsonable(r.get(k)) for k in _CURVE_KEYS}
            for r in (history or []) if r.get("iteration", math.inf) < n]


def _curve_summary(rows: Sequence[Mapping[str, Any]]) -> dict:
    ys = [r["post_return"] for r in rows if r.get("post_return") is not None]
    if not ys:
        return {"n": 0}
    k = max(1, int(math.ceil(0.1 * len(ys))))
    x = np.arange(len(ys), dtype=float)
    area = float(np.sum(0.5 * (np.array(ys[1:]) + np.array(ys[:-1])) * np.diff(x))) \
        if len(ys) > 1 else float(ys[0])
    return {"n": len(ys), "first": float(ys[0]), "final_mean_last_10pct": float(np.mean(ys[-k:])),
            "best": float(np.max(ys)), "mean": float(np.mean(ys)), "area": area}


def part_guided_maml(run: Run) -> dict:
    """Part 3: vanilla vs aedist_guided_maml vs mutual, same config, seed and budget."""
    from aedist_ros.learn.algorithm1 import make_hooks
    cfg = run.cfg
    seed = cfg.seeds[0]
    meta = run.meta("ant", 0)
    mcfg = guided_maml_config(cfg, seed)
    n_it = mcfg.num_iterations
    runs: "OrderedDict[str, list]" = OrderedDict()
    sources = {}
    vanilla_rows = _rows(meta.history, n_it)
    if len(vanilla_rows) >= n_it and _same_run_config(meta.config, mcfg):
        runs["vanilla"] = vanilla_rows
        sources["vanilla"] = meta.source
    else:
        run.log(f"training a vanilla MAML baseline ({n_it} iterations)")
        vm = train_meta(mcfg, guided_run_dir(run.work, "vanilla", seed, n_it), run,
                        workers=run.workers)
        runs["vanilla"] = _rows(vm.history, n_it)
        sources["vanilla"] = vm.source
    rec = run.bag(f"guided_maml_s{seed}")
    a1s = {}
    for mode in ("aedist_guided_maml", "mutual"):
        a1 = a1_config(cfg.aedist.algorithm1, cfg.guided.algorithm1, mode,
                       derive_seed(seed, mode, "a1"))
        a1s[mode] = _jsonable(a1.to_dict())
        er = run.expert_return("ant_direction", mcfg.horizon) if a1.guides_ae else None
        hooks = make_hooks(a1, expert_return=er)
        last = _LastRollouts()
        run.log(f"training MAML with {mode} hooks ({n_it} iterations)")
        gm = train_meta(mcfg, guided_run_dir(run.work, mode, seed), run,
                        hooks + [last.hook], run_tag(mode, a1.to_dict()), run.workers)
        runs[mode] = _rows(gm.history, n_it)
        sources[mode] = gm.source
        if rec is not None:
            for e in last.train:
                rec.add(f"{mode}_meta_{task_id(e.task)}", e, "meta")
            for e in last.valid:
                rec.add(f"{mode}_adapted_{task_id(e.task)}", e, "adapted")
    run.close_bag(rec, "guided_maml")
    gae = run.__dict__.get("_guided_runs", {}).get("guided_ae")
    if gae is not None:
        runs["guided_ae"] = _rows(gae.history, n_it)
        sources["guided_ae"] = gae.source
    summary = {m: _curve_summary(r) for m, r in runs.items()}
    van = summary["vanilla"]
    deltas = {}
    for m in ("aedist_guided_maml", "mutual"):
        s = summary[m]
        if s.get("n") and van.get("n"):
            deltas[m] = {"final_minus_vanilla": s["final_mean_last_10pct"]
                         - van["final_mean_last_10pct"],
                         "area_minus_vanilla": s["area"] - van["area"],
                         "below_vanilla_at_end": s["final_mean_last_10pct"]
                         < van["final_mean_last_10pct"]}
    f4 = plot_guided_curves(runs, ["vanilla", "aedist_guided_maml"],
                            run.out / "fig4_aedist_guided_maml.png",
                            "Figure 4: vanilla MAML vs AEDist-guided MAML")
    f5 = plot_guided_curves(runs, ["vanilla", "mutual"], run.out / "fig5_mutual.png",
                            "Figure 5: vanilla MAML vs mutual guidance")
    return {"seed": seed, "iterations": n_it, "config": _jsonable(mcfg.to_dict()),
            "algorithm1": a1s, "sources": sources, "curves": runs, "summary": summary,
            "deltas": deltas, "figures": [run.rel(f4), run.rel(f5)],
            "seed_claim": "AEDist-guided MAML and mutual guidance give lower one-shot returns "
                          "than vanilla MAML (Figures 4-5)",
            "curve_definition": "mean over the meta-batch of the 1-step post-adaptation "
                                "return of each meta-iteration (curve.json post_return); the "
                                "seed plots one subtask"}
