"""PointEnv (family point_goal): task sampling, dynamics, reward, truncation, bad input."""
import math

import numpy as np
import pytest

from aedist_ros.sim import Task, make_env, make_vector_env
from aedist_ros.sim.point import PointEnv


def test_spaces_names_and_reset():
    env = make_env("point_goal")
    assert isinstance(env, PointEnv)
    assert env.obs_names == ("x", "y")
    obs, info = env.reset(seed=3)
    assert obs.shape == (2,) and np.all(obs == 0.0)
    assert info["task"].startswith("point_goal[goal=")


def test_sample_tasks_uniform_in_box():
    env = PointEnv()
    tasks = env.sample_tasks(200, np.random.default_rng(0))
    goals = np.array([t.p["goal"] for t in tasks])
    assert goals.shape == (200, 2)
    assert goals.min() >= -0.5 and goals.max() <= 0.5
    assert goals.std() > 0.2   # spread over the box, not a constant
    again = env.sample_tasks(200, np.random.default_rng(0))
    assert tasks == again


def test_step_clips_action_and_rewards_minus_distance():
    env = PointEnv(task=Task.make("point_goal", goal=(0.3, -0.2)))
    env.reset()
    obs, r, term, trunc, info = env.step(np.array([5.0, -0.05]))
    assert np.allclose(obs, [0.1, -0.05])
    assert r == pytest.approx(-math.hypot(0.1 - 0.3, -0.05 + 0.2))
    assert info["reward_terms"] == {"distance": r} and info["reward_distance"] == r
    assert not term and not trunc


def test_input_action_array_not_modified():
    env = PointEnv()
    env.reset()
    a = np.array([3.0, -3.0])
    env.step(a)
    assert a.tolist() == [3.0, -3.0]


def test_horizon_truncation_and_goal_termination():
    env = PointEnv(horizon=5, task=Task.make("point_goal", goal=(0.5, 0.5)))
    env.reset()
    flags = [env.step([0.0, 0.0])[2:4] for _ in range(5)]
    assert flags[-1] == (False, True) and all(f == (False, False) for f in flags[:-1])
    env = PointEnv(task=Task.make("point_goal", goal=(0.2, 0.0)))
    env.reset()
    env.step([0.1, 0.0])
    _, _, term, trunc, _ = env.step([0.1, 0.0])
    assert term and not trunc


def test_set_task_takes_effect_at_reset():
    env = PointEnv(task=Task.make("point_goal", goal=(0.1, 0.1)))
    env.reset()
    env.set_task(Task.make("point_goal", goal=(-0.4, 0.4)))
    assert env.goal == (0.1, 0.1)
    env.reset()
    assert env.goal == (-0.4, 0.4)


@pytest.mark.parametrize("action", [[0.1], [0.1, 0.2, 0.3], [[0.1, 0.1]], [np.nan, 0.0],
                                    [np.inf, 0.0]])
def test_bad_action_raises(action):
    env = PointEnv()
    env.reset()
    with pytest.raises(ValueError, match="action"):
        env.step(action)


def test_bad_tasks_and_kwargs_raise():
    env = PointEnv()
    with pytest.raises(ValueError, match="goal"):
        env.set_task(Task.make("point_goal", goal=(0.1, 0.2, 0.3)))
    with pytest.raises(ValueError, match="goal"):
        env.set_task(Task.make("point_goal", goal=(99.0, 0.0)))
    with pytest.raises(ValueError, match="exactly one parameter"):
        env.set_task(Task.make("point_goal", goal=(0.1, 0.2), speed=1.0))
    with pytest.raises(ValueError, match="unknown task family"):
        env.set_task(Task.make("ant_goal", goal=(0.1, 0.2)))
    with pytest.raises(ValueError, match="horizon"):
        PointEnv(horizon=0)
    with pytest.raises(ValueError, match="goal_low"):
        PointEnv(goal_low=0.5, goal_high=-0.5)


def test_step_before_reset_raises():
    with pytest.raises(RuntimeError, match="reset"):
        PointEnv().step([0.0, 0.0])


def test_vector_env_inactive_after_done():
    venv = make_vector_env("point_goal", 3, horizon=4)
    venv.reset(seed=0)
    for _ in range(4):
        _, r, term, trunc, terms = venv.step(np.zeros((3, 2)))
    assert np.all(trunc) and not venv.active.any()
    _, r, term, trunc, _ = venv.step(np.zeros((3, 2)))
    assert np.all(r == 0.0) and np.all(term | trunc)
