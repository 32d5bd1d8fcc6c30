"""Benchmark of the learning core (``aedist_ros.learn``); prints one JSON object.

1. Sampler throughput: environment steps per second of ``BatchSampler.sample`` (policy
   inference for every env each step, action noise, buffers, baseline fit and GAE) against
   raw batched ``VectorTaskEnv.step`` with zero actions on the *same* vector env (same
   environments, same batch), measured alternately in the same process; the ratio
   ``sampler / raw`` (goal >= 0.7) is the median over rounds. On point_goal and, when
   ``aedist_ros.sim.ant`` exists, on ant_direction.
2. Wall-time split of one MAML-TRPO meta-iteration (``Trainer.run_iteration``) into sampling,
   inner step and outer (TRPO) step, on ant_direction with the reference preset (meta-batch
   40, 40 trajectories per task, horizon 200) and on point_goal's reference preset. With
   ``--quick`` the Ant iteration uses a reduced meta-batch (labelled in the output).

Usage: ``.venv/bin/python benchmarks/bench_learn.py [--rounds 3] [--quick]``
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import platform
import statistics
import time

import numpy as np
import torch

from aedist_ros.learn.config import load_preset
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler, total_steps
from aedist_ros.learn.train import Trainer


def _raw_round(venv, tasks, trajs, horizon, seed, actions_fn) -> tuple[int, float]:
    steps = 0
    t0 = time.perf_counter()
    venv.set_tasks([t for t in tasks for _ in range(trajs)])
    venv.reset(seed=seed)
    for _ in range(horizon):
        n = int(venv.active.sum())
        if n == 0:
            break
        venv.step(actions_fn())
        steps += n
    return steps, time.perf_counter() - t0


def bench_sampler(family: str, num_tasks: int, trajs: int, horizon: int, rounds: int) -> dict:
    """Sampler steps/s vs raw zero-action VectorTaskEnv steps/s on the same vector env.

    Also reports raw steps/s with N(0, 1) actions and no policy (the initial policy's action
    distribution): on the Ant, zero actions keep the robot standing for the whole horizon
    while random actions make it fall and terminate, and the physics cost per step differs
    between the two states, which the zero-action ratio mixes with the sampler overhead."""
    sampler = BatchSampler(family, trajs, horizon, seed=0)
    torch.manual_seed(0)
    policy = GaussianMLPPolicy(sampler.obs_dim, sampler.act_dim)
    tasks = sampler.sample_tasks(num_tasks, np.random.default_rng(0))
    venv = sampler.vector_env(num_tasks)
    zero = np.zeros((venv.num_envs, venv.act_dim))
    sampler.sample(policy, tasks)                      # warm-up (allocations, caches)
    noise_rng = np.random.default_rng(1)
    raw_sps, smp_sps, ratios, raw_steps, smp_steps = [], [], [], [], []
    gauss_sps, gauss_ratios = [], []
    for r in range(rounds):
        steps, dt_raw = _raw_round(venv, tasks, trajs, horizon, r, lambda: zero)
        g_steps, dt_g = _raw_round(venv, tasks, trajs, horizon, r,
                                   lambda: noise_rng.standard_normal(zero.shape))
        t0 = time.perf_counter()
        eps = sampler.sample(policy, tasks)
        dt_smp = time.perf_counter() - t0
        s_steps = total_steps(eps)
        raw_sps.append(steps / dt_raw)
        smp_sps.append(s_steps / dt_smp)
        ratios.append(smp_sps[-1] / raw_sps[-1])
        gauss_sps.append(g_steps / dt_g)
        gauss_ratios.append(smp_sps[-1] / gauss_sps[-1])
        raw_steps.append(steps)
        smp_steps.append(s_steps)
    sampler.close()
    return {"family": family, "num_tasks": num_tasks, "trajs_per_task": trajs,
            "num_envs": num_tasks * trajs, "horizon": horizon, "rounds": rounds,
            "raw_steps_per_s": round(statistics.median(raw_sps)),
            "sampler_steps_per_s": round(statistics.median(smp_sps)),
            "ratio": round(statistics.median(ratios), 3),
            "ratios": [round(x, 3) for x in ratios],
            "raw_gaussian_steps_per_s": round(statistics.median(gauss_sps)),
            "ratio_vs_gaussian": round(statistics.median(gauss_ratios), 3),
            "raw_steps_per_round": int(statistics.median(raw_steps)),
            "sampler_steps_per_round": int(statistics.median(smp_steps))}


def bench_iteration(preset: str, overrides: dict, label: str, iterations: int = 1) -> dict:
    """Wall-time split of meta-iterations (after building the vector envs)."""
    cfg = load_preset(preset, dict(overrides, eval_interval=0, checkpoint_interval=0))
    trainer = Trainer(cfg)
    trainer.sampler.vector_env(cfg.meta_batch_size)    # build the envs outside the timing
    rows = [trainer.run_iteration() for _ in range(iterations)]
    row = rows[-1]
    total = row["time_sample"] + row["time_inner"] + row["time_outer"]
    steps = rows[-1]["env_steps"] - (rows[-2]["env_steps"] if len(rows) > 1 else 0)
    return {"label": label, "preset": preset, "family": cfg.family,
            "meta_batch_size": cfg.meta_batch_size, "trajs_per_task": cfg.trajs_per_task,
            "horizon": cfg.horizon, "first_order": cfg.first_order,
            "env_steps": steps, "time_sample_s": row["time_sample"],
            "time_inner_s": row["time_inner"], "time_outer_s": row["time_outer"],
            "time_total_s": round(total, 3),
            "share_sample": round(row["time_sample"] / total, 3),
            "share_inner": round(row["time_inner"] / total, 3),
            "share_outer": round(row["time_outer"] / total, 3),
            "ls_steps": row["ls_steps"], "kl": row["kl"]}


def main() -> None:
    """Run the benchmark and print one JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="alternating sampler/raw rounds")
    ap.add_argument("--quick", action="store_true",
                    help="reduced Ant meta-iteration (meta-batch 10, labelled)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    have_ant = importlib.util.find_spec("aedist_ros.sim.ant") is not None
    out: dict = {"machine": f"{platform.machine()} {torch.get_num_threads()} torch thread(s), "
                            "2-core CPU shared with other contributors, no GPU",
                 "goal_ratio": 0.7, "sampler": [], "meta_iteration": []}
    out["sampler"].append(bench_sampler("point_goal", 20, 20, 100, args.rounds))
    if have_ant:
        out["sampler"].append(bench_sampler("ant_direction", 10, 40, 200, args.rounds))
    out["ratio_min"] = min(s["ratio"] for s in out["sampler"])
    out["meta_iteration"].append(bench_iteration("point_goal", {}, "point_goal reference "
                                                 "preset (20 tasks x 20 trajs x 100 steps)", 2))
    out["meta_iteration"].append(bench_iteration(
        "point_goal", {"first_order": True}, "point_goal reference preset, first-order", 2))
    if have_ant:
        if args.quick:
            out["meta_iteration"].append(bench_iteration(
                "ant_direction", {"meta_batch_size": 10},
                "ant_direction REDUCED meta-batch 10 (reference 40), 40 trajs x 200 steps"))
        else:
            out["meta_iteration"].append(bench_iteration(
                "ant_direction", {}, "ant_direction reference preset (40 tasks x 40 trajs x "
                "200 steps)"))
    print(json.dumps(out))


if __name__ == "__main__":
    main()
