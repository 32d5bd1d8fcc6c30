"""``reproduce`` as a job graph (:mod:`aedist_ros.experiments.study.graph`): every training and
every part is a :class:`~aedist_ros.experiments.study.graph.Job` with its dependencies and its
CPUs declared, run in this process or on Ray.

Jobs (:func:`build_jobs`)
    ``meta/<group>/s<seed>``: the vanilla MAML meta-policy of ``group`` ('ant', 'tensegrity')
    for a study seed without a checkpoint, trained (or continued) in
    :func:`~.runstate.meta_run_dir`, the one place run directories are named.
    ``expert/<family>/<task>``: one per-task expert (the one serving the targets listed in
    its inputs), trained into the expert cache, and the targets' ``R_expert`` measured.
    ``part/<part>``: one part of the report (:data:`~.presets.PARTS`), after the trainings it
    uses; it loads them (never trains them again) and returns its report section with its
    budget, bags, notes and the experts it used. ``part/guided_maml`` also waits for
    ``part/guided_ae`` (optionally: a failed guided_ae only takes its curve out of Figure 4).

Budget and experts as one process would write them
    A training's environment steps are counted in the first part, in PARTS order, that uses
    it (``owns``; for experts: the experts the earlier parts use are marked as used there,
    ``prior``), and a part that needs another part's work recomputes it uncounted (guided_ae
    recomputes vanilla's transfer curves), so report.json is the one a sequential run wrote.

Each job declares 1 CPU and runs its samplers with 1 worker where the preset leaves
``num_workers`` open (results do not depend on it). Keys hash the job's inputs (the
configuration it uses, checkpoints and their digests, what it counts), not paths: output
paths reach the jobs through the run's context (``out``, ``work``, ``cwd``, ``progress``).
"""
from __future__ import annotations

import os
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from aedist_ros.experiments.study.graph import Job
from aedist_ros.experiments.reproduce.presets import (PARTS, ReproduceConfig, _jsonable,
                                                      _many_targets, a1_config, section_tasks)

HERE = "aedist_ros.experiments.reproduce.jobs"
#: version of what the jobs compute (part of every key): bump when a job's results change
VERSION = 1
#: the parts on the Ant meta-policy of the first seed and the ant_direction experts
TABLE_PARTS = ("vanilla", "guided_ae", "guided_maml")


def meta_job_name(group: str, seed: int) -> str:
    """Name of the job training the ``group`` meta-policy of study seed ``seed``."""
    return f"meta/{group}/s{int(seed)}"


def part_job_name(part: str) -> str:
    """Name of the job of one report part."""
    return f"part/{part}"


# -- what each part uses ---------------------------------------------------------------------
def meta_needs(cfg: ReproduceConfig, part: str, n_ckpts: Mapping[str, int]) -> list:
    """(group, seed index) of every meta-policy ``part`` trains here (no checkpoint given)."""
    if part in TABLE_PARTS:
        need = [("ant", 0)]
    elif part == "many_tasks":
        need = [(g, i) for g in _many_targets(cfg) for i in range(len(cfg.seeds))]
    else:
        need = []
    return [(g, i) for g, i in need if i >= n_ckpts.get(g, 0)]


def expert_targets(cfg: ReproduceConfig, part: str) -> list:
    """The target tasks whose experts ``part`` uses (R_expert, oracle rollouts, D_i)."""
    if part in ("vanilla", "guided_ae"):
        return section_tasks(cfg, "tables")
    if part == "guided_maml":
        guides = any(a1_config(cfg.aedist.algorithm1, cfg.guided.algorithm1, m, 0).guides_ae
                     for m in ("aedist_guided_maml", "mutual"))
        return section_tasks(cfg, "tables") if guides else []
    return section_tasks(cfg, part)


def _expert_jobs(cfg: ReproduceConfig, parts: Sequence[str], cache: str) -> tuple:
    """The expert jobs of ``parts`` and, per part, the names of those it uses."""
    from aedist_ros.experiments.reproduce.runstate import with_workers
    from aedist_ros.learn.experts import ExpertLibrary
    from aedist_ros.sim.families import task_id
    libs: dict = {}
    jobs: "OrderedDict[str, dict]" = OrderedDict()
    uses: dict = {}
    try:
        for part in parts:
            uses[part] = []
            for t in expert_targets(cfg, part):
                if t.family not in libs:
                    ecfg = with_workers(cfg.experts.expert_config(t.family), 1)
                    libs[t.family] = ExpertLibrary(t.family, cache, ecfg, train_missing=False)
                target = libs[t.family].resolve(t)
                name = f"expert/{t.family}/{task_id(target)}"
                doc = jobs.setdefault(name, {
                    "version": VERSION, "family": t.family, "cache": cache,
                    "config": _jsonable(cfg.experts.expert_config(t.family).to_dict()),
                    "expert": target.to_dict(), "targets": []})
                if t.to_dict() not in doc["targets"]:
                    doc["targets"].append(t.to_dict())
                if name not in uses[part]:
                    uses[part].append(name)
    finally:
        for lib in libs.values():
            lib.close()
    return [Job(n, f"{HERE}:expert_job", doc) for n, doc in jobs.items()], uses


def build_jobs(cfg: ReproduceConfig, parts: Sequence[str], checkpoints: Sequence[str] = (),
               tensegrity_checkpoints: Sequence[str] = (), experts_dir: Optional[str] = None,
               work: Any = "work", prior_used: Optional[Mapping[str, Any]] = None,
               digests: Optional[Mapping[str, Any]] = None) -> list:
    """The job graph of the ``parts`` to run now (in PARTS order). ``prior_used``: the
    experts the parts kept from an earlier run used (``--resume``)."""
    parts = [p for p in PARTS if p in parts]
    n_ckpts = {"ant": len(checkpoints), "tensegrity": len(tensegrity_checkpoints)}
    cache = str(experts_dir or cfg.experts.cache or Path(work) / "experts")
    jobs = []
    owner: dict = {}
    for part in parts:
        for gi in meta_needs(cfg, part, n_ckpts):
            owner.setdefault(gi, part)
    for (group, i) in owner:
        seed = cfg.seeds[i]
        section = getattr(cfg, group)
        mcfg = section.maml_config(seed, group)
        jobs.append(Job(meta_job_name(group, seed), f"{HERE}:meta_job",
                        {"version": VERSION, "group": group, "seed_index": i, "seed": seed,
                         "maml": _jsonable(mcfg.to_dict())}))
    expert_jobs, uses = _expert_jobs(cfg, parts, cache)
    jobs += expert_jobs
    jobs_by_name = {j.name: j for j in expert_jobs}
    conf = {k: v for k, v in _jsonable(cfg.to_dict()).items() if k != "parts"}
    earlier: list = []
    for part in parts:
        metas = [[g, i, meta_job_name(g, cfg.seeds[i])]
                 for g, i in meta_needs(cfg, part, n_ckpts)]
        fams = {jobs_by_name[n].inputs["family"] for n in uses[part]}
        prior = [n for n in earlier if jobs_by_name[n].inputs["family"] in fams]
        deps = [m[2] for m in metas] + list(dict.fromkeys(uses[part] + prior))
        optional = []
        if part == "guided_maml" and "guided_ae" in parts:
            deps.append(part_job_name("guided_ae"))
            optional.append(part_job_name("guided_ae"))
        inputs = {"version": VERSION, "part": part, "config": conf,
                  "checkpoints": list(checkpoints),
                  "tensegrity_checkpoints": list(tensegrity_checkpoints),
                  "checkpoint_digests": _jsonable(dict(digests or {})), "experts_dir": cache,
                  "metas": metas, "owns": [[g, i] for (g, i), p in owner.items() if p == part],
                  "experts": uses[part], "prior": prior,
                  "prior_used": _jsonable(dict(prior_used or {})),
                  "vanilla_elsewhere": part == "guided_ae" and "vanilla" in parts}
        jobs.append(Job(part_job_name(part), f"{HERE}:part_job", inputs, tuple(deps),
                        optional=tuple(optional)))
        earlier += [n for n in uses[part] if n not in earlier]
    return jobs


# -- the job functions -------------------------------------------------------------------------
def _enter(ctx: Any) -> None:
    """A job's process settings: the driver's working directory (paths are as given)."""
    cwd = ctx.extra.get("cwd")
    if cwd and os.path.isdir(cwd):
        os.chdir(cwd)
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def meta_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx: Any) -> dict:
    """Train (or continue, or only load) one vanilla meta-policy into its run directory."""
    import torch
    from aedist_ros.experiments.reproduce.runstate import meta_run_dir, train_meta
    from aedist_ros.learn.config import MAMLConfig
    _enter(ctx)
    cfg = MAMLConfig.from_dict(inputs["maml"])
    torch.set_num_threads(cfg.torch_threads)
    work = ctx.extra.get("work") or str(ctx.workdir)
    run_dir = meta_run_dir(work, inputs["group"], inputs["seed"])
    mp = train_meta(cfg, run_dir, workers=max(1, int(ctx.num_cpus)))
    return {"group": inputs["group"], "seed_index": inputs["seed_index"],
            "env_steps": int(mp.env_steps), "resumed_at": mp.resumed_at,
            "iterations": cfg.num_iterations}


def expert_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx: Any) -> dict:
    """Train (or find cached) one expert and measure R_expert on the targets it serves."""
    from aedist_ros.experiments.reproduce.runstate import with_workers
    from aedist_ros.learn.experts import ExpertConfig, ExpertLibrary
    from aedist_ros.sim import Task
    _enter(ctx)
    cfg = with_workers(ExpertConfig.from_dict(inputs["config"]), max(1, int(ctx.num_cpus)))
    lib = ExpertLibrary(inputs["family"], inputs["cache"], cfg, train_missing=True)
    try:
        task = Task.from_dict(inputs["expert"])
        cached = lib.is_cached(task)
        lib.get(task)
        steps = int((lib.training_info(task).get("env_steps") or [0])[-1])
        for t in inputs["targets"]:
            lib.expert_return_info(Task.from_dict(t))
        name = lib.resolve(task).name
    finally:
        lib.close()
    return {"family": inputs["family"], "expert": name, "trained_here": not cached,
            "training_env_steps": steps}


def _part_run(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx: Any):
    """The :class:`~.runstate.Run` of one part job, primed with what its dependencies did."""
    from aedist_ros.experiments.reproduce.runstate import MetaPolicy, Run
    part = inputs["part"]
    cfg = ReproduceConfig.from_dict({**inputs["config"], "parts": [part]})
    cfg.validate()
    work = Path(ctx.extra.get("work") or ctx.workdir)
    run = Run(cfg, Path(ctx.extra.get("out", "out")), work,
              inputs["checkpoints"], inputs["tensegrity_checkpoints"], inputs["experts_dir"],
              bool(ctx.extra.get("progress", False)))
    run.workers = max(1, int(ctx.num_cpus))
    run.vanilla_elsewhere = bool(inputs["vanilla_elsewhere"])
    for group, i, name in inputs["metas"]:
        run.job_metas[(group, int(i))] = deps[name]
    run.owned_metas = {(g, int(i)) for g, i in inputs["owns"]}
    for name in list(inputs["experts"]) + list(inputs["prior"]):
        r = deps[name]
        run.job_experts[(r["family"], r["expert"])] = r
    for fam, used in (inputs.get("prior_used") or {}).items():
        run.used_experts.setdefault(fam, OrderedDict()).update(used)
    by_family: "OrderedDict[str, list]" = OrderedDict()
    for name in inputs["prior"]:
        by_family.setdefault(deps[name]["family"], []).append(deps[name])
    for fam, results in by_family.items():
        run.seed_used(fam, results)
    gae = deps.get(part_job_name("guided_ae"))
    if part == "guided_maml" and gae is not None and gae.get("guided_ae_run"):
        g = gae["guided_ae_run"]
        run.__dict__["_guided_runs"] = {"guided_ae": MetaPolicy(None, None, g["source"],
                                                                g["history"])}
    run.section = part
    return run


def part_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx: Any) -> dict:
    """Run one part; its report section and what the report's run-wide entries need."""
    import torch
    from aedist_ros.experiments.reproduce.parts import part_guided_maml, part_tables
    from aedist_ros.experiments.reproduce.parts_beyond import part_incline_study, part_many_tasks
    _enter(ctx)
    funcs = {"vanilla": lambda r: part_tables(r, "vanilla"),
             "guided_ae": lambda r: part_tables(r, "guided_ae"),
             "guided_maml": part_guided_maml, "many_tasks": part_many_tasks,
             "incline_study": part_incline_study}
    run = _part_run(inputs, deps, ctx)
    torch.set_num_threads(run.cfg.torch_threads)
    part = inputs["part"]
    t0 = time.perf_counter()
    run.log("start")
    try:
        section = funcs[part](run)
        families = list(OrderedDict.fromkeys(list(run._libraries) + list(run.used_experts)))
        experts = {f: run.expert_info(f) for f in families}
    finally:
        run.close()
    wall = round(time.perf_counter() - t0, 2)
    run.log(f"done in {wall:.1f} s")
    out = {"part": part, "section": section, "env_steps": dict(run.env_steps),
           "wall_s": wall, "bags": list(run.bags), "notes": list(run.notes),
           "experts": experts, "meta_policies": run.meta_rows()}
    gae = run.__dict__.get("_guided_runs", {}).get("guided_ae")
    if part == "guided_ae" and gae is not None:
        out["guided_ae_run"] = {"source": gae.source, "history": gae.history}
    return _jsonable(out)
