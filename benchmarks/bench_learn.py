"""Benchmark of the learning core (``aedist_ros.learn``); prints one JSON object.

1. Sampler throughput: environment steps per second of ``BatchSampler.sample`` (policy
   inference for every env each step, action noise, buffers, baseline fit and GAE) against
   raw batched ``VectorTaskEnv.step`` with zero actions on the *same* vector env (same
   environments, same batch), measured alternately in the same process; the ratio
   ``sampler / raw`` (goal >= 0.7) is the median over rounds of the ratio of steps per
   second of *process CPU time* (``ratio``; the machine is shared, and CPU time is far less
   disturbed by other processes than wall time; ``ratio_wall`` is the wall-clock one). On
   point_goal and, when ``aedist_ros.sim.ant`` exists, on ant_direction.
2. Wall-time split of one MAML-TRPO meta-iteration (``Trainer.run_iteration``) into sampling,
   inner step and outer (TRPO) step, on ant_direction with the reference preset (meta-batch
   40, 40 trajectories per task, horizon 200) and on point_goal's reference preset. With
   ``--quick`` the Ant iteration uses a reduced meta-batch (labelled in the output).

3. Parallel sampling (``parallel_sampler``): ``BatchSampler`` on 1 and 2 workers against
   Gymnasium's ``AsyncVectorEnv`` with 2 workers over the same environments and policy
   (``benchmarks/parallel_bench.py``), on ant_direction (10 tasks x 40 trajectories x 200
   steps, the presets' torque actions) and tensegrity_incline (10 x 10 x 100), wall-clock.
   The ant_direction reference meta-iteration is timed three times in the same run: on 1
   worker with 1 torch thread and the outer step through autograd's graph
   (``hvp_method: fisher_autograd``, the path before the parallel sampler), on every core
   with that outer step, and on every core with the hand-written curvature
   (``hvp_method: fisher``, the default; :mod:`aedist_ros.learn.curvature`).

4. ``--meta-iteration`` runs only the reference ant_direction meta-iterations (meta-batch 40,
   40 trajectories x 200 steps, second order; ``--iterations`` of them, 2 by default, the last
   one reported as the steady state of a training run, every total listed in ``totals_s``) on
   every core with the default outer step (the hand-written curvature): its wall-time split
   and the CPU seconds of every phase (this process and the sampler's workers). Then that
   iteration's outer step again from the same episodes and parameters, through autograd's
   graph (``fisher_autograd``, the path before) and through the curvature (``fisher``),
   alternately, ``--outer-repeats`` times each (``outer_step_paths``: wall and CPU seconds of
   each run, the median ratios; both paths must take the same step: ``kl``, ``loss_after``,
   ``ls_steps``). Last (``sampler_paths``, ``--sampler-repeats``), the reference sampling
   with the pipelined rollout (the default, :class:`~aedist_ros.learn.sampler.BatchSampler`'s
   ``pipeline``) and the plain loop, alternately: wall and CPU seconds, the same episodes.
   About 6 minutes on the 2-core machine.

Usage: ``.venv/bin/python benchmarks/bench_learn.py [--rounds 3] [--quick]
[--meta-iteration [--iterations 2] [--outer-repeats 2] [--sampler-repeats 2]] [--out FILE]``
"""
from __future__ import annotations

import argparse
import copy
import importlib.util
import statistics
import time

import numpy as np
import parallel_bench
import torch
from benchlib import add_out_argument, emit, machine

from aedist_ros.learn.config import load_preset
from aedist_ros.learn.maml import MAMLTRPO
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler, total_steps
from aedist_ros.learn.train import Trainer


def _raw_round(venv, tasks, trajs, horizon, seed, actions_fn) -> tuple[int, float, float]:
    steps = 0
    c0 = time.process_time()
    t0 = time.perf_counter()
    venv.set_tasks([t for t in tasks for _ in range(trajs)])
    venv.reset(seed=seed)
    for _ in range(horizon):
        n = int(venv.active.sum())
        if n == 0:
            break
        venv.step(actions_fn())
        steps += n
    return steps, time.perf_counter() - t0, time.process_time() - c0


def bench_sampler(family: str, num_tasks: int, trajs: int, horizon: int, rounds: int,
                  env_kwargs: dict | None = None) -> dict:
    """Sampler steps/s vs raw zero-action VectorTaskEnv steps/s on the same vector env.

    Also reports a *replay* baseline: the raw vector env stepped from the same reset seed with
    the actions the sampler drew (no policy, no buffers, no post-processing), i.e. the same
    physics as the sampler round. On the Ant, zero actions keep the robot standing for the
    whole horizon while the initial policy's actions make it fall and terminate early, and the
    physics cost per step differs between those states; the replay ratio isolates the
    sampler's own overhead. ``env_kwargs``: as a preset's (the Ant presets' torque actions)."""
    sampler = BatchSampler(family, trajs, horizon, env_kwargs or {}, seed=0)
    torch.manual_seed(0)
    policy = GaussianMLPPolicy(sampler.obs_dim, sampler.act_dim)
    tasks = sampler.sample_tasks(num_tasks, np.random.default_rng(0))
    venv = sampler.vector_env(num_tasks)
    zero = np.zeros((venv.num_envs, venv.act_dim))
    sampler.sample(policy, tasks)                      # warm-up (allocations, caches)
    keys = ("raw", "replay", "smp", "raw_cpu", "replay_cpu", "smp_cpu", "raw_steps",
            "replay_steps", "smp_steps")
    rec: dict = {k: [] for k in keys}
    for r in range(rounds):
        steps, dt, cpu = _raw_round(venv, tasks, trajs, horizon, r, lambda: zero)
        rec["raw"].append(steps / dt)
        rec["raw_cpu"].append(steps / cpu)
        rec["raw_steps"].append(steps)
        state = copy.deepcopy(sampler.rng.bit_generator.state)
        c0 = time.process_time()
        t0 = time.perf_counter()
        eps = sampler.sample(policy, tasks)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        steps = total_steps(eps)
        rec["smp"].append(steps / dt)
        rec["smp_cpu"].append(steps / cpu)
        rec["smp_steps"].append(steps)
        g = np.random.default_rng()
        g.bit_generator.state = state
        seed = int(g.integers(0, 2 ** 31 - 1))          # the sampler's reset seed
        acts = np.concatenate([e.actions.double().numpy() for e in eps], axis=1)
        it = iter(acts)
        steps, dt, cpu = _raw_round(venv, tasks, trajs, horizon, seed, lambda: next(it))
        rec["replay"].append(steps / dt)
        rec["replay_cpu"].append(steps / cpu)
        rec["replay_steps"].append(steps)
    sampler.close()

    def med(key):
        return statistics.median(rec[key])

    def ratio(a, b):
        return round(statistics.median(x / y for x, y in zip(rec[a], rec[b])), 3)
    return {"family": family, "env_kwargs": dict(env_kwargs or {}), "num_tasks": num_tasks,
            "trajs_per_task": trajs,
            "num_envs": num_tasks * trajs, "horizon": horizon, "rounds": rounds,
            "raw_steps_per_s": round(med("raw")), "sampler_steps_per_s": round(med("smp")),
            "replay_steps_per_s": round(med("replay")),
            "ratio_wall": ratio("smp", "raw"), "ratio_wall_vs_replay": ratio("smp", "replay"),
            "raw_steps_per_cpu_s": round(med("raw_cpu")),
            "sampler_steps_per_cpu_s": round(med("smp_cpu")),
            "replay_steps_per_cpu_s": round(med("replay_cpu")),
            "ratio": ratio("smp_cpu", "raw_cpu"),
            "ratio_vs_replay": ratio("smp_cpu", "replay_cpu"),
            "ratios_cpu": [round(x / y, 3) for x, y in zip(rec["smp_cpu"], rec["raw_cpu"])],
            "ratios_cpu_vs_replay": [round(x / y, 3) for x, y in
                                     zip(rec["smp_cpu"], rec["replay_cpu"])],
            "raw_steps_per_round": int(med("raw_steps")),
            "replay_steps_per_round": int(med("replay_steps")),
            "sampler_steps_per_round": int(med("smp_steps"))}


class _CpuSplit:
    """CPU seconds (this process and the sampler's workers) of the trainer's phases: the
    sampler's ``sample``, the inner ``adapt_step`` and the outer ``step``, by wrapping them."""

    def __init__(self, trainer: Trainer) -> None:
        self.cpu = {"sample": 0.0, "inner": 0.0, "outer": 0.0}
        sampler, maml = trainer.sampler, trainer.maml
        for obj, name, phase in ((sampler, "sample", "sample"), (maml, "adapt_step", "inner"),
                                 (maml, "step", "outer")):
            setattr(obj, name, self._wrap(getattr(obj, name), phase, sampler))

    def _wrap(self, fn, phase: str, sampler):
        def timed(*args, **kwargs):
            c0 = parallel_bench.cpu_seconds(parallel_bench._pids(sampler))
            try:
                return fn(*args, **kwargs)
            finally:
                self.cpu[phase] += parallel_bench.cpu_seconds(
                    parallel_bench._pids(sampler)) - c0
        return timed


def bench_iteration(preset: str, overrides: dict, label: str, iterations: int = 1,
                    outer_threads: int | None = None, on_trainer=None) -> dict:
    """Wall-time (and CPU-time) split of the last of ``iterations`` meta-iterations (after
    building the vector envs; ``totals_s`` lists every iteration's total, the first one
    included); ``on_trainer(trainer)`` is called before the first iteration."""
    cfg = load_preset(preset, dict(overrides, eval_interval=0, checkpoint_interval=0))
    trainer = Trainer(cfg)
    if outer_threads is not None:
        trainer.outer_threads = outer_threads
    if on_trainer is not None:
        on_trainer(trainer)
    trainer.sampler.vector_env(cfg.meta_batch_size)    # build the envs outside the timing
    rows = []
    for _ in range(iterations):
        split = _CpuSplit(trainer)                     # the last iteration's CPU seconds
        load0 = parallel_bench.load()
        rows.append(trainer.run_iteration())
    row = rows[-1]
    total = row["time_sample"] + row["time_inner"] + row["time_outer"]
    steps = rows[-1]["env_steps"] - (rows[-2]["env_steps"] if len(rows) > 1 else 0)
    trainer.sampler.close()
    return {"label": label, "preset": preset, "family": cfg.family,
            "num_workers": trainer.num_workers, "sampler_pipeline": trainer.sampler.pipeline,
            "outer_torch_threads": trainer.outer_threads,
            "hvp_method": cfg.hvp_method, "outer_path": "curvature" if
            trainer.maml.uses_curvature else "autograd graph",
            "load_average_before": load0, "load_average": parallel_bench.load(),
            "meta_batch_size": cfg.meta_batch_size, "trajs_per_task": cfg.trajs_per_task,
            "horizon": cfg.horizon, "first_order": cfg.first_order,
            "env_steps": steps, "time_sample_s": row["time_sample"],
            "time_inner_s": row["time_inner"], "time_outer_s": row["time_outer"],
            "time_total_s": round(total, 3), "iterations": len(rows),
            "totals_s": [round(r["time_sample"] + r["time_inner"] + r["time_outer"], 3)
                         for r in rows],
            "share_sample": round(row["time_sample"] / total, 3),
            "share_inner": round(row["time_inner"] / total, 3),
            "share_outer": round(row["time_outer"] / total, 3),
            "cpu_sample_s": round(split.cpu["sample"], 3),
            "cpu_inner_s": round(split.cpu["inner"], 3),
            "cpu_outer_s": round(split.cpu["outer"], 3),
            "ls_steps": row["ls_steps"], "kl": row["kl"], "loss_after": row["loss_after"]}


def bench_outer_paths(what: str, overrides: dict, repeats: int,
                      iterations: int = 1) -> tuple[dict, dict]:
    """The reference meta-iteration (default path, every core), then its outer step re-run
    from the same inputs with each ``hvp_method``, alternately (see the module docstring)."""
    cap: dict = {}

    def capture(trainer: Trainer) -> None:
        step = trainer.maml.step

        def recording_step(train, valid, task_weights=None, adapted=None):
            cap.update(policy=copy.deepcopy(trainer.policy), train=train, valid=valid,
                       weights=task_weights, maml=trainer.maml,
                       threads=max(trainer.config.torch_threads, trainer.outer_threads))
            return step(train, valid, task_weights=task_weights, adapted=adapted)
        trainer.maml.step = recording_step

    cores = parallel_bench.worker_counts()[-1]
    row = bench_iteration("ant_direction", dict(overrides, num_workers=cores),
                          _reference_label(what, cores, cores, "fisher"), outer_threads=cores,
                          on_trainer=capture, iterations=iterations)
    m, runs = cap["maml"], []
    old_threads = torch.get_num_threads()
    torch.set_num_threads(cap["threads"])
    try:
        for _ in range(repeats):
            for hvp in ("fisher_autograd", "fisher"):
                maml = MAMLTRPO(copy.deepcopy(cap["policy"]), m.fast_lr, m.num_inner_steps,
                                m.first_order, m.max_kl, m.cg_iters, m.cg_damping,
                                m.ls_backtrack_ratio, m.ls_max_steps, hvp)
                load0 = parallel_bench.load()
                c0, t0 = time.process_time(), time.perf_counter()
                st = maml.step(cap["train"], cap["valid"], task_weights=cap["weights"])
                wall, cpu = time.perf_counter() - t0, time.process_time() - c0
                runs.append({"hvp_method": hvp, "wall_s": round(wall, 3),
                             "cpu_s": round(cpu, 3), "load_average_before": load0,
                             "load_average": parallel_bench.load(), "kl": st["kl"],
                             "loss_after": st["loss_after"], "ls_steps": st["ls_steps"]})
    finally:
        torch.set_num_threads(old_threads)

    def ratio(key):
        old = [r[key] for r in runs if r["hvp_method"] == "fisher_autograd"]
        new = [r[key] for r in runs if r["hvp_method"] == "fisher"]
        return round(statistics.median(a / b for a, b in zip(old, new)), 3)
    paths = {"what": "the iteration's outer step (inner step included: adapted parameters "
                     "recomputed) from the same episodes and parameters, "
                     f"{cap['threads']} torch thread(s), alternately",
             "runs": runs, "speedup_wall_median": ratio("wall_s"),
             "speedup_cpu_median": ratio("cpu_s")}
    return row, paths


def bench_sampler_paths(overrides: dict, repeats: int) -> dict:
    """The reference sampling (one ``BatchSampler.sample`` call of the preset's meta-batch,
    every core) with the pipelined rollout (the default) and the plain loop, alternately,
    ``repeats`` calls each, from the same seed and policy: wall and CPU seconds (this process
    and the workers) and whether both sampled the same episodes, bit for bit."""
    cfg = load_preset("ant_direction", overrides)
    cores = parallel_bench.worker_counts()[-1]
    samplers = {pipe: BatchSampler(cfg.family, cfg.trajs_per_task, cfg.horizon, cfg.env_kwargs,
                                   seed=cfg.seed, num_workers=cores, pipeline=pipe)
                for pipe in (True, False)}
    first = samplers[True]
    torch.manual_seed(cfg.seed)
    policy = GaussianMLPPolicy(first.obs_dim, first.act_dim, cfg.hidden_sizes, cfg.activation,
                               cfg.init_std)
    tasks = first.sample_tasks(cfg.meta_batch_size, np.random.default_rng(cfg.seed))
    runs, same = [], True
    try:
        for s in samplers.values():
            s.sample(policy, tasks)                    # warm-up: builds the envs and workers
        for r in range(repeats):
            eps = {}
            for pipe in ((True, False) if r % 2 == 0 else (False, True)):
                s = samplers[pipe]
                load0 = parallel_bench.load()
                c0 = parallel_bench.cpu_seconds(parallel_bench._pids(s))
                t0 = time.perf_counter()
                eps[pipe] = s.sample(policy, tasks)
                wall = time.perf_counter() - t0
                runs.append({"pipeline": pipe, "wall_s": round(wall, 3), "cpu_s": round(
                    parallel_bench.cpu_seconds(parallel_bench._pids(s)) - c0, 3),
                    "load_average_before": load0, "load_average": parallel_bench.load()})
            same = same and all(torch.equal(a.obs, b.obs) and torch.equal(a.actions, b.actions)
                                for a, b in zip(eps[True], eps[False]))
    finally:
        for s in samplers.values():
            s.close()

    def ratio(key):
        plain = [r[key] for r in runs if not r["pipeline"]]
        piped = [r[key] for r in runs if r["pipeline"]]
        return round(statistics.median(a / b for a, b in zip(plain, piped)), 3)
    return {"what": f"one BatchSampler.sample call, {len(tasks)} tasks x {cfg.trajs_per_task} "
                    f"trajectories x {cfg.horizon} steps, {cores} worker(s): pipelined "
                    "rollout (default) and plain loop alternately",
            "runs": runs, "same_episodes": same, "speedup_wall_median": ratio("wall_s"),
            "speedup_cpu_median": ratio("cpu_s")}


def _reference_label(what: str, workers: int, threads: int, hvp: str) -> str:
    path = "hand-written curvature" if hvp == "fisher" else "autograd graph"
    return (f"{what}, {workers} worker(s), outer step on {threads} torch thread(s) through "
            f"the {path} (hvp_method {hvp})")


def bench_reference_iteration(what: str, overrides: dict, runs) -> list[dict]:
    """The ant_direction meta-iteration once per ``(workers, outer threads, hvp_method)`` of
    ``runs``, each from the preset's seed; the rows end with the outer step's time ratio
    against the first run with the same workers (``outer_speedup``)."""
    rows = []
    for w, threads, hvp in runs:
        rows.append(bench_iteration("ant_direction", dict(overrides, num_workers=w,
                                                          hvp_method=hvp),
                                    _reference_label(what, w, threads, hvp),
                                    outer_threads=threads))
    for row in rows:
        base = next(r for r in rows if r["num_workers"] == row["num_workers"])
        row["outer_speedup_wall"] = round(base["time_outer_s"] / row["time_outer_s"], 3)
        row["outer_speedup_cpu"] = round(base["cpu_outer_s"] / row["cpu_outer_s"], 3)
    return rows


def main() -> None:
    """Run the benchmark and print one JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="alternating sampler/raw rounds")
    ap.add_argument("--quick", action="store_true",
                    help="reduced Ant meta-iteration (meta-batch 10, labelled)")
    ap.add_argument("--meta-iteration", action="store_true",
                    help="only the reference ant_direction meta-iteration on every core, then "
                    "its outer step through autograd's graph and through the hand-written "
                    "curvature, alternately (about 4 min)")
    ap.add_argument("--iterations", type=int, default=2,
                    help="--meta-iteration: meta-iterations run; the last one is reported, as "
                         "in a training run (default 2; the first one's total is listed too)")
    ap.add_argument("--outer-repeats", type=int, default=2,
                    help="--meta-iteration: runs of each outer-step path (default 2)")
    ap.add_argument("--sampler-repeats", type=int, default=2,
                    help="--meta-iteration: then the reference sampling with the pipelined "
                         "rollout and the plain loop, alternately, this many calls each "
                         "(default 2; 0: skip)")
    add_out_argument(ap)
    args = ap.parse_args()
    torch.set_num_threads(1)
    have_ant = importlib.util.find_spec("aedist_ros.sim.ant") is not None
    mb, what = ({"meta_batch_size": 10}, "ant_direction REDUCED meta-batch 10 (reference "
                "40), 40 trajs x 200 steps") if args.quick else \
        ({}, "ant_direction reference preset (40 tasks x 40 trajs x 200 steps)")
    cores = parallel_bench.worker_counts()[-1]
    if args.meta_iteration:
        row, paths = bench_outer_paths(what, mb, max(1, args.outer_repeats),
                                       max(1, args.iterations))
        sampling = bench_sampler_paths(mb, max(0, args.sampler_repeats)) \
            if args.sampler_repeats > 0 else None
        emit({"machine": machine(), "meta_iteration": [row], "outer_step_paths": paths,
              "sampler_paths": sampling, "load_average_end": parallel_bench.load()}, args.out)
        return
    out: dict = {"machine": machine(f"{torch.get_num_threads()} torch thread(s)"),
                 "goal_ratio": 0.7, "sampler": [], "meta_iteration": []}
    out["sampler"].append(bench_sampler("point_goal", 20, 20, 100, args.rounds))
    if have_ant:
        out["sampler"].append(bench_sampler("ant_direction", 10, 40, 200, args.rounds,
                                            load_preset("ant_direction").env_kwargs))
    out["ratio_min"] = min(s["ratio"] for s in out["sampler"])
    out["meta_iteration"].append(bench_iteration("point_goal", {}, "point_goal reference "
                                                 "preset (20 tasks x 20 trajs x 100 steps)", 2))
    out["meta_iteration"].append(bench_iteration(
        "point_goal", {"first_order": True}, "point_goal reference preset, first-order", 2))
    if have_ant:       # 1 worker, autograd graph: the path before the workers
        runs = [(1, 1, "fisher_autograd")] + ([(cores, cores, "fisher_autograd")]
                                              if cores > 1 else []) + [(cores, cores, "fisher")]
        out["meta_iteration"] += bench_reference_iteration(what, mb, runs)
    rounds = max(1, args.rounds)
    out["parallel_sampler"] = [
        parallel_bench.bench_sampling("ant_direction", load_preset("ant_direction").env_kwargs,
                                      4 if args.quick else 10, 40, 200, rounds),
        parallel_bench.bench_sampling("tensegrity_incline", {}, 4 if args.quick else 10, 10,
                                      100, rounds)]
    out["load_average_end"] = parallel_bench.load()
    emit(out, args.out)


if __name__ == "__main__":
    main()
