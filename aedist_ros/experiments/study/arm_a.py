"""Arm A of the transfer study, the positive control on ``point_goal`` (``docs/study_design.md``).

The job graph (:func:`build_jobs`):

* ``train/seed{s}``: a MAML-TRPO meta-policy per seed with the ``point_goal`` preset
  (``params/maml/point_goal.yaml``: goals U(-0.5, 0.5)^2, 100 iterations), through
  :class:`~aedist_ros.learn.train.Trainer`; in-training evaluation is switched off
  (``eval_interval=0``: it does not change training) and checkpoints go to the job's scratch
  directory, so an interrupted job resumes. The result carries the final policy's parameters.
* ``finetune/seed{s}/c{c}``: on each target goal of chunk ``c`` (``chunk`` targets sampled
  together), the fine-tuning curves with transfer (from
  the meta-policy) and without (from the seed's random initialisation): K = 5 VPG steps of 20
  trajectories each, step sizes 0.1 then 0.05 (the preset's ``eval_step_sizes``, the
  reference protocol; both curves share the rollout noise), the random initialisation's
  step-0 return (``R_random``) and the oracle's return (``R_ref``).
* ``metric/seed{s}/{kind}``: the four metric kinds, each fitted on the meta-policy's rollouts
  on source goals drawn from the meta-training region and scored, per target, on (primary)
  the meta-policy's step-0 rollouts on the target (expert-free: the very rollouts of the
  zero-shot return), and on the labelled variants below.
* ``stats``: the design's statistics and decision rule (:mod:`.stats`), run even when some
  jobs failed: missing targets and kinds are listed.

Tuples without absolute positions
    The point's observation is its absolute position (x, y); what remains is the action and
    the displacement. The tuple is ``(v, a, v')`` with ``v' = s' - s`` (this step's
    displacement, the clipped action) and ``v = s - s_prev`` (the previous step's, 0 at an
    episode's first step): the velocity-state of a point mass, 6 dimensions. The labelled
    variant with positions uses the raw ``(s, a, s')``.

Oracle (``R_ref``)
    ``a = clip(goal - pos, -max_action, max_action)`` per coordinate. Every step's reachable
    set is the box ``pos_0 +- t * max_action``, and this controller attains the smallest
    ``|dx|`` and ``|dy|`` in it at every step, hence the smallest distance at every step: its
    return (the negative sum of distances) is the exact optimum, not an approximation. For the
    seed's variant (target *expert* rollouts) the oracle acts with Gaussian noise of std
    ``ORACLE_NOISE`` (an expert's rollouts are stochastic; the deterministic one ends within
    a few steps on goals near the origin, too few tuples to score).

Labelled variants (reported, decide nothing): ``oracle`` (the seed's definition: target
expert rollouts), ``positions`` / ``oracle_positions`` (the same with absolute x, y),
``adapted1`` (rollouts after one adaptation step on the target; amendment of 2026-12-16).
"""
from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any, Mapping

import numpy as np
import torch

from aedist_ros.experiments.study.graph import Job
from aedist_ros.experiments.study.region import REGION, region_distance  # noqa: F401

HERE = "aedist_ros.experiments.study.arm_a"
#: job-function versions: bump when what a job computes changes (they are part of the keys)
TRAIN_VERSION = 1
VERSION = 2
#: the outside targets' largest distance from the meta-training region (region.REGION)
MAX_DISTANCE = 3.0
METRIC_KINDS = ("ae", "vae", "recurrent", "rbm")
#: std of the oracle's action noise in the seed's (expert-rollout) variant, per coordinate
ORACLE_NOISE = 0.05
#: entropy words of the study's random streams
STREAM = {"targets": 0x54415247, "roll": 0x524F4C4C, "random": 0x52414E44,
          "source": 0x534F5552, "oracle": 0x4F524143, "metric": 0x4D455452}

#: sizes of the arm (``chunk``: targets per fine-tuning job, sampled together)
SIZES = {
    "full": {"n_inside": 50, "n_outside": 50, "seeds": [0, 1, 2], "K": 5, "trajs": 20,
             "step_sizes": [0.1, 0.05],
             "train_overrides": {"eval_interval": 0, "num_iterations": 20},
             "chunk": 10, "source_tasks": 10, "source_trajs": 10, "metric_epochs": 20,
             "n_boot": 10_000, "n_perm": 10_000},
    "smoke": {"n_inside": 4, "n_outside": 4, "seeds": [0], "K": 2, "trajs": 3,
              "step_sizes": [0.1, 0.05],
              "train_overrides": {"eval_interval": 0, "num_iterations": 1,
                                  "meta_batch_size": 2, "trajs_per_task": 3, "horizon": 20,
                                  "checkpoint_interval": 0, "cg_iters": 3},
              "chunk": 3, "source_tasks": 2, "source_trajs": 3, "metric_epochs": 1,
              "n_boot": 100, "n_perm": 100},
}


def stream_seed(*words: int) -> int:
    """An integer seed from the study's entropy words (numpy SeedSequence)."""
    return int(np.random.SeedSequence([int(w) for w in words]).generate_state(1)[0])


# -- targets ---------------------------------------------------------------------------------
def make_targets(n_inside: int, n_outside: int, max_distance: float = MAX_DISTANCE,
                 seed: int = 0) -> list:
    """Target goals: ``n_inside`` uniform in the region, ``n_outside`` at distances evenly
    spaced on (0, max_distance] from it, in uniformly random directions (fixed stream)."""
    rng = np.random.default_rng(stream_seed(STREAM["targets"], seed))
    inside = rng.uniform(REGION[0], REGION[1], size=(n_inside, 2))
    out = []
    for i in range(n_outside):
        d = max_distance * (i + 1) / n_outside
        phi = rng.uniform(0.0, 2 * math.pi)
        u = np.array([math.cos(phi), math.sin(phi)])
        lo, hi = 0.0, 0.5 * math.sqrt(2) + d + 1.0
        for _ in range(100):            # region_distance(r u) is monotone in r
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if region_distance(mid * u) < d else (lo, mid)
        out.append(0.5 * (lo + hi) * u)
    goals = [[float(v) for v in g] for g in inside] + [[float(v) for v in g] for g in out]
    return [[round(g[0], 9), round(g[1], 9)] for g in goals]


# -- policies ----------------------------------------------------------------------------------
def policy_to_json(policy) -> dict:
    """A policy as JSON: constructor spec and parameters as nested lists (float32 values)."""
    return {"spec": policy.spec(),
            "params": {n: p.detach().tolist() for n, p in policy.named_parameters()}}


def policy_from_json(doc: Mapping[str, Any]):
    """Rebuild :class:`GaussianMLPPolicy` from :func:`policy_to_json`."""
    from aedist_ros.learn.policy import GaussianMLPPolicy
    spec = dict(doc["spec"])
    spec["hidden"] = tuple(spec["hidden"])
    pol = GaussianMLPPolicy(**spec)
    with torch.no_grad():
        for n, p in pol.named_parameters():
            p.copy_(torch.tensor(doc["params"][n], dtype=p.dtype))
    return pol


def random_policy(spec: Mapping[str, Any], seed: int):
    """The seed's random initialisation (same architecture as the meta-policy)."""
    from aedist_ros.learn.policy import GaussianMLPPolicy
    spec = dict(spec)
    spec["hidden"] = tuple(spec["hidden"])
    with torch.random.fork_rng():
        torch.manual_seed(stream_seed(STREAM["random"], seed))
        return GaussianMLPPolicy(**spec)


def _config(train_result: Mapping[str, Any]):
    from aedist_ros.learn.config import MAMLConfig
    return MAMLConfig.from_dict(train_result["config"])


def make_sampler(cfg, trajs: int, seed: int):
    """A sampler with the meta-policy's env and advantage settings and its own stream."""
    from aedist_ros.learn.sampler import BatchSampler
    return BatchSampler(cfg.family, trajs, cfg.horizon, cfg.env_kwargs, gamma=cfg.gamma,
                        gae_lambda=cfg.gae_lambda, baseline_reg=cfg.baseline_reg,
                        normalize_advantages=cfg.normalize_advantages, seed=seed,
                        fill_steps=cfg.fill_steps)


def goal_task(goal):
    """The point_goal task of ``goal``."""
    from aedist_ros.sim import Task
    return Task.make("point_goal", goal=(float(goal[0]), float(goal[1])))


def protocol(policy, cfg, goals, *, seed: int, chunk: int, num_steps: int, trajs: int,
             step_sizes, keep=(), task=None) -> tuple:
    """0..num_steps VPG steps on each of ``goals`` (the adaptation protocol of
    ``learn/adapt.py``), all goals sampled together; ``task`` makes a goal's task
    (default :func:`goal_task`; arm B passes its velocity task).

    The rollout stream depends on (seed, chunk) only, so the curves with and without transfer
    share their noise and a rerun reproduces the same rollouts. Returns ``(returns
    (num_steps + 1, n), return_std, {k: [EpisodeBatch per goal] for k in keep})``.
    """
    sampler = make_sampler(cfg, trajs, stream_seed(STREAM["roll"], seed, chunk))
    try:
        return vpg_curves(sampler, policy, [(task or goal_task)(g) for g in goals], num_steps,
                          step_sizes, keep)
    finally:
        sampler.close()


def vpg_curves(sampler, policy, tasks, num_steps: int, step_sizes, keep=()) -> tuple:
    """The learning curves of 0..num_steps first-order VPG steps from ``policy`` on each of
    ``tasks``, all sampled together by ``sampler`` (step ``k`` uses ``step_sizes[k]``, the
    last one after the list ends); returns ``(returns (num_steps + 1, n), return_std,
    {k: [EpisodeBatch per task] for k in keep})``. Arms A and C share it."""
    from aedist_ros.learn.maml import adapt_stacked
    p = OrderedDict((k, v.detach()) for k, v in policy.expand_params(len(tasks)).items())
    rets = np.zeros((num_steps + 1, len(tasks)))
    stds = np.zeros_like(rets)
    kept = {}
    for k in range(num_steps + 1):
        eps = sampler.sample(policy, tasks, params=p)
        for i, e in enumerate(eps):
            r = e.episode_returns()
            rets[k, i], stds[k, i] = float(r.mean()), float(r.std())
        if k in keep:
            kept[k] = eps
        if k < num_steps:
            lr = float(step_sizes[min(k, len(step_sizes) - 1)])
            with torch.enable_grad():
                p = adapt_stacked(policy, p, eps, lr, first_order=True)
            p = OrderedDict((n, v.detach()) for n, v in p.items())
    return rets, stds, kept


def oracle_action(pos, goal, max_action: float) -> np.ndarray:
    """The exact optimum's action: per coordinate, as far towards the goal as allowed."""
    return np.clip(np.asarray(goal) - pos, -max_action, max_action)


def oracle_rollouts(cfg, goal, trajs: int, noise: float = 0.0, seed: int = 0) -> tuple:
    """``trajs`` oracle episodes on ``goal``: ``(returns, transitions dict)`` (see
    :meth:`EpisodeBatch.to_transitions` for the keys)."""
    from aedist_ros.sim import make_env
    env = make_env("point_goal", **dict(cfg.env_kwargs, horizon=cfg.horizon))
    env.set_task(goal_task(goal))
    rng = np.random.default_rng(seed)
    rows = {k: [] for k in ("s", "a", "s_next", "episode", "step", "reward")}
    rets = []
    try:
        for ep in range(trajs):
            obs, _ = env.reset(seed=int(rng.integers(0, 2 ** 31 - 1)))
            total, t, done = 0.0, 0, False
            while not done:
                a = oracle_action(obs, goal, env.max_action)
                if noise > 0:
                    a = a + noise * rng.standard_normal(2)
                nxt, r, term, trunc, _ = env.step(a)
                for k, v in (("s", obs), ("a", a), ("s_next", nxt), ("episode", ep),
                             ("step", t), ("reward", r)):
                    rows[k].append(v)
                total += r
                t += 1
                obs = nxt
                done = term or trunc
            rets.append(total)
    finally:
        env.close()
    out = {k: np.asarray(v, dtype=np.int64 if k in ("episode", "step") else np.float64)
           for k, v in rows.items()}
    return np.asarray(rets), out


# -- tuples --------------------------------------------------------------------------------------
def transition_set(tr: Mapping[str, np.ndarray], task_id: str, positions: bool):
    """A :class:`TransitionSet` of ``tr`` (``to_transitions()`` layout), with or without the
    absolute positions (see the module docstring for the position-free tuple)."""
    from aedist_ros.metric import TransitionSet
    s, a, s2 = tr["s"], tr["a"], tr["s_next"]
    meta = {"act_names": ["dx", "dy"]}
    if positions:
        meta["obs_names"] = ["x", "y"]
        return TransitionSet(s=s, a=a, s_next=s2, task_id=task_id, episode=tr["episode"],
                             step=tr["step"], metadata=meta)
    v_next = s2 - s
    v = np.zeros_like(v_next)
    v[1:] = v_next[:-1]
    v[np.asarray(tr["step"]) == 0] = 0.0
    meta["obs_names"] = ["vx", "vy"]
    return TransitionSet(s=v, a=a, s_next=v_next, task_id=task_id, episode=tr["episode"],
                         step=tr["step"], metadata=meta)


def _concat(parts) -> dict:
    out = {k: [] for k in ("s", "a", "s_next", "episode", "step", "reward")}
    offset = 0
    for tr in parts:
        for k in out:
            out[k].append(tr[k] + offset if k == "episode" else tr[k])
        offset += int(tr["episode"].max()) + 1 if len(tr["episode"]) else 0
    return {k: np.concatenate(v) for k, v in out.items()}


def source_transitions(meta, cfg, seed: int, tasks: int, trajs: int) -> dict:
    """The metrics' source data: the meta-policy's rollouts on ``tasks`` goals drawn from the
    meta-training region, ``trajs`` each (the seed's stream), concatenated."""
    src_rng = np.random.default_rng(stream_seed(STREAM["source"], seed))
    src_goals = src_rng.uniform(REGION[0], REGION[1], size=(int(tasks), 2))
    sampler = make_sampler(cfg, int(trajs), stream_seed(STREAM["source"], seed, 1))
    try:
        eps = sampler.sample(meta, [goal_task(g) for g in src_goals])
    finally:
        sampler.close()
    return _concat([e.to_transitions() for e in eps])


# -- job functions ---------------------------------------------------------------------------
def train_config(preset: str, overrides: Mapping[str, Any], seed: int, num_workers: int = 1):
    """The meta-training config: ``preset`` with ``overrides``, the seed, 1 torch thread and
    ``num_workers`` sampler workers (the CPUs the job declared: without it the trainer would
    take every core of the machine whatever Ray granted; results do not depend on it)."""
    from aedist_ros.learn.config import load_preset
    return load_preset(preset, dict(overrides, seed=int(seed), torch_threads=1,
                                    num_workers=int(num_workers)))


def train_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """Meta-train one seed's point_goal policy (resumes from the job's scratch checkpoints)."""
    from aedist_ros.learn.train import Trainer
    torch.set_num_threads(1)
    cfg = train_config(inputs["preset"], inputs["overrides"], inputs["seed"],
                       num_workers=max(1, int(ctx.num_cpus)))
    out = ctx.scratch() / "train"
    trainer = Trainer(cfg, out_dir=out, resume=(out / "checkpoints" / "last.safetensors")
                      .exists())
    trainer.train()
    return {"config": cfg.to_dict(), "policy": policy_to_json(trainer.policy),
            "iterations": trainer.iteration, "env_steps": trainer.env_steps,
            "train_wall_s": trainer.wall_time,
            "curve": [{k: row[k] for k in ("iteration", "pre_return", "post_return")}
                      for row in trainer.history]}


def finetune_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """Fine-tuning curves with and without transfer on a chunk of targets, R_random, R_ref."""
    torch.set_num_threads(1)
    train = deps[inputs["train"]]
    cfg = _config(train)
    meta = policy_from_json(train["policy"])
    rand = random_policy(train["policy"]["spec"], int(inputs["seed"]))
    kw = dict(seed=int(inputs["seed"]), chunk=int(inputs["chunk"]), num_steps=int(inputs["K"]),
              trajs=int(inputs["trajs"]), step_sizes=inputs["step_sizes"])
    with_r, with_s, _ = protocol(meta, cfg, inputs["goals"], **kw)
    without_r, without_s, _ = protocol(rand, cfg, inputs["goals"], **kw)
    out = []
    for j, (i, goal) in enumerate(zip(inputs["indices"], inputs["goals"])):
        ref, _ = oracle_rollouts(cfg, goal, 1)
        out.append({"index": int(i), "goal": goal, "with": with_r[:, j].tolist(),
                    "with_std": with_s[:, j].tolist(), "without": without_r[:, j].tolist(),
                    "without_std": without_s[:, j].tolist(), "R_random": float(without_r[0, j]),
                    "R_ref": float(ref[0]), "zero_shot": float(with_r[0, j])})
    return {"targets": out}


def fit_and_score(kind: str, metric_config: Mapping[str, Any], source: Mapping[str, Any],
                  to_set, targets) -> tuple:
    """Fit metric ``kind`` on the ``source`` transitions (with and without positions, through
    ``to_set(tr, task_id, positions)``) and score every target of ``targets``, an iterable of
    ``(task_id, step0, oracle, step1)`` transition dicts, on the five variants (arms A and B).
    Returns ``({variant: [value or None per target]}, {variant/task_id: why not scored})``."""
    from aedist_ros.metric import make_metric
    metrics = {pos: make_metric(kind, **metric_config).fit(to_set(source, "source", pos))
               for pos in (False, True)}
    variants: dict = {"expert_free": [], "positions": [], "oracle": [], "oracle_positions": [],
                      "adapted1": []}
    status: dict = {}

    def score(name, tr, pos, tid):
        res = metrics[pos].score(to_set(tr, tid, pos))
        variants[name].append(res.value if res.ok else None)
        if not res.ok:
            status[f"{name}/{tid}"] = res.message

    for tid, step0, orc, step1 in targets:
        score("expert_free", step0, False, tid)
        score("positions", step0, True, tid)
        score("oracle", orc, False, tid)
        score("oracle_positions", orc, True, tid)
        score("adapted1", step1, False, tid)
    return variants, status


def metric_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """One metric kind for one seed: fitted on the source rollouts, scored on every target
    (primary: expert-free, no positions) and on the labelled variants."""
    torch.set_num_threads(1)
    train = deps[inputs["train"]]
    cfg = _config(train)
    seed = int(inputs["seed"])
    meta = policy_from_json(train["policy"])
    source = source_transitions(meta, cfg, seed, int(inputs["source_tasks"]),
                                int(inputs["source_trajs"]))
    mseed = stream_seed(STREAM["metric"], seed) % (2 ** 31)

    def rollouts():
        targets = inputs["targets"]
        for c, start in enumerate(range(0, len(targets), int(inputs["chunk_size"]))):
            goals = targets[start:start + int(inputs["chunk_size"])]
            _, _, kept = protocol(meta, cfg, goals, seed=seed, chunk=c, num_steps=1,
                                  trajs=int(inputs["trajs"]), step_sizes=inputs["step_sizes"],
                                  keep=(0, 1))
            for j, goal in enumerate(goals):
                i = start + j
                _, orc = oracle_rollouts(cfg, goal, int(inputs["trajs"]), ORACLE_NOISE,
                                         stream_seed(STREAM["oracle"], seed, i))
                yield (f"t{i:03d}", kept[0][j].to_transitions(), orc,
                       kept[1][j].to_transitions())
    variants, status = fit_and_score(inputs["kind"], dict(inputs["metric_config"], seed=mseed),
                                     source, transition_set, rollouts())
    return {"kind": inputs["kind"], "values": variants, "not_scored": status,
            "source_tuples": int(len(source["s"]))}


def stats_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """The design's statistics and decision on whatever finished (missing parts listed)."""
    from aedist_ros.experiments.study.analysis import analyse_arm_a
    return analyse_arm_a(inputs, deps)


# -- the graph ---------------------------------------------------------------------------------
def build_jobs(size: str = "full") -> list:
    """Arm A's job graph at ``size`` ('full': the design's 100 targets x 3 seeds; 'smoke')."""
    if size not in SIZES:
        raise ValueError(f"unknown size {size!r}; allowed: {', '.join(SIZES)}")
    z = SIZES[size]
    return task_list_jobs(
        HERE, size, z, make_targets(z["n_inside"], z["n_outside"]),
        lambda s: (f"{HERE}:train_job", {"version": TRAIN_VERSION, "preset": "point_goal",
                                         "seed": s, "overrides": z["train_overrides"]}),
        version=VERSION, target_key="goals", metric_config={"epochs": z["metric_epochs"]})


def task_list_jobs(here: str, size: str, z: Mapping[str, Any], targets: list, train,
                   *, version: int, target_key: str, metric_config: Mapping[str, Any],
                   deps: tuple = ()) -> list:
    """The job graph of an arm whose targets are a task list (arms A and B): per seed of
    ``z`` a ``train/seed{s}`` job (``train(s)`` gives its function and inputs), fine-tuning
    jobs over chunks of ``z["chunk"]`` targets (their tasks under ``target_key``) and one
    metric job per kind, all of them ``here``'s ``finetune_job`` / ``metric_job`` and also
    depending on ``deps``; then ``here``'s ``stats_job`` on whatever finished."""
    jobs, stats_deps = [], []
    for s in z["seeds"]:
        train_name = f"train/seed{s}"
        func, inputs = train(s)
        jobs.append(Job(train_name, func, inputs))
        common = {"version": version, "seed": s, "train": train_name, "K": z["K"],
                  "trajs": z["trajs"], "step_sizes": z["step_sizes"]}
        for c, start in enumerate(range(0, len(targets), z["chunk"])):
            idx = list(range(start, min(len(targets), start + z["chunk"])))
            name = f"finetune/seed{s}/c{c:02d}"
            jobs.append(Job(name, f"{here}:finetune_job",
                            dict(common, chunk=c, indices=idx,
                                 **{target_key: [targets[i] for i in idx]}),
                            deps=(train_name, *deps)))
            stats_deps.append(name)
        for kind in METRIC_KINDS:
            name = f"metric/seed{s}/{kind}"
            jobs.append(Job(name, f"{here}:metric_job",
                            dict(common, kind=kind, targets=targets, chunk_size=z["chunk"],
                                 source_tasks=z["source_tasks"],
                                 source_trajs=z["source_trajs"],
                                 metric_config=metric_config),
                            deps=(train_name, *deps)))
            stats_deps.append(name)
    jobs.append(Job("stats", f"{here}:stats_job",
                    {"version": version, "size": size, "targets": targets,
                     "seeds": z["seeds"], "kinds": list(METRIC_KINDS), "K": z["K"],
                     "chunk_size": z["chunk"],
                     "n_boot": z["n_boot"], "n_perm": z["n_perm"]},
                    deps=tuple(stats_deps), needs_all=False))
    return jobs


def targets_inside(targets) -> list:
    """True for each target inside the meta-training region."""
    return [region_distance(g) == 0.0 for g in targets]
