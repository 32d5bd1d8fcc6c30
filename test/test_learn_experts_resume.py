"""An interrupted expert run resumes from its partial checkpoint exactly where it stopped."""
from __future__ import annotations

import pytest
import torch

from aedist_ros.learn import experts as E
from aedist_ros.learn.experts import ExpertCacheError, ExpertConfig, train_expert
from aedist_ros.sim.base import Task

torch.set_num_threads(1)
GOAL = Task.make("point_goal", goal=(0.3, -0.2))
CFG = dict(iterations=7, trajs_per_task=4, horizon=12, hidden_sizes=[8], init_std=0.3,
           eval_trajs=3)


class _Stop(Exception):
    pass


def _interrupting(sampler, after):
    """Make ``sampler.sample`` raise on its call number ``after + 1``."""
    calls = {"n": 0}
    inner = sampler.sample

    def sample(*a, **k):
        calls["n"] += 1
        if calls["n"] > after:
            raise _Stop
        return inner(*a, **k)
    sampler.sample = sample


def test_resume_matches_an_uninterrupted_run(tmp_path):
    cfg = ExpertConfig(**CFG)
    ref_policy, ref = train_expert(GOAL, cfg)
    partial = tmp_path / "goal.partial.safetensors"
    sampler = E._make_sampler(cfg, cfg.trajs_per_task, cfg.horizon)
    _interrupting(sampler, 5)
    with pytest.raises(_Stop):
        train_expert(GOAL, cfg, sampler, partial=partial, save_every=2)
    assert partial.is_file() and partial.with_suffix(".json").is_file()
    policy, info = train_expert(GOAL, cfg, partial=partial, save_every=2)
    assert info["curve"] == ref["curve"] and info["env_steps"] == ref["env_steps"]
    assert info["best_iteration"] == ref["best_iteration"]
    for a, b in zip(policy.parameters(), ref_policy.parameters()):
        assert torch.equal(a, b)
    assert not partial.exists()   # removed once the expert is complete


def test_partial_of_another_config_is_refused(tmp_path):
    cfg = ExpertConfig(**CFG)
    partial = tmp_path / "goal.partial.safetensors"
    sampler = E._make_sampler(cfg, cfg.trajs_per_task, cfg.horizon)
    _interrupting(sampler, 3)
    with pytest.raises(_Stop):
        train_expert(GOAL, cfg, sampler, partial=partial, save_every=2)
    with pytest.raises(ExpertCacheError, match="remove it to start over"):
        train_expert(GOAL, cfg.replace(max_kl=0.02), partial=partial)
