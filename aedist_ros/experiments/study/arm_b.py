"""Arm B of the transfer study: the Ant velocity family on the reference Ant
(``docs/study_design.md``).

The source is a MAML-TRPO meta-policy of rllab's Ant (``aedist_ros/AntRllab-v0``, family
``ant_velocity_rllab``, the reference's preset ``params/maml/ant_velocity_rllab.yaml``)
meta-trained on target velocities U(0, 1.5) m/s (:data:`TRAIN_RANGE`); the targets are 40
velocities evenly spaced on [0, 3] m/s, 20 inside the meta-training interval and 20 outside.
The job graph (:func:`build_jobs`) follows arm A's (:mod:`.arm_a`):

* ``train/seed{s}``: the meta-policy of seed ``s`` (:func:`.arm_a.train_job`: resumes from
  the job's scratch checkpoints; in-training evaluation off).
* ``oracle``: the target oracle, one TRPO policy with the target velocity in its observation
  (issue 14's ``params/maml/ant_velocity_rllab_oracle.yaml``, the reference's oracle). At
  size ``full`` it is the committed checkpoint :data:`ORACLE_CHECKPOINT`, checked by its
  SHA-256; at ``smoke`` the job trains a tiny one.
* ``finetune/seed{s}/c{c}``: on each target of chunk ``c``, the fine-tuning curves with
  transfer (from the meta-policy) and without (from the seed's random initialisation):
  K = 3 VPG steps of 20 trajectories, step sizes 0.1 then 0.05 (the reference protocol;
  both curves share the rollout noise); ``R_random`` (the random initialisation's step-0
  return) and ``R_ref`` (the oracle's sampled return on the target, 20 trajectories).
* ``metric/seed{s}/{kind}``: the four metric kinds, each fitted on the meta-policy's rollouts
  on source velocities drawn from the meta-training interval, scored per target on the
  oracle's rollouts (primary, the seed's definition) and on the labelled variants.
* ``stats``: :func:`.analysis.analyse_task_list`, the design's statistics and decision rule.

Tuples without absolute positions
    The Ant's observation (125 values, ``aedist_ros/sim/ant_rllab.py``) holds the torso's
    x, y (``qpos_root_x``, ``qpos_root_y``) and the centre of mass's (``com_x``, ``com_y``):
    how far the robot walked. :data:`POSITION_NAMES` are dropped from ``s`` and ``s'`` (121
    values remain); the variants with positions keep them. The oracle's appended target
    velocity is dropped from every tuple (a metric must not read the task off the state).

Distance baseline
    ``max(0, v - 1.5)``: the target's distance from the meta-training interval (m/s).

Labelled variants (reported, decide nothing): ``expert_free`` (the meta-policy's step-0
rollouts on the target), ``positions`` / ``oracle_positions`` (with absolute x, y),
``adapted1`` (rollouts after one adaptation step on the target).
"""
from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import torch

from aedist_ros.experiments.study import arm_a
from aedist_ros.experiments.study.arm_a import (policy_from_json, policy_to_json, protocol,
                                                random_policy, stream_seed)
from aedist_ros.experiments.study.graph import GraphError, Job

HERE = "aedist_ros.experiments.study.arm_b"
FAMILY = "ant_velocity_rllab"
#: the meta-training interval of the target velocity (m/s) and the family's whole range
TRAIN_RANGE = (0.0, 1.5)
VELOCITY_RANGE = (0.0, 3.0)
#: job-function versions: bump when what a job computes changes (they are part of the keys);
#: TRAIN_VERSION 2: the preset's rllab batch unit (fill_steps; docs/study_design.md, 11:00 UTC)
TRAIN_VERSION = 2
VERSION = 1
METRIC_KINDS = arm_a.METRIC_KINDS
#: observation entries that are absolute positions (dropped from the primary tuples)
POSITION_NAMES = ("qpos_root_x", "qpos_root_y", "com_x", "com_y")
#: the committed oracle of issue 14 (relative to the repository root)
ORACLE_CHECKPOINT = Path("results/maml_ant_velocity_rllab/oracle/checkpoints/last.safetensors")
ORACLE_PRESET = "ant_velocity_rllab_oracle"
#: entropy words of the arm's random streams
STREAM = {"roll": 0x42524F4C, "source": 0x42534F55, "oracle": 0x424F5241,
          "metric": 0x424D4554, "oracle_train": 0x424F5452}
#: the meta-training settings: the reference preset on U(0, 1.5), in-training evaluation off
TRAIN_ENV = {"task_config": {"ant_velocity": {"velocity": list(TRAIN_RANGE)}}}

_TINY = {"horizon": 20, "trajs_per_task": 3, "meta_batch_size": 2, "num_iterations": 1,
         "hidden_sizes": [8], "checkpoint_interval": 0, "cg_iters": 3, "eval_interval": 0}
SIZES = {
    "full": {"n_targets": 40, "seeds": [0, 1, 2], "K": 3, "trajs": 20,
             "step_sizes": [0.1, 0.05],
             "train_overrides": {"eval_interval": 0, "num_iterations": 200,
                                 "checkpoint_interval": 25, "env_kwargs": TRAIN_ENV},
             "oracle": "checkpoint", "chunk": 10, "source_tasks": 20, "source_trajs": 5,
             "metric_config": {"epochs": 50}, "n_boot": 10_000, "n_perm": 10_000},
    "smoke": {"n_targets": 6, "seeds": [0], "K": 1, "trajs": 2, "step_sizes": [0.1, 0.05],
              "train_overrides": dict(_TINY, env_kwargs=TRAIN_ENV),
              "oracle": "train", "oracle_overrides": dict(_TINY, meta_batch_size=2),
              "chunk": 3, "source_tasks": 2, "source_trajs": 2,
              "metric_config": {"epochs": 1, "min_samples": 4}, "n_boot": 100, "n_perm": 100},
}


def make_targets(n: int) -> list:
    """``n`` target velocities evenly spaced on [0, 3] m/s (n = 40: 20 inside [0, 1.5])."""
    return [round(float(v), 9) for v in np.linspace(*VELOCITY_RANGE, int(n))]


def velocity_distance(v: float) -> float:
    """The target's distance from the meta-training interval (m/s)."""
    return float(max(0.0, TRAIN_RANGE[0] - v, v - TRAIN_RANGE[1]))


def velocity_task(v: float):
    from aedist_ros.sim import Task
    return Task.make(FAMILY, velocity=float(v))


# -- the oracle ------------------------------------------------------------------------------
def oracle_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """The oracle policy: the committed checkpoint (its SHA-256 checked) or, without one, a
    policy trained here (resumable, as the train jobs)."""
    from aedist_ros.learn.checkpoint import load_checkpoint
    from aedist_ros.learn.experts import file_sha256
    torch.set_num_threads(1)
    if inputs.get("checkpoint"):
        path = Path(inputs["checkpoint"])
        if not path.is_file():
            raise FileNotFoundError(f"oracle {str(path)!r} is missing")
        if file_sha256(path) != inputs["sha256"]:
            raise ValueError(f"oracle {str(path)!r} changed since the graph was built "
                             "(SHA-256 differs); rebuild the graph")
        ckpt = load_checkpoint(path)
        return {"config": dict(ckpt.config), "policy": policy_to_json(ckpt.make_policy()),
                "source": str(path)}
    res = arm_a.train_job({"preset": inputs["preset"], "overrides": inputs["overrides"],
                           "seed": stream_seed(STREAM["oracle_train"]) % 2 ** 31}, {}, ctx)
    return {"config": res["config"], "policy": res["policy"], "source": "trained"}


def oracle_rollouts(oracle: Mapping[str, Any], velocities, trajs: int, seed: int) -> list:
    """The oracle's sampled episodes on each velocity (one EpisodeBatch per velocity, its
    observation with the appended target velocity)."""
    from aedist_ros.learn.config import MAMLConfig
    cfg = MAMLConfig.from_dict(oracle["config"])
    sampler = arm_a.make_sampler(cfg, int(trajs), seed)
    try:
        return sampler.sample(policy_from_json(oracle["policy"]),
                              [velocity_task(v) for v in velocities])
    finally:
        sampler.close()


# -- tuples ----------------------------------------------------------------------------------
@functools.lru_cache(maxsize=1)
def _obs_names() -> tuple:
    """rllab Ant's observation names (one env built per process, not one per tuple set)."""
    from aedist_ros.sim.ant_rllab import AntRllabEnv
    env = AntRllabEnv(FAMILY, seed=0)
    try:
        return env.obs_names
    finally:
        env.close()


def transition_set(tr: Mapping[str, np.ndarray], task_id: str, positions: bool):
    """A :class:`TransitionSet` of ``tr`` (``to_transitions()`` layout; a 126-value oracle
    observation loses its appended velocity), with or without the absolute positions."""
    from aedist_ros.metric import TransitionSet
    names = list(_obs_names())
    keep = [i for i, n in enumerate(names) if positions or n not in POSITION_NAMES]
    s, s2 = np.asarray(tr["s"])[:, :len(names)], np.asarray(tr["s_next"])[:, :len(names)]
    meta = {"obs_names": [names[i] for i in keep]}
    return TransitionSet(s=s[:, keep], a=tr["a"], s_next=s2[:, keep], task_id=task_id,
                         episode=tr["episode"], step=tr["step"], metadata=meta)


def source_transitions(meta, cfg, seed: int, tasks: int, trajs: int) -> dict:
    """The metrics' source data: the meta-policy's rollouts on ``tasks`` velocities drawn
    from the meta-training interval, ``trajs`` each (the seed's stream), concatenated."""
    rng = np.random.default_rng(stream_seed(STREAM["source"], seed))
    src = rng.uniform(*TRAIN_RANGE, size=int(tasks))
    sampler = arm_a.make_sampler(cfg, int(trajs), stream_seed(STREAM["source"], seed, 1))
    try:
        eps = sampler.sample(meta, [velocity_task(v) for v in src])
    finally:
        sampler.close()
    return arm_a._concat([e.to_transitions() for e in eps])


def _protocol(policy, cfg, velocities, *, seed: int, chunk: int, num_steps: int, trajs: int,
              step_sizes, keep=()) -> tuple:
    """Arm A's protocol (:func:`.arm_a.protocol`) on velocity tasks, arm B's streams."""
    return protocol(policy, cfg, velocities, seed=stream_seed(STREAM["roll"], seed),
                    chunk=chunk, num_steps=num_steps, trajs=trajs, step_sizes=step_sizes,
                    keep=keep, task=velocity_task)


# -- job functions ---------------------------------------------------------------------------
def finetune_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """Fine-tuning curves with and without transfer on a chunk of targets, R_random, R_ref."""
    torch.set_num_threads(1)
    train = deps[inputs["train"]]
    cfg = arm_a._config(train)
    meta = policy_from_json(train["policy"])
    rand = random_policy(train["policy"]["spec"], int(inputs["seed"]))
    kw = dict(seed=int(inputs["seed"]), chunk=int(inputs["chunk"]), num_steps=int(inputs["K"]),
              trajs=int(inputs["trajs"]), step_sizes=inputs["step_sizes"])
    vs = inputs["velocities"]
    with_r, with_s, _ = _protocol(meta, cfg, vs, **kw)
    without_r, without_s, _ = _protocol(rand, cfg, vs, **kw)
    ref = oracle_rollouts(deps["oracle"], vs, int(inputs["trajs"]),
                          stream_seed(STREAM["oracle"], int(inputs["seed"]),
                                      int(inputs["chunk"])))
    out = []
    for j, (i, v) in enumerate(zip(inputs["indices"], vs)):
        out.append({"index": int(i), "velocity": v, "with": with_r[:, j].tolist(),
                    "with_std": with_s[:, j].tolist(), "without": without_r[:, j].tolist(),
                    "without_std": without_s[:, j].tolist(), "R_random": float(without_r[0, j]),
                    "R_ref": float(ref[j].episode_returns().mean()),
                    "zero_shot": float(with_r[0, j])})
    return {"targets": out}


def metric_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """One metric kind for one seed: fitted on the source rollouts, scored on every target
    (primary: the oracle's rollouts, no positions) and on the labelled variants."""
    torch.set_num_threads(1)
    train = deps[inputs["train"]]
    cfg = arm_a._config(train)
    seed = int(inputs["seed"])
    meta = policy_from_json(train["policy"])
    source = source_transitions(meta, cfg, seed, int(inputs["source_tasks"]),
                                int(inputs["source_trajs"]))

    def rollouts():
        targets, size = inputs["targets"], int(inputs["chunk_size"])
        for c, start in enumerate(range(0, len(targets), size)):
            vs = targets[start:start + size]
            _, _, kept = _protocol(meta, cfg, vs, seed=seed, chunk=c, num_steps=1,
                                   trajs=int(inputs["trajs"]), step_sizes=inputs["step_sizes"],
                                   keep=(0, 1))
            orc = oracle_rollouts(deps["oracle"], vs, int(inputs["trajs"]),
                                  stream_seed(STREAM["oracle"], seed, c))
            for j in range(len(vs)):
                yield (f"t{start + j:03d}", kept[0][j].to_transitions(),
                       orc[j].to_transitions(), kept[1][j].to_transitions())
    mcfg = dict(inputs["metric_config"], seed=stream_seed(STREAM["metric"], seed) % 2 ** 31)
    variants, status = arm_a.fit_and_score(inputs["kind"], mcfg, source, transition_set,
                                           rollouts())
    return {"kind": inputs["kind"], "values": variants, "not_scored": status,
            "source_tuples": int(len(source["s"]))}


def stats_job(inputs: Mapping[str, Any], deps: Mapping[str, Any], ctx) -> dict:
    """The design's statistics and decision on whatever finished (missing parts listed)."""
    from aedist_ros.experiments.study.analysis import analyse_task_list
    dist = [velocity_distance(v) for v in inputs["targets"]]
    return analyse_task_list(inputs, deps, dist, target_key="velocity")


# -- the graph -------------------------------------------------------------------------------
def oracle_inputs(z: Mapping[str, Any], checkpoint: Path = ORACLE_CHECKPOINT) -> dict:
    """The oracle job's inputs at size ``z``; GraphError when the committed oracle is missing."""
    from aedist_ros.learn.experts import file_sha256
    if z["oracle"] == "train":
        return {"version": VERSION, "preset": ORACLE_PRESET, "overrides": z["oracle_overrides"]}
    if not Path(checkpoint).is_file():
        raise GraphError(f"arm b needs the velocity oracle {str(checkpoint)!r} (issue 14: "
                         f"train_maml --preset {ORACLE_PRESET}, then scripts/"
                         "ant_rllab_collect.py --family velocity)")
    return {"version": VERSION, "checkpoint": str(checkpoint),
            "sha256": file_sha256(checkpoint)}


def build_jobs(size: str = "full", oracle: Path = ORACLE_CHECKPOINT) -> list:
    """Arm B's job graph at ``size`` ('full': the design's 40 targets x 3 seeds; 'smoke')."""
    if size not in SIZES:
        raise GraphError(f"unknown size {size!r}; allowed: {', '.join(SIZES)}")
    z = SIZES[size]
    oracle_job = Job("oracle", f"{HERE}:oracle_job", oracle_inputs(z, oracle))
    return [oracle_job] + arm_a.task_list_jobs(
        HERE, size, z, make_targets(z["n_targets"]),
        lambda s: ("aedist_ros.experiments.study.arm_a:train_job",
                   {"version": TRAIN_VERSION, "arm": "b", "preset": FAMILY, "seed": s,
                    "overrides": z["train_overrides"]}),
        version=VERSION, target_key="velocities", metric_config=z["metric_config"],
        deps=("oracle",))


def markdown(doc: Mapping[str, Any]) -> str:
    """The generated report of arm B (arm A's layout, :func:`.analysis.markdown`)."""
    from aedist_ros.experiments.study.analysis import markdown as task_list_markdown
    return task_list_markdown(doc, title="Arm B (the Ant velocity family, rllab's Ant)",
                              region="the meta-training interval")
