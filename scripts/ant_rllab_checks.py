"""Cheap checks of rllab's Ant (aedist_ros/AntRllab-v0) against the reference, before long runs.

1. ``random_init``: the step-0 return of a freshly initialised policy (std 1), averaged over
   both directions (the reference's random-init row: 3.1). Two estimates:
   ``paired``: every episode is scored under direction +1 and -1 (the trajectory does not
   depend on the direction, so the direction-averaged return is the survive bonus plus the
   costs: a low-variance estimate), for several policy seeds; ``sampled``: the reference's
   protocol, ``--tasks`` tasks drawn from {-1, +1} with 20 trajectories each.
2. ``zero_action``: length and return of zero-action episodes (they must last 200 steps).
3. ``trpo``: 20 single-task TRPO iterations on direction +1, rllab's Ant against the project
   Ant's torque preset (action_scale 150, frame_skip 2), the same seeds and batch. ``slope``:
   the least-squares slope of the training return per iteration (every iteration counts);
   ``rise``: the mean of the last 5 iterations minus that of the first 5. Single iterations
   of 50 trajectories are noisy (the first version of this check took the last-5 mean minus
   the first iteration, and its first iteration of rllab's Ant happened to be high).

With ``--family velocity`` (ant_velocity_rllab, v_goal ~ U(0, 3)) the check is the random-init
row of the velocity table (reference: -78.6): ``paired`` scores every episode under the
expectation over v_goal of ``-|v_x - v_goal|`` (the trajectory does not depend on v_goal, so
the goal-averaged return is exact given the trajectory), ``sampled`` is the reference's
protocol as above; and the zero-action check.

Prints one JSON object (``--out`` also writes it). Usage:
    OMP_NUM_THREADS=1 .venv/bin/python scripts/ant_rllab_checks.py \\
        --out results/maml_ant_direction_rllab/checks.json
    OMP_NUM_THREADS=1 .venv/bin/python scripts/ant_rllab_checks.py --family velocity \\
        --out results/maml_ant_velocity_rllab/checks.json
"""
import argparse
import json
import time

import numpy as np
import torch

from aedist_ros.learn.experts import load_expert_config, train_expert
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.sim.ant_rllab import AntRllabEnv
from aedist_ros.sim.base import Task

FAMILY = "ant_direction_rllab"
VELOCITY_FAMILY = "ant_velocity_rllab"
#: the reference's random-init step-0 rows (cbfinn/maml_rl, ../shared/reference/maml-rl.md)
REFERENCE_RANDOM_STEP0 = {FAMILY: 3.1, VELOCITY_FAMILY: -78.6}
TORQUE_PRESET = {"family": "ant_direction", "env_kwargs": {"action_scale": 150.0,
                                                           "frame_skip": 2}}


def policy_for(env, seed: int) -> GaussianMLPPolicy:
    """The initial MAML policy (100x100 ReLU, std 1) with torch seed ``seed``."""
    torch.manual_seed(seed)
    return GaussianMLPPolicy(env.observation_space.shape[0], env.action_space.shape[0],
                             (100, 100), "relu", 1.0)


def _random_episodes(env, seed: int, episodes: int, horizon: int, step_terms) -> tuple:
    """``episodes`` episodes of the seed-``seed`` initial policy on ``env`` (reset seeds
    ``seed * 10000 + episode``); ``step_terms(reward, info)`` gives each step's values, summed
    per episode. Returns ``(sums (episodes, k), lengths)``."""
    policy = policy_for(env, seed)
    rng = np.random.default_rng(seed)
    sums, lens = [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed * 10_000 + ep)
        total, t = None, 0
        for t in range(horizon):
            with torch.no_grad():
                mean, log_std = policy.mean_log_std(torch.as_tensor(obs, dtype=policy.dtype))
            std = np.exp(log_std.detach().numpy())
            obs, r, term, trunc, info = env.step(mean.numpy() + std * rng.standard_normal(8))
            terms = step_terms(r, info)
            total = list(terms) if total is None else [a + b for a, b in zip(total, terms)]
            if term or trunc:
                break
        sums.append(total)
        lens.append(t + 1)
    return np.asarray(sums, dtype=float), lens


def paired_random_return(seed: int, episodes: int, horizon: int = 200) -> dict:
    """Direction-averaged step-0 return of the seed-``seed`` initial policy (paired estimate)."""
    env = AntRllabEnv(FAMILY, task=Task.make(FAMILY, direction=1.0), seed=seed,
                      horizon=horizon)
    sums, lens = _random_episodes(
        env, seed, episodes, horizon,
        lambda r, info: (r - info["reward_forward"], info["reward_forward"]))
    rets, fwd = sums[:, 0], sums[:, 1]   # (return under +1 + return under -1) / 2; forward
    return {"seed": seed, "episodes": episodes, "direction_averaged_return": float(np.mean(rets)),
            "mean_length": float(np.mean(lens)),
            "forward_return_std": float(np.std(fwd))}


def expected_velocity_error(v: float, hi: float = 3.0) -> float:
    """E|v - g| for g ~ U(0, hi): the velocity term of ant_velocity_rllab averaged over its
    task distribution."""
    if v <= 0.0:
        return hi / 2 - v
    if v >= hi:
        return v - hi / 2
    return (v * v + (hi - v) ** 2) / (2 * hi)


def paired_velocity_random_return(seed: int, episodes: int, horizon: int = 200) -> dict:
    """Goal-averaged step-0 return of the seed-``seed`` initial policy on ant_velocity_rllab:
    each step's ``-|v_x - v_goal|`` replaced by its expectation over v_goal ~ U(0, 3)."""
    env = AntRllabEnv(VELOCITY_FAMILY, task=Task.make(VELOCITY_FAMILY, velocity=0.0),
                      seed=seed, horizon=horizon)

    def goal_averaged(r, info):
        v = -info["reward_velocity_error"]           # |v_x - 0| = |v_x| under goal 0
        vx = float(env._data.subtree_linvel[env._torso, 0])  # the COM velocity
        assert abs(abs(vx) - v) < 1e-9
        return (r - info["reward_velocity_error"] - expected_velocity_error(vx),)
    sums, lens = _random_episodes(env, seed, episodes, horizon, goal_averaged)
    return {"seed": seed, "episodes": episodes,
            "goal_averaged_return": float(np.mean(sums[:, 0])),
            "mean_length": float(np.mean(lens))}


def sampled_random_return(seed: int, tasks: int, trajs: int, family: str = FAMILY) -> dict:
    """The reference's protocol: ``tasks`` tasks drawn from the family's distribution
    (directions uniformly, velocities U(0, 3)), ``trajs`` each."""
    sampler = BatchSampler(family, trajs, 200, seed=seed)
    policy = policy_for(sampler.env, seed)
    draw = sampler.sample_tasks(tasks, np.random.default_rng(seed))
    eps = sampler.sample(policy, draw)
    per_task = [e.mean_return() for e in eps]
    out = {"seed": seed, "tasks": tasks, "trajs_per_task": trajs,
           "mean_return": float(np.mean(per_task)),
           "std_over_tasks": float(np.std(per_task))}
    if family == FAMILY:
        out["forward_tasks"] = int(sum(t.p["direction"] > 0 for t in draw))
    return out


def zero_action(episodes: int = 5, family: str = FAMILY) -> dict:
    task = Task.make(family, **({"direction": 1.0} if family == FAMILY else {"velocity": 1.5}))
    env = AntRllabEnv(family, task=task, seed=0)
    lens, rets = [], []
    for ep in range(episodes):
        env.reset(seed=ep)
        ret, t = 0.0, 0
        for t in range(200):
            _, r, term, trunc, _ = env.step(np.zeros(8))
            ret += r
            if term or trunc:
                break
        lens.append(t + 1)
        rets.append(ret)
    return {"lengths": lens, "mean_return": float(np.mean(rets))}


def trpo_rise(family: str, env_kwargs: dict, iterations: int, trajs: int, seed: int) -> dict:
    """``iterations`` TRPO iterations on direction +1; the curve and its rise."""
    preset = "ant_direction_rllab" if family == FAMILY else "ant_direction"
    cfg = load_expert_config(preset).replace(env_kwargs=env_kwargs, iterations=iterations,
                                             trajs_per_task=trajs, seed=seed)
    t0 = time.perf_counter()
    _, info = train_expert(Task.make(family, direction=1.0), cfg)
    c = info["curve"]
    k = min(5, len(c))
    slope = float(np.polyfit(np.arange(len(c)), c, 1)[0]) if len(c) > 1 else 0.0
    return {"family": family, "env_kwargs": env_kwargs, "iterations": iterations,
            "trajs_per_iteration": trajs, "seed": seed, "curve": [round(x, 3) for x in c],
            "first5_mean": round(float(np.mean(c[:k])), 3),
            "last5_mean": round(float(np.mean(c[-k:])), 3),
            "rise": round(float(np.mean(c[-k:]) - np.mean(c[:k])), 3),
            "slope": round(slope, 4),
            "env_steps": int(info["env_steps"][-1]),
            "wall_s": round(time.perf_counter() - t0, 1)}


def run(seeds: int = 8, episodes: int = 50, tasks: int = 40, trajs: int = 20,
        iterations: int = 20, trpo_trajs: int = 50, seed: int = 0,
        trpo_seeds: tuple = (0,)) -> dict:
    """Every check; small arguments make a smoke run."""
    paired = [paired_random_return(s, episodes) for s in range(seeds)]
    vals = [p["direction_averaged_return"] for p in paired]
    out = {"reference": {"random_init_step0": 3.1},
           "random_init": {"paired": paired, "paired_mean": float(np.mean(vals)),
                           "paired_std_over_seeds": float(np.std(vals)),
                           "sampled": sampled_random_return(seed, tasks, trajs)},
           "zero_action": zero_action()}
    if iterations > 0:
        rows = []
        for s in trpo_seeds:
            rl = trpo_rise(FAMILY, {}, iterations, trpo_trajs, s)
            tq = trpo_rise(TORQUE_PRESET["family"], TORQUE_PRESET["env_kwargs"], iterations,
                           trpo_trajs, s)
            rows.append({"seed": s, "rllab": rl, "torque_preset": tq,
                         "rllab_rises_faster": rl["slope"] > tq["slope"]})
        out["trpo"] = {"per_seed": rows,
                       "rllab_rises_faster": all(r["rllab_rises_faster"] for r in rows)}
    return out


def run_velocity(seeds: int = 8, episodes: int = 50, tasks: int = 40, trajs: int = 20,
                 seed: int = 0) -> dict:
    """The velocity family's checks (random-init row, zero action); small arguments: smoke."""
    paired = [paired_velocity_random_return(s, episodes) for s in range(seeds)]
    vals = [p["goal_averaged_return"] for p in paired]
    return {"family": VELOCITY_FAMILY,
            "reference": {"random_init_step0": REFERENCE_RANDOM_STEP0[VELOCITY_FAMILY]},
            "random_init": {"paired": paired, "paired_mean": float(np.mean(vals)),
                            "paired_std_over_seeds": float(np.std(vals)),
                            "sampled": sampled_random_return(seed, tasks, trajs,
                                                             VELOCITY_FAMILY)},
            "zero_action": zero_action(family=VELOCITY_FAMILY)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="policy seeds of the paired estimate")
    ap.add_argument("--episodes", type=int, default=50, help="episodes per seed (paired)")
    ap.add_argument("--tasks", type=int, default=40, help="tasks of the sampled estimate")
    ap.add_argument("--iterations", type=int, default=20, help="TRPO iterations (0: skip)")
    ap.add_argument("--trpo-trajs", type=int, default=50, help="trajectories per iteration")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sampled estimate")
    ap.add_argument("--trpo-seeds", type=int, nargs="+", default=[0, 1],
                    help="seeds of the TRPO comparison")
    ap.add_argument("--family", choices=("direction", "velocity"), default="direction",
                    help="ant_direction_rllab (every check) or ant_velocity_rllab (random "
                         "init and zero action)")
    ap.add_argument("--out", help="also write the JSON here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    if args.family == "velocity":
        out = run_velocity(args.seeds, args.episodes, args.tasks, 20, args.seed)
    else:
        out = run(args.seeds, args.episodes, args.tasks, 20, args.iterations, args.trpo_trajs,
                  args.seed, tuple(args.trpo_seeds))
    text = json.dumps(out, indent=1)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    print(text)


if __name__ == "__main__":
    main()
