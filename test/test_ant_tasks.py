"""Ant task families: parameter validation, sampling and the YAML task-distribution config."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aedist_ros.sim import Task, make_env
from aedist_ros.sim import ant as A
from aedist_ros.sim.ant import AntEnv, load_family_config, validate_family_config

ROOT = Path(__file__).resolve().parents[1]


def test_default_tasks_per_family():
    assert AntEnv().task.family == "ant_direction"
    for family in A.FAMILIES:
        env = AntEnv(family=family)
        assert env.task.family == family
    # a given task's family wins over the default family argument
    env = AntEnv(task=Task.make("ant_goal", goal=(1, 1)))
    assert env.family == "ant_goal"


def test_sample_tasks_in_range_and_seeded():
    env = AntEnv(family="ant_direction", seed=0)
    dirs = {t.p["direction"] for t in env.sample_tasks(40)}
    assert dirs == {-1.0, 1.0}
    env = AntEnv(family="ant_velocity", seed=0)
    v = np.array([t.p["velocity"] for t in env.sample_tasks(200)])
    assert v.min() >= 0 and v.max() <= 3 and v.max() - v.min() > 2.5
    env = AntEnv(family="ant_goal", seed=0)
    g = np.array([t.p["goal"] for t in env.sample_tasks(200)])
    assert g.shape == (200, 2) and np.abs(g).max() <= 3 and g.min() < -2.5 and g.max() > 2.5
    rng_a, rng_b = np.random.default_rng(7), np.random.default_rng(7)
    assert env.sample_tasks(5, rng_a) == env.sample_tasks(5, rng_b)
    assert AntEnv(family="ant_goal", seed=3).sample_tasks(4) == \
        AntEnv(family="ant_goal", seed=3).sample_tasks(4)
    for task in env.sample_tasks(5):  # every sampled task is accepted back
        env.set_task(task)
        env.set_task(task.to_dict())


@pytest.mark.parametrize("value", [0, 0.5, 2, -1.5, "left", None, float("nan")])
def test_bad_direction(value):
    with pytest.raises(ValueError, match=r"direction must be -1 or \+1"):
        AntEnv(task=Task("ant_direction", (("direction", value),)))


@pytest.mark.parametrize("value", [-0.1, 3.01, float("inf"), "fast"])
def test_bad_velocity(value):
    with pytest.raises(ValueError, match=r"velocity must be .*\[0, 3\]"):
        AntEnv(task=Task("ant_velocity", (("velocity", value),)))


@pytest.mark.parametrize("goal,match", [
    ((3.5, 0.0), r"goal\[0\] \(x\) must be in \[-3, 3\]"),
    ((0.0, -4.0), r"goal\[1\] \(y\) must be in \[-3, 3\]"),
    ((1.0,), r"goal must be an \(x, y\) pair in \[-3, 3\]\^2"),
    ((1.0, 2.0, 3.0), r"goal must be an \(x, y\) pair"),
    (2.0, r"goal must be an \(x, y\) pair"),
])
def test_bad_goal(goal, match):
    with pytest.raises(ValueError, match=match):
        AntEnv(task=Task("ant_goal", (("goal", goal),)))


def test_wrong_parameter_names():
    with pytest.raises(ValueError, match=r"takes exactly the parameters \['velocity'\]"):
        AntEnv(task=Task.make("ant_velocity", direction=1))
    with pytest.raises(ValueError, match=r"\['direction'\]"):
        AntEnv(task=Task.make("ant_direction"))
    env = AntEnv()
    with pytest.raises(ValueError, match="goal"):
        env.set_task(Task.make("ant_goal", goal=(0, 0), extra=1.0))


def test_unknown_family():
    with pytest.raises(ValueError, match="unknown task family 'ant_fly'.*ant_direction"):
        AntEnv(family="ant_fly")
    with pytest.raises(ValueError, match="unknown task family 'ant_fly'"):
        make_env("ant_fly")
    env = AntEnv()
    with pytest.raises(ValueError, match="unknown task family 'point_goal'.*allowed"):
        env.set_task(Task.make("point_goal", goal=(0, 0)))
    with pytest.raises(TypeError, match="set_task needs a Task"):
        env.set_task(42)


def test_out_of_range_task_leaves_current_task():
    env = AntEnv(task=Task.make("ant_velocity", velocity=1.0))
    with pytest.raises(ValueError):
        env.set_task(Task.make("ant_velocity", velocity=9.0))
    assert env.task.p["velocity"] == 1.0


def test_shipped_config_loads():
    cfg = load_family_config()
    assert set(cfg) == set(A.FAMILIES)
    assert cfg == A.family_config
    assert load_family_config(ROOT / "params" / "tasks" / "ant.yaml") == cfg
    assert set(cfg["ant_direction"]["directions"]) <= {-1.0, 1.0}
    lo, hi = cfg["ant_velocity"]["velocity"]
    assert 0 <= lo <= hi <= 3


def test_config_file_changes_distribution(tmp_path):
    path = tmp_path / "ant.yaml"
    path.write_text("ant_velocity:\n  velocity: [0.5, 1.0]\nant_direction:\n  directions: [1]\n")
    cfg = load_family_config(path)
    assert cfg["ant_velocity"]["velocity"] == [0.5, 1.0]
    assert cfg["ant_goal"] == A.DEFAULT_FAMILY_CONFIG["ant_goal"]  # missing family: defaults
    env = AntEnv(family="ant_velocity", task_config=path, seed=0)
    v = [t.p["velocity"] for t in env.sample_tasks(50)]
    assert min(v) >= 0.5 and max(v) <= 1.0
    env = AntEnv(family="ant_direction", task_config=cfg, seed=0)
    assert {t.p["direction"] for t in env.sample_tasks(20)} == {1.0}


@pytest.mark.parametrize("text,match", [
    ("ant_jump:\n  height: [0, 1]\n", r"unknown Ant task families \['ant_jump'\].*allowed"),
    ("ant_velocity:\n  speed: [0, 1]\n", r"unknown keys \['speed'\].*allowed: velocity"),
    ("ant_velocity:\n  velocity: [0, 4]\n", r"ant_velocity.velocity\[1\] must be in \[0, 3\]"),
    ("ant_velocity:\n  velocity: [2, 1]\n", r"low <= high"),
    ("ant_velocity:\n  velocity: 1.0\n", r"\[low, high\] pair within \[0, 3\]"),
    ("ant_goal:\n  goal_x: [-5, 3]\n", r"ant_goal.goal_x\[0\] must be in \[-3, 3\]"),
    ("ant_direction:\n  directions: [0]\n", r"directions must be -1 or \+1"),
    ("ant_direction:\n  directions: []\n", r"non-empty list"),
    ("ant_direction: [1, -1]\n", r"section 'ant_direction' must be a mapping"),
    ("- 1\n- 2\n", r"must be a mapping of family"),
    ("ant_velocity: {velocity: [0, 1\n", r"malformed YAML"),
])
def test_bad_config(tmp_path, text, match):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_family_config(path)


def test_config_missing_file_and_empty(tmp_path):
    with pytest.raises(FileNotFoundError, match="Ant task config not found"):
        load_family_config(tmp_path / "nope.yaml")
    with pytest.raises(FileNotFoundError):
        AntEnv(task_config=tmp_path / "nope.yaml")
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_family_config(empty) == validate_family_config(A.DEFAULT_FAMILY_CONFIG)
    with pytest.raises(ValueError, match="unknown Ant task families"):
        AntEnv(task_config={"ant_fly": {}})


def test_task_round_trip_names():
    t = Task.make("ant_goal", goal=(1.5, -2))
    assert t.name == "ant_goal[goal=(1.5,-2)]"
    assert Task.from_dict(t.to_dict()) == t
    env = AntEnv(task=t)
    assert env.task == t
