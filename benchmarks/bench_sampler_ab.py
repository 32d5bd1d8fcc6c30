"""A/B of the reference sampling against a baseline checkout, interleaved; prints one JSON object.

Two long-lived server processes sample the reference ant_direction batch (``--tasks`` x
``--trajs`` trajectories x ``--horizon`` steps, the preset's torque actions, ``--workers``
workers, the same policy and seeds): one imports the package from ``--baseline`` (a checkout
of the commit to compare against, e.g. ``git worktree add ../base HEAD~3``), the other from
this repository. Each builds its envs once; then they sample alternately, ABBA order, one
``BatchSampler.sample`` call at a time (the other server waits), ``--rounds`` calls each. Every
call reports its wall and CPU seconds (the server and its workers) and a digest of the
episodes: the two trees must sample bitwise the same episodes (``same_episodes``).

``ratio_wall`` / ``ratio_cpu`` are the medians of baseline / this tree over the pairs of
neighbouring calls (above 1: this tree is faster). The load average is recorded beside every
call: on a shared machine read the ratios, not the seconds.

Usage: ``.venv/bin/python benchmarks/bench_sampler_ab.py --baseline DIR [--baseline-commit SHA]
[--rounds 4]
[--tasks 40] [--trajs 40] [--horizon 200] [--workers 2] [--out FILE]``
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time

from benchlib import add_out_argument, emit, machine, ROOT


def serve(args) -> None:
    """Server side: build the sampler, answer one line of JSON per 'sample' line on stdin."""
    import numpy as np
    import torch

    from aedist_ros.learn.config import load_preset
    from aedist_ros.learn.policy import GaussianMLPPolicy
    from aedist_ros.learn.sampler import BatchSampler, total_steps

    torch.set_num_threads(1)
    cfg = load_preset("ant_direction")
    sampler = BatchSampler("ant_direction", args.trajs, args.horizon, cfg.env_kwargs, seed=0,
                           num_workers=args.workers)
    torch.manual_seed(0)
    policy = GaussianMLPPolicy(sampler.obs_dim, sampler.act_dim, cfg.hidden_sizes,
                               cfg.activation, cfg.init_std)
    tasks = sampler.sample_tasks(args.tasks, np.random.default_rng(0))
    sampler.vector_env(args.tasks)
    pids = [w.pid for v in sampler._venvs.values() for w in v.workers]

    def cpu() -> float:
        total = time.process_time()
        tick = os.sysconf("SC_CLK_TCK")
        for pid in pids:
            with open(f"/proc/{pid}/stat") as fh:
                f = fh.read().rsplit(")", 1)[1].split()
            total += (int(f[11]) + int(f[12])) / tick
        return total

    print(json.dumps({"ready": True, "module": sys.modules["aedist_ros"].__file__}), flush=True)
    for line in sys.stdin:
        if line.strip() != "sample":
            break
        load0 = os.getloadavg()[0]
        c0, t0 = cpu(), time.perf_counter()
        eps = sampler.sample(policy, tasks)
        wall, used = time.perf_counter() - t0, cpu() - c0
        h = hashlib.sha256()
        for e in eps:
            for x in (e.obs, e.actions, e.rewards, e.mask, e.advantages):
                h.update(x.numpy().tobytes())
        print(json.dumps({"wall_s": round(wall, 3), "cpu_s": round(used, 3),
                          "steps": total_steps(eps), "digest": h.hexdigest()[:16],
                          "load_average_before": round(load0, 2),
                          "load_average": round(os.getloadavg()[0], 2)}), flush=True)
    sampler.close()


def _start(tree: str, args) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [tree] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    cmd = [sys.executable, os.path.abspath(__file__), "--serve", "--tasks", str(args.tasks),
           "--trajs", str(args.trajs), "--horizon", str(args.horizon),
           "--workers", str(args.workers)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env=env, cwd=tree)
    ready = json.loads(proc.stdout.readline())
    if not ready.get("ready"):
        raise SystemExit(f"server for {tree} did not start")
    return proc


def _call(proc: subprocess.Popen) -> dict:
    proc.stdin.write("sample\n")
    proc.stdin.flush()
    line = proc.stdout.readline()
    if not line:
        raise SystemExit("a sampling server stopped")
    return json.loads(line)


def main() -> None:
    """Parse the arguments, run the interleaved A/B (or serve) and print the JSON object."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="checkout of the baseline commit (its root folder)")
    ap.add_argument("--baseline-commit", default=None,
                    help="the baseline's commit, recorded (default: git rev-parse in it)")
    ap.add_argument("--rounds", type=int, default=4, help="sample calls per tree (default 4)")
    ap.add_argument("--tasks", type=int, default=40)
    ap.add_argument("--trajs", type=int, default=40)
    ap.add_argument("--horizon", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--serve", action="store_true", help=argparse.SUPPRESS)
    add_out_argument(ap)
    args = ap.parse_args()
    if args.serve:
        serve(args)
        return
    marker = os.path.join(args.baseline or "", "aedist_ros", "learn", "sampler.py")
    if not args.baseline or not os.path.isfile(marker):
        raise SystemExit(f"--baseline must be a checkout of this repository, got "
                         f"{args.baseline!r}")
    if args.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {args.rounds}")
    base = _start(os.path.abspath(args.baseline), args)
    new = _start(ROOT, args)
    rows = {"baseline": [], "this": []}
    try:
        for r in range(args.rounds):
            order = (("baseline", base), ("this", new)) if r % 2 == 0 else \
                (("this", new), ("baseline", base))
            for name, proc in order:
                rows[name].append(_call(proc))
    finally:
        for proc in (base, new):
            proc.stdin.close()
            proc.wait(timeout=60)

    def ratio(key: str) -> float:
        return round(statistics.median(b[key] / n[key] for b, n in
                                       zip(rows["baseline"], rows["this"])), 3)
    rev = subprocess.run(["git", "-C", os.path.abspath(args.baseline), "rev-parse", "HEAD"],
                         capture_output=True, text=True).stdout.strip() or args.baseline_commit
    emit({"machine": machine(), "what": f"ant_direction reference sampling, {args.tasks} tasks "
          f"x {args.trajs} trajectories x {args.horizon} steps, {args.workers} worker(s), one "
          "BatchSampler.sample call per entry, trees alternately (ABBA)",
          "baseline_commit": rev, "runs": rows,
          "same_episodes": [b["digest"] == n["digest"] for b, n in
                            zip(rows["baseline"], rows["this"])],
          "ratio_wall": ratio("wall_s"), "ratio_cpu": ratio("cpu_s")}, args.out)


if __name__ == "__main__":
    main()
