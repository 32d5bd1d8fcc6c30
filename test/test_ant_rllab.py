"""rllab's Ant (aedist_ros/AntRllab-v0): the reference's conventions, inputs and cheap checks."""
from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aedist_ros.sim  # noqa: F401  (registers the Gymnasium ids)
from aedist_ros.graph_tasks import format_task_spec, parse_task_spec
from aedist_ros.sim import make_env
from aedist_ros.sim import conventions as C
from aedist_ros.sim.ant_rllab import AntRllabEnv, normalized_to_ctrl
from aedist_ros.sim.base import Task

TASKS = {"ant_direction_rllab": Task.make("ant_direction_rllab", direction=-1.0),
         "ant_velocity_rllab": Task.make("ant_velocity_rllab", velocity=1.5),
         "ant_goal_rllab": Task.make("ant_goal_rllab", goal=(1.0, -2.0))}
MAIN = {"ant_direction_rllab": ("forward",),
        "ant_velocity_rllab": ("velocity_error", "velocity_bonus"),
        "ant_goal_rllab": ("goal_distance", "goal_bonus")}


def test_check_env_and_spaces():
    env = gym.make("aedist_ros/AntRllab-v0")
    check_env(env.unwrapped, skip_render_check=True)
    u = env.unwrapped
    assert u.observation_space.shape == (125,) and len(u.obs_names) == 125
    assert u.action_space.shape == (8,)
    assert (u.action_space.low == -1).all() and (u.action_space.high == 1).all()
    assert u.dt == pytest.approx(0.02)
    m = u.physics.model
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and m.nbody == 14
    assert list(u.action_names) == ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2",
                                    "hip_3", "ankle_3"]
    assert (m.actuator_ctrlrange == [-150, 150]).all() and (m.actuator_gear[:, 0] == 1).all()


def test_normalize_maps_and_clips_like_rllab():
    lb, ub = -150.0 * np.ones(8), 150.0 * np.ones(8)
    a = np.array([-3.0, -1.0, -0.5, 0.0, 0.25, 1.0, 2.0, 0.9])
    np.testing.assert_allclose(normalized_to_ctrl(a, lb, ub), np.clip(150 * a, -150, 150))


@pytest.mark.parametrize("family", list(TASKS))
def test_reward_terms_sum_and_follow_the_reference(family):
    env = AntRllabEnv(task=TASKS[family], seed=0)
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    m, d = env.physics.model, env.physics.data
    for _ in range(30):
        a = 2.0 * rng.standard_normal(8)           # often outside [-1, 1]: clipped
        _, r, term, trunc, info = env.step(a)
        terms = info["reward_terms"]
        assert list(terms) == [*MAIN[family], "ctrl_cost", "contact_cost", "survive"]
        assert sum(terms.values()) == pytest.approx(r, abs=1e-12)
        assert info["reward_ctrl_cost"] == pytest.approx(-0.5e-2 * np.sum(np.clip(a, -1, 1) ** 2))
        assert info["reward_contact_cost"] == pytest.approx(
            -0.5e-3 * np.sum(np.clip(d.cfrc_ext, -1, 1) ** 2))   # all 14 rows
        assert info["reward_survive"] == 0.05
        # whole-robot (torso subtree) centre-of-mass velocity, as rllab's mass-weighted sum
        vel = np.zeros(6)
        mom = np.zeros(3)
        for b in range(1, m.nbody):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            mom += m.body_mass[b] * vel[3:]
        v_x = mom[0] / m.body_mass[1:].sum()
        if family == "ant_direction_rllab":
            assert terms["forward"] == pytest.approx(-v_x, abs=1e-9)
        elif family == "ant_velocity_rllab":
            assert terms["velocity_error"] == pytest.approx(-abs(v_x - 1.5), abs=1e-9)
        if term or trunc:
            break


def test_observation_layout():
    env = AntRllabEnv(seed=0)
    obs, _ = env.reset(seed=0)
    d = env.physics.data
    np.testing.assert_array_equal(obs[:15], d.qpos)
    np.testing.assert_array_equal(obs[15:29], d.qvel)
    np.testing.assert_array_equal(obs[29:113], np.clip(d.cfrc_ext, -1, 1).ravel())
    np.testing.assert_array_equal(obs[113:122], d.xmat[1])
    np.testing.assert_array_equal(obs[122:], d.subtree_com[1])
    assert env.obs_names[122:] == ("com_x", "com_y", "com_z")


def test_reset_noise_is_rllabs():
    env = AntRllabEnv(seed=0)
    init = np.array([0, 0, 0.55, 1, 0, 0, 0, 0, 1, 0, -1, 0, -1, 0, 1.0])
    qpos, qvel = [], []
    for s in range(300):
        obs, _ = env.reset(seed=s)
        qpos.append(obs[:15] - init)
        qvel.append(obs[15:29])
    assert np.std(qpos) == pytest.approx(0.01, rel=0.1)
    assert np.std(qvel) == pytest.approx(0.1, rel=0.1)
    assert abs(np.mean(qpos)) < 0.002


def test_seeded_determinism():
    def roll(seed):
        env = AntRllabEnv(task=TASKS["ant_velocity_rllab"], seed=seed)
        out = [env.reset(seed=seed)[0]]
        rng = np.random.default_rng(seed)
        for _ in range(40):
            o, r, term, trunc, _ = env.step(rng.standard_normal(8))
            out.append(np.append(o, r))
            if term:
                out.append(env.reset()[0])
        return np.concatenate(out)
    np.testing.assert_array_equal(roll(3), roll(3))
    assert not np.array_equal(roll(3), roll(4))
    a, b = AntRllabEnv(seed=5), AntRllabEnv(seed=5)
    assert a.sample_tasks(6) == b.sample_tasks(6)


def test_zero_action_lasts_the_horizon():
    env = AntRllabEnv(seed=0)
    env.reset(seed=0)
    for t in range(200):
        _, _, term, trunc, _ = env.step(np.zeros(8))
        assert not term
    assert trunc and t == 199


def test_random_policy_step0_return_is_about_the_references():
    """Direction-averaged step-0 return of the initial policy (std 1). The trajectory does not
    depend on the direction, so averaging its returns under +1 and -1 leaves survive + costs.
    Reference (cbfinn/maml_rl random init, 0 steps): 3.1. The bounds come from
    results/maml_ant_direction_rllab/checks.json: 3.72 with a spread of 0.34 over 8 seeds of
    50 episodes (3.06-4.03); 20 episodes, about 0.5: 3.7 +- 1.5."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from ant_rllab_checks import paired_random_return
    got = paired_random_return(seed=0, episodes=20)
    assert 2.2 <= got["direction_averaged_return"] <= 5.2, got
    assert got["mean_length"] > 60


def test_velocity_random_policy_step0_return_is_about_the_references():
    """Goal-averaged step-0 return of the initial policy (std 1) on ant_velocity_rllab, each
    step's -|v_x - v_goal| replaced by its mean over v_goal ~ U(0, 3). Reference (cbfinn/maml_rl
    velocity random init, 0 steps): -78.6. The bounds come from
    results/maml_ant_velocity_rllab/checks.json: -77.6 with a spread of 4.0 over 8 seeds of 50
    episodes (-86.1 to -73.4); 20 episodes, about 6.5: -77.6 +- 17."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    from ant_rllab_checks import expected_velocity_error, paired_velocity_random_return
    assert expected_velocity_error(1.5) == 0.75 and expected_velocity_error(0.0) == 1.5
    assert expected_velocity_error(-1.0) == 2.5 and expected_velocity_error(4.0) == 2.5
    got = paired_velocity_random_return(seed=0, episodes=20)
    assert -95.0 <= got["goal_averaged_return"] <= -60.0, got
    assert got["mean_length"] > 60


def test_non_finite_state_terminates():
    env = AntRllabEnv(seed=0)
    env.reset(seed=0)
    env.physics.data.qvel[:] = np.nan
    _, _, term, _, _ = env.step(np.zeros(8))
    assert term


def test_termination_on_height():
    env = AntRllabEnv(seed=0)
    env.reset(seed=0)
    env.physics.data.qpos[2] = 3.0   # far above the 1.0 m limit (falls less than 1 m in 0.02 s)
    mujoco.mj_forward(env.physics.model, env.physics.data)
    _, _, term, _, _ = env.step(np.zeros(8))
    assert term


@pytest.mark.parametrize("family,params,names", [
    ("ant_direction_rllab", {"direction": -1.0}, ("task_direction",)),
    ("ant_velocity_rllab", {"velocity": 0.7}, ("task_velocity",)),
    ("ant_goal_rllab", {"goal": (1.0, -2.0)}, ("task_goal_x", "task_goal_y"))])
def test_task_in_observation_appends_the_current_task(family, params, names):
    """The reference's oracle envs: the task's parameters after rllab's 125 values; a task
    switched at reset shows from that reset on; the rest of the observation is unchanged."""
    task = Task.make(family, **params)
    plain = AntRllabEnv(family, task=task, seed=3)
    env = AntRllabEnv(family, task=task, seed=3, task_in_observation=True)
    assert env.observation_space.shape == (125 + len(names),) and env.obs_names[125:] == names
    o0, _ = plain.reset(seed=1)
    o1, _ = env.reset(seed=1)
    np.testing.assert_array_equal(o1[:125], o0)
    want = np.ravel(list(params.values())).astype(float)
    np.testing.assert_array_equal(o1[125:], want)
    o2, *_ = env.step(np.full(8, 0.3))
    np.testing.assert_array_equal(o2[:125], plain.step(np.full(8, 0.3))[0])
    other = env.sample_tasks(1, np.random.default_rng(0))[0]
    o3, _ = env.reset(options={"task": other})
    np.testing.assert_array_equal(o3[125:], np.ravel(list(other.p.values())).astype(float))


# -- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize("value", [0.0, 2, 0.5, "forward", None])
def test_direction_outside_plus_minus_one(value):
    with pytest.raises(ValueError, match=r"direction must be -1 or \+1, got"):
        AntRllabEnv(task=Task.make("ant_direction_rllab", direction=value))


def test_bad_actions_and_families():
    env = AntRllabEnv(seed=0)
    with pytest.raises(RuntimeError, match="before reset"):
        env.step(np.zeros(8))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(7))
    with pytest.raises(ValueError, match="NaN or infinite"):
        env.step(np.full(8, np.nan))
    with pytest.raises(ValueError, match="allowed: ant_direction_rllab"):
        AntRllabEnv(family="ant_direction")


def test_task_in_observation_bad_input():
    with pytest.raises(ValueError, match="task_in_observation must be true or false, got 'yes'"):
        AntRllabEnv(task_in_observation="yes")
    env = AntRllabEnv("ant_velocity_rllab", seed=0, task_in_observation=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="has 2 parameter.*holds 1"):
        env.reset(options={"task": Task.make("ant_goal_rllab", goal=(1.0, 1.0))})
    assert env.reset(seed=0)[0].shape == (126,)   # the env still works, its task unchanged


def test_task_spec_conventions():
    t = parse_task_spec("ant_direction:direction=1,convention=rllab")
    assert t == Task.make("ant_direction_rllab", direction=1.0)
    assert parse_task_spec(format_task_spec(t)) == t
    assert parse_task_spec("ant_velocity_rllab:velocity=2,convention=project").family == \
        "ant_velocity"
    assert isinstance(make_env(t.family, task=t), AntRllabEnv)
    with pytest.raises(ValueError, match=r"unknown Ant convention 'mujoco131'; allowed: "
                                         r"project, rllab"):
        parse_task_spec("ant_direction:direction=1,convention=mujoco131")
    with pytest.raises(ValueError, match="has no Ant convention"):
        parse_task_spec("tensegrity_incline:incline=0,convention=rllab")
    with pytest.raises(ValueError, match="unknown Ant convention"):
        C.check_convention("torque")


def test_served_convention_check():
    C.check_served("ant_direction_rllab", "rllab")
    C.check_served("ant_direction", "")            # not checked
    C.check_served("tensegrity_incline", "rllab")   # not an Ant checkpoint
    with pytest.raises(ValueError, match=r"rllab Ant convention \(family ant_direction_rllab\) "
                                         r"but the sim runs the project Ant convention"):
        C.check_served("ant_direction_rllab", "project")
    assert C.sim_convention(["ant_goal_rllab", "point_goal"]) == "rllab"
    with pytest.raises(ValueError, match="both Ant conventions"):
        C.sim_convention(["ant_goal_rllab", "ant_goal"])
