"""Learnable rolling: landing control, the gait-residual policy class, evaluate_policy."""
import json
import math

import numpy as np
import pytest
import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from aedist_ros.learn.config import ConfigError, MAMLConfig
from aedist_ros.learn.evaluate import main as evaluate_main
from aedist_ros.learn.experts import ExpertConfig, ExpertConfigError, train_expert
from aedist_ros.learn.gait_policy import GaitResidualPolicy, make_policy, policy_from_spec
from aedist_ros.learn.maml import MAMLTRPO, adapt
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.sim import env_class, make_env
from aedist_ros.sim.tensegrity import make_task
from aedist_ros.sim.tensegrity_locomotion import TensegrityLocomotionEnv

SHORT = {"control": "landing", "episode_seconds": 4.0}


def landing_env(incline=0.0, **kw):
    return TensegrityLocomotionEnv(task=make_task(incline), seed=0, **{**SHORT, **kw})


def test_family_host_and_cable_mode_unchanged():
    assert env_class("tensegrity_incline") is TensegrityLocomotionEnv
    env = make_env("tensegrity_incline", seed=0, episode_seconds=1.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (100,) and env.action_space.shape == (24,)
    assert env.horizon == 20   # 1 s of 50 ms steps
    _, r, term, _, info = env.step(np.zeros(24))
    assert info["nan"] is False and not term
    assert math.isclose(r, sum(info["reward_terms"].values()))


def test_unknown_control_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown tensegrity control 'walk'; allowed: cable"):
        TensegrityLocomotionEnv(control="walk")


def test_landing_zero_action_rolls_forward_and_episode_is_timed():
    env = landing_env(episode_seconds=8.0)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (45,) and env.action_space.shape == (50,)
    assert len(env.obs_names) == 45 and len(env.action_names) == 50
    x0, total, n = env.com_forward(), 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape))
        n += 1
        assert math.isclose(r, sum(info["reward_terms"].values()))
        total += info["reward_progress"]
        assert not term and info["nan"] is False
        if trunc:
            break
    assert math.isclose(env.sim_time(), 8.0, abs_tol=1e-6)
    assert n == 4   # 2 s per flip of the scripted timing
    assert math.isclose(total, env.com_forward() - x0, rel_tol=1e-9)
    assert total > 2.0   # four flips of the scripted gait, about 0.7 m each


def test_landing_seeded_determinism():
    a = np.linspace(-0.5, 0.5, 50)
    runs = []
    for _ in range(2):
        env = landing_env()
        obs, _ = env.reset(seed=3)
        o2, r, *_ = env.step(a)
        runs.append((obs, o2, r))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert runs[0][2] == runs[1][2]


def test_landing_nan_state_ends_episode_with_flag():
    env = landing_env()
    env.reset(seed=0)
    env._data.qvel[:] = np.nan
    obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape))
    assert term and not trunc and info["nan"] is True
    assert np.isfinite(obs).all() and math.isfinite(r)


def test_landing_bad_action_shape():
    env = landing_env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(50,\)"):
        env.step(np.zeros(24))


def test_gait_residual_policy_starts_at_zero_mean_and_round_trips(tmp_path):
    torch.manual_seed(0)
    pol = make_policy("gait_residual", 45, 50, (8,), "tanh", 0.3, SHORT)
    assert isinstance(pol, GaitResidualPolicy) and pol.control == "landing"
    assert np.allclose(pol.act(np.ones(45), deterministic=True), 0.0)
    path = save_checkpoint(tmp_path / "p.safetensors", pol)
    back = load_checkpoint(path).make_policy()
    assert type(back) is GaitResidualPolicy and back.spec() == pol.spec()
    assert type(policy_from_spec(GaussianMLPPolicy(3, 2, (4,)).spec())) is GaussianMLPPolicy
    with pytest.raises(ValueError, match="unknown policy_class 'bogus'; allowed: gaussian_mlp"):
        make_policy("bogus", 3, 2, (4,), "tanh", 1.0)


def test_unknown_policy_class_in_checkpoint_is_a_checkpoint_error(tmp_path):
    class Bogus(GaussianMLPPolicy):
        def spec(self):
            return {**super().spec(), "policy_class": "bogus"}
    path = save_checkpoint(tmp_path / "b.safetensors", Bogus(3, 2, (4,)))
    with pytest.raises(CheckpointError, match="unknown policy_class 'bogus'"):
        load_checkpoint(path).make_policy()


def test_configs_take_policy_class():
    assert MAMLConfig(policy_class="gait_residual").policy_class == "gait_residual"
    with pytest.raises(ConfigError, match="policy_class"):
        MAMLConfig(policy_class="bogus")
    with pytest.raises(ExpertConfigError, match="policy_class"):
        ExpertConfig(family="tensegrity_incline", policy_class="bogus")
    base = ExpertConfig(family="tensegrity_incline")
    # the default class leaves existing expert caches' hashes unchanged
    assert base.replace(policy_class="gaussian_mlp").hash() == base.hash()
    assert base.replace(policy_class="gait_residual").hash() != base.hash()


def test_maml_inner_and_outer_steps_act_on_gait_residual_params():
    torch.manual_seed(0)
    sampler = BatchSampler("tensegrity_incline", 2, 3, SHORT, seed=0)
    pol = make_policy("gait_residual", sampler.obs_dim, sampler.act_dim, (8,), "tanh", 0.3,
                      SHORT)
    tasks = [make_task(0.0), make_task(10.0)]
    train = sampler.sample(pol, tasks)
    before = {n: p.detach().clone() for n, p in pol.params().items()}
    new = adapt(pol, None, train[0], 0.1)
    assert set(new) == set(before) and all(new[n] is not p for n, p in pol.params().items())
    for n, p in pol.params().items():   # adapt returns new tensors, the module is untouched
        assert torch.equal(p, before[n])
    maml = MAMLTRPO(pol, 0.1, 1)
    adapted = maml.adapt_tasks(train)
    valid = sampler.sample(pol, tasks, params=adapted)
    maml.step(train, valid)
    sampler.close()


def test_expert_trainer_smoke_with_gait_residual():
    cfg = ExpertConfig(family="tensegrity_incline", env_kwargs=SHORT,
                       policy_class="gait_residual", iterations=1, trajs_per_task=2, horizon=3,
                       hidden_sizes=(8,), activation="tanh", init_std=0.3)
    pol, info = train_expert(make_task(5.0), cfg)
    assert isinstance(pol, GaitResidualPolicy) and len(info["curve"]) == 1


def test_expert_partial_run_keeps_the_best_gait_residual(tmp_path, monkeypatch):
    """The resumable state of an unfinished run (keep_best: the best iteration's parameters in a
    policy of the same class) is written for a gait-residual expert too (kept here: a finished
    run removes it)."""
    from aedist_ros.learn import experts
    from aedist_ros.learn.checkpoint import load_checkpoint
    monkeypatch.setattr(experts._PartialRun, "remove", lambda self: None)
    cfg = ExpertConfig(family="tensegrity_incline", env_kwargs=SHORT,
                       policy_class="gait_residual", iterations=3, trajs_per_task=2, horizon=3,
                       hidden_sizes=(8,), activation="tanh", init_std=0.3, keep_best=True)
    partial = tmp_path / "e.partial.safetensors"
    train_expert(make_task(5.0), cfg, partial=partial, save_every=1)
    best = load_checkpoint(tmp_path / "e.partial.best.safetensors")
    assert best.policy_spec["policy_class"] == "gait_residual"
    assert isinstance(best.make_policy(), GaitResidualPolicy)


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.manual_seed(0)
    pol = make_policy("gait_residual", 45, 50, (8,), "tanh", 0.3, SHORT)
    return str(save_checkpoint(tmp_path_factory.mktemp("c") / "g.safetensors", pol,
                               {"env_kwargs": SHORT, "trajs_per_task": 2}))


def test_evaluate_policy_json(ckpt, capsys):
    rc = evaluate_main(["--checkpoint", ckpt, "--env", "aedist_ros/TensegrityLocomotion-v0",
                        "--task", "tensegrity_incline:incline=12.5", "--env-kwargs",
                        "control=landing", "episode_seconds=4", "--episodes", "2", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["env"] == "aedist_ros/TensegrityLocomotion-v0"
    assert out["env_kwargs"] == {"control": "landing", "episode_seconds": 4}
    assert out["task"] == "tensegrity_incline[heading=0,incline=12.5]"
    assert len(out["episodes"]) == 2 and out["policy_class"] == "gait_residual"
    for row in out["episodes"] + [out["mean"], out["sampled"]["mean"]]:
        assert set(row) >= {"return", "distance_m", "speed_m_s", "speed_bar_lengths_s", "nan"}
    ep = out["episodes"][0]
    assert ep["nan"] is False and math.isclose(ep["seconds"], 4.0, abs_tol=1e-6)
    assert math.isclose(ep["speed_m_s"], ep["distance_m"] / 4.0, rel_tol=1e-6)
    assert math.isclose(ep["speed_bar_lengths_s"], ep["speed_m_s"] / 1.5, rel_tol=1e-3)
    # deterministic: the mean-action episodes of the same seeds repeat exactly
    assert evaluate_main(["--checkpoint", ckpt, "--env", "tensegrity_incline", "--task",
                          "tensegrity_incline:incline=12.5", "--env-kwargs", "control=landing",
                          "episode_seconds=4", "--episodes", "2", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["episodes"] == out["episodes"]


def test_evaluate_policy_adapt_steps(ckpt, capsys):
    assert evaluate_main(["--checkpoint", ckpt, "--env", "aedist_ros/TensegrityLocomotion-v0",
                          "--env-kwargs", "control=landing", "episode_seconds=2",
                          "--adapt-steps", "1", "--episodes", "1", "--no-sampled",
                          "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["adapt_steps"] == 1 and "sampled" not in out


def test_evaluate_steps_equals_separate_adapt_steps_runs(tmp_path):
    from aedist_ros.learn.evaluate import evaluate, evaluate_steps
    torch.manual_seed(1)
    pol = make_policy("gait_residual", 45, 50, (8,), "tanh", 0.3, SHORT)
    kw = {"control": "landing", "episode_seconds": 2.0}
    ck = str(save_checkpoint(tmp_path / "m.safetensors", pol,
                             {"env_kwargs": kw, "trajs_per_task": 2, "inner_params": "mu_bias",
                              "normalize_advantages": False, "eval_step_sizes": [0.5]}))
    env_id, task = "aedist_ros/TensegrityLocomotion-v0", "tensegrity_incline:incline=15"
    steps = evaluate_steps(ck, env_id, task, kw, 2, 1)
    assert [r["adapt_steps"] for r in steps] == [0, 1, 2]
    for k in range(3):
        ref = evaluate(ck, env_id, task, kw, k, 1, sampled=False)
        assert steps[k]["episodes"] == ref["episodes"], k
    assert steps[0]["episodes"] != steps[2]["episodes"]


@pytest.mark.parametrize("args, message", [
    (["--env", "aedist_ros/TensegrityLocomotion-v0", "--env-kwargs", "control=landing",
      "--task", "tensegrity_incline:incline=45"], "incline must be in [-30, 30], got 45"),
    (["--env", "aedist_ros/Tensegrity-v0"], "action space does not match the env"),
    (["--env", "aedist_ros/TensegrityLocomotion-v0"], "control='landing'"),
    (["--env", "nope"], "unknown --env 'nope'; allowed"),
    (["--env", "aedist_ros/TensegrityLocomotion-v0", "--env-kwargs", "wheels=4"],
     "not accepted"),
    (["--env", "aedist_ros/TensegrityLocomotion-v0", "--env-kwargs", "control=landing",
      "--task", "ant_velocity:velocity=1"], "not hosted"),
])
def test_evaluate_policy_bad_input_one_line_exit_2(ckpt, capsys, args, message):
    rc = evaluate_main(["--checkpoint", ckpt, "--episodes", "1"] + args)
    err = capsys.readouterr().err
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_evaluate_policy_missing_checkpoint(tmp_path, capsys):
    rc = evaluate_main(["--checkpoint", str(tmp_path / "none.safetensors"), "--env",
                        "tensegrity_incline", "--episodes", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "--checkpoint" in err and len(err.strip().splitlines()) == 1


def test_gait_search_writes_a_warm_start_checkpoint(tmp_path, capsys):
    from aedist_ros.learn.gait_search import main as search_main
    out = tmp_path / "g.safetensors"
    assert search_main(["--incline", "5", "--out", str(out), "--generations", "1",
                        "--popsize", "2", "--elite", "1", "--seeds", "1"]) == 0
    res = json.loads(capsys.readouterr().out)
    ck = load_checkpoint(out)
    pol = ck.make_policy()
    assert isinstance(pol, GaitResidualPolicy) and ck.state["kind"] == "gait_search"
    mu = ck.params["mu.bias"].double().numpy()
    assert np.allclose(pol.act(np.zeros(45), deterministic=True), mu)
    assert len(ck.state["curve"]) == 2 and res["best"] == max(ck.state["curve"])
    # a warm start for the expert trainer
    cfg = ExpertConfig(family="tensegrity_incline", env_kwargs=SHORT,
                       policy_class="gait_residual", iterations=1, trajs_per_task=2, horizon=2,
                       hidden_sizes=(64, 64), activation="tanh", init_std=0.1,
                       init_checkpoint=str(out))
    assert cfg.hash() != cfg.replace(init_checkpoint="").hash()
    warm, _ = train_expert(make_task(5.0), cfg)
    assert warm.act(np.zeros(45), deterministic=True).shape == (50,)
    assert search_main(["--incline", "45", "--out", str(tmp_path / "x")]) == 2


def test_maml_locomotion_preset_trains_and_checkpoints_its_policy_class(tmp_path):
    from aedist_ros.learn.config import load_preset
    from aedist_ros.learn.train import Trainer
    cfg = load_preset("tensegrity_locomotion").replace(**{
        "meta_batch_size": 2, "trajs_per_task": 2, "horizon": 2, "num_iterations": 1,
        "eval_interval": 0, "hidden_sizes": [8], "env_kwargs.episode_seconds": 4.0})
    assert cfg.policy_class == "gait_residual" and cfg.env_kwargs["control"] == "landing"
    tr = Trainer(cfg, tmp_path / "m")
    tr.train()
    assert isinstance(tr.policy, GaitResidualPolicy)
    ck = load_checkpoint(tmp_path / "m" / "checkpoints" / "last.safetensors")
    assert type(ck.make_policy()) is GaitResidualPolicy
