"""The ES adaptation step (aedist_ros/learn/es_step.py) and evaluate_policy --inner-step es."""
import json

import numpy as np
import pytest
import torch

from aedist_ros.learn.es_step import ESStep, es_adapt


def quadratic(target):
    def ret(params, i):
        return -float(((params["c"] - target) ** 2).sum())
    return ret


def test_the_step_climbs_the_return_and_is_pure():
    params = {"c": torch.zeros(2), "w": torch.ones(3)}
    target = torch.tensor([1.0, -2.0])
    new = es_adapt(params, ["c"], quadratic(target), ESStep(0.1, 0.2, 2000),
                   np.random.default_rng(0))
    assert torch.equal(params["c"], torch.zeros(2))          # the input is not changed
    assert new["w"] is params["w"]                            # the rest is the same tensor
    before = -float((target ** 2).sum())
    assert quadratic(target)(new, 0) > before
    # the estimate of grad = 2 (target - c) = (2, -4), step 0.2: about (0.4, -0.8)
    assert new["c"].numpy() == pytest.approx([0.4, -0.8], abs=0.15)


def test_antithetic_pairs_and_the_formula():
    seen = []

    def ret(params, i):
        seen.append((i, float(params["c"][0])))
        return 3.0 * float(params["c"][0])      # linear: the estimate is exact in expectation
    step = ESStep(0.5, 1.0, 4)
    new = es_adapt({"c": torch.zeros(1)}, ["c"], ret, step, np.random.default_rng(7))
    half = np.random.default_rng(7).standard_normal((2, 1))
    eps = np.concatenate([half, -half])[:, 0]
    assert [i for i, _ in seen] == [0, 1, 2, 3]
    assert [x for _, x in seen] == pytest.approx(list(0.5 * eps))
    r = 3.0 * 0.5 * eps
    assert float(new["c"][0]) == pytest.approx(float((r - r.mean()) @ eps / (4 * 0.5)))


def test_the_same_generator_state_gives_the_same_step():
    params = {"c": torch.zeros(3)}
    a = es_adapt(params, ["c"], quadratic(torch.ones(3)), ESStep(0.2, 0.1, 8),
                 np.random.default_rng(3))
    b = es_adapt(params, ["c"], quadratic(torch.ones(3)), ESStep(0.2, 0.1, 8),
                 np.random.default_rng(3))
    assert torch.equal(a["c"], b["c"])


@pytest.mark.parametrize("args, message", [
    ((0.0, 0.1, 8), "sigma must be a finite number > 0, got 0.0"),
    ((0.1, float("nan"), 8), "step_size must be a finite number > 0"),
    ((0.1, 0.1, 7), "episodes must be an even integer >= 2"),
    ((0.1, 0.1, 0), "episodes must be an even integer >= 2"),
])
def test_bad_settings_are_value_errors(args, message):
    with pytest.raises(ValueError, match=message):
        ESStep(*args)


def test_unknown_names_are_value_errors():
    with pytest.raises(ValueError, match="no parameter"):
        es_adapt({"c": torch.zeros(1)}, ["d"], quadratic(0.0), ESStep(0.1, 0.1, 2),
                 np.random.default_rng(0))


@pytest.fixture(scope="module")
def context_ckpt(tmp_path_factory):
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.gait_policy import make_policy
    kw = {"control": "landing", "episode_seconds": 2.0}
    torch.manual_seed(0)
    pol = make_policy("gait_context", 45, 50, (8,), "tanh", 0.3, kw)
    with torch.no_grad():
        pol.context_basis.normal_()
    return str(save_checkpoint(tmp_path_factory.mktemp("c") / "ctx.safetensors", pol,
                               {"env_kwargs": kw, "trajs_per_task": 2,
                                "inner_params": "context"}))


def test_evaluate_policy_adapts_with_es_steps_on_the_inner_params(context_ckpt, capsys):
    from aedist_ros.learn.evaluate import evaluate_steps
    from aedist_ros.learn.evaluate import main as evaluate_main
    base = ["--checkpoint", context_ckpt, "--env", "aedist_ros/TensegrityLocomotion-v0",
            "--env-kwargs", "control=landing", "episode_seconds=2", "--task",
            "tensegrity_incline:incline=10", "--episodes", "1", "--no-sampled", "--json"]
    es = ["--inner-step", "es", "--es-sigma", "0.5", "--es-step-size", "0.05"]
    assert evaluate_main(base + ["--adapt-steps", "1"] + es) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["inner_step"] == {"kind": "es", "sigma": 0.5, "step_size": 0.05, "episodes": 2}
    steps = evaluate_steps(context_ckpt, "aedist_ros/TensegrityLocomotion-v0",
                           "tensegrity_incline:incline=10",
                           {"control": "landing", "episode_seconds": 2.0}, 1, 1,
                           es={"sigma": 0.5, "step_size": 0.05})
    assert steps[1]["episodes"] == out["episodes"]             # the same step both ways
    assert evaluate_main(base) == 0
    assert json.loads(capsys.readouterr().out)["inner_step"] == {"kind": "vpg"}


@pytest.mark.parametrize("extra, message", [
    (["--inner-step", "es", "--es-step-size", "0.1"], "needs --es-sigma"),
    (["--inner-step", "es", "--es-sigma", "0.1", "--es-step-size", "0.1", "--es-episodes",
      "3"], "episodes must be an even integer >= 2"),
    (["--es-sigma", "0.1"], "need --inner-step es"),
])
def test_evaluate_policy_bad_es_input_is_one_line(context_ckpt, capsys, extra, message):
    from aedist_ros.learn.evaluate import main as evaluate_main
    rc = evaluate_main(["--checkpoint", context_ckpt, "--env",
                        "aedist_ros/TensegrityLocomotion-v0", "--env-kwargs", "control=landing",
                        "episode_seconds=2", "--episodes", "1", "--adapt-steps", "1",
                        "--no-sampled"] + extra)
    err = capsys.readouterr().err
    assert rc == 2 and message in err and len(err.strip().splitlines()) == 1
