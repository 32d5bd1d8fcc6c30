"""Benchmark the Ant environment; prints one JSON object.

Measured in one process:

* ``single``: :meth:`AntEnv.step` against the raw physics it wraps, ``mujoco.mj_step`` for
  ``frame_skip`` steps (plus setting ``ctrl``) on the same model, from the same initial states
  with the same uniform-random actions, so both run exactly the same trajectories (checked
  bitwise). The two advance in lockstep and each step is timed (resets are not).
  ``overhead_ratio`` = median env step time / median raw step time
  (``overhead_ratio_mean`` uses the mean times, which preemption on a loaded machine inflates).
* ``vector``: env steps per second through :class:`VectorTaskEnv` with 8 and 40 environments
  (mixed directions, random actions, one episode of ``horizon`` steps per round; only active
  environments' steps are counted), against a plain loop over the same environments.
* ``gym``: Gymnasium's ``Ant-v5`` against our env, both through ``gymnasium.make`` (v5 adds its
  TimeLimit wrapper), random actions, stepped in lockstep, per-step medians; plus raw
  ``mj_step`` x frame_skip on each model.
* ``parallel``: the old ``VectorTaskEnv`` against ``ParallelVectorEnv`` on 1 and 2 workers and
  Gymnasium's ``AsyncVectorEnv`` with 2 workers on the same envs (``parallel_bench.py``).

Usage: ``python benchmarks/bench_sim_ant.py [--steps N] [--quick] [--out FILE]``.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
import types

import mujoco
import numpy as np
import parallel_bench
from benchlib import add_out_argument, emit, machine

from aedist_ros.sim import Task, make_vector_env
from aedist_ros.sim.ant import AntEnv

perf = time.perf_counter


def bench_single(total_steps: int, seed: int = 0, integrator: str | None = None) -> dict:
    """Env step vs raw mj_step x frame_skip on the same model and trajectories.

    The env (its own MjData) and the raw loop (a second MjData of the same MjModel, started
    from the env's reset state) advance in lockstep with the same actions: every step times
    both, env first on even steps and raw first on odd ones, so both see the same machine load
    and neither gains from going second, and the medians of the per-step times give
    the ratio (robust to preemption on a shared machine). Both trajectories must stay bitwise
    identical, which shows the two do the same physics. ``integrator`` (e.g. "RK4") overrides
    the model's integrator for both, for context.
    """
    env = AntEnv("ant_direction", task=Task.make("ant_direction", direction=1.0), seed=seed)
    model = env.physics.model
    if integrator is not None:
        model.opt.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{integrator.upper()}")
    raw = mujoco.MjData(model)
    fs = env.frame_skip
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    rng = np.random.default_rng(seed)
    clock = time.perf_counter_ns
    env_ns: list[int] = []
    raw_ns: list[int] = []
    identical = True
    episode = 0
    step = env.step
    ctrl = raw.ctrl
    while len(env_ns) < total_steps:
        actions = rng.uniform(-1.0, 1.0, size=(env.horizon, 8))
        env.reset(seed=seed + episode)
        mujoco.mj_resetData(model, raw)  # like env.reset: clears the solver warm start too
        mujoco.mj_setState(model, raw, env.physics.get_state(), spec)
        mujoco.mj_forward(model, raw)
        for k, a in enumerate(actions):
            # alternate which side goes first: the first of two back-to-back timings runs
            # colder (caches, branch predictors), which would bias a fixed order
            if k % 2 == 0:
                t0 = clock()
                _, _, term, trunc, _ = step(a)
                t1 = clock()
                ctrl[:] = a
                mujoco.mj_step(model, raw, fs)
                t2 = clock()
                env_ns.append(t1 - t0)
                raw_ns.append(t2 - t1)
            else:
                t0 = clock()
                ctrl[:] = a
                mujoco.mj_step(model, raw, fs)
                t1 = clock()
                _, _, term, trunc, _ = step(a)
                t2 = clock()
                raw_ns.append(t1 - t0)
                env_ns.append(t2 - t1)
            if term or trunc:
                break
        raw_state = np.empty(mujoco.mj_stateSize(model, spec))
        mujoco.mj_getState(model, raw, raw_state, spec)
        identical &= bool(np.array_equal(raw_state, env.physics.get_state()))
        episode += 1
    env.close()
    e_med, r_med = statistics.median(env_ns), statistics.median(raw_ns)
    n = len(env_ns)
    return {
        "integrator": mujoco.mjtIntegrator(int(model.opt.integrator)).name,
        "steps": n,
        "episodes": episode,
        "env_us_per_step_median": e_med / 1e3,
        "raw_us_per_step_median": r_med / 1e3,
        "overhead_us_per_step_median": (e_med - r_med) / 1e3,
        "env_steps_per_s": 1e9 / e_med,
        "raw_steps_per_s": 1e9 / r_med,
        "overhead_ratio": e_med / r_med,
        "overhead_ratio_mean": sum(env_ns) / sum(raw_ns),
        "same_trajectories": identical,
    }


def bench_vector(num_envs: int, rounds: int, seed: int = 0) -> dict:
    """Env steps/s through VectorTaskEnv (mixed directions), and through a plain loop.

    A second set of the same environments (same tasks, seeds and actions, hence the same
    trajectories and active counts) is stepped one by one in a plain Python loop, in lockstep
    with the vector env; each batch step of either is timed and divided by the number of active
    environments, and the medians give env steps/s. ``vector_overhead_ratio`` is
    VectorTaskEnv's own cost per env step (loop rate / vector rate).
    """
    tasks = [Task.make("ant_direction", direction=(1.0 if i % 2 else -1.0))
             for i in range(num_envs)]
    venv = make_vector_env("ant_direction", num_envs, seed=seed)
    venv.set_tasks(tasks)
    loop_envs = [AntEnv(task=t, seed=seed) for t in tasks]
    horizon = venv.envs[0].horizon
    rng = np.random.default_rng(seed)
    clock = time.perf_counter_ns
    vec_ns: list[float] = []
    loop_ns: list[float] = []
    steps = 0
    same = True
    for r in range(rounds):
        acts = rng.uniform(-1.0, 1.0, size=(horizon, num_envs, 8))
        venv.reset(seed=seed + 1000 * r)
        for i, env in enumerate(loop_envs):
            env.reset(seed=seed + 1000 * r + i)
        active = [True] * num_envs
        lobs = np.zeros((num_envs, venv.obs_dim))
        for t in range(horizon):
            n_active = int(venv.active.sum())
            if n_active == 0:
                break
            t0 = clock()
            vobs = venv.step(acts[t])[0]
            t1 = clock()
            for i, env in enumerate(loop_envs):
                if active[i]:
                    lobs[i], _, term, trunc, _ = env.step(acts[t, i])
                    if term or trunc:
                        active[i] = False
            t2 = clock()
            same &= bool(np.array_equal(lobs, vobs)) and active == venv.active.tolist()
            vec_ns.append((t1 - t0) / n_active)
            loop_ns.append((t2 - t1) / n_active)
            steps += n_active
    venv.close()
    vec_rate = 1e9 / statistics.median(vec_ns)
    loop_rate = 1e9 / statistics.median(loop_ns)
    return {"num_envs": num_envs, "env_steps": steps, "env_steps_per_s": vec_rate,
            "plain_loop_env_steps_per_s": loop_rate,
            "vector_overhead_ratio": loop_rate / vec_rate, "same_trajectories": same}


def bench_gym(total_steps: int, seed: int = 0) -> dict:
    """Gymnasium Ant-v5 vs our Ant, both via gymnasium.make, in the same run."""
    import gymnasium as gym

    import aedist_ros.sim  # noqa: F401  (registers aedist_ros/Ant-v0)

    note = None
    try:
        import imageio  # noqa: F401
    except ImportError:
        # gymnasium.envs.mujoco imports imageio at module level, only to save videos; it is not
        # in the project environment, so an empty stand-in lets Ant-v5 load (never rendered).
        sys.modules["imageio"] = types.ModuleType("imageio")
        note = ("imageio is not installed (gymnasium[mujoco] extra); an empty stand-in module "
                "was inserted so gymnasium.envs.mujoco imports (it is used only for videos)")
    try:
        theirs = gym.make("Ant-v5")
    except Exception as exc:  # report why Ant-v5 cannot run with this mujoco
        return {"error": f"gymnasium.make('Ant-v5') failed: {type(exc).__name__}: {exc}",
                "note": note}
    ours = gym.make("aedist_ros/Ant-v0", seed=seed)
    out = {"note": note}
    # lockstep: one step of each per iteration, each timed; an env whose episode ended is reset
    # (untimed). Medians of the per-step times are robust to preemption on a shared machine.
    # The raw entries step a second MjData of each model with the same action (ctrl + mj_step
    # x frame_skip), reset every 200 steps or when the torso leaves [0.2, 1.0].
    rng = np.random.default_rng(seed)
    clock = time.perf_counter_ns
    envs = {"ours": ours, "gym_ant_v5": theirs}
    raws = {k: (env.unwrapped.model if k != "ours" else env.unwrapped.physics.model,
                env.unwrapped.frame_skip) for k, env in envs.items()}
    raw_data = {k: mujoco.MjData(m) for k, (m, _) in raws.items()}
    times: dict[str, list[int]] = {k: [] for k in ("ours", "gym_ant_v5", "raw_ours",
                                                   "raw_gym_ant_v5")}
    for env in envs.values():
        env.reset(seed=seed)
    for i in range(total_steps):
        for k, env in envs.items():
            a = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            t0 = clock()
            _, _, term, trunc, _ = env.step(a)
            t1 = clock()
            model, fs = raws[k]
            data = raw_data[k]
            data.ctrl[:] = a
            mujoco.mj_step(model, data, fs)
            t2 = clock()
            times[k].append(t1 - t0)
            times["raw_" + k].append(t2 - t1)
            if term or trunc:
                env.reset(seed=seed + i)
            if i % 200 == 199 or not 0.2 <= data.qpos[2] <= 1.0:
                mujoco.mj_resetData(model, data)
    for k, v in times.items():
        out[f"{k}_steps_per_s"] = 1e9 / statistics.median(v)
    out["speedup_ours_vs_v5"] = out["ours_steps_per_s"] / out["gym_ant_v5_steps_per_s"]
    out["raw_speedup_ours_vs_v5"] = (out["raw_ours_steps_per_s"]
                                     / out["raw_gym_ant_v5_steps_per_s"])
    tu = theirs.unwrapped
    out["gym_ant_v5_obs_dim"] = int(tu.observation_space.shape[0])
    out["gym_ant_v5_integrator"] = mujoco.mjtIntegrator(int(tu.model.opt.integrator)).name
    out["ours_obs_dim"] = int(ours.observation_space.shape[0])
    out["ours_integrator"] = mujoco.mjtIntegrator(
        int(ours.unwrapped.physics.model.opt.integrator)).name
    theirs.close()
    ours.close()
    return out


def main(argv=None) -> dict:
    """Run every benchmark and print one JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="single-env steps to time")
    ap.add_argument("--quick", action="store_true", help="tiny run (smoke test)")
    ap.add_argument("--parallel-rounds", type=int, default=5,
                    help="alternating rounds of the parallel-stepping comparison")
    add_out_argument(ap)
    args = ap.parse_args(argv)
    steps = 400 if args.quick else args.steps
    rounds = 1 if args.quick else 3
    result = {
        "benchmark": "bench_sim_ant",
        "machine": machine(),
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,
        "single": bench_single(steps),
        # context: the same env on the classic Ant's RK4 integrator (slower physics, so the
        # same Python overhead is a smaller fraction)
        "single_rk4": bench_single(max(200, steps // 4), integrator="RK4"),
        "vector": [bench_vector(n, rounds) for n in (8, 40)],
        "gym": bench_gym(max(600, steps // 2)),
        # the old VectorTaskEnv, ParallelVectorEnv on 1 and 2 workers and gymnasium's
        # AsyncVectorEnv (2 workers) on the same envs, random actions (preset torque actions)
        "parallel": parallel_bench.bench_env_stepping(
            "ant_direction", {"action_scale": 150.0, "frame_skip": 2}, 8 if args.quick else 40,
            50 if args.quick else 200, 1 if args.quick else args.parallel_rounds),
    }
    return emit(result, args.out, indent=1)


if __name__ == "__main__":
    main()
