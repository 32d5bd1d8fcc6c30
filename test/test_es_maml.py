"""ES-MAML (aedist_ros/learn/es_maml.py): the trainer's smoke run, its outer estimate, worker-
count independence, bitwise resumption, evaluate_policy's default step and bad input."""
import json

import numpy as np
import pytest
import torch

from aedist_ros.learn.checkpoint import load_checkpoint
from aedist_ros.learn.config import ConfigError, MAMLConfig
from aedist_ros.learn.es_maml import ESMAMLTrainer, score_job

# point navigation, 10-step episodes: each job is a few milliseconds
BASE = dict(algo="es_maml", family="point_goal", policy_class="gaussian_mlp",
            hidden_sizes=(8,), horizon=10, meta_batch_size=3, trajs_per_task=4,
            inner_params="mu_bias", es_outer_params=("mu.bias", "log_std"), es_sigma=0.2,
            fast_lr=0.05, es_outer_sigma=0.1, es_outer_lr=0.05, num_iterations=3,
            eval_interval=2, eval_num_tasks=2, eval_trajs_per_task=2, eval_inner_steps=2,
            checkpoint_interval=2, num_workers=1, seed=3)


def config(**kw):
    return MAMLConfig(**{**BASE, **kw})


def test_smoke_run_writes_curves_checkpoints_and_moves_only_the_outer_params(tmp_path):
    tr = ESMAMLTrainer(config(), tmp_path / "run")
    before = {n: p.detach().clone() for n, p in tr.policy.params().items()}
    hist = tr.train()
    assert [r["iteration"] for r in hist] == [0, 1, 2]
    # 3 pairs x 2 members x (4 inner + 1 post) episodes per iteration
    assert [r["episodes"] for r in hist] == [30, 60, 90]
    assert all(np.isfinite(r["post_return"]) and r["nan_episodes"] == 0 for r in hist)
    after = tr.policy.params()
    for n in after:
        moved = not torch.equal(after[n], before[n])
        assert moved == (n in ("mu.bias", "log_std")), n
    assert [r["iteration"] for r in tr.eval_history] == [2, 3]
    assert set(tr.eval_history[0]) == {"iteration", "env_steps", "return_step0",
                                       "return_step1", "return_step2"}
    run = tmp_path / "run"
    for name in ("config.json", "curve.csv", "curve.json", "curve.png", "eval.json",
                 "checkpoints/last.safetensors", "checkpoints/iter_000002.safetensors"):
        assert (run / name).is_file(), name
    ck = load_checkpoint(run / "checkpoints/last.safetensors")
    assert ck.typed_config().algo == "es_maml" and ck.state["iteration"] == 3
    assert np.allclose(np.array(ck.state["theta"]), tr.theta)
    assert torch.equal(ck.params["mu.bias"], after["mu.bias"].detach())


def test_the_outer_step_is_adam_on_the_antithetic_estimate(monkeypatch):
    tr = ESMAMLTrainer(config(meta_batch_size=2))
    seen = []

    def fake_jobs(jobs):
        out = []
        for j in jobs:
            seen.append(j)
            b = np.concatenate([j["params"]["mu.bias"], j["params"]["log_std"]])
            out.append({"inner": [0.0], "post": float(b @ np.arange(1, 5)), "steps": [],
                        "nan": 0})
        return out
    monkeypatch.setattr(tr, "_run_jobs", fake_jobs)
    theta0 = tr.theta.copy()
    state = tr.outer_rng.bit_generator.state
    tr.run_iteration()
    rng = np.random.default_rng()
    rng.bit_generator.state = state
    g = rng.standard_normal((2, 4))
    # pair members share task and seed and sit at theta +- sigma g
    assert seen[0]["task"] == seen[1]["task"] and seen[0]["seed"] == seen[1]["seed"]
    got = np.concatenate([seen[0]["params"]["mu.bias"], seen[0]["params"]["log_std"]])
    assert got == pytest.approx(theta0 + 0.1 * g[0], abs=1e-6)
    # linear return w . theta: the estimate is sum_j (w . g_j) g_j / M, and Adam's first step
    # moves every entry by the step size in the estimate's sign
    w = np.arange(1, 5)
    est = (g @ w) @ g / 2
    assert tr.theta - theta0 == pytest.approx(0.05 * np.sign(est), rel=1e-4)


def test_results_do_not_depend_on_the_worker_count():
    a = ESMAMLTrainer(config(num_iterations=2, eval_interval=0))
    b = ESMAMLTrainer(config(num_iterations=2, eval_interval=0, num_workers=2))
    ha, hb = a.train(), b.train()
    for ra, rb in zip(ha, hb):
        for k in ("pre_return", "post_return", "grad_norm", "step_norm"):
            assert ra[k] == rb[k], k
    assert np.array_equal(a.theta, b.theta)


def test_resume_continues_bitwise(tmp_path):
    full = ESMAMLTrainer(config(eval_interval=0), tmp_path / "full")
    full.train()
    part = ESMAMLTrainer(config(eval_interval=0), tmp_path / "part")
    part.train(2)
    again = ESMAMLTrainer(config(eval_interval=0), tmp_path / "part", resume=True)
    assert again.iteration == 2 and again.adam["t"] == 2
    again.train()
    assert np.array_equal(again.theta, full.theta)
    assert [r["post_return"] for r in again.history] == [r["post_return"] for r in full.history]


def test_score_job_reports_failures_instead_of_raising():
    tr = ESMAMLTrainer(config())
    job = tr._job(tr.theta, tr.env.sample_tasks(1, np.random.default_rng(0))[0], 5)
    ok = score_job(job)
    assert len(ok["inner"]) == 4 and np.isfinite(ok["post"])
    job["names"] = ["no_such_parameter"]
    assert "no parameter" in score_job(job)["error"]


@pytest.mark.parametrize("kw, message", [
    ({"trajs_per_task": 3}, "trajs_per_task must be an even integer >= 2"),
    ({"es_sigma": 0.0}, "es_sigma must be a positive finite number"),
    ({"es_outer_lr": float("nan")}, "es_outer_lr must be a positive finite number"),
    ({"es_outer_params": ()}, "es_outer_params must name at least one"),
    ({"learn_inner_lr": True}, "learn_inner_lr (Meta-SGD) is not available"),
])
def test_bad_es_settings_are_config_errors(kw, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
        config(**kw).validate()


def test_outer_params_must_exist_and_the_trpo_trainer_refuses_es_maml():
    with pytest.raises(ConfigError, match="no parameters of the gaussian_mlp policy"):
        ESMAMLTrainer(config(es_outer_params=("context",)))
    from aedist_ros.learn.train import Trainer
    with pytest.raises(ConfigError, match="ESMAMLTrainer"):
        Trainer(config())


def test_train_maml_runs_es_maml_and_rejects_algorithm1_hooks(tmp_path, capsys):
    import yaml
    from aedist_ros.learn.train import main
    preset = tmp_path / "es.yaml"
    preset.write_text(yaml.safe_dump(config(num_iterations=1, eval_interval=0).to_dict()))
    assert main(["--preset", str(preset), "--out", str(tmp_path / "r"), "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["iterations"] == 1
    assert main(["--preset", str(preset), "--out", str(tmp_path / "r"), "--resume",
                 "--iterations", "2", "--no-progress"]) == 0
    assert json.loads(capsys.readouterr().out)["iterations"] == 2
    rc = main(["--preset", str(preset), "--out", str(tmp_path / "s"), "--mode", "guided_ae",
               "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and "algo 'es_maml' takes none" in err and len(err.strip().splitlines()) == 1


def test_evaluate_policy_adapts_an_es_maml_checkpoint_with_its_own_step(tmp_path):
    from aedist_ros.learn.evaluate import evaluate, evaluate_steps
    tr = ESMAMLTrainer(config(num_iterations=1, eval_interval=0), tmp_path / "r")
    tr.train()
    ck = str(tmp_path / "r/checkpoints/last.safetensors")
    out = evaluate(ck, "point_goal", "point_goal:goal=(0.2,0.1)", {"horizon": 10}, 1, 1,
                   sampled=False)
    assert out["inner_step"] == {"kind": "es", "sigma": 0.2, "step_size": 0.05, "episodes": 4}
    vpg = evaluate(ck, "point_goal", "point_goal:goal=(0.2,0.1)", {"horizon": 10}, 1, 1,
                   sampled=False, inner_step="vpg")
    assert vpg["inner_step"] == {"kind": "vpg"}
    # the trainer's own evaluation protocol (score_job with measure) gives the same returns
    task = out["task"]
    steps = evaluate_steps(ck, "point_goal", "point_goal:goal=(0.2,0.1)", {"horizon": 10}, 1,
                           1)
    from aedist_ros.graph_tasks import parse_task_spec
    fresh = ESMAMLTrainer(config(eval_inner_steps=1, eval_trajs_per_task=1,
                                 init_checkpoint=ck))
    res = score_job(fresh._job(fresh.theta, parse_task_spec("point_goal:goal=(0.2,0.1)"), 0,
                               measure=True))
    assert task is not None
    assert res["steps"] == pytest.approx([s["mean"]["return"] for s in steps], rel=1e-6)


def test_a_failing_job_stops_the_iteration_naming_its_task_and_seed(monkeypatch):
    from aedist_ros.sim.parallel import WorkerError
    tr = ESMAMLTrainer(config(num_workers=2))
    own = tr._job
    monkeypatch.setattr(tr, "_job", lambda *a, **k: {**own(*a, **k), "names": ["nope"]})
    with pytest.raises(WorkerError, match=r"ES-MAML job on task point_goal\[goal=.*\] with "
                                          r"seed \d+ failed: ValueError: .*no parameter"):
        tr.run_iteration()
    assert tr._pool is None and tr.iteration == 0
