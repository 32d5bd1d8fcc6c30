"""Trainer and train_maml CLI: end to end, resume, hooks, pretrain, errors."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint
from aedist_ros.learn.config import MAMLConfig
from aedist_ros.learn.hooks import MetaHook, combine_task_weights
from aedist_ros.learn.sampler import EpisodeBatch
from aedist_ros.learn.train import CURVE_COLUMNS, Trainer, main

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]


def tiny(**kw):
    base = dict(meta_batch_size=3, trajs_per_task=4, horizon=20, num_iterations=3,
                hidden_sizes=(16,), seed=1, checkpoint_interval=2, eval_num_tasks=2,
                eval_trajs_per_task=2, eval_inner_steps=1)
    base.update(kw)
    return MAMLConfig(**base)


def test_cli_smoke_end_to_end_and_resume(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "aedist_ros.learn.train", "--preset", "smoke", "--out",
           str(out), "--no-progress"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    summary = json.loads(res.stdout.strip().splitlines()[-1])
    assert summary["iterations"] == 4
    for name in ("config.json", "curve.csv", "curve.json", "curve.png", "eval.csv",
                 "checkpoints/last.safetensors", "checkpoints/best.safetensors",
                 "checkpoints/iter_000002.safetensors", "checkpoints/iter_000004.safetensors"):
        assert (out / name).is_file(), name
    with open(out / "curve.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["iteration"]) for r in rows] == [0, 1, 2, 3]
    assert list(rows[0]) == list(CURVE_COLUMNS)
    res = subprocess.run(cmd[:-1] + ["--resume", "--iterations", "5", "--no-progress"],
                         cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    curve = json.loads((out / "curve.json").read_text())
    assert [r["iteration"] for r in curve] == list(range(5))
    assert curve[4]["env_steps"] > curve[3]["env_steps"]
    assert load_checkpoint(out / "checkpoints/last.safetensors").state["iteration"] == 5


def test_resume_reproduces_an_uninterrupted_run(tmp_path):
    straight = Trainer(tiny(num_iterations=4), tmp_path / "a")
    straight.train()
    first = Trainer(tiny(num_iterations=2), tmp_path / "b")
    first.train()
    second = Trainer(tiny(num_iterations=4), tmp_path / "b", resume=True)
    assert second.iteration == 2 and len(second.history) == 2
    second.train()
    keys = ("env_steps", "pre_return", "post_return", "kl", "surrogate_improvement")
    for ra, rb in zip(straight.history, second.history):
        assert all(ra[k] == rb[k] for k in keys), (ra, rb)
    for a, b in zip(straight.policy.parameters(), second.policy.parameters()):
        assert torch.equal(a, b)


def test_resume_rejects_changed_config(tmp_path):
    Trainer(tiny(num_iterations=1), tmp_path / "r").train()
    with pytest.raises(CheckpointError, match="horizon"):
        Trainer(tiny(horizon=10), tmp_path / "r", resume=True)
    with pytest.raises(CheckpointError, match="does not exist"):
        Trainer(tiny(), tmp_path / "empty", resume=True)
    with pytest.raises(ValueError, match="out_dir"):
        Trainer(tiny(), None, resume=True)


class Recorder(MetaHook):
    def __init__(self, weights=None):
        self.weights = weights
        self.calls = []
        self.data = []

    def on_train_start(self, trainer):
        self.calls.append("train_start")

    def on_iteration_start(self, iteration, tasks):
        self.calls.append(("start", iteration, len(tasks)))

    def task_weights(self, tasks, train_episodes, valid_episodes):
        self.calls.append("weights")
        return self.weights

    def on_iteration_end(self, iteration, tasks, train_episodes, valid_episodes, stats):
        self.calls.append(("end", iteration))
        self.data.append((tasks, train_episodes, valid_episodes, stats))

    def on_train_end(self, trainer):
        self.calls.append("train_end")


def test_hooks_receive_episodes_and_supply_weights():
    rec = Recorder(weights=np.array([1.0, 0.5, 2.0]))
    other = Recorder(weights=np.array([2.0, 2.0, 0.0]))
    trainer = Trainer(tiny(num_iterations=2), hooks=[rec, other])
    trainer.train()
    assert rec.calls == ["train_start", ("start", 0, 3), "weights", ("end", 0),
                         ("start", 1, 3), "weights", ("end", 1), "train_end"]
    tasks, train, valid, stats = rec.data[0]
    assert len(train) == len(valid) == 3
    assert all(isinstance(e, EpisodeBatch) for e in train + valid)
    assert [e.task for e in train] == tasks == [e.task for e in valid]
    assert np.allclose(stats["pre_returns"], [e.mean_return() for e in train])
    assert np.allclose(stats["post_returns"], [e.mean_return() for e in valid])
    assert np.allclose(stats["task_weights"], [2.0, 1.0, 0.0])     # product of both hooks
    assert trainer.history[0]["weight_mean"] == pytest.approx(1.0)
    tr = train[0].to_transitions()
    assert tr["s"].shape[1] == 2 and len(tr["s"]) == train[0].num_steps


def test_combine_task_weights_errors():
    class Bad(MetaHook):
        def __init__(self, w):
            self.w = w

        def task_weights(self, tasks, train, valid):
            return self.w
    with pytest.raises(ValueError, match="shape"):
        combine_task_weights([Bad(np.ones(2))], [1, 2, 3], [], [])
    with pytest.raises(ValueError, match="finite"):
        combine_task_weights([Bad(np.array([1.0, np.inf, 1.0]))], [1, 2, 3], [], [])
    assert combine_task_weights([Bad(None)], [1, 2, 3], [], []) is None
    with pytest.raises(TypeError, match="MetaHook"):
        Trainer(tiny(), hooks=[object()])


def test_pretrain_algo_and_multiple_inner_steps(tmp_path):
    pre = Trainer(tiny(algo="pretrain", num_iterations=2), tmp_path / "p")
    rows = pre.train()
    assert pre.maml.num_inner_steps == 0
    assert all(np.isnan(r["post_return"]) for r in rows)
    assert rows[0]["env_steps"] == pre.history[0]["env_steps"] <= 3 * 4 * 20
    curve = json.loads((tmp_path / "p" / "curve.json").read_text())
    assert curve[0]["post_return"] is None                 # strict JSON
    two = Trainer(tiny(num_inner_steps=2, num_iterations=1))
    two.train()
    assert len(two.last_stats["inner_episodes"]) == 2
    assert two.history[0]["env_steps"] > 2 * 3 * 4 * 20 * 0.9


def test_main_refuses_to_overwrite(tmp_path, capsys):
    Trainer(tiny(num_iterations=1), tmp_path / "run").train()
    assert main(["--preset", "smoke", "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    assert "already holds a run" in capsys.readouterr().err


def test_main_reports_bad_input(tmp_path, capsys):
    assert main(["--preset", "nope", "--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "unknown preset" in capsys.readouterr().err
    assert main(["--preset", "smoke", "--out", str(tmp_path / "x"), "--set", "fast_lr=-1",
                 "--no-progress"]) == 2
    assert "fast_lr" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "x"), "--no-progress"]) == 2
    assert "--preset is required" in capsys.readouterr().err
    assert main(["--out", str(tmp_path / "x"), "--resume", "--no-progress"]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_main_in_process_pretrain(tmp_path, capsys):
    out = tmp_path / "pre"
    assert main(["--preset", "smoke", "--out", str(out), "--algo", "pretrain", "--iterations",
                 "2", "--set", "eval_interval=0", "--no-progress"]) == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["iterations"] == 2 and summary["last_post_return"] is None
    assert load_checkpoint(out / "checkpoints" / "best.safetensors").config["algo"] == \
        "pretrain"


def test_init_checkpoint_warm_starts_the_meta_policy(tmp_path, capsys):
    first = Trainer(tiny(num_iterations=1), tmp_path / "a")
    first.train()
    ckpt = tmp_path / "a" / "checkpoints" / "last.safetensors"
    warm = Trainer(tiny(num_iterations=1, seed=5, init_checkpoint=str(ckpt)))
    fresh = Trainer(tiny(num_iterations=1, seed=5))
    for (name, w), t, f in zip(warm.policy.state_dict().items(),
                               first.policy.state_dict().values(),
                               fresh.policy.state_dict().values()):
        assert torch.equal(w, t), name
    assert not all(torch.equal(t, f) for t, f in zip(first.policy.state_dict().values(),
                                                     fresh.policy.state_dict().values()))
    bad = tmp_path / "other.safetensors"
    Trainer(tiny(num_iterations=1, hidden_sizes=(8,)), tmp_path / "o").train()
    (tmp_path / "o" / "checkpoints" / "last.safetensors").rename(bad)
    assert main(["--preset", "smoke", "--out", str(tmp_path / "x"), "--set",
                 f"init_checkpoint={bad}", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "other.safetensors" in err and not (tmp_path / "x").exists()
