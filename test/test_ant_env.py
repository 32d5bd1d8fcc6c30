"""AntEnv behaviour: spaces, observation layout, rewards, termination, determinism, vector env."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aedist_ros.sim  # noqa: F401  (registers aedist_ros/Ant-v0)
from aedist_ros.sim import Task, VectorTaskEnv, make_env, make_vector_env
from aedist_ros.sim import ant as A
from aedist_ros.sim.ant import AntEnv

ROOT = Path(__file__).resolve().parents[1]
COST_TERMS = ("ctrl_cost", "contact_cost", "survive")
FAMILY_TERMS = {
    "ant_direction": ("forward",) + COST_TERMS,
    "ant_velocity": ("velocity_error", "velocity_bonus") + COST_TERMS,
    "ant_goal": ("goal_distance", "goal_bonus") + COST_TERMS,
}
TASKS = {
    "ant_direction": Task.make("ant_direction", direction=-1),
    "ant_velocity": Task.make("ant_velocity", velocity=1.5),
    "ant_goal": Task.make("ant_goal", goal=(2.0, -1.0)),
}


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


def test_spaces_and_obs_layout():
    env = AntEnv(seed=0)
    assert env.observation_space.shape == (29,)
    assert len(env.obs_names) == 29 == len(set(env.obs_names))
    assert env.obs_names[:3] == ("torso_x", "torso_y", "torso_z")
    assert env.obs_names[7:15] == A.JOINTS
    assert env.obs_names[15] == "torso_vx"
    assert env.action_space.shape == (8,)
    assert env.action_names == A.JOINTS
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    assert env.dt == pytest.approx(0.05)
    obs, info = env.reset(seed=1)
    assert obs.shape == (29,) and obs.dtype == np.float64
    # obs is [qpos, qvel]: position/orientation/joints then velocities
    np.testing.assert_array_equal(obs[:15], env.physics.data.qpos)
    np.testing.assert_array_equal(obs[15:], env.physics.data.qvel)
    assert info["task"] == env.task.name


def test_obs_with_contact_forces():
    env = AntEnv(seed=0, contact_forces_in_obs=True)
    assert env.observation_space.shape == (83,) and len(env.obs_names) == 83
    assert env.obs_names[29] == "cfrc_torso_tx"
    env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(np.zeros(8))
    contact = obs[29:]
    assert np.all(np.abs(contact) <= 1.0)
    assert np.any(contact != 0.0)  # the feet touch the ground
    expect = np.clip(env.physics.data.cfrc_ext[1:], -1, 1).reshape(-1)
    np.testing.assert_array_equal(contact, expect)


@pytest.mark.filterwarnings("ignore:.*is different from the unwrapped version")
@pytest.mark.filterwarnings("ignore:.*Box observation space m")
def test_check_env_via_gymnasium_make():
    env = gym.make("aedist_ros/Ant-v0")
    check_env(env, skip_render_check=True)
    env.close()
    env = gym.make("aedist_ros/Ant-v0", family="ant_goal", seed=3)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.family == "ant_goal"


@pytest.mark.parametrize("family", list(FAMILY_TERMS))
def test_reward_terms_sum_and_match_formulas(family):
    env = AntEnv(task=TASKS[family], seed=0)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=2)
    p = TASKS[family].p
    for _ in range(30):
        a = rng.uniform(-1.5, 1.5, size=8)  # beyond the bounds: the cost uses a as given
        prev = obs
        obs, r, term, trunc, info = env.step(a)
        terms = info["reward_terms"]
        assert tuple(terms) == FAMILY_TERMS[family]
        assert r == sum(terms.values())
        for k, v in terms.items():
            assert info[f"reward_{k}"] == v
        v_x = (obs[0] - prev[0]) / env.dt
        assert terms["ctrl_cost"] == pytest.approx(-0.5e-2 * np.sum(a ** 2), rel=1e-12)
        cfrc = np.clip(env.physics.data.cfrc_ext[1:], -1, 1)
        assert terms["contact_cost"] == pytest.approx(-0.5e-3 * np.sum(cfrc ** 2), rel=1e-12)
        assert terms["survive"] == 0.05
        if family == "ant_direction":
            assert terms["forward"] == pytest.approx(p["direction"] * v_x, rel=1e-9, abs=1e-12)
        elif family == "ant_velocity":
            assert terms["velocity_error"] == pytest.approx(-abs(v_x - p["velocity"]))
            assert terms["velocity_bonus"] == 1.0
        else:
            gx, gy = p["goal"]
            assert terms["goal_distance"] == pytest.approx(
                -(abs(obs[0] - gx) + abs(obs[1] - gy)))
            assert terms["goal_bonus"] == 4.0
        if term or trunc:
            obs, _ = env.reset()


def test_reward_term_functions():
    a = np.array([1.0, -2.0, 0.5, 0, 0, 0, 0, 3.0])
    assert A.ctrl_cost(a, 0.5e-2) == pytest.approx(0.5e-2 * 14.25)
    assert A.ctrl_cost(a, 0.5e-2, scale=150.0) == pytest.approx(0.5e-2 * 14.25 / 150 ** 2)
    f = np.array([[2.0, -3.0, 0.5], [0.0, 0.1, -0.2]])
    out = np.empty_like(f)
    assert A.contact_cost(f, 0.5e-3, out) == pytest.approx(0.5e-3 * (1 + 1 + 0.25 + 0.01 + 0.04))
    np.testing.assert_array_equal(out, np.clip(f, -1, 1))
    assert A.contact_cost(f, 1.0) == pytest.approx(2.3)
    assert A.forward_reward(-1.0, 0.7) == -0.7
    assert A.velocity_error(1.0, 2.5) == -1.5
    assert A.goal_distance(1.0, 1.0, -1.0, 2.0) == -3.0
    assert A.survive_reward() == 0.05


def test_zero_action_survives_horizon():
    env = AntEnv(seed=0)
    for seed in (0, 1, 2):
        env.reset(seed=seed)
        for t in range(1, env.horizon + 1):
            obs, _, term, trunc, _ = env.step(np.zeros(8))
            assert not term, f"zero action fell at step {t} (z={obs[2]:.3f})"
            assert trunc == (t == env.horizon)
        assert 0.2 < obs[2] < 1.0


def test_horizon_truncation_is_configurable():
    env = AntEnv(horizon=7, seed=0)
    env.reset(seed=0)
    truncs = [env.step(np.zeros(8))[3] for _ in range(7)]
    assert truncs == [False] * 6 + [True]


def test_direction_sign_flips_for_same_motion():
    actions = np.random.default_rng(0).uniform(-1, 1, size=(40, 8))
    traj, terms = {}, {}
    for d in (1, -1):
        env = AntEnv(task=Task.make("ant_direction", direction=d), seed=0)
        env.reset(seed=4)
        obs_list, term_list = [], []
        for a in actions:
            obs, _, term, _, info = env.step(a)
            obs_list.append(obs)
            term_list.append(info["reward_terms"])
            if term:
                break
        traj[d], terms[d] = np.array(obs_list), term_list
    np.testing.assert_array_equal(traj[1], traj[-1])  # the task only changes the reward
    fwd_p = np.array([t["forward"] for t in terms[1]])
    fwd_m = np.array([t["forward"] for t in terms[-1]])
    np.testing.assert_array_equal(fwd_p, -fwd_m)
    assert np.any(fwd_p > 0) and np.any(fwd_p < 0)
    for k in COST_TERMS:
        assert [t[k] for t in terms[1]] == [t[k] for t in terms[-1]]


def test_termination_above_range():
    env = AntEnv(seed=0)
    env.reset(seed=0)
    env.physics.data.qpos[2] = 1.5
    mujoco.mj_forward(env.physics.model, env.physics.data)
    obs, _, term, _, _ = env.step(np.zeros(8))
    assert obs[2] > 1.0 and term


def test_termination_below_range(tmp_path):
    xml = (ROOT / "mjcf" / "ant.xml").read_text()
    start = xml.index('<geom name="floor"')
    end = xml.index("/>", start) + 2
    path = tmp_path / "ant_no_floor.xml"
    path.write_text(xml[:start] + xml[end:])  # nothing to stand on: the ant falls
    env = AntEnv(model_path=path, seed=0)
    env.reset(seed=0)
    for t in range(100):
        obs, _, term, _, _ = env.step(np.zeros(8))
        if term:
            break
    assert term and obs[2] < 0.2
    # it terminated on the first step below the range, not earlier
    assert t > 0


def test_seeded_determinism_bitwise():
    actions = np.random.default_rng(5).uniform(-1, 1, size=(60, 8))
    runs = []
    for _ in range(2):
        env = AntEnv(family="ant_velocity", seed=11)
        assert env.np_random_seed == -1  # reading it must not reseed the generator
        runs.append(_rollout(env, actions, seed=None) + (env.sample_tasks(3),))
    (o1, r1, t1), (o2, r2, t2) = runs
    assert o1.tobytes() == o2.tobytes() and r1.tobytes() == r2.tobytes()
    assert t1 == t2
    env = AntEnv(seed=0)
    a1 = _rollout(env, actions, seed=123)
    a2 = _rollout(env, actions, seed=123)  # reset(seed=) reseeds the same instance
    assert a1[0].tobytes() == a2[0].tobytes() and a1[1].tobytes() == a2[1].tobytes()
    b = _rollout(env, actions, seed=124)
    assert not np.array_equal(a1[0][0], b[0][0])  # different seed, different start


def test_set_task_takes_effect_at_reset():
    env = AntEnv(task=Task.make("ant_direction", direction=1), seed=0)
    env.reset(seed=0)
    env.set_task(Task.make("ant_direction", direction=-1))
    before = env._qpos[0]
    _, _, _, _, info = env.step(np.full(8, 0.3))
    v_x = (env._qpos[0] - before) / env.dt
    assert info["reward_forward"] == pytest.approx(v_x)  # still +1 until reset
    env.reset(seed=0)
    before = env._qpos[0]
    _, _, _, _, info = env.step(np.full(8, 0.3))
    assert info["reward_forward"] == pytest.approx(-(env._qpos[0] - before) / env.dt)
    # switching family through reset options
    obs, info = env.reset(seed=0, options={"task": TASKS["ant_goal"]})
    assert env.family == "ant_goal" and info["task"] == TASKS["ant_goal"].name
    assert "goal_distance" in env.step(np.zeros(8))[4]["reward_terms"]


def test_vector_env_mixed_directions():
    dirs = [1, -1, 1, -1]
    venv = make_vector_env("ant_direction", 4, seed=0)
    assert isinstance(venv, VectorTaskEnv)
    venv.set_tasks([Task.make("ant_direction", direction=d) for d in dirs])
    obs = venv.reset(seed=10)
    assert obs.shape == (4, 29)
    actions = np.random.default_rng(2).uniform(-1, 1, size=(15, 4, 8))
    dt = venv.envs[0].dt
    for t in range(15):
        was_active = venv.active.copy()
        nobs, rew, term, trunc, terms = venv.step(actions[t])
        assert rew.shape == (4,) and set(terms) == set(FAMILY_TERMS["ant_direction"])
        v_x = (nobs[:, 0] - obs[:, 0]) / dt
        expect = np.where(was_active, np.array(dirs) * v_x, 0.0)
        np.testing.assert_allclose(terms["forward"], expect, rtol=1e-9, atol=1e-12)
        total = sum(terms[k] for k in terms)
        np.testing.assert_allclose(rew, total, rtol=0, atol=1e-12)
        obs = nobs
    # member i reproduces a single env with seed 10 + i
    single = AntEnv(task=Task.make("ant_direction", direction=-1), seed=0)
    o, r = _rollout(single, actions[:, 1], seed=11)
    venv.reset(seed=10)
    for t in range(len(r)):
        vo, vr, *_ = venv.step(actions[t])
        assert vo[1].tobytes() == o[t + 1].tobytes() and vr[1] == r[t]
    venv.close()


def test_make_env_registry_families():
    for family in FAMILY_TERMS:
        env = make_env(family, seed=0)
        assert isinstance(env, AntEnv) and env.family == family
        assert env.task.family == family


def test_render_none_without_render_mode():
    assert AntEnv(seed=0).render() is None


def test_render_rgb_array_headless():
    code = textwrap.dedent("""
        import numpy as np
        from aedist_ros.sim.ant import AntEnv
        env = AntEnv(render_mode="rgb_array", seed=0)
        env.reset(seed=0)
        env.step(np.zeros(8))
        try:
            img = env.render()
        except RuntimeError as exc:
            assert "MUJOCO_GL" in str(exc)
            print("NO_GL")
        else:
            assert img.shape == (480, 480, 3) and img.dtype == np.uint8 and img.std() > 1
            print("OK")
        env.close()
    """)
    results = []
    for backend in ("egl", "osmesa"):
        envvars = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              cwd=ROOT, env=envvars, timeout=60)
        if "OK" in proc.stdout:
            return
        results.append((backend, proc.returncode, proc.stdout[-300:], proc.stderr[-300:]))
    pytest.skip(f"no headless OpenGL backend here: {results}")


def test_cost_weights_configurable():
    actions = np.random.default_rng(3).uniform(-1, 1, size=(20, 8))
    base = AntEnv(seed=0)
    off = AntEnv(seed=0, ctrl_cost_weight=0.0, contact_cost_weight=0.0)
    double = AntEnv(seed=0, ctrl_cost_weight=1e-2, contact_cost_weight=1e-3)
    for e in (base, off, double):
        e.reset(seed=9)
    for a in actions:
        ob, _, tb, _, ib = base.step(a)
        oo, _, to, _, io = off.step(a)
        od, _, _, _, idd = double.step(a)
        np.testing.assert_array_equal(ob, oo)  # weights change the reward only
        np.testing.assert_array_equal(ob, od)
        assert io["reward_ctrl_cost"] == 0.0 and io["reward_contact_cost"] == 0.0
        assert idd["reward_ctrl_cost"] == pytest.approx(2 * ib["reward_ctrl_cost"])
        assert idd["reward_contact_cost"] == pytest.approx(2 * ib["reward_contact_cost"])
        if tb:
            break


def test_action_scale_is_a_change_of_units():
    """action_scale=150 (torques in N m, the reference's convention) drives the same physics as
    the normalised action scaled down, with the same control cost per unit of torque."""
    norm = AntEnv(task=TASKS["ant_direction"], seed=0)
    ref = AntEnv(task=TASKS["ant_direction"], seed=0, action_scale=A.REFERENCE_ACTION_SCALE)
    assert ref.action_space.high[0] == 150.0 and ref.action_space.low[0] == -150.0
    assert norm.action_space.high[0] == 1.0
    rng = np.random.default_rng(3)
    actions = rng.uniform(-1, 1, size=(40, 8))
    o1, r1 = _rollout(norm, actions, seed=4)
    o2, r2 = _rollout(ref, actions * 150.0, seed=4)
    np.testing.assert_allclose(o2, o1, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(r2, r1, rtol=1e-9, atol=1e-12)
    ref.reset(seed=0)
    a = np.full(8, 75.0)
    _, _, _, _, info = ref.step(a)
    assert info["reward_ctrl_cost"] == pytest.approx(-0.5e-2 * 8 * 0.25)
    np.testing.assert_allclose(ref.physics.data.ctrl, 0.5)


def test_reference_action_scale_random_policy_survives():
    """With actions in N m a unit-std Gaussian policy barely moves the ant: the episode runs
    the full horizon (in normalised units the same noise makes the ant jump and terminate)."""
    env = AntEnv(task=TASKS["ant_direction"], seed=0, action_scale=A.REFERENCE_ACTION_SCALE,
                 frame_skip=2)
    rng = np.random.default_rng(0)
    lengths = []
    for ep in range(3):
        env.reset(seed=ep)
        for t in range(200):
            _, _, term, trunc, _ = env.step(rng.normal(size=8))
            if term or trunc:
                break
        lengths.append(t + 1)
        assert trunc and not term
    assert lengths == [200, 200, 200]


@pytest.mark.parametrize("family", sorted(TASKS))
@pytest.mark.parametrize("kwargs", [{}, {"action_scale": 150.0, "frame_skip": 2},
                                    {"contact_forces_in_obs": True},
                                    {"contact_cost_weight": 0.0, "horizon": 30}])
def test_step_into_is_step_bit_for_bit(family, kwargs):
    # the vector envs' path (no info dict, observation written into a buffer row) gives the
    # same observation, reward and flags as step, bit for bit, up to a termination
    a_env, b_env = AntEnv(task=TASKS[family], **kwargs), AntEnv(task=TASKS[family], **kwargs)
    scale = b_env.action_scale
    actions = np.random.default_rng(3).uniform(-1.5, 1.5, size=(80, 8)) * scale
    actions[5] = 0.0                                      # exact zeros (signed-zero terms)
    buf = np.full((3, b_env.observation_space.shape[0]), np.nan)
    assert np.array_equal(a_env.reset(seed=4)[0], b_env.reset(seed=4)[0])
    for a in actions:
        obs, r, term, trunc, _ = a_env.step(a)
        r2, term2, trunc2 = b_env.step_into(a, buf[1])
        assert obs.tobytes() == buf[1].tobytes()
        assert np.float64(r).tobytes() == np.float64(r2).tobytes()
        assert (term, trunc) == (term2, trunc2) and type(r2) is float
        assert np.isnan(buf[0]).all() and np.isnan(buf[2]).all()   # only its row written
        if term or trunc:
            break
    with pytest.raises(ValueError, match="action must have shape"):
        b_env.step_into(np.zeros(7), buf[1])
    with pytest.raises(RuntimeError, match="before reset"):
        AntEnv().step_into(np.zeros(8), buf[1])


def test_task_env_default_step_into_matches_step():
    for family in ("point_goal", "tensegrity_incline"):
        a_env, b_env = make_env(family), make_env(family)
        a_env.reset(seed=1)
        b_env.reset(seed=1)
        row = np.zeros(a_env.observation_space.shape[0])
        for a in np.random.default_rng(0).uniform(-1, 1, (6,) + a_env.action_space.shape):
            obs, r, term, trunc, _ = a_env.step(a)
            assert b_env.step_into(a, row) == (r, term, trunc)
            assert np.asarray(obs, dtype=np.float64).tobytes() == row.tobytes()
