"""Why the Ant presets act in N m: the two action conventions side by side.

For action_scale 1 (normalised control, 0.05 s step) and 150 (torques in N m as in
cbfinn/maml_rl, 0.02 s step) it measures, on ant_direction forward: the length and return of
episodes under a unit-std Gaussian random policy (the initial MAML policy's noise), and the
learning curve of single-task TRPO (params/experts/ant_direction.yaml with 20 trajectories per
iteration). Prints one JSON object. Usage:
    OMP_NUM_THREADS=1 .venv/bin/python scripts/ant_action_scale_check.py [--iterations 60]
"""
import argparse
import json

import numpy as np

from aedist_ros.learn.experts import load_expert_config, train_expert
from aedist_ros.sim.ant import AntEnv
from aedist_ros.sim.base import Task

CONVENTIONS = {"normalised": {"action_scale": 1.0, "frame_skip": 5},
               "torque_N_m": {"action_scale": 150.0, "frame_skip": 2}}


def random_episodes(env_kwargs: dict, episodes: int = 20) -> dict:
    env = AntEnv("ant_direction", task=Task.make("ant_direction", direction=1.0), seed=0,
                 **env_kwargs)
    rng = np.random.default_rng(0)
    lengths, returns = [], []
    for ep in range(episodes):
        env.reset(seed=ep)
        ret, t = 0.0, 0
        for t in range(200):
            _, r, term, trunc, _ = env.step(rng.normal(size=8))
            ret += r
            if term or trunc:
                break
        lengths.append(t + 1)
        returns.append(ret)
    return {"mean_length": float(np.mean(lengths)), "mean_return": float(np.mean(returns))}


def trpo_curve(env_kwargs: dict, iterations: int) -> dict:
    cfg = load_expert_config("ant_direction").replace(
        env_kwargs=env_kwargs, iterations=iterations, trajs_per_task=20)
    _, info = train_expert(Task.make("ant_direction", direction=1.0), cfg)
    c = info["curve"]
    k = max(1, len(c) // 10)
    return {"first_10pct": float(np.mean(c[:k])), "last_10pct": float(np.mean(c[-k:])),
            "env_steps": int(info["env_steps"][-1])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--iterations", type=int, default=60, help="TRPO iterations")
    args = ap.parse_args()
    out = {name: {"env_kwargs": kw, "random_policy": random_episodes(kw),
                  "trpo": trpo_curve(kw, args.iterations)}
           for name, kw in CONVENTIONS.items()}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
