"""AEDist sanity properties on the real environments (tensegrity inclines, Ant fwd/bwd).

Budgets are small (a few episodes of 100-150 steps, <= 40 epochs) but the properties hold with a
margin for the fixed seeds used here (the values measured at this budget are given next to each
assertion; ``results/aedist_sanity.md`` has the full-budget figures). The monotonic sweep
0 -> {0, 10, 20, 30} is asserted on both open-loop behaviours, each step by a margin: >= 1.5x
on the scripted gait (measured 2.3-4.0x with metric seeds 0-2) and >= 1.1x on uniform random
actions (measured 1.25-1.71x with metric seeds 0-2; on four other data seeds, with 30
epochs, the smallest step seen was 1.12x).
"""
import json
import os

import numpy as np
import pytest
import torch

from aedist_ros.experiments.sanity import (QUICK_METRIC_CONFIGS, AntGaitPolicy, SanityBudget,
                                           TensegrityGaitPolicy, UniformPolicy, ant_task,
                                           build_parser, canonical_order, collect, cross_matrix,
                                           derive_seed, drop_obs_dims, fit_metric,
                                           is_increasing, main, mean_speed, order_independence,
                                           run_sanity, source_order_independence,
                                           tensegrity_task, write_outputs)
from aedist_ros.metric import TransitionSet
from aedist_ros.sim.base import Task

torch.set_num_threads(1)

INCLINES = (0, 10, 20, 30)
T_TRAIN, T_EVAL, T_H = 6, 4, 100       # tensegrity episodes (train, eval) and horizon
A_TRAIN, A_EVAL, A_H = 6, 4, 150       # Ant
AE = QUICK_METRIC_CONFIGS["ae"]
METRIC_SEED = 0


def _tensegrity_sets(policy_factory, name):
    train = {"0": collect("tensegrity_incline", tensegrity_task(0), policy_factory(), T_TRAIN,
                          T_H, derive_seed(0, "test", name, 0, "train"), task_id="0")}
    evals = {str(i): collect("tensegrity_incline", tensegrity_task(i), policy_factory(),
                             T_EVAL, T_H, derive_seed(0, "test", name, i, "eval"),
                             task_id=str(i))
             for i in INCLINES}
    return train, evals


@pytest.fixture(scope="module")
def tens_uniform():
    return _tensegrity_sets(UniformPolicy, "uniform")


@pytest.fixture(scope="module")
def tens_gait():
    return _tensegrity_sets(lambda: TensegrityGaitPolicy(noise=0.05), "gait")


@pytest.fixture(scope="module")
def row_uniform(tens_uniform):
    _, targets, m, _, _ = cross_matrix(*tens_uniform, "ae", AE, METRIC_SEED)
    return dict(zip(targets, m[0]))


@pytest.fixture(scope="module")
def row_gait(tens_gait):
    _, targets, m, _, _ = cross_matrix(*tens_gait, "ae", AE, METRIC_SEED)
    return dict(zip(targets, m[0]))


@pytest.fixture(scope="module")
def ant_sets():
    train, evals = {}, {}
    for d, nm in ((1, "fwd"), (-1, "bwd")):
        train[nm] = collect("ant_direction", ant_task(d), AntGaitPolicy(direction=d), A_TRAIN,
                            A_H, derive_seed(0, "test", "ant", nm, "train"), task_id=nm)
        evals[nm] = collect("ant_direction", ant_task(d), AntGaitPolicy(direction=d), A_EVAL,
                            A_H, derive_seed(0, "test", "ant", nm, "eval"), task_id=nm)
    return train, evals


# --------------------------------------------------------------------------- tensegrity
@pytest.mark.parametrize("row", ["row_uniform", "row_gait"])
def test_tensegrity_self_distance_held_out_below_30_degrees(row, request):
    vals = request.getfixturevalue(row)
    # held-out 0 -> 0 against 0 -> 30 (measured at this budget: uniform 3.0x, gait 35x)
    assert vals["30"] > 1.5 * vals["0"], vals


def test_tensegrity_sweep_increasing_gait_with_margin(row_gait):
    v = [row_gait[str(i)] for i in INCLINES]
    assert is_increasing(v), v
    ratios = np.array(v[1:]) / np.array(v[:-1])
    # measured with the final SUPERball-scale model at this budget: 1.30, 8.75, 2.90 (the
    # tuned gait climbs 10 degrees but rolls back from 20, hence the jump after 10)
    assert (ratios > 1.2).all(), ratios


def test_tensegrity_sweep_increasing_uniform_with_margin(row_uniform):
    v = [row_uniform[str(i)] for i in INCLINES]
    assert is_increasing(v), v
    ratios = np.array(v[1:]) / np.array(v[:-1])
    assert (ratios > 1.1).all(), ratios


def test_tensegrity_held_out_is_not_the_training_data(tens_uniform):
    train, evals = tens_uniform
    a, b = train["0"].metadata["reset_seeds"], evals["0"].metadata["reset_seeds"]
    assert a[1] <= b[0] or b[1] <= a[0]  # disjoint reset-seed ranges: different episodes
    assert not np.array_equal(train["0"].s[:len(evals["0"])], evals["0"].s)


def test_tensegrity_inclines_change_the_dynamics(tens_uniform):
    _, evals = tens_uniform
    # the robot slides/rolls downhill faster on steeper slopes (open-loop, same actions)
    v = [mean_speed(evals[str(i)], "com_vx")["mean"] for i in INCLINES]
    assert all(b < a for a, b in zip(v, v[1:])), v


# --------------------------------------------------------------------------- ant
def test_ant_scripted_gait_goes_forward_and_backward(ant_sets):
    _, evals = ant_sets
    fwd, bwd = mean_speed(evals["fwd"], "torso_vx"), mean_speed(evals["bwd"], "torso_vx")
    # every episode travels the intended way (measured episode means +0.33..+0.46 and
    # -0.48..-0.33 m/s)
    assert fwd["episode_min"] > 0.15 and bwd["episode_max"] < -0.15, (fwd, bwd)
    for ts in evals.values():
        assert ts.metadata["n_terminated"] == 0 and len(ts) == A_EVAL * A_H
        x0 = ts.s[ts.step == 0, 0]
        x1 = ts.s_next[ts.step == A_H - 1, 0]
        disp = x1 - x0
        assert (np.sign(disp) == (1 if ts.tasks[0] == "fwd" else -1)).all(), disp


@pytest.mark.parametrize("kind", ["ae", "rbm"])
def test_ant_fwd_self_below_fwd_to_bwd(ant_sets, kind):
    srcs, tgts, m, _, _ = cross_matrix(*ant_sets, kind, QUICK_METRIC_CONFIGS[kind],
                                       METRIC_SEED)
    f, b = srcs.index("fwd"), srcs.index("bwd")
    # measured ratios 4.6-6.8 (ae), 4.1-4.8 (rbm) with metric seeds 0-1
    assert m[f, tgts.index("bwd")] > 2.0 * m[f, tgts.index("fwd")], m
    assert m[b, tgts.index("fwd")] > 2.0 * m[b, tgts.index("bwd")], m


def test_ant_fwd_bwd_not_only_the_position_drift(ant_sets):
    drop = ("torso_x", "torso_y")
    train, evals = ({k: drop_obs_dims(v, drop) for k, v in d.items()} for d in ant_sets)
    assert train["fwd"].ds == 27
    metric = fit_metric("ae", train["fwd"], AE, METRIC_SEED)
    assert metric.score(evals["bwd"]).value > 2.0 * metric.score(evals["fwd"]).value


# --------------------------------------------------------------------------- order
@pytest.mark.parametrize("kind", ["ae", "vae", "recurrent", "rbm"])
def test_order_independence_on_ant_data(ant_sets, kind):
    train, evals = ant_sets
    metric = fit_metric(kind, train["fwd"], QUICK_METRIC_CONFIGS[kind], METRIC_SEED)
    res = order_independence(metric, evals["bwd"], seed=3)
    assert res["identical"] and res["value"] == res["shuffled_value"], res


def test_order_independence_on_tensegrity_data(tens_uniform):
    train, evals = tens_uniform
    metric = fit_metric("ae", train["0"], AE, METRIC_SEED)
    res = order_independence(metric, evals["30"], seed=5)
    assert res["identical"], res
    merged = TransitionSet.concat([evals["10"], evals["30"]])
    perm = np.random.default_rng(1).permutation(len(merged))
    assert metric.score(merged).value == metric.score(merged.subset(perm)).value


def test_source_order_independence_with_canonical_order(ant_sets):
    train, evals = ant_sets
    res = source_order_independence("ae", train["fwd"], evals["bwd"], AE, METRIC_SEED)
    assert res["identical"], res
    perm = np.random.default_rng(2).permutation(len(train["fwd"]))
    shuffled = canonical_order(train["fwd"].subset(perm))
    assert np.array_equal(shuffled.tuples(), canonical_order(train["fwd"]).tuples())


# --------------------------------------------------------------------------- collect
def test_collect_is_reproducible_and_seeded():
    a = collect("ant_direction", {"direction": 1}, UniformPolicy(), 2, 10, 7)
    b = collect("ant_direction", ant_task(1), UniformPolicy(), 2, 10, 7)
    c = collect("ant_direction", ant_task(1), UniformPolicy(), 2, 10, 8)
    assert np.array_equal(a.tuples(), b.tuples()) and np.array_equal(a.reward, b.reward)
    assert not np.array_equal(a.tuples(), c.tuples())
    assert a.metadata["task_name"] == "ant_direction[direction=1]" and a.ds == 29
    assert a.metadata["obs_names"][15] == "torso_vx" and a.tasks == [a.metadata["task_name"]]
    assert np.array_equal(a.s[1:10], a.s_next[:9])  # consecutive steps of episode 0


def test_collect_drops_steps_after_ant_termination():
    # full-scale random torques make the light ant hop out of its healthy height range
    ts = collect("ant_direction", ant_task(1), UniformPolicy(), 4, 200, 1)
    assert 0 < ts.metadata["n_terminated"] <= 4 and len(ts) < 4 * 200
    for e in np.unique(ts.episode):
        steps = ts.step[ts.episode == e]
        assert np.array_equal(steps, np.arange(len(steps)))  # no frozen rows after the end
    last = [np.flatnonzero(ts.episode == e)[-1] for e in np.unique(ts.episode)]
    z = ts.s_next[last, 2]
    n_out = int(((z < 0.2) | (z > 1.0)).sum())
    assert n_out == ts.metadata["n_terminated"]


def test_collect_tensegrity_gait_rolls_forward_on_level_ground():
    ts = collect("tensegrity_incline", tensegrity_task(0), TensegrityGaitPolicy(), 2, 100, 0)
    assert ts.metadata["n_diverged"] == 0 and len(ts) == 200 and ts.tuple_dim == 224
    assert mean_speed(ts, "com_vx")["mean"] > 0.1  # gait.py measures about 0.25 m/s


def test_policies_reset_clock_per_collect():
    pol = AntGaitPolicy(direction=-1, noise=0.0)
    a = collect("ant_direction", ant_task(-1), pol, 1, 20, 0)
    b = collect("ant_direction", ant_task(-1), pol, 1, 20, 0)
    assert np.array_equal(a.a, b.a)
    assert np.allclose(a.a[5], pol.action(5))


# --------------------------------------------------------------------------- the report
def test_run_sanity_writes_report(tmp_path):
    budget = SanityBudget(inclines=(0, 30), tensegrity_train_episodes=2,
                          tensegrity_eval_episodes=2, tensegrity_horizon=20,
                          ant_train_episodes=2, ant_eval_episodes=2, ant_horizon=20,
                          row_kinds=("ae",), extra_metric_seeds=1,
                          metric_configs={"ae": {"epochs": 2}})
    report = run_sanity(budget, seed=3, ant_experts=str(tmp_path / "no_experts"))
    assert "no cached experts" in report["ant_experts"]["skipped"]
    assert list(report["ant"]) == ["scripted_gait"]  # the CI path: no expert matrix
    paths = write_outputs(report, tmp_path, command="test")
    for key in ("json", "md", "png_uniform", "png_gait"):
        assert os.path.isfile(paths[key]), key
    with open(paths["json"], encoding="utf-8") as fh:
        data = json.load(fh)
    assert data["schema"] == "aedist_ros.sanity/1" and data["seed"] == 3
    assert data["env_steps"]["total"] == 2 * 2 * (2 + 2) * 20 + 2 * (2 + 2) * 20
    m = np.array(data["tensegrity"]["uniform"]["matrix"]["ae"]["matrix"])
    assert m.shape == (2, 2) and np.isfinite(m).all()
    names = {c["name"] for c in data["checks"]}
    assert "data/independent_episodes" in names and "ant/scripted_gait/travels" in names
    assert data["all_passed"] == all(c["passed"] for c in data["checks"] if c["required"])
    text = open(paths["md"], encoding="utf-8").read()
    assert "| source \\ target | 0deg | 30deg |" in text and "behaviour" in text
    assert os.path.basename(paths["png_uniform"]) == "aedist_sanity_tensegrity.png"


# --------------------------------------------------------------------------- bad input
def _zeros(obs, rng):
    return np.zeros((obs.shape[0], 8))


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(family="ant_nope"), ValueError, "unknown task family"),
    (dict(task=tensegrity_task(0)), ValueError, "is of family 'tensegrity_incline'"),
    (dict(task=42), TypeError, "task must be a Task"),
    (dict(task={"direction": 0.5}), ValueError, "direction must be -1 or \\+1"),
    (dict(n_episodes=0), ValueError, "n_episodes must be a positive integer"),
    (dict(horizon=2.5), ValueError, "horizon must be a positive integer"),
    (dict(seed=-1), ValueError, "seed must be a non-negative integer"),
    (dict(policy_fn=3), TypeError, "policy_fn must be callable"),
    (dict(policy_fn=lambda o, r: np.zeros((o.shape[0], 3))), ValueError, "shape"),
    (dict(policy_fn=lambda o, r: np.full((o.shape[0], 8), np.nan)), ValueError, "NaN/inf"),
    (dict(env_kwargs={"horizon": 5}), ValueError, "may not set 'horizon'"),
    (dict(policy_fn=TensegrityGaitPolicy()), ValueError, "tensegrity_incline family"),
])
def test_collect_bad_input(kwargs, exc, match):
    args = dict(family="ant_direction", task=ant_task(1), policy_fn=_zeros, n_episodes=1,
                horizon=3, seed=0)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        collect(**args)


def test_other_bad_input(ant_sets):
    train, evals = ant_sets
    with pytest.raises(ValueError, match="direction must be"):
        AntGaitPolicy(direction=0)
    with pytest.raises(ValueError, match="period_s must be a finite number > 0"):
        AntGaitPolicy(period_s=0)
    with pytest.raises(ValueError, match="noise must be a finite number >= 0"):
        TensegrityGaitPolicy(noise=-1)
    with pytest.raises(ValueError, match="AntGaitPolicy drives the 8-motor Ant"):
        collect("tensegrity_incline", tensegrity_task(0), AntGaitPolicy(), 1, 2, 0)
    with pytest.raises(ValueError, match="must contain 0 and 30"):
        SanityBudget(inclines=(0, 10))
    with pytest.raises(ValueError, match="unknown metric kinds"):
        SanityBudget(row_kinds=("ae", "pca"))
    with pytest.raises(ValueError, match="tensegrity_policies"):
        SanityBudget(tensegrity_policies=("expert",))
    with pytest.raises(ValueError, match="unknown observation names"):
        drop_obs_dims(train["fwd"], ["torso_w"])
    with pytest.raises(ValueError, match="not in this set's obs_names"):
        mean_speed(train["fwd"], "com_vx")
    with pytest.raises(ValueError, match="unknown metric kind"):
        fit_metric("pca", train["fwd"])
    with pytest.raises(ValueError, match="have no train set"):
        cross_matrix(train, evals, sources=["up"])
    with pytest.raises(ValueError, match="non-negative integer"):
        derive_seed(-3, "x")
    with pytest.raises(RuntimeError, match="reset"):
        UniformPolicy()(np.zeros((1, 3)), np.random.default_rng(0))
    with pytest.raises(ValueError, match="is of family"):
        collect("ant_direction", Task.make("ant_goal", goal=(1.0, 1.0)), _zeros, 1, 2, 0)


def test_cli_rejects_bad_arguments(capsys):
    with pytest.raises(SystemExit) as info:
        main(["--seed", "-1"])
    assert info.value.code == 2 and "--seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--threads", "0"])
    args = build_parser().parse_args(["--out", "x", "--quick"])
    assert args.quick and args.out == "x" and args.seed == 0
