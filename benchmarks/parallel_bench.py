"""Shared parts of the parallel-sampling benchmarks (imported by bench_sim_*.py, bench_learn.py).

Three ways to step the same environments, measured alternately round by round in one process:

* ``old``: :class:`~aedist_ros.sim.base.VectorTaskEnv` (one process, the path before workers);
* ``workers_W``: :class:`~aedist_ros.sim.parallel.ParallelVectorEnv` with W workers;
  ``workers_2_block`` the same with ``spin_us=0`` (every wait blocks in the pipe read: the
  hand-off before the spin-then-block wait);
* ``threads_2``: the thread alternative (:class:`ThreadedVectorEnv`, 2 threads);
* ``gym_async_2``: Gymnasium's own ``gymnasium.vector.AsyncVectorEnv`` with 2 sub-environment
  processes (what a user would pick instead), over the same environment class and kwargs;
* ``ceiling_1`` / ``ceiling_2``: the machine's ceiling (:class:`Ceiling`): the same env work
  (same envs, tasks, reset seeds and actions, the workers' own stepping code) done by one
  independent process, and split round-robin between two independent processes started
  together that never communicate until they are done. ``ceiling_2 / ceiling_1`` is the best
  any 2-worker sampler can reach on this machine (steal time, shared caches, clock), and
  ``fraction_of_ceiling`` is the 2-worker sampler's speed-up as a fraction of it.

:func:`bench_env_stepping` steps them with random actions (no policy); :func:`bench_sampling`
collects the same trajectories (same tasks, trajectories per task, horizon and policy: a
100x100 Gaussian MLP, one forward per step over every environment of the batch) with
``BatchSampler`` at each worker count and with AsyncVectorEnv (2 environments at a time, the
two of a round on the same task). Rates are valid environment steps per wall second, medians
over rounds; the machine's load average is recorded with each result.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from typing import Any, Optional, Sequence

import gymnasium as gym
import numpy as np
import torch

from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler, total_steps
from aedist_ros.sim import FAMILIES, Task, VectorTaskEnv, env_class
from aedist_ros.sim.parallel import ParallelVectorEnv, _layout, _Slice, _views, available_cores

_CEILING_CHILD = "--ceiling-child"


def cpu_seconds(pids: Sequence[int] = ()) -> float:
    """CPU seconds used so far by this process plus the processes ``pids`` (Linux /proc)."""
    total = time.process_time()
    tick = os.sysconf("SC_CLK_TCK")
    for pid in pids:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / tick
        except (OSError, IndexError, ValueError):
            pass
    return total


def _pids(v) -> list[int]:
    if isinstance(v, ParallelVectorEnv):
        return [w.pid for w in v.workers]
    if isinstance(v, gym.vector.AsyncVectorEnv):
        return [p.pid for p in v.processes]
    if isinstance(v, BatchSampler):
        return [w.pid for venv in v._venvs.values() for w in venv.workers]
    return []


def load() -> float:
    """1-minute load average."""
    return round(os.getloadavg()[0], 2)


def worker_counts() -> list[int]:
    """1 and 2 workers (only 1 on a one-core machine)."""
    return [1, 2] if available_cores() >= 2 else [1]


def _make(family: str, env_kwargs: dict):
    cls = env_class(family)
    return lambda: cls(family=family, **env_kwargs)


class ThreadedVectorEnv:
    """The thread alternative: two halves of a VectorTaskEnv stepped by a 2-thread pool (MuJoCo
    releases the GIL inside ``mj_step``; the envs' Python code holds it)."""

    def __init__(self, make, num_envs: int, threads: int = 2) -> None:
        from concurrent.futures import ThreadPoolExecutor
        self.parts = [VectorTaskEnv(make, len(ix)) for ix in
                      np.array_split(np.arange(num_envs), threads)]
        self.pool = ThreadPoolExecutor(threads)

    @property
    def active(self) -> np.ndarray:
        return np.concatenate([p.active for p in self.parts])

    def set_tasks(self, tasks) -> None:
        i = 0
        for p in self.parts:
            p.set_tasks(tasks[i:i + p.num_envs])
            i += p.num_envs

    def reset(self, seed: int) -> None:
        i = 0
        for p in self.parts:
            p.reset(seed=seed + i)
            i += p.num_envs

    def step(self, actions: np.ndarray) -> None:
        bounds = np.cumsum([0] + [p.num_envs for p in self.parts])
        futs = [self.pool.submit(p.step, actions[a:b])
                for p, a, b in zip(self.parts, bounds[:-1], bounds[1:])]
        for f in futs:
            f.result()

    def close(self) -> None:
        self.pool.shutdown()
        for p in self.parts:
            p.close()


def _gym_async(family: str, env_kwargs: dict, n: int = 2):
    # spawned workers: forking a process that holds a meta-iteration's rollouts fails with
    # ENOMEM under the kernel's overcommit heuristic (bench_learn after the Ant iteration)
    return gym.vector.AsyncVectorEnv([_make(family, env_kwargs)] * n, shared_memory=True,
                                     context="spawn")


def _round_async(venv, tasks: Sequence[Any], trajs: int, horizon: int, seed: int,
                 act_fn) -> int:
    """Roll ``trajs`` trajectories of each task through a 2-env AsyncVectorEnv."""
    steps = 0
    n = venv.num_envs
    k = 0
    for task in tasks:
        for _ in range(0, trajs, n):
            obs, _ = venv.reset(seed=[seed + k + j for j in range(n)],
                                options={"task": task.to_dict()})
            k += n
            alive = np.ones(n, dtype=bool)
            for _t in range(horizon):
                obs, _, term, trunc, _ = venv.step(act_fn(obs))
                steps += int(alive.sum())
                alive &= ~(term | trunc)
                if not alive.any():
                    break
    return steps


def _time_async(gym_env, rates: dict, cpu: dict, tasks, trajs: int, horizon: int, seed: int,
                act) -> None:
    """One timed :func:`_round_async` round of AsyncVectorEnv: env steps/s and CPU us per env
    step appended under ``gym_async_2``."""
    c0, t0 = cpu_seconds(_pids(gym_env)), time.perf_counter()
    count = _round_async(gym_env, tasks, trajs, horizon, seed, act)
    rates["gym_async_2"].append(count / (time.perf_counter() - t0))
    cpu["gym_async_2"].append((cpu_seconds(_pids(gym_env)) - c0) / count * 1e6)


def _run_ceilings(ceilings: dict, r: int, rates: dict, cpu: dict) -> None:
    """Round ``r`` of every :class:`Ceiling`: env steps/s and CPU us per env step appended."""
    for name, c in ceilings.items():
        count, wall, cpu_s = c.run(r)
        rates[name].append(count / wall)
        cpu[name].append(cpu_s / count * 1e6)


def _round_actions(seed: int, r: int, steps: int, num_envs: int, a_dim: int) -> np.ndarray:
    """The random actions of round ``r`` (the same for every path of a round)."""
    return np.random.default_rng([seed, r]).uniform(-1, 1, size=(steps, num_envs, a_dim))


def _ceiling_child(cfg_text: str) -> None:  # pragma: no cover - a benchmark subprocess
    """One independent stepping process: builds its envs (``index`` of the batch), then per
    line ``R`` on stdin draws round R's actions, answers ``ready``, waits for ``go``, resets
    and steps its envs with the workers' own code (:class:`_Slice`), answers ``steps cpu_s``."""
    cfg = json.loads(cfg_text)
    family, kw, n, index = cfg["family"], cfg["env_kwargs"], cfg["num_envs"], cfg["index"]
    make = _make(family, kw)
    probe = make()
    tasks = [Task.from_dict(t) for t in cfg["tasks"]]
    d = int(np.prod(probe.observation_space.shape))
    a_dim = int(np.prod(probe.action_space.shape))
    probe.close()
    envs = [make() for _ in index]
    sl = _Slice(envs, np.asarray(index, dtype=np.int64), _views(bytearray(_layout(n, d, a_dim)[1]),
                                                                n, d, a_dim))
    sl.set_tasks([tasks[i] for i in index])
    act = sl.bufs["act"]
    print("built", flush=True)
    for line in sys.stdin:
        r = int(line)
        acts = _round_actions(cfg["seed"], r, cfg["steps"], n, a_dim)
        print("ready", flush=True)
        sys.stdin.readline()                            # "go"
        c0 = time.process_time()
        sl.reset(cfg["seed"] + 1000 * r)
        count = 0
        for a in acts:
            active = int(sl.bufs["active"][sl.index].sum())
            if active == 0:
                break
            act[:] = a
            sl.step()
            count += active
        print(count, time.process_time() - c0, flush=True)


class Ceiling:
    """``procs`` independent processes stepping the batch's envs round-robin (see module doc).

    Each keeps its envs for the whole benchmark; :meth:`run` times one round from the moment
    every process has its actions ready (``go`` written to all) until all have answered."""

    def __init__(self, family: str, env_kwargs: dict, tasks: Sequence[Any], steps: int,
                 procs: int, seed: int = 0) -> None:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                   MKL_NUM_THREADS="1")
        self.procs = []
        num_envs = len(tasks)
        for k in range(procs):
            cfg = {"family": family, "env_kwargs": env_kwargs, "num_envs": num_envs,
                   "tasks": [t.to_dict() for t in tasks],
                   "index": list(range(k, num_envs, procs)), "seed": seed, "steps": steps}
            self.procs.append(subprocess.Popen(
                [sys.executable, os.path.abspath(__file__), _CEILING_CHILD, json.dumps(cfg)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env))
        for p in self.procs:
            self._expect(p, "built")

    @staticmethod
    def _expect(p, what: str) -> str:
        line = p.stdout.readline()
        if not line or (what and line.strip() != what):
            raise RuntimeError(f"ceiling process {p.pid} answered {line!r}, expected {what!r}")
        return line

    def run(self, r: int) -> tuple[int, float, float]:
        """Round ``r``: ``(env steps, wall s, CPU s of all processes)``."""
        for p in self.procs:
            p.stdin.write(f"{r}\n")
            p.stdin.flush()
        for p in self.procs:
            self._expect(p, "ready")
        t0 = time.perf_counter()
        for p in self.procs:
            p.stdin.write("go\n")
            p.stdin.flush()
        answers = [self._expect(p, "").split() for p in self.procs]
        wall = time.perf_counter() - t0
        return (sum(int(a[0]) for a in answers), wall, sum(float(a[1]) for a in answers))

    def close(self) -> None:
        for p in self.procs:
            p.stdin.close()
            p.wait()


def bench_env_stepping(family: str, env_kwargs: dict, num_envs: int, steps: int,
                       rounds: int, seed: int = 0) -> dict:
    """Random-action env steps/s: old VectorTaskEnv, ParallelVectorEnv 1/2, AsyncVectorEnv 2,
    and the machine's ceiling (one vs two independent processes, :class:`Ceiling`)."""
    make = _make(family, env_kwargs)
    probe = make()
    tasks = probe.sample_tasks(num_envs, np.random.default_rng(seed))
    a_dim = int(np.prod(probe.action_space.shape))
    probe.close()
    envs: dict[str, Any] = {"old": VectorTaskEnv(make, num_envs),
                            "threads_2": ThreadedVectorEnv(make, num_envs)}
    for w in worker_counts():
        envs[f"workers_{w}"] = ParallelVectorEnv(FAMILIES[family], family, env_kwargs,
                                                 num_envs, w)
    if "workers_2" in envs:             # the same without the spin (always a blocking wait)
        envs["workers_2_block"] = ParallelVectorEnv(FAMILIES[family], family, env_kwargs,
                                                    num_envs, 2, spin_us=0)
    for v in envs.values():
        v.set_tasks(tasks)
    gym_env = _gym_async(family, env_kwargs)
    ceilings = {f"ceiling_{w}": Ceiling(family, env_kwargs, tasks, steps, w, seed)
                for w in worker_counts()}
    rng = np.random.default_rng(seed)
    rates: dict[str, list[float]] = {k: [] for k in list(envs) + ["gym_async_2"]
                                     + list(ceilings)}
    cpu: dict[str, list[float]] = {k: [] for k in rates}
    loads = [load()]
    for r in range(rounds):
        acts = _round_actions(seed, r, steps, num_envs, a_dim)
        _run_ceilings(ceilings, r, rates, cpu)
        for name, v in envs.items():
            c0, t0 = cpu_seconds(_pids(v)), time.perf_counter()
            v.reset(seed=seed + 1000 * r)
            count = 0
            for a in acts:
                active = int(v.active.sum())
                if active == 0:
                    break
                v.step(a)
                count += active
            rates[name].append(count / (time.perf_counter() - t0))
            cpu[name].append((cpu_seconds(_pids(v)) - c0) / count * 1e6)
        # the same number of env steps through gymnasium's AsyncVectorEnv, 2 at a time
        it = iter(rng.uniform(-1, 1, size=(steps * num_envs, 2, a_dim)))
        _time_async(gym_env, rates, cpu, tasks[: max(1, num_envs // 2)], 2, steps, seed,
                    lambda obs: next(it))
        loads.append(load())
    for v in envs.values():
        v.close()
    for c in ceilings.values():
        c.close()
    gym_env.close()
    return _summary({"family": family, "env_kwargs": env_kwargs, "num_envs": num_envs,
                     "steps_per_round": steps, "rounds": rounds}, rates, loads, cpu)


def bench_handoff(family: str, env_kwargs: dict, num_envs: int, steps: int, rounds: int,
                  seed: int = 0) -> dict:
    """Where a 2-worker batch step's wall time goes, spin-then-block (default) vs blocking.

    Each batch step of :class:`ParallelVectorEnv` is split, in the calling process, into
    ``send`` (actions into the shared buffer, one message per worker), ``own`` (worker 0's
    envs, stepped here), ``wait`` (until every other worker has answered) and ``copy`` (the
    returned arrays); medians over all steps of all rounds, microseconds per batch step.
    ``worker_cpu_us`` is worker 1's CPU per batch step (its env work plus its waiting)."""
    if available_cores() < 2:
        return {"skipped": "needs 2 cores"}
    probe = _make(family, env_kwargs)()
    tasks = probe.sample_tasks(num_envs, np.random.default_rng(seed))
    a_dim = int(np.prod(probe.action_space.shape))
    probe.close()
    out: dict[str, Any] = {"family": family, "num_envs": num_envs, "steps_per_round": steps,
                           "rounds": rounds, "load_average": [load()]}
    variants = {"spin": ParallelVectorEnv(FAMILIES[family], family, env_kwargs, num_envs, 2),
                "block": ParallelVectorEnv(FAMILIES[family], family, env_kwargs, num_envs, 2,
                                           spin_us=0)}
    parts: dict[str, dict[str, list[float]]] = {
        k: {p: [] for p in ("send", "own", "wait", "copy", "total")} for k in variants}
    wcpu: dict[str, list[float]] = {k: [] for k in variants}
    clock = time.perf_counter
    for v in variants.values():
        v.set_tasks(tasks)
    for r in range(rounds):
        acts = _round_actions(seed, r, steps, num_envs, a_dim)
        for name, v in variants.items():
            v.reset(seed=seed + 1000 * r)
            b, rec = v._b, parts[name]
            c0, n_steps = cpu_seconds(_pids(v)) - time.process_time(), 0
            for a in acts:
                if not b["active"].any():
                    break
                t0 = clock()
                b["act"][:] = a
                for wk in v.workers:
                    wk.send(["step"])
                t1 = clock()
                v._run_own(v._own.step)
                t2 = clock()
                v._gather("step", extra_s=0.25 * (t2 - t1) if v.spin_s > 0 else 0.0)
                t3 = clock()
                (b["obs"].copy(), b["rew"].copy(), b["term"].astype(bool),
                 b["trunc"].astype(bool))
                t4 = clock()
                for key, x in (("send", t1 - t0), ("own", t2 - t1), ("wait", t3 - t2),
                               ("copy", t4 - t3), ("total", t4 - t0)):
                    rec[key].append(x * 1e6)
                n_steps += 1
            wcpu[name].append((cpu_seconds(_pids(v)) - time.process_time() - c0)
                              / max(n_steps, 1) * 1e6)
        out["load_average"].append(load())
    for v in variants.values():
        v.close()
    for name in variants:
        out[name] = {k: round(statistics.median(x), 1) for k, x in parts[name].items()}
        out[name]["worker_cpu_us"] = round(statistics.median(wcpu[name]), 1)
    return out


def _summary(head: dict, rates: dict, loads: list, cpu: dict) -> dict:
    """Medians; ``cpu_us_per_step`` counts every process involved (parent and workers), so
    ``cpu_efficiency_2_workers`` (1-worker CPU / 2-worker CPU per step) is what the hand-off
    costs whatever the load; ``2 x`` it bounds the 2-worker speed-up on two idle cores.
    ``*_per_round`` speed-ups are medians of the ratios within each round (the two paths of a
    round ran a few seconds apart, so they share the machine's state more than medians do)."""
    med = {k: round(statistics.median(v)) for k, v in rates.items()}
    per_round = {k: [round(x) for x in v] for k, v in rates.items()}
    cpu_med = {k: round(statistics.median(v), 1) for k, v in cpu.items()}
    out = dict(head, steps_per_s=med, per_round=per_round, cpu_us_per_step=cpu_med,
               load_average=loads)
    if "workers_2" in cpu_med:
        out["cpu_efficiency_2_workers"] = round(cpu_med["workers_1"] / cpu_med["workers_2"], 3)
    if "threads_2" in med:
        out["speedup_threads_2_vs_old"] = round(med["threads_2"] / med["old"], 3)
    if "workers_2" in med:
        out["speedup_2_vs_1_workers"] = round(med["workers_2"] / med["workers_1"], 3)
        out["speedup_2_workers_vs_gym_async_2"] = round(med["workers_2"] / med["gym_async_2"],
                                                        3)
        out["speedup_2_vs_1_workers_per_round"] = _ratio(rates, "workers_2", "workers_1")
    if "ceiling_2" in med:
        out["ceiling_speedup_2_vs_1"] = round(med["ceiling_2"] / med["ceiling_1"], 3)
        out["ceiling_speedup_2_vs_1_per_round"] = _ratio(rates, "ceiling_2", "ceiling_1")
        out["fraction_of_ceiling"] = round(out["speedup_2_vs_1_workers"]
                                           / out["ceiling_speedup_2_vs_1"], 3)
        out["fraction_of_ceiling_per_round"] = round(
            out["speedup_2_vs_1_workers_per_round"] / out["ceiling_speedup_2_vs_1_per_round"],
            3)
    return out


def _ratio(rates: dict, a: str, b: str) -> float:
    return round(statistics.median(x / y for x, y in zip(rates[a], rates[b])), 3)


def bench_sampling(family: str, env_kwargs: dict, num_tasks: int, trajs: int, horizon: int,
                   rounds: int, seed: int = 0, hidden=(100, 100)) -> dict:
    """Trajectory collection with the same policy: BatchSampler (1, 2 workers) vs Async.

    ``serial_share``: the 1-worker sampler's wall time outside its vector env's ``step``,
    ``reset`` and ``set_tasks`` (policy forward, noise, buffers, baseline fit, GAE: what
    stays in the calling process
    whatever the worker count), as a share of its whole ``sample`` call, median over rounds;
    ``amdahl_bound_2_workers`` = 1 / (serial + (1 - serial) / ceiling speed-up) is then the
    best the 2-worker sampler can do on this machine without overlapping that part."""
    samplers = {f"workers_{w}": BatchSampler(family, trajs, horizon, env_kwargs, seed=seed,
                                             num_workers=w) for w in worker_counts()}
    first = next(iter(samplers.values()))
    torch.manual_seed(seed)
    policy = GaussianMLPPolicy(first.obs_dim, first.act_dim, hidden)
    tasks = first.sample_tasks(num_tasks, np.random.default_rng(seed))
    for s in samplers.values():
        s.sample(policy, tasks)                        # warm-up: builds the envs and workers
    in_step = [0.0]
    for venv in first._venvs.values():                 # the 1-worker sampler's env time
        for name in ("step", "reset", "set_tasks"):
            setattr(venv, name, _timed(getattr(venv, name), in_step))
    serial: list[float] = []
    kw = dict(first.env_kwargs)
    gym_env = _gym_async(family, kw)
    # the machine's ceiling for this env work: the same envs (tasks x trajs) and horizon,
    # random actions, in one vs two independent processes
    ceilings = {f"ceiling_{w}": Ceiling(family, kw, [t for t in tasks for _ in range(trajs)],
                                        horizon, w, seed) for w in worker_counts()}
    std = np.exp(policy.log_std.detach().double().numpy())
    noise = np.random.default_rng(seed + 1)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            mean = policy.mean_log_std(torch.as_tensor(obs, dtype=policy.dtype))[0]
            mean = mean.double().numpy()
        return mean + std * noise.standard_normal(mean.shape)
    rates: dict[str, list[float]] = {k: [] for k in list(samplers) + ["gym_async_2"]
                                     + list(ceilings)}
    cpu: dict[str, list[float]] = {k: [] for k in rates}
    loads = [load()]
    same: Optional[bool] = True
    for r in range(rounds):
        _run_ceilings(ceilings, r, rates, cpu)
        results = {}
        for name, s in samplers.items():
            in_step[0] = 0.0
            c0, t0 = cpu_seconds(_pids(s)), time.perf_counter()
            eps = s.sample(policy, tasks)
            wall = time.perf_counter() - t0
            if s is first:
                serial.append(1.0 - in_step[0] / wall)
            rates[name].append(total_steps(eps) / wall)
            cpu[name].append((cpu_seconds(_pids(s)) - c0) / total_steps(eps) * 1e6)
            results[name] = eps
        if len(results) == 2:
            a, b = results.values()
            same = same and all(torch.equal(x.obs, y.obs) and torch.equal(x.actions, y.actions)
                                for x, y in zip(a, b))
        _time_async(gym_env, rates, cpu, tasks, trajs, horizon, seed, act)
        loads.append(load())
    for s in samplers.values():
        s.close()
    for c in ceilings.values():
        c.close()
    gym_env.close()
    out = _summary({"family": family, "env_kwargs": kw, "num_tasks": num_tasks,
                    "trajs_per_task": trajs, "horizon": horizon, "rounds": rounds,
                    "policy": f"GaussianMLP {list(hidden)}"}, rates, loads, cpu)
    out["bitwise_equal_1_vs_2_workers"] = same if len(samplers) == 2 else None
    out["serial_share"] = round(statistics.median(serial), 4)
    if "ceiling_speedup_2_vs_1" in out:
        c = out["ceiling_speedup_2_vs_1"]
        out["amdahl_bound_2_workers"] = round(1.0 / (out["serial_share"]
                                                     + (1.0 - out["serial_share"]) / c), 3)
    return out


def _timed(fn, acc: list):
    """``fn`` adding its wall time to ``acc[0]``."""
    def wrapped(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[0] += time.perf_counter() - t0
    return wrapped


def main(argv=None) -> dict:
    """Env stepping only (Ant and tensegrity), one JSON object: the quick comparison of the
    old path, 2 threads, 1 and 2 worker processes, AsyncVectorEnv and the machine's ceiling,
    plus where a 2-worker step's time goes (``handoff_*``)."""
    import argparse

    from benchlib import add_out_argument, emit, machine
    ap = argparse.ArgumentParser(description=main.__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds")
    add_out_argument(ap)
    ap.add_argument("--sampling", action="store_true",
                    help="also the sampler with a policy (bench_learn.py's parallel_sampler "
                         "settings: ant_direction 10 x 40 x 200, tensegrity 10 x 10 x 100)")
    ap.add_argument("--sampling-only", action="store_true",
                    help="only the sampler part of --sampling (no env-stepping rounds)")
    args = ap.parse_args(argv)
    out = {"machine": machine(f"{available_cores()} available")}
    if not args.sampling_only:
        ant_kw = {"action_scale": 150.0, "frame_skip": 2}
        out.update({
            "ant_direction": bench_env_stepping("ant_direction", ant_kw, 40, 100, args.rounds),
            "tensegrity_incline": bench_env_stepping("tensegrity_incline", {}, 20, 25,
                                                     args.rounds),
            "handoff_ant_direction": bench_handoff("ant_direction", ant_kw, 40, 100,
                                                   args.rounds),
            "handoff_tensegrity_incline": bench_handoff("tensegrity_incline", {}, 20, 25,
                                                        args.rounds)})
    if args.sampling or args.sampling_only:
        from aedist_ros.learn.config import load_preset
        out["sampling_ant_direction"] = bench_sampling(
            "ant_direction", load_preset("ant_direction").env_kwargs, 10, 40, 200, args.rounds)
        out["sampling_tensegrity_incline"] = bench_sampling("tensegrity_incline", {}, 10, 10,
                                                            100, args.rounds)
    return emit(out, args.out, indent=1)


if __name__ == "__main__":
    if sys.argv[1:2] == [_CEILING_CHILD]:
        _ceiling_child(sys.argv[2])
    else:
        main()
