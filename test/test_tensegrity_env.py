"""TensegrityEnv: Gymnasium API, determinism, rewards, tasks, configs and bad input."""
import math

import gymnasium
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aedist_ros.sim  # noqa: F401  (registers the Gymnasium ids)
from aedist_ros.sim import make_env, make_vector_env
from aedist_ros.sim.base import Task, VectorTaskEnv
from aedist_ros.sim.tensegrity import (DEFAULT_CONFIG_PATH, DEFAULT_FAMILY_CONFIG, ENDS,
                                       TensegrityEnv, gravity_vector, load_family_config,
                                       make_task, sweep_tasks, validate_family_config)


@pytest.fixture(scope="module")
def env():
    e = TensegrityEnv(seed=0)
    yield e
    e.close()


def _rollout(env, actions, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


def test_check_env_through_gymnasium_make():
    e = gymnasium.make("aedist_ros/Tensegrity-v0")
    check_env(e.unwrapped, skip_render_check=True)
    assert isinstance(e.unwrapped, TensegrityEnv)
    e.close()


def test_spaces_and_names(env):
    assert env.observation_space.shape == (100,)
    assert env.action_space.shape == (24,)
    assert (env.action_space.low == -1).all() and (env.action_space.high == 1).all()
    assert len(env.obs_names) == 100 and len(set(env.obs_names)) == 100
    assert env.obs_names[:4] == ("com_z", "com_vx", "com_vy", "com_vz")
    assert env.obs_names[4] == "pos_x0m_x" and env.obs_names[40] == "vel_x0m_x"
    assert env.obs_names[76].startswith("len_")
    assert len(env.action_names) == 24 and all(n.startswith("cable_") for n in env.action_names)
    assert env.dt == pytest.approx(0.05)
    assert env.family_config == load_family_config()


def test_observation_matches_its_layout(env):
    obs, _ = env.reset(seed=3)
    for _ in range(5):
        obs, *_ = env.step(np.full(24, -0.3))
    d = env.physics.data
    pos = np.array([env.physics.site_xpos(f"end_{e}") for e in ENDS])
    # sensors describe the state after the step: a fresh forward pass agrees
    mujoco.mj_forward(env.physics.model, d)
    com = pos.mean(axis=0)
    np.testing.assert_allclose(obs[0], com[2], atol=1e-12)
    np.testing.assert_allclose(obs[4:40].reshape(12, 3), pos - com, atol=1e-12)
    np.testing.assert_allclose(obs[76:], d.ten_length, atol=1e-12)
    vel = np.array([env.physics.sensor(f"vel_{e}") for e in ENDS])
    np.testing.assert_allclose(obs[1:4], vel.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(obs[40:76].reshape(12, 3), vel - vel.mean(axis=0), atol=1e-12)


def test_same_seed_and_actions_give_identical_trajectories():
    actions = np.random.default_rng(5).uniform(-1, 1, size=(40, 24))
    a = TensegrityEnv(task=make_task(12.0), seed=7)
    b = TensegrityEnv(task=make_task(12.0), seed=7)
    oa, ra = _rollout(a, actions, seed=11)
    ob, rb = _rollout(b, actions, seed=11)
    assert np.array_equal(oa, ob) and np.array_equal(ra, rb)
    oc, rc = _rollout(a, actions, seed=11)  # same env, reset again
    assert np.array_equal(oa, oc) and np.array_equal(ra, rc)
    od, _ = _rollout(a, actions[:1], seed=12)  # another seed, another start
    assert not np.array_equal(oa[0], od[0])
    # the constructor seed seeds the first reset
    c = TensegrityEnv(task=make_task(12.0), seed=7)
    d = TensegrityEnv(task=make_task(12.0), seed=7)
    assert np.array_equal(c.reset()[0], d.reset()[0])


def test_sensors_off_in_the_middle_substeps_change_nothing(monkeypatch):
    """The step runs its unread substeps without sensors: bitwise the same trajectory as with
    sensors on every substep, and the model's own disable flags are left as they were."""
    import aedist_ros.sim.tensegrity as tensegrity
    actions = np.random.default_rng(6).uniform(-1, 1, size=(30, 24))
    a = TensegrityEnv(task=make_task(8.0), seed=3)
    flags = a._model.opt.disableflags
    oa, ra = _rollout(a, actions, seed=4)
    assert a._model.opt.disableflags == flags
    monkeypatch.setattr(tensegrity, "_SENSOR_OFF", 0)     # sensors on every substep
    ob, rb = _rollout(TensegrityEnv(task=make_task(8.0), seed=3), actions, seed=4)
    assert np.array_equal(oa, ob) and np.array_equal(ra, rb)


def test_reward_terms_sum_and_forward_is_com_velocity():
    e = TensegrityEnv(task=make_task(5.0, 30.0), seed=0)
    e.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(10):
        x0 = e.com_forward()
        a = rng.uniform(-1, 1, 24)
        obs, r, term, trunc, info = e.step(a)
        terms = info["reward_terms"]
        assert set(terms) == {"forward", "ctrl_cost"}
        assert r == pytest.approx(sum(terms.values()), abs=1e-12)
        assert info["reward_forward"] == terms["forward"]
        assert terms["forward"] == pytest.approx((e.com_forward() - x0) / e.dt)
        assert terms["ctrl_cost"] == pytest.approx(-e.ctrl_cost_weight * float(a @ a))
        h = math.radians(30.0)
        com = e.com()
        assert e.com_forward() == pytest.approx(com[0] * math.cos(h) + com[1] * math.sin(h))
        assert not term
    e.close()


def test_truncated_at_horizon():
    e = TensegrityEnv(horizon=3, seed=0)
    e.reset(seed=0)
    flags = [e.step(np.zeros(24))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_action_maps_to_rest_lengths_and_is_clipped(env):
    env.reset(seed=0)
    m = env.physics.model
    lo, hi = m.actuator_ctrlrange.T
    env.step(np.full(24, -1.0))
    np.testing.assert_allclose(env.rest_lengths(), lo)
    env.step(np.full(24, 1.0))
    np.testing.assert_allclose(env.rest_lengths(), hi)
    env.step(np.zeros(24))
    np.testing.assert_allclose(env.rest_lengths(), 0.5 * (lo + hi))
    env.step(np.full(24, 7.0))  # clipped to +1
    np.testing.assert_allclose(env.rest_lengths(), hi)
    env.step(np.full(24, 0.5, dtype=np.float32).tolist())  # lists are accepted
    np.testing.assert_allclose(env.rest_lengths(), 0.5 * (lo + hi) + 0.25 * (hi - lo))


def test_incline_tilts_gravity_at_reset_and_set_task_waits_for_reset():
    e = TensegrityEnv(task=make_task(20.0, -45.0), seed=0)
    e.reset(seed=0)
    np.testing.assert_allclose(e.physics.model.opt.gravity, gravity_vector(20.0, -45.0))
    assert e.incline == 20.0 and e.heading == -45.0
    e.set_task(make_task(-10.0))
    np.testing.assert_allclose(e.physics.model.opt.gravity, gravity_vector(20.0, -45.0))
    e.reset(seed=0)
    np.testing.assert_allclose(e.physics.model.opt.gravity, gravity_vector(-10.0, 0.0))
    e.reset(seed=0, options={"task": {"family": "tensegrity_incline",
                                      "params": {"incline": 3.0}}})
    assert e.task == make_task(3.0, 0.0)
    np.testing.assert_allclose(e.physics.model.opt.gravity, gravity_vector(3.0, 0.0))


def test_heading_does_not_change_the_dynamics_in_the_task_frame():
    actions = np.random.default_rng(2).uniform(-1, 1, size=(10, 24))
    o0, r0 = _rollout(TensegrityEnv(task=make_task(10.0, 0.0)), actions, seed=4)
    o1, r1 = _rollout(TensegrityEnv(task=make_task(10.0, 120.0)), actions, seed=4)
    np.testing.assert_allclose(o0, o1, atol=1e-6)
    np.testing.assert_allclose(r0, r1, atol=1e-5)


def test_initial_state_rests_on_the_ground():
    e = TensegrityEnv(seed=0)
    obs, _ = e.reset(seed=0)
    z = e.end_positions()[:, 2]
    assert z.min() == pytest.approx(e.layout.cap_radius, abs=2e-3)
    assert np.abs(obs[1:4]).max() < 0.02
    for _ in range(20):
        obs, *_ = e.step(np.zeros(24))
    assert np.linalg.norm(e.com()[:2]) < 0.05  # stays put under neutral actions
    assert np.abs(obs[1:4]).max() < 0.05


def test_sample_tasks_follow_the_family_config():
    e = TensegrityEnv(seed=0)
    tasks = e.sample_tasks(50, np.random.default_rng(0))
    inc = np.array([t.p["incline"] for t in tasks])
    assert ((inc >= -30) & (inc <= 30)).all() and inc.std() > 5
    assert {t.p["heading"] for t in tasks} == {0.0}
    assert e.sample_tasks(3, np.random.default_rng(1)) == e.sample_tasks(
        3, np.random.default_rng(1))
    cfg = {"incline": {"distribution": "choice", "values": [-10, 10]},
           "heading": {"distribution": "uniform", "low": -90, "high": 90}}
    e2 = TensegrityEnv(task_config=cfg, seed=0)
    assert e2.family_config["incline"]["values"] == [-10.0, 10.0]
    tasks = e2.sample_tasks(20)
    assert {t.p["incline"] for t in tasks} == {-10.0, 10.0}
    assert all(-90 <= t.p["heading"] <= 90 for t in tasks)
    # the constructor seed makes sample_tasks reproducible
    assert TensegrityEnv(seed=3).sample_tasks(4) == TensegrityEnv(seed=3).sample_tasks(4)


def test_shipped_yaml_matches_defaults_and_sweep():
    assert DEFAULT_CONFIG_PATH.is_file()
    assert load_family_config(DEFAULT_CONFIG_PATH) == validate_family_config(
        DEFAULT_FAMILY_CONFIG)
    tasks = sweep_tasks()
    assert [t.p["incline"] for t in tasks] == [-30, -20, -10, 0, 10, 20, 30]


@pytest.mark.parametrize("config, match", [
    ({"incline": {"distribution": "uniform", "low": -40, "high": 0}}, r"incline.low.*\[-30, 30\]"),
    ({"incline": {"distribution": "normal", "mean": 0}}, "fixed, uniform, choice"),
    ({"incline": {"distribution": "uniform", "low": 0}}, "exactly the keys"),
    ({"incline": {"distribution": "uniform", "low": 10, "high": 0}}, "low <= high"),
    ({"incline": {"distribution": "choice", "values": []}}, "non-empty"),
    ({"heading": 200}, r"heading.value.*\[-180, 180\]"),
    ({"slope": 3}, "unknown keys"),
    ({"family": "ant_goal"}, "tensegrity_incline"),
    ({"sweep": {"incline": [0, 45]}}, r"sweep.incline\[1\]"),
    ({"sweep": {"inclines": [0]}}, "unknown keys"),
    ([1, 2], "mapping"),
])
def test_bad_family_config(config, match):
    with pytest.raises(ValueError, match=match):
        validate_family_config(config)


def test_bad_config_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        load_family_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("incline: [unclosed\n")
    with pytest.raises(ValueError, match="malformed YAML"):
        load_family_config(bad)
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("incline: 0\nfriction: 2\n")
    with pytest.raises(ValueError, match="unknown keys"):
        TensegrityEnv(task_config=unknown)


@pytest.mark.parametrize("action, match", [
    (np.zeros(23), r"shape \(24,\)"),
    (np.zeros((2, 24)), r"shape \(24,\)"),
    (np.r_[np.zeros(23), np.nan], "NaN or infinite"),
    (np.r_[np.inf, np.zeros(23)], "NaN or infinite"),
])
def test_bad_actions(env, action, match):
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="reset"):
        TensegrityEnv().step(np.zeros(24))


@pytest.mark.parametrize("params, match", [
    ({"incline": 31.0}, r"incline must be in \[-30, 30\]"),
    ({"incline": -45}, r"incline must be in \[-30, 30\]"),
    ({"incline": float("nan")}, "incline"),
    ({"incline": "steep"}, "incline must be a number"),
    ({"incline": 0, "heading": 181}, r"heading must be in \[-180, 180\]"),
    ({"heading": 0}, "needs 'incline'"),
    ({"incline": 0, "friction": 1}, "unknown tensegrity_incline task parameters"),
])
def test_bad_tasks(env, params, match):
    with pytest.raises(ValueError, match=match):
        env.set_task(Task.make("tensegrity_incline", **params))
    with pytest.raises(ValueError, match=match):
        TensegrityEnv(task=Task.make("tensegrity_incline", **params))


def test_unknown_family_and_bad_arguments():
    with pytest.raises(ValueError, match="unknown task family 'ant_goal'.*tensegrity_incline"):
        TensegrityEnv(family="ant_goal")
    with pytest.raises(ValueError, match="unknown task family"):
        TensegrityEnv().set_task(Task.make("ant_goal", goal=(1, 1)))
    with pytest.raises(ValueError, match="unknown task family"):
        make_env("tensegrity_flat")
    for kwargs, match in [({"horizon": 0}, "horizon"), ({"frame_skip": 2.5}, "frame_skip"),
                          ({"ctrl_cost_weight": -1}, "ctrl_cost_weight"),
                          ({"render_mode": "human"}, "render_mode"),
                          ({"seed": -1}, "seed"),
                          ({"reset_noise_scale": float("inf")}, "reset_noise_scale")]:
        with pytest.raises(ValueError, match=match):
            TensegrityEnv(**kwargs)
    e = TensegrityEnv()
    with pytest.raises(ValueError, match="unknown reset options"):
        e.reset(options={"incline": 3})


def test_vector_env_with_four_inclines():
    inclines = [-20.0, 0.0, 10.0, 25.0]
    vec = make_vector_env("tensegrity_incline", 4, horizon=5)
    assert isinstance(vec, VectorTaskEnv)
    vec.set_tasks([make_task(i) for i in inclines])
    obs = vec.reset(seed=0)
    assert obs.shape == (4, 100) and vec.obs_names == vec.envs[0].obs_names
    for env, inc in zip(vec.envs, inclines):
        np.testing.assert_allclose(env.physics.model.opt.gravity, gravity_vector(inc))
    actions = np.random.default_rng(0).uniform(-1, 1, size=(4, 24))
    for t in range(5):
        obs, rew, term, trunc, terms = vec.step(actions)
        assert obs.shape == (4, 100) and rew.shape == (4,)
        np.testing.assert_allclose(rew, terms["forward"] + terms["ctrl_cost"])
    assert trunc.all() and not vec.active.any()
    # each env matches a lone env with the same task, seed and actions
    lone = TensegrityEnv(task=make_task(10.0), horizon=5)
    lone.reset(seed=2)
    for _ in range(5):
        o = lone.step(actions[2])[0]
    np.testing.assert_array_equal(o, obs[2])
    vec.close()


def test_env_step_is_plain_mujoco_stepping():
    """The split step (mj_step2, mj_step x 39, mj_step1) is bitwise the plain stepping."""
    e = TensegrityEnv(task=make_task(8.0), seed=0)
    e.reset(seed=0)
    m = e.physics.model
    ref = mujoco.MjData(m)
    ref.qpos[:], ref.qvel[:] = e.physics.data.qpos, e.physics.data.qvel
    ref.ctrl[:] = e.physics.data.ctrl
    mujoco.mj_forward(m, ref)
    rng = np.random.default_rng(1)
    for _ in range(20):
        a = rng.uniform(-1.2, 1.2, 24)
        e.step(a)
        ref.ctrl[:] = e.layout.ctrl_mid + np.clip(a, -1, 1) * e.layout.ctrl_half
        mujoco.mj_step(m, ref, nstep=e.frame_skip)
        assert np.array_equal(e.physics.data.qpos, ref.qpos)
        assert np.array_equal(e.physics.data.qvel, ref.qvel)


def test_diverged_simulation_terminates_the_episode():
    e = TensegrityEnv(seed=0)
    e.reset(seed=0)
    e.physics.data.qvel[0] = np.nan  # MuJoCo detects it, warns and resets its state
    obs, r, term, trunc, info = e.step(np.zeros(24))
    assert term and info["sim_diverged"]
    assert np.isfinite(obs).all()
    e.reset(seed=0)
    assert not e.step(np.zeros(24))[2]
