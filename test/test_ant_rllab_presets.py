"""The rllab-Ant presets carry the reference's settings; their trainers and checks smoke-run."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

from aedist_ros.learn.config import load_preset
from aedist_ros.learn.experts import load_expert_config
from aedist_ros.learn.train import Trainer

torch.set_num_threads(1)
REFERENCE = dict(meta_batch_size=40, horizon=200, fast_lr=0.1, first_order=False, max_kl=0.01,
                 cg_iters=10, num_inner_steps=1, hidden_sizes=(100, 100), init_std=1.0,
                 env_kwargs={})

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("preset,family,trajs", [
    ("ant_direction_rllab", "ant_direction_rllab", 40),
    ("ant_velocity_rllab", "ant_velocity_rllab", 20)])
def test_maml_presets_are_the_references(preset, family, trajs):
    cfg = load_preset(preset)
    assert cfg.family == family and cfg.trajs_per_task == trajs and cfg.algo == "maml"
    assert cfg.fill_steps      # rllab's VectorizedSampler: a step budget per task
    for k, v in REFERENCE.items():
        assert getattr(cfg, k) == v, k


@pytest.mark.parametrize("preset", ["ant_direction_rllab", "ant_velocity_rllab"])
def test_expert_presets(preset):
    cfg = load_expert_config(preset)
    assert cfg.family == preset and cfg.trajs_per_task == 100 and cfg.horizon == 200
    assert cfg.max_kl == 0.01 and cfg.env_kwargs == {}


def test_velocity_oracle_preset_is_the_references_oracle():
    """One TRPO policy with v_goal in its observation, 20 000 steps per iteration, 2000
    iterations (cluster_trpo_ant.py on AntEnvOracle)."""
    cfg = load_preset("ant_velocity_rllab_oracle")
    assert cfg.algo == "pretrain" and cfg.family == "ant_velocity_rllab"
    assert cfg.env_kwargs == {"task_in_observation": True}
    assert cfg.meta_batch_size * cfg.trajs_per_task * cfg.horizon == 20_000
    assert cfg.num_iterations == 2000 and cfg.max_kl == 0.01 and cfg.eval_interval == 0
    assert cfg.hidden_sizes == (100, 100) and cfg.init_std == 1.0


def test_maml_smoke_on_rllab_ant(tmp_path):
    cfg = load_preset("ant_direction_rllab", {
        "meta_batch_size": 2, "trajs_per_task": 2, "horizon": 10, "num_iterations": 2,
        "hidden_sizes": [8], "eval_interval": 0, "checkpoint_interval": 0})
    tr = Trainer(cfg, tmp_path)
    rows = tr.train()
    assert len(rows) == 2 and tr.policy.obs_dim == 125
    assert (tmp_path / "checkpoints" / "last.safetensors").is_file()
    # the reference's test protocol on it: 40 trajectories, per-row step sizes
    import json
    from aedist_ros.learn.adapt import REFERENCE_STEP_SIZES, main as adapt_main
    out = tmp_path / "proto"
    assert adapt_main(["--checkpoint", str(tmp_path / "checkpoints" / "last.safetensors"),
                       "--random", "--reference-protocol", "--tasks", "2", "--steps", "1",
                       "--out", str(out), "--quiet"]) == 0
    doc = json.loads((out / "adapt.json").read_text())
    ref = REFERENCE_STEP_SIZES["ant_direction_rllab"]
    assert doc["trajs_per_task"] == 40 and doc["step_sizes"] == [0.1, 0.001]
    assert doc["settings"]["method_step_sizes"]["random"] == list(ref["random"]) == [1.0, 0.01]
    assert doc["settings"]["fill_steps"] is True      # rllab's batch unit
    # each step's batch: at least 40 x 10 steps of whole episodes per task
    steps = doc["methods"]["maml"]["env_steps"]
    assert all(b - a >= 400 for a, b in zip(steps[0], steps[1]))
    out2 = tmp_path / "proto2"
    assert adapt_main(["--checkpoint", str(tmp_path / "checkpoints" / "last.safetensors"),
                       "--reference-protocol", "--no-fill-steps", "--tasks", "2", "--steps",
                       "0", "--out", str(out2), "--quiet"]) == 0
    assert json.loads((out2 / "adapt.json").read_text())["settings"]["fill_steps"] is False
    # the probes on it: the inner step from both batch units; the reference's
    # finite-difference meta-step beside ours
    import importlib.util
    spec = importlib.util.spec_from_file_location("ant_rllab_probe",
                                                  ROOT / "scripts" / "ant_rllab_probe.py")
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    ck = str(tmp_path / "checkpoints" / "last.safetensors")
    pj = tmp_path / "probe.json"
    args = ["fill", "--checkpoint", ck, "--tasks", "2", "--trajs", "2", "--out", str(pj)]
    assert probe.main(args) == 0
    doc = json.loads(pj.read_text())
    assert doc["steps"]["pre_steps_per_task"] >= 20 and doc["config_fill_steps"] is True
    assert probe.main(args) == 2                      # never overwritten
    hj = tmp_path / "hvp.json"
    assert probe.main(["hvp", "--checkpoint", ck, "--tasks", "2", "--trajs", "2",
                       "--out", str(hj)]) == 0
    doc = json.loads(hj.read_text())
    assert set(doc["steps"]) == {"reference_fd", "ours_exact"}
    assert doc["eps"] == pytest.approx(1e-8 / doc["param_norm"], rel=1e-5)
    for step in doc["steps"].values():
        assert "held_out_improvement" in step and step["surrogate_improvement"] >= 0.0
    assert probe.main(["hvp", "--checkpoint", str(tmp_path / "nope"), "--out",
                       str(tmp_path / "x.json")]) == 2


def test_checks_script_smoke():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from ant_rllab_checks import run
    out = run(seeds=1, episodes=2, tasks=2, trajs=2, iterations=2, trpo_trajs=2)
    assert set(out) == {"reference", "random_init", "zero_action", "trpo"}
    assert out["zero_action"]["lengths"] == [200] * 5
    assert isinstance(out["trpo"]["rllab_rises_faster"], bool)
    assert {"slope", "rise"} <= set(out["trpo"]["per_seed"][0]["rllab"])


def test_velocity_checks_script_smoke():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from ant_rllab_checks import run_velocity
    out = run_velocity(seeds=1, episodes=2, tasks=2, trajs=2)
    assert out["family"] == "ant_velocity_rllab"
    assert out["reference"]["random_init_step0"] == -78.6
    assert out["zero_action"]["lengths"] == [200] * 5
    assert "forward_tasks" not in out["random_init"]["sampled"]


def test_collect_and_restore_smoke(tmp_path, monkeypatch):
    """scripts/ant_rllab_collect.py on a tiny partial oracle and a tiny MAML run."""
    import json

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import ant_rllab_collect as col
    from aedist_ros.learn import experts as E
    from aedist_ros.sim.base import Task

    runs = tmp_path / "runs"
    monkeypatch.setattr(col, "ROOT", tmp_path)
    monkeypatch.setattr(col, "OUT", tmp_path / "results")
    cfg = load_expert_config("ant_direction_rllab").replace(
        iterations=5, trajs_per_task=2, horizon=10, hidden_sizes=[8])
    task = Task.make("ant_direction_rllab", direction=1.0)
    part = runs / "experts" / "ant_direction_rllab" / cfg.hash() / \
        f"{E.task_slug(task)}.partial.safetensors"
    sampler = E._make_sampler(cfg, 2, 10)
    inner, calls = sampler.sample, []

    def sample(*a, **k):
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt
        return inner(*a, **k)
    sampler.sample = sample
    with pytest.raises(KeyboardInterrupt):
        E.train_expert(task, cfg, sampler, partial=part, save_every=2)
    mcfg = load_preset("ant_direction_rllab", {
        "meta_batch_size": 2, "trajs_per_task": 2, "horizon": 10, "num_iterations": 1,
        "hidden_sizes": [8], "eval_interval": 0, "checkpoint_interval": 0})
    Trainer(mcfg, runs / "maml_direction_mb2_s0").train()
    Trainer(mcfg.replace(outer_direction="gradient"), runs / "gradient_direction_mb2_s0").train()
    (tmp_path / "results").mkdir()
    s = col.summary(col.collect_oracles(runs), col.collect_maml(runs), {}, None,
                    col.collect_maml(runs, "gradient"))
    assert s["oracle_training"][0]["iterations"] == 2 and not s["oracle_training"][0]["finished"]
    assert s["budget"]["meta_iterations"] == 1 and s["protocol"]["maml"] == [None] * 4
    text = col.readme(s)
    assert "| reference MAML | 8.7 | 499.2" in text
    # the ablation is listed with its outer step and batch unit, not averaged into the row
    assert [r["outer_direction"] for r in s["gradient_runs"]] == ["gradient"]
    assert "gradient_mb2_s0 | 2 | 2 | steps | gradient |" in text
    assert "maml_mb2_s0 | 2 | 2 | steps | natural |" in text
    out = tmp_path / "results"
    assert (out / "maml_mb2_s0" / "checkpoints" / "last.safetensors").is_file()
    assert json.loads((out / "oracles" / "cache.json").read_text())["config_hash"] == cfg.hash()
    fresh = tmp_path / "fresh"
    col.restore(fresh)
    assert (fresh / "maml_direction_mb2_s0" / "checkpoints" / "last.safetensors").is_file()
    assert (fresh / "gradient_direction_mb2_s0" / "checkpoints" / "last.safetensors").is_file()
    assert (fresh / part.relative_to(runs)).is_file()


def test_collect_selects_the_velocity_family(tmp_path, monkeypatch):
    """--family velocity: its own results directory, run prefixes, expert family and
    reference rows; the README of an empty collection says no figure is set; the contextual
    oracle's run is collected, evaluated and restored."""
    import json
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import ant_rllab_collect as col
    try:
        col.select("velocity")
        assert col.OUT.name == "maml_ant_velocity_rllab" and col.FAMILY == "ant_velocity_rllab"
        assert col.RUN_KINDS["maml"] == ("maml_velocity_", "maml_")
        monkeypatch.setattr(col, "OUT", tmp_path)
        text = col.readme(col.summary([], [], {}))
        assert "| reference MAML | 30.6 | 96.7 | 100.1 | 101.4 |" in text
        assert "Targets (issue 14): oracle >= 95 (-: not measured); MAML after one step >= 80 " \
            "(-: not measured)." in text and "collect.py --family velocity" in text
        assert "Ours MAML / pretrained:" not in text
        # the contextual oracle: copied, evaluated on the held-out tasks, the oracle row
        runs = tmp_path / "runs"
        cfg = load_preset("ant_velocity_rllab_oracle", {
            "meta_batch_size": 2, "trajs_per_task": 2, "horizon": 10, "num_iterations": 2,
            "hidden_sizes": [8], "checkpoint_interval": 0})
        Trainer(cfg, runs / "oracle_velocity").train()
        monkeypatch.setattr(col, "ROOT", tmp_path)
        monkeypatch.setattr(col, "ORACLE_EVAL_TRAJS", 2)
        rows = col.collect_context_oracle(runs)
        assert len(rows) == 1 and rows[0]["iterations"] == 2 and rows[0]["finished"]
        rec = json.loads((tmp_path / "oracle" / "eval_oracle.json").read_text())
        assert rec["tasks"] == 40 and rec["sampled"] == rows[0]["expert_return"]
        assert (tmp_path / "oracle" / "checkpoints" / "last.safetensors").is_file()
        s = col.summary(rows, [], {})
        assert s["protocol"]["oracle"] == rec["sampled"]
        col.restore(tmp_path / "fresh")
        assert (tmp_path / "fresh" / "oracle_velocity" / "checkpoints" /
                "last.safetensors").is_file()
    finally:
        col.select("direction")
    assert col.OUT.name == "maml_ant_direction_rllab"


def test_collect_per_direction_splits_the_adaptation_by_direction(tmp_path, monkeypatch):
    """The per-direction table of an adapt_maml run: means, min and max per direction."""
    import json

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import ant_rllab_collect as col

    monkeypatch.setattr(col, "ROOT", tmp_path)
    assert col.per_direction(tmp_path / "none.json") is None
    tasks = [{"family": "ant_direction_rllab", "params": {"direction": d}}
             for d in (1.0, -1.0, 1.0, -1.0)]
    doc = {"tasks": tasks, "num_tasks": 4, "trajs_per_task": 2, "step_sizes": [0.1],
           "settings": {"checkpoint": "c.safetensors"},
           "methods": {"maml": {"returns": [[1.0, 2.0, 3.0, 4.0], [10.0, 0.0, 30.0, 2.0]]}}}
    path = tmp_path / "adapt.json"
    path.write_text(json.dumps(doc))
    pd = col.per_direction(path)
    fwd, bwd = pd["methods"]["maml"]["direction=+1"], pd["methods"]["maml"]["direction=-1"]
    assert fwd == {"n_tasks": 2, "mean": [2.0, 20.0], "min": [1.0, 10.0], "max": [3.0, 30.0]}
    assert bwd == {"n_tasks": 2, "mean": [3.0, 1.0], "min": [2.0, 0.0], "max": [4.0, 2.0]}
    text = "\n".join(col._per_direction_lines(pd))
    assert "| maml, direction=+1 | 2 | 2.0 [1.0, 3.0] | 20.0 [10.0, 30.0] |" in text


def test_collect_first_reaching_reads_the_running_mean():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import ant_rllab_collect as col

    curve = [0.0, 10.0, 20.0, None, 30.0, 40.0, 50.0]
    fr = col.first_reaching(curve, levels=(15, 45, 99), window=2)
    assert fr == {"15": 2, "45": 6, "99": None}       # the window holding None is skipped


def test_collect_outer_step_ablation_pairs_runs_of_the_same_seed_and_batch():
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import ant_rllab_collect as col

    def run(name, seed, evals, t):
        return {"run": name, "seed": seed, "meta_batch_size": 40, "trajs_per_task": 20,
                "fill_steps": True, "iterations": 10, "median_iteration_s": t,
                "evals": [{"iteration": i, "returns": r} for i, r in evals]}
    nat = [run("maml_s0", 0, [(5, [1, 4, 5, 6]), (10, [2, 8, 9, 9])], 40.0),
           run("maml_s1", 1, [(5, [0, 0, 0, 0])], 40.0)]
    grad = [run("gradient_s0", 0, [(5, [1, 2, 2, 2]), (7, [1, 3, 3, 3])], 30.0),
            run("gradient_s2", 2, [(5, [1, 2, 2, 2])], 30.0)]    # no natural partner
    ab = col.outer_step_ablation(nat, grad)
    assert len(ab) == 1 and ab[0]["natural_run"] == "maml_s0"
    assert ab[0]["evaluations"] == [{"iteration": 5, "natural": [1, 4, 5, 6],
                                     "gradient": [1, 2, 2, 2]}]   # common iterations only
    text = "\n".join(col._ablation_lines(ab))
    assert "| 5 | 1.0 / 4.0 / 5.0 / 6.0 | 1.0 / 2.0 / 2.0 / 2.0 | 2.0 |" in text
    assert "natural 40.0, gradient 30.0 (ratio 0.75)" in text


def test_gradient_snr_analysis_on_synthetic_gradients():
    """scripts/ant_rllab_gradient_snr.py's statistics: signal, noise, direction agreement."""
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import ant_rllab_gradient_snr as snr

    rng = np.random.default_rng(0)
    n, p = 400, 50
    dirs = np.array([1.0 if i % 2 == 0 else -1.0 for i in range(n)])
    up, down = np.zeros(p), np.zeros(p)
    up[0], down[0], down[1] = 1.0, -0.5, 0.5            # cos(up, down) = -1/sqrt(2)
    grads = np.where(dirs[:, None] > 0, up, down) + 0.1 * rng.standard_normal((n, p))
    a = snr.analyse(grads, dirs, batch_sizes=(20, 40))
    assert abs(a["cos_between_directions"] + 2 ** -0.5) < 0.02
    assert abs(a["per_direction"]["direction=+1"]["within_spread"] - 0.01 * p) < 0.05
    c20, c40 = a["predicted_alignment"]["20"]["cos"], a["predicted_alignment"]["40"]["cos"]
    assert 0 < c20 < c40 < 1
    noise = rng.standard_normal((40, p))
    noise -= noise.mean(axis=0)                           # no signal at all: not measurable
    b = snr.analyse(noise, dirs[:40])
    assert b["mean_grad_norm2_unbiased"] < 0
    assert b["predicted_alignment"]["20"] == {"cos2": None, "cos": None}


def test_gradient_snr_bad_input_is_one_line(tmp_path):
    import subprocess

    script = Path(__file__).resolve().parents[1] / "scripts" / "ant_rllab_gradient_snr.py"
    for args, needle in ((["--tasks", "3"], "--tasks must be even"),
                         (["--trajs", "1"], "--trajs must be >= 2"),
                         (["--checkpoint", str(tmp_path / "none")], "no checkpoint")):
        res = subprocess.run([sys.executable, str(script), *args, "--out",
                              str(tmp_path / "o.json")], capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 2 and needle in res.stderr, res.stderr
        assert len(res.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "o.json").exists()
