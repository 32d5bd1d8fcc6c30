"""Benchmark: TensegrityEnv.step against raw MuJoCo stepping, and batched stepping.

Prints one JSON object:

* ``env_step_us`` / ``raw_step_us``: microseconds per environment step of
  ``TensegrityEnv.step`` and of the bare physics it wraps on the same model in the same run
  (``data.ctrl[:] = u; mujoco.mj_step(model, data, nstep=frame_skip)`` with the same actions
  mapped to rest lengths), measured in alternating rounds; medians over the rounds.
* ``overhead_ratio = env_step_us / raw_step_us`` (goal: at most 1.15), for incline 10 deg at
  heading 0 (the default family's heading) and, under ``per_task``, also at heading 30 (the
  observation is then turned into the task frame).
* ``env_steps_per_s`` (single environment) and ``vector_steps_per_s`` for VectorTaskEnv with 8
  and 40 environments (environment steps per second summed over the batch).

* ``parallel``: the old ``VectorTaskEnv`` against ``ParallelVectorEnv`` on 1 and 2 workers and
  Gymnasium's ``AsyncVectorEnv`` with 2 workers on the same envs (``parallel_bench.py``).

Usage: ``python benchmarks/bench_sim_tensegrity.py [--steps N] [--rounds R] [--out FILE]``.
"""
from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np
import parallel_bench
from benchlib import add_out_argument, emit, machine

from aedist_ros.sim.base import VectorTaskEnv
from aedist_ros.sim.tensegrity import TensegrityEnv, make_task


def _time_env(env: TensegrityEnv, actions: np.ndarray) -> float:
    env.reset(seed=0)
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    return (time.perf_counter() - t) / len(actions)


def _time_raw(env: TensegrityEnv, actions: np.ndarray) -> float:
    env.reset(seed=0)  # same start state and model as the environment's run
    m, d = env.physics.model, env.physics.data
    ctrl = env.layout.ctrl_mid + np.clip(actions, -1, 1) * env.layout.ctrl_half
    fs = env.frame_skip
    t = time.perf_counter()
    for u in ctrl:
        d.ctrl[:] = u
        mujoco.mj_step(m, d, nstep=fs)
    return (time.perf_counter() - t) / len(actions)


def _time_vector(n: int, steps: int, rng: np.random.Generator) -> float:
    inclines = np.linspace(-20, 20, n)
    vec = VectorTaskEnv(lambda: TensegrityEnv(horizon=10 ** 9), n)
    vec.set_tasks([make_task(float(i)) for i in inclines])
    vec.reset(seed=0)
    actions = rng.uniform(-1, 1, size=(steps, n, 24))
    t = time.perf_counter()
    for a in actions:
        vec.step(a)
    el = time.perf_counter() - t
    vec.close()
    return steps * n / el


def main(argv=None) -> dict:
    """Run the benchmark and print (and return) one JSON object."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200, help="environment steps per round")
    p.add_argument("--rounds", type=int, default=7, help="alternating env/raw rounds")
    p.add_argument("--vector-steps", type=int, default=25,
                   help="batched steps per VectorTaskEnv size")
    p.add_argument("--parallel-envs", type=int, default=20,
                   help="environments of the parallel-stepping comparison")
    p.add_argument("--parallel-rounds", type=int, default=5,
                   help="alternating rounds of the parallel-stepping comparison")
    add_out_argument(p)
    args = p.parse_args(argv)
    host = machine()   # the load before the rounds
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(args.steps, 24))
    per_task = {}
    for name, task in (("incline10_heading0", make_task(10.0, 0.0)),
                       ("incline10_heading30", make_task(10.0, 30.0))):
        env = TensegrityEnv(task=task, horizon=10 ** 9, seed=0)
        _time_env(env, actions[:20])  # warm-up
        _time_raw(env, actions[:20])
        env_t, raw_t = [], []
        for _ in range(args.rounds):
            env_t.append(_time_env(env, actions))
            raw_t.append(_time_raw(env, actions))
        env.close()
        env_us = statistics.median(env_t) * 1e6
        raw_us = statistics.median(raw_t) * 1e6
        per_task[name] = {
            "env_step_us": round(env_us, 1),
            "raw_step_us": round(raw_us, 1),
            "overhead_ratio": round(env_us / raw_us, 4),
            "overhead_ratio_per_round": [round(e / r, 3) for e, r in zip(env_t, raw_t)],
            "python_overhead_us": round(env_us - raw_us, 1),
            "env_steps_per_s": round(1e6 / env_us, 1),
        }
    main_task = per_task["incline10_heading0"]
    result = {
        "benchmark": "sim_tensegrity",
        "machine": host,
        "frame_skip": env.frame_skip,
        "timestep_s": env.physics.timestep,
        "steps_per_round": args.steps,
        "rounds": args.rounds,
        "env_step_us": main_task["env_step_us"],
        "raw_step_us": main_task["raw_step_us"],
        "overhead_ratio": main_task["overhead_ratio"],
        "overhead_goal": 1.15,
        "env_steps_per_s": main_task["env_steps_per_s"],
        "per_task": per_task,
        "vector_steps_per_s": {str(n): round(_time_vector(n, args.vector_steps, rng), 1)
                               for n in (8, 40)},
        # the old VectorTaskEnv, ParallelVectorEnv on 1 and 2 workers and gymnasium's
        # AsyncVectorEnv (2 workers) on the same envs, random actions
        "parallel": parallel_bench.bench_env_stepping("tensegrity_incline", {}, args.parallel_envs,
                                                      args.vector_steps,
                                                      args.parallel_rounds),
        "load_average": parallel_bench.load(),
    }
    return emit(result, args.out)


if __name__ == "__main__":
    main()
