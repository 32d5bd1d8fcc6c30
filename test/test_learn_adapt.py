"""Few-shot adaptation protocol (aedist_ros.learn.adapt): shapes, per-step structure, agreement
with evaluate_adaptation, MAML adaptation gain on point_goal, random/pretrained/oracle rows,
output files, curves usable by transfer.py, ant plumbing and every bad-input case."""
import json

import numpy as np
import pytest
import torch

from aedist_ros.learn import transfer
from aedist_ros.learn.adapt import (FamilyMismatchError, ProtocolResult, held_out_tasks, main,
                                    run_protocol)
from aedist_ros.learn.checkpoint import CheckpointError, save_checkpoint
from aedist_ros.learn.config import MAMLConfig
from aedist_ros.learn.experts import ExpertConfig, ExpertLibrary
from aedist_ros.learn.maml import evaluate_adaptation
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.learn.train import Trainer
from aedist_ros.seeding import make_rng, spawn_seeds
from aedist_ros.sim import Task, make_env

torch.set_num_threads(1)

POINT = dict(meta_batch_size=10, trajs_per_task=10, horizon=50, hidden_sizes=(32, 32), seed=0,
             checkpoint_interval=0)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A MAML-trained and a pretrained point_goal checkpoint (8 and 4 iterations)."""
    root = tmp_path_factory.mktemp("adapt_runs")
    Trainer(MAMLConfig(num_iterations=8, **POINT), root / "maml").train()
    Trainer(MAMLConfig(num_iterations=4, algo="pretrain", **POINT), root / "pre").train()
    return {"maml": root / "maml" / "checkpoints" / "best.safetensors",
            "pre": root / "pre" / "checkpoints" / "best.safetensors", "root": root}


# -- held-out tasks --------------------------------------------------------------------------
def test_held_out_tasks_are_seeded_and_a_separate_stream():
    a = held_out_tasks("point_goal", 5, seed=3)
    assert a == held_out_tasks("point_goal", 5, seed=3)
    assert a != held_out_tasks("point_goal", 5, seed=4)
    # the training streams of a run with the same seed (Trainer: spawn_seeds(seed, 4))
    env = make_env("point_goal")
    train_names = set()
    for s in spawn_seeds(3, 4):
        train_names |= {t.name for t in env.sample_tasks(50, make_rng(s))}
    assert not train_names & {t.name for t in a}


def test_ant_direction_test_tasks_are_balanced():
    tasks = held_out_tasks("ant_direction", 6, seed=0)
    dirs = [t.p["direction"] for t in tasks]
    assert dirs.count(1.0) == dirs.count(-1.0) == 3
    with pytest.raises(ValueError, match="even number"):
        held_out_tasks("ant_direction", 3)


# -- protocol structure ----------------------------------------------------------------------
def test_protocol_shapes_rows_and_files(runs, tmp_path):
    res = run_protocol(runs["maml"], pretrained=runs["pre"], random_init=True, num_tasks=4,
                       num_steps=2, trajs_per_task=4, seed=1)
    assert list(res.methods) == ["maml", "pretrained", "random"]
    assert len(res.tasks) == 4 and res.horizon == 50
    for m in res.methods.values():
        assert m.returns.shape == m.return_std.shape == m.env_steps.shape == (3, 4)
        assert np.isfinite(m.returns).all() and (m.return_std >= 0).all()
        assert (m.env_steps[0] == 0).all() and (np.diff(m.env_steps, axis=0) > 0).all()
        # point_goal: at most horizon * trajs valid steps per rollout
        assert (np.diff(m.env_steps, axis=0) <= 50 * 4).all()
        assert m.mean().shape == m.std().shape == (3,)
    paths = res.save(tmp_path / "out")
    data = json.loads(paths["json"].read_text())
    assert [r["method"] for r in data["table"]] == ["maml", "pretrained", "random"]
    assert len(data["methods"]["random"]["returns"]) == 3
    md = paths["markdown"].read_text()
    assert "| task, method | 0 steps | 1 step | 2 steps |" in md
    assert "point_goal, random init" in md and res.tasks[0].name in md
    back = ProtocolResult.load(tmp_path / "out")
    np.testing.assert_allclose(back["maml"].returns, res["maml"].returns)
    assert back.task_names == res.task_names
    curves = json.loads(paths["curves"].read_text())
    d = curves["curves"]["maml"]["env_steps"][res.tasks[0].name]
    c = transfer.LearningCurve.from_dict(d)
    assert len(c) == 3
    # curves plug into the transfer metrics
    rep = transfer.compare(res.curve("maml", 0), res.curve("random", 0))
    assert rep.x_range == (0.0, 2.0)
    rep = transfer.compare(res.curve("maml", 1, x="env_steps"),
                           res.curve("random", 1, x="env_steps"))
    assert np.isfinite(rep.total_reward_difference)


def test_protocol_equals_evaluate_adaptation(runs):
    res = run_protocol(runs["maml"], num_tasks=3, num_steps=2, trajs_per_task=3, seed=2)
    from aedist_ros.learn.checkpoint import load_checkpoint
    ck = load_checkpoint(runs["maml"])
    cfg = MAMLConfig.from_dict(ck.config)
    s = BatchSampler("point_goal", 3, cfg.horizon, cfg.env_kwargs, gamma=cfg.gamma,
                     baseline_reg=cfg.baseline_reg, rng=make_rng(res.settings["rollout_seed"]))
    ref = evaluate_adaptation(ck.make_policy(), s, res.tasks, 2, (0.1, 0.05))
    np.testing.assert_allclose(res["maml"].returns, ref, rtol=1e-10, atol=1e-10)


def test_maml_adaptation_improves_one_step_return(runs):
    res = run_protocol(runs["maml"], random_init=True, num_tasks=10, num_steps=1,
                       trajs_per_task=10, seed=0)
    m = res["maml"].mean()
    # measured for this seed: about -24.8 -> -17.9 (random init: about -40.7 -> -37.4); over
    # 3 training x 4 protocol seeds the gain was 6.8 to 10.2 and 80-100 % of tasks improved
    assert m[1] > m[0] + 4.0
    assert (res["maml"].returns[1] > res["maml"].returns[0]).mean() >= 0.7
    assert m[1] > res["random"].mean()[1] + 8.0


def test_random_init_is_seeded(runs):
    a = run_protocol(runs["maml"], random_init=True, num_tasks=2, num_steps=1,
                     trajs_per_task=2, seed=5)
    b = run_protocol(runs["maml"], random_init=True, num_tasks=2, num_steps=1,
                     trajs_per_task=2, seed=5)
    c = run_protocol(runs["maml"], random_init=True, num_tasks=2, num_steps=1,
                     trajs_per_task=2, seed=6)
    np.testing.assert_array_equal(a["random"].returns, b["random"].returns)
    assert a.settings["random_init_seed"] != c.settings["random_init_seed"]
    assert not np.allclose(a["random"].returns, c["random"].returns)


def test_row_step_sizes_change_only_their_row(runs, capsys):
    """The reference's test protocol steps each row with its own size (MAML 0.1, pretrained
    0.2, random 1.0): a per-row override changes that row and nothing else."""
    kw = dict(random_init=True, pretrained=runs["pre"], num_tasks=2, num_steps=1,
              trajs_per_task=2, seed=5)
    base = run_protocol(runs["maml"], **kw)
    same = run_protocol(runs["maml"], method_step_sizes={"random": (0.1, 0.05)}, **kw)
    big = run_protocol(runs["maml"], method_step_sizes={"random": (1.0, 0.5)}, **kw)
    np.testing.assert_array_equal(base["random"].returns, same["random"].returns)
    np.testing.assert_array_equal(base["maml"].returns, big["maml"].returns)
    np.testing.assert_array_equal(base["pretrained"].returns, big["pretrained"].returns)
    np.testing.assert_array_equal(base["random"].returns[0], big["random"].returns[0])
    assert not np.allclose(base["random"].returns[1], big["random"].returns[1])
    assert big.settings["method_step_sizes"] == {"random": [1.0, 0.5]}
    assert any("per-row step sizes" in n for n in big.notes)
    with pytest.raises(ValueError, match="unknown row 'oracle'"):
        run_protocol(runs["maml"], method_step_sizes={"oracle": (0.1,)}, **kw)
    with pytest.raises(ValueError, match="step sizes of row 'random'"):
        run_protocol(runs["maml"], method_step_sizes={"random": (-1.0,)}, **kw)
    rc, err = _run_cli(capsys, "--checkpoint", str(runs["maml"]), "--row-step-sizes", "random")
    assert rc == 2 and "ROW=S" in err and "\n" not in err.strip()
    rc, err = _run_cli(capsys, "--checkpoint", str(runs["maml"]), "--reference-protocol")
    assert rc == 2 and "no reference protocol for family 'point_goal'" in err


def test_zero_steps_and_explicit_tasks(runs):
    tasks = [Task.make("point_goal", goal=(0.1, 0.1)), Task.make("point_goal", goal=(-0.2, 0))]
    res = run_protocol(runs["maml"], tasks=tasks, num_steps=0, trajs_per_task=2)
    assert res["maml"].returns.shape == (1, 2) and res.tasks == tasks
    with pytest.raises(ValueError, match="at least 2 points"):
        res.curve("maml", 0)
    assert "0 steps |" in res.to_markdown()


def test_oracle_row_and_transfer_loss(runs, tmp_path):
    cfg = ExpertConfig(family="point_goal", iterations=6, trajs_per_task=6, horizon=50,
                       hidden_sizes=(16,), max_kl=0.05, init_std=0.2,
                       grid={"goal": [[-0.25, -0.25], [0.25, 0.25]]}, lookup="nearest")
    lib = ExpertLibrary("point_goal", tmp_path / "experts", cfg)
    res = run_protocol(runs["maml"], experts=lib, num_tasks=4, num_steps=1, trajs_per_task=3)
    o = res["oracle"]
    assert o.returns.shape == (1, 4)
    assert set(o.expert_tasks) <= {t.name for t in lib.grid()}
    assert any("nearest grid expert" in n for n in res.notes)
    t = res.transfer_loss("maml")
    np.testing.assert_allclose(t, o.returns[0][None] - res["maml"].returns)
    data = res.to_dict()
    assert len(data["transfer_loss"]["maml"]["mean"]) == 2
    assert "Transfer loss" in res.to_markdown()
    # the CLI opens the cache directory (never trains) and reaches the same oracle numbers
    rc = main(["--checkpoint", str(runs["maml"]), "--experts", str(tmp_path / "experts"),
               "--tasks", "4", "--steps", "1", "--trajs", "3", "--quiet",
               "--out", str(tmp_path / "cli")])
    assert rc == 0
    saved = ProtocolResult.load(tmp_path / "cli")
    np.testing.assert_allclose(saved["oracle"].returns, o.returns)


def test_cli_trains_missing_experts_on_request(runs, tmp_path, capsys):
    preset = tmp_path / "tiny_experts.yaml"
    preset.write_text("family: point_goal\niterations: 2\ntrajs_per_task: 3\nhorizon: 50\n"
                      "hidden_sizes: [8]\nlookup: exact\neval_trajs: 2\n")
    base = ["--checkpoint", str(runs["maml"]), "--experts", str(tmp_path / "e"), "--tasks", "2",
            "--steps", "1", "--trajs", "2", "--quiet"]
    assert main(base) == 2                     # nothing cached and no --train-experts
    assert "train_experts" in capsys.readouterr().err
    assert main(base + ["--train-experts", "--expert-preset", str(preset)]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert len(summary["table"]["oracle"]) == 1
    assert main(base) == 0                     # now cached: the plain run finds them


def test_cli_writes_outputs(runs, tmp_path, capsys):
    rc = main(["--checkpoint", str(runs["maml"]), "--pretrained", str(runs["pre"]), "--random",
               "--tasks", "2", "--steps", "1", "--trajs", "2", "--seed", "0", "--quiet",
               "--out", str(tmp_path / "o")])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(summary["table"]) == {"maml", "pretrained", "random"}
    for f in ("adapt.json", "adapt.md", "curves.json"):
        assert (tmp_path / "o" / f).is_file()


def test_ant_direction_plumbing(tmp_path):
    cfg = MAMLConfig(family="ant_direction", meta_batch_size=2, trajs_per_task=2, horizon=6,
                     num_iterations=1, hidden_sizes=(8,), checkpoint_interval=0)
    Trainer(cfg, tmp_path / "ant").train()
    ck = tmp_path / "ant" / "checkpoints" / "last.safetensors"
    res = run_protocol(ck, random_init=True, family="ant_direction", num_tasks=2, num_steps=1,
                       trajs_per_task=2)
    assert sorted(t.p["direction"] for t in res.tasks) == [-1.0, 1.0]
    assert res["maml"].returns.shape == res["random"].returns.shape == (2, 2)
    assert (res["maml"].env_steps[1] <= 12).all()


# -- bad inputs ------------------------------------------------------------------------------
def _run_cli(capsys, *args):
    rc = main(list(args))
    err = capsys.readouterr().err.strip()
    return rc, err


def test_missing_checkpoint(tmp_path, capsys):
    with pytest.raises(CheckpointError, match="does not exist"):
        run_protocol(tmp_path / "nope.safetensors")
    rc, err = _run_cli(capsys, "--checkpoint", str(tmp_path / "nope.safetensors"))
    assert rc == 2 and err.startswith("adapt_maml: error:") and "does not exist" in err
    assert len(err.splitlines()) == 1


def test_corrupt_checkpoint(runs, tmp_path, capsys):
    bad = tmp_path / "bad.safetensors"
    data = bytearray(runs["maml"].read_bytes())
    data[-20:] = b"\x00" * 20                      # flip tensor bytes: checksum mismatch
    bad.write_bytes(bytes(data))
    rc, err = _run_cli(capsys, "--checkpoint", str(bad))
    assert rc == 2 and "corrupted" in err and len(err.splitlines()) == 1
    trunc = tmp_path / "trunc.safetensors"
    trunc.write_bytes(runs["maml"].read_bytes()[:100])
    rc, err = _run_cli(capsys, "--checkpoint", str(trunc))
    assert rc == 2 and "safetensors" in err and len(err.splitlines()) == 1


def test_negative_steps_and_zero_tasks(runs, capsys):
    with pytest.raises(ValueError, match="num_steps must be an integer >= 0"):
        run_protocol(runs["maml"], num_steps=-1)
    with pytest.raises(ValueError, match="num_tasks must be an integer >= 1"):
        run_protocol(runs["maml"], num_tasks=0)
    with pytest.raises(ValueError, match="trajs_per_task"):
        run_protocol(runs["maml"], trajs_per_task=0)
    with pytest.raises(ValueError, match="step_sizes"):
        run_protocol(runs["maml"], step_sizes=())
    with pytest.raises(ValueError, match="step_sizes"):
        run_protocol(runs["maml"], step_sizes=(0.1, -1.0))
    rc, err = _run_cli(capsys, "--checkpoint", str(runs["maml"]), "--steps", "-1")
    assert rc == 2 and "num_steps" in err
    rc, err = _run_cli(capsys, "--checkpoint", str(runs["maml"]), "--tasks", "0")
    assert rc == 2 and "num_tasks" in err


def test_family_mismatch(runs, tmp_path, capsys):
    with pytest.raises(FamilyMismatchError, match="point_goal.*ant_direction"):
        run_protocol(runs["maml"], family="ant_direction")
    rc, err = _run_cli(capsys, "--checkpoint", str(runs["maml"]), "--family", "ant_velocity")
    assert rc == 2 and "ant_velocity" in err
    with pytest.raises(ValueError, match="unknown task family"):
        run_protocol(runs["maml"], family="nope")
    with pytest.raises(FamilyMismatchError):
        run_protocol(runs["maml"], tasks=[Task.make("ant_direction", direction=1)])
    lib = ExpertLibrary("ant_direction", tmp_path / "e", {"iterations": 1})
    with pytest.raises(FamilyMismatchError, match="expert library"):
        run_protocol(runs["maml"], experts=lib, num_tasks=1, trajs_per_task=1)


def test_wrong_kind_of_checkpoints(runs, tmp_path):
    with pytest.raises(ValueError, match="expected 'pretrain'"):
        run_protocol(runs["maml"], pretrained=runs["maml"])
    with pytest.raises(ValueError, match="already a 'pretrain'"):
        run_protocol(runs["pre"], pretrained=runs["pre"])
    bare = tmp_path / "bare.safetensors"
    save_checkpoint(bare, GaussianMLPPolicy(2, 2, (4,)))
    with pytest.raises(CheckpointError, match="no training config"):
        run_protocol(bare)
    foreign = tmp_path / "foreign.safetensors"
    save_checkpoint(foreign, GaussianMLPPolicy(2, 2, (4,)), {"iterations": 3})
    with pytest.raises(CheckpointError, match="not a train_maml checkpoint"):
        run_protocol(foreign)
    wrong_dims = tmp_path / "dims.safetensors"
    save_checkpoint(wrong_dims, GaussianMLPPolicy(3, 2, (4,)), MAMLConfig(**POINT))
    with pytest.raises(CheckpointError, match="obs/act dims"):
        run_protocol(wrong_dims, num_tasks=1)


def test_missing_experts(runs, tmp_path, capsys):
    rc, err = _run_cli(capsys, "--checkpoint", str(runs["maml"]), "--experts",
                       str(tmp_path / "empty"))
    assert rc == 2 and "train_experts" in err
