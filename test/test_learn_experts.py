"""Per-task experts (aedist_ros.learn.experts): training beats a random policy, the cache is
hit without retraining, nearest-grid lookup, rollouts D_i, R_expert caching, the CLI (resume,
--retrain) and every bad-input case."""
import json
import time

import numpy as np
import pytest
import torch
import yaml

from aedist_ros.learn.experts import (ExpertCacheError, ExpertConfig, ExpertConfigError,
                                      ExpertLibrary, ExpertNotFoundError, grid_tasks,
                                      load_expert_config, main, nearest_grid_task,
                                      parse_task_name, parse_tasks_arg, task_distance)
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.learn.transfer import LearningCurve
from aedist_ros.sim import Task

torch.set_num_threads(1)

GOAL = Task.make("point_goal", goal=(0.3, -0.2))
#: tiny point_goal experts: about 1 s each on the dev machine
TINY = dict(iterations=60, trajs_per_task=10, horizon=50, hidden_sizes=[32, 32], max_kl=0.05,
            init_std=0.2, lookup="exact", eval_trajs=10)
#: even tinier: plumbing only
MICRO = dict(iterations=2, trajs_per_task=3, horizon=10, hidden_sizes=[8], eval_trajs=3)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny point_goal expert trained into a cache directory, with its training time."""
    cache = tmp_path_factory.mktemp("experts")
    lib = ExpertLibrary("point_goal", cache, TINY)
    t0 = time.perf_counter()
    lib.get(GOAL)
    return {"cache": cache, "lib": lib, "seconds": time.perf_counter() - t0}


def _random_return(task, init_std, horizon=50, trajs=10):
    torch.manual_seed(0)
    pol = GaussianMLPPolicy(2, 2, (32, 32), init_std=init_std)
    return BatchSampler("point_goal", trajs, horizon, seed=0).sample(pol, [task])[0].mean_return()


def test_expert_beats_random_policy(trained):
    lib = trained["lib"]
    r = lib.expert_return(GOAL)
    rand = max(_random_return(GOAL, 0.2), _random_return(GOAL, 1.0))
    # measured: expert about -2.8; random policies about -58 (std 0.2) and -30 (std 1.0)
    assert r > rand + 15.0
    assert r > -12.0
    info = lib.training_info(GOAL)
    assert len(info["curve"]) == TINY["iterations"] and info["task_name"] == GOAL.name
    curve = lib.training_curve(GOAL)
    assert isinstance(curve, LearningCurve) and curve.y[-5:].mean() > curve.y[0] + 15.0


def test_cache_hit_does_not_retrain(trained):
    lib2 = ExpertLibrary("point_goal", trained["cache"], TINY)
    t0 = time.perf_counter()
    pol = lib2.get(GOAL)
    dt = time.perf_counter() - t0
    assert lib2.stats == {"trained": 0, "loaded": 1}
    assert dt < 0.5 * trained["seconds"]
    for (n, a), b in zip(pol.params().items(), trained["lib"].get(GOAL).params().values()):
        assert torch.equal(a, b), n
    # R_expert is cached in a JSON next to the checkpoint
    r1 = trained["lib"].expert_return(GOAL)
    rpath = lib2.checkpoint_path(GOAL).with_name(
        lib2.checkpoint_path(GOAL).name.replace(".safetensors", ".returns.json"))
    assert GOAL.name in json.loads(rpath.read_text())["returns"]
    assert lib2.expert_return(GOAL) == r1
    lib2.get(GOAL)
    assert lib2.stats["loaded"] == 1            # in-memory afterwards


def test_config_hash_covers_training_settings_only():
    base = ExpertConfig(**TINY)
    assert base.hash() == ExpertConfig(**TINY).hash()
    assert base.replace(iterations=61).hash() != base.hash()
    assert base.replace(seed=1).hash() != base.hash()
    assert base.replace(**{"env_kwargs.max_action": 0.2}).hash() != base.hash()
    for same in ({"lookup": "nearest"}, {"eval_trajs": 3}, {"grid": {"goal": [[0, 0]]}},
                 {"torch_threads": 2}, {"description": "x"}, {"max_envs": 4}):
        assert base.replace(**same).hash() == base.hash(), same


def test_rollouts_are_on_the_requested_task_and_reproducible(trained):
    lib = trained["lib"]
    a = lib.rollouts(GOAL, 3, seed=5)
    b = lib.rollouts(GOAL, 3, seed=5)
    c = lib.rollouts(GOAL, 3, seed=6)
    assert a.task == GOAL and a.obs.shape == (50, 3, 2) and a.actions.shape == (50, 3, 2)
    assert torch.equal(a.actions, b.actions) and not torch.equal(a.actions, c.actions)
    tr = a.to_transitions()
    assert tr["s"].shape[1] == 2 and tr["s"].shape[0] == a.num_steps
    assert lib.rollouts(GOAL, 2, seed=0, horizon=7).obs.shape == (7, 2, 2)


def test_nearest_grid_lookup(tmp_path):
    grid = grid_tasks("ant_velocity", {"velocity": [0.0, 1.0, 2.0, 3.0]})
    assert nearest_grid_task(Task.make("ant_velocity", velocity=1.4), grid).p["velocity"] == 1
    assert nearest_grid_task(Task.make("ant_velocity", velocity=1.6), grid).p["velocity"] == 2
    assert nearest_grid_task(Task.make("ant_velocity", velocity=1.0), grid) is grid[1]
    g2 = grid_tasks("ant_goal", {"goal": {"product": [[-3, 0, 3], [-3, 0, 3]]}})
    assert len(g2) == 9
    assert nearest_grid_task(Task.make("ant_goal", goal=(2.0, -1.0)), g2).p["goal"] == (3, 0)
    # headings are angles: 170 and -170 degrees are 20 degrees apart
    a = Task.make("tensegrity_incline", incline=0.0, heading=170.0)
    b = Task.make("tensegrity_incline", incline=0.0, heading=-170.0)
    assert task_distance(a, b) == pytest.approx(20.0)
    tg = grid_tasks("tensegrity_incline")
    near = nearest_grid_task(Task.make("tensegrity_incline", incline=13.0, heading=0.0), tg)
    assert near.p == {"heading": 0.0, "incline": 10.0}
    # the library: resolve, and R_expert of an off-grid task names the grid task it used
    cfg = dict(MICRO, lookup="nearest", grid={"goal": [[-0.25, -0.25], [0.25, 0.25]]})
    lib = ExpertLibrary("point_goal", tmp_path, cfg)
    off = Task.make("point_goal", goal=(0.2, 0.3))
    assert lib.resolve(off).p["goal"] == (0.25, 0.25)
    info = lib.expert_return_info(off)
    assert info.expert_task == "point_goal[goal=(0.25,0.25)]" and not info.exact
    assert info.task == off.name and np.isfinite(info.mean) and info.n_trajs == 3
    assert lib.rollouts(off, 2, seed=0).task == off
    assert lib.stats["trained"] == 1
    assert lib.expert_return_info(lib.grid()[1]).exact
    assert lib.stats["trained"] == 1


def test_ant_direction_plumbing(tmp_path):
    lib = ExpertLibrary("ant_direction", tmp_path, dict(MICRO, iterations=1, horizon=6,
                                                        trajs_per_task=2, eval_trajs=2))
    assert [t.p["direction"] for t in lib.grid()] == [-1.0, 1.0]
    back = Task.make("ant_direction", direction=-1)
    assert lib.resolve(back) == back
    pol = lib.get(back)
    assert (pol.obs_dim, pol.act_dim) == (29, 8)
    batch = lib.rollouts(back, 2, seed=0)
    assert batch.obs.shape[1:] == (2, 29) and batch.obs.shape[0] <= 6
    assert np.isfinite(lib.expert_return(back))
    lib.close()


def test_task_specs():
    grid = grid_tasks("point_goal")
    assert len(grid) == 25 and parse_tasks_arg("point_goal", "all", grid) == grid
    t = parse_task_name(GOAL.name)
    assert t == GOAL
    tasks = parse_tasks_arg("ant_velocity", "[{velocity: 0.5}, {velocity: 2}]", [])
    assert [x.p["velocity"] for x in tasks] == [0.5, 2.0]
    assert parse_tasks_arg("point_goal", "{goal: [0.1, 0.2]}", [])[0].p["goal"] == (0.1, 0.2)
    two = parse_tasks_arg("ant_velocity", "ant_velocity[velocity=1];ant_velocity[velocity=2]",
                          [])
    assert len(two) == 2
    from aedist_ros.learn.adapt import held_out_tasks
    assert parse_tasks_arg("point_goal", "heldout:4:3", []) == held_out_tasks("point_goal", 4, 3)
    assert parse_tasks_arg("ant_direction", "held_out:2", [])[1].p["direction"] == -1.0
    with pytest.raises(ValueError, match="family"):
        parse_tasks_arg("point_goal", "ant_velocity[velocity=1]", [])
    with pytest.raises(ValueError, match="mapping"):
        parse_tasks_arg("point_goal", "[1, 2]", [])
    with pytest.raises(ValueError, match="not a task name"):
        parse_task_name("point_goal(goal=1)")


def test_presets_load_and_validate():
    for fam in ("point_goal", "ant_direction", "ant_velocity", "ant_goal",
                "tensegrity_incline"):
        cfg = load_expert_config(family=fam)
        assert cfg.family == fam and len(grid_tasks(fam, cfg.grid)) >= 2
    assert load_expert_config("point_goal", {"iterations": 7}).iterations == 7


# -- CLI -------------------------------------------------------------------------------------
def _cli(capsys, *args):
    rc = main(list(args))
    out = capsys.readouterr()
    return rc, out.out.strip(), out.err.strip()


CLI_TINY = ("--iterations", "2", "--set", "trajs_per_task=3", "--set", "horizon=10",
            "--set", "hidden_sizes=[8]", "--set", "eval_trajs=2", "--no-progress")


def test_cli_trains_then_resumes_from_cache(tmp_path, capsys):
    args = ("--family", "point_goal", "--cache", str(tmp_path), "--tasks",
            "[{goal: [0.1, 0.2]}, {goal: [-0.3, 0.0]}]") + CLI_TINY
    rc, out, err = _cli(capsys, *args)
    assert rc == 0, err
    res = json.loads(out)
    assert res["trained"] == 2 and res["cached"] == 0
    assert all(np.isfinite(r["expert_return"]) for r in res["experts"])
    assert "[2/2]" in err
    rc, out, err = _cli(capsys, *args)
    res2 = json.loads(out)
    assert rc == 0 and res2["trained"] == 0 and res2["cached"] == 2
    assert [r["expert_return"] for r in res2["experts"]] == \
        [r["expert_return"] for r in res["experts"]]
    lib = ExpertLibrary.open(tmp_path, "point_goal")
    assert lib.config_hash == res["config_hash"] and lib.config.iterations == 2


def test_cli_names_an_off_grid_task_it_serves_from_the_nearest(tmp_path, capsys):
    """With lookup 'nearest' an explicitly named off-grid task is served (and trained) as its
    nearest grid task: the CLI says so, and --set lookup=exact trains the task itself."""
    args = ("--family", "point_goal", "--cache", str(tmp_path), "--tasks",
            "[{goal: [0.31, -0.2]}]", "--set", "lookup=nearest",
            "--set", "grid={goal: [[0.3, -0.2], [-0.3, 0.0]]}") + CLI_TINY
    rc, out, err = _cli(capsys, *args)
    assert rc == 0, err
    assert "off the grid" in err and "lookup=exact" in err
    assert list(json.loads(out)["task_to_expert"].values()) == [GOAL.name]
    rc, out, err = _cli(capsys, *(args + ("--set", "lookup=exact")))
    assert rc == 0 and "off the grid" not in err
    mapping = json.loads(out)["task_to_expert"]
    assert list(mapping.values()) == list(mapping)


def test_corrupted_cache_and_retrain(tmp_path, capsys):
    preset = tmp_path / "micro.yaml"
    preset.write_text(yaml.safe_dump(dict(MICRO, family="point_goal", lookup="exact")))
    cache = tmp_path / "cache"
    lib = ExpertLibrary("point_goal", cache, str(preset))
    lib.get(GOAL)
    path = lib.checkpoint_path(GOAL)
    data = bytearray(path.read_bytes())
    data[-16:] = b"\xff" * 16
    path.write_bytes(bytes(data))
    with pytest.raises(ExpertCacheError, match="--retrain"):
        ExpertLibrary("point_goal", cache, str(preset)).get(GOAL)
    fixed = ExpertLibrary("point_goal", cache, str(preset), retrain="corrupt")
    fixed.get(GOAL)
    assert fixed.stats == {"trained": 1, "loaded": 0}
    assert ExpertLibrary("point_goal", cache, str(preset)).get(GOAL)
    # CLI: truncated file -> exit 2 with one clear error line; --retrain replaces it
    path.write_bytes(path.read_bytes()[:50])
    args = ("--family", "point_goal", "--cache", str(cache), "--tasks", GOAL.name,
            "--preset", str(preset), "--no-progress")
    rc, out, err = _cli(capsys, *args)
    assert rc == 2 and "--retrain" in err and "unusable" in err
    assert err.splitlines()[-1].startswith("train_experts: error:")
    rc, out, err = _cli(capsys, *(args + ("--retrain",)))
    assert rc == 0 and json.loads(out)["trained"] == 1
    rc, out, err = _cli(capsys, *(args + ("--retrain-all",)))
    assert rc == 0 and json.loads(out)["trained"] == 1
    rc, out, err = _cli(capsys, *args)
    assert rc == 0 and json.loads(out)["cached"] == 1
    # an expert of another task copied under this name is refused
    other = Task.make("point_goal", goal=(0.0, 0.1))
    lib.get(other)
    lib.checkpoint_path(other).replace(path)
    with pytest.raises(ExpertCacheError, match="does not belong"):
        ExpertLibrary("point_goal", cache, str(preset)).get(GOAL)


# -- bad inputs ------------------------------------------------------------------------------
def test_bad_inputs(tmp_path, capsys):
    with pytest.raises(ValueError, match="unknown task family 'nope'.*allowed"):
        ExpertLibrary("nope", tmp_path)
    rc, out, err = _cli(capsys, "--family", "nope", "--cache", str(tmp_path))
    assert rc == 2 and "unknown task family" in err and "point_goal" in err
    with pytest.raises(ExpertConfigError, match="unknown expert config key"):
        ExpertConfig.from_dict({"bogus": 1})
    with pytest.raises(ExpertConfigError, match="iterations must be >= 1"):
        ExpertConfig(iterations=0)
    with pytest.raises(ExpertConfigError, match="integer"):
        ExpertConfig(iterations=2.5)
    with pytest.raises(ExpertConfigError, match="lookup"):
        ExpertConfig(lookup="closest")
    with pytest.raises(ExpertConfigError, match="grid entry"):
        grid_tasks("ant_velocity", {"velocity": []})
    with pytest.raises(ExpertConfigError, match="not a valid ant_velocity task"):
        ExpertLibrary("ant_velocity", tmp_path, {"grid": {"velocity": [5.0]}})
    with pytest.raises(ValueError, match="family"):
        ExpertLibrary("point_goal", tmp_path, ExpertConfig(family="ant_velocity"))
    with pytest.raises(ValueError, match="retrain"):
        ExpertLibrary("point_goal", tmp_path, MICRO, retrain="sometimes")
    with pytest.raises(ExpertConfigError, match="unknown expert preset"):
        load_expert_config("no_such_preset")
    with pytest.raises(FileNotFoundError):
        load_expert_config("missing/dir/x.yaml")
    lib = ExpertLibrary("point_goal", tmp_path, dict(MICRO, lookup="exact"),
                        train_missing=False)
    with pytest.raises(ExpertNotFoundError, match="train_experts"):
        lib.get(GOAL)
    with pytest.raises(ValueError, match="family"):
        lib.resolve(Task.make("ant_velocity", velocity=1.0))
    with pytest.raises(ValueError, match="goal"):
        lib.resolve(Task.make("point_goal", goal=(9.0, 0.0)))
    with pytest.raises(ValueError, match="n_trajs"):
        lib.rollouts(GOAL, 0, seed=0)
    with pytest.raises(ValueError, match="seed"):
        lib.rollouts(GOAL, 2, seed=-1)
    with pytest.raises(ExpertNotFoundError, match="train_experts"):
        ExpertLibrary.open(tmp_path / "empty", "point_goal")
    rc, out, err = _cli(capsys, "--family", "point_goal", "--cache", str(tmp_path),
                        "--tasks", "{goal: [9, 9]}", *CLI_TINY)
    assert rc == 2 and "goal" in err
    rc, out, err = _cli(capsys, "--family", "point_goal", "--cache", str(tmp_path),
                        "--set", "bogus=1")
    assert rc == 2 and "unknown expert config key" in err
