"""AntEnv bad input: actions, constructor arguments, MJCF files; and the model file itself."""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from aedist_ros.sim import ant as A
from aedist_ros.sim.ant import AntEnv
from aedist_ros.sim.physics import MJCFError, Physics

ROOT = Path(__file__).resolve().parents[1]
XML = ROOT / "mjcf" / "ant.xml"


@pytest.fixture()
def env():
    e = AntEnv(seed=0)
    e.reset(seed=0)
    return e


@pytest.mark.parametrize("shape", [(7,), (9,), (1, 8), (8, 1), ()])
def test_wrong_action_shape(env, shape):
    with pytest.raises(ValueError, match=r"action must have shape \(8,\), got"):
        env.step(np.zeros(shape))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action(env, bad):
    a = np.zeros(8)
    a[3] = bad
    with pytest.raises(ValueError, match="1 NaN or infinite entries; all entries must be finite"):
        env.step(a)
    # the rejected step changed nothing: the env still steps normally
    obs, r, *_ = env.step(np.zeros(8))
    assert np.isfinite(obs).all() and math.isfinite(r)


def test_overflowing_action(env):
    with pytest.raises(ValueError, match="overflows"):
        env.step(np.full(8, 1e200))


def test_action_types_accepted(env):
    for a in ([0.1] * 8, np.zeros(8, dtype=np.float32), np.zeros(16)[::2], (0,) * 8):
        obs, r, term, trunc, info = env.step(a)
        assert obs.shape == (29,)
    with pytest.raises(ValueError):
        env.step(["a"] * 8)
    # a strided view and a float32 copy act exactly like the contiguous float64 action
    base = np.random.default_rng(0).uniform(-1, 1, size=16)
    outs = []
    for a in (base[::2], np.ascontiguousarray(base[::2]), list(base[::2])):
        e = AntEnv(seed=0)
        e.reset(seed=1)
        outs.append(e.step(a))
    for o in outs[1:]:
        np.testing.assert_array_equal(o[0], outs[0][0])
        assert o[1] == outs[0][1]


def test_actions_clamped_by_motors(env):
    """The physics sees at most the ctrlrange; the cost sees the action as given."""
    _, _, _, _, info = env.step(np.full(8, 5.0))
    np.testing.assert_array_equal(env.physics.data.ctrl, 5.0)  # stored as given ...
    assert info["reward_ctrl_cost"] == pytest.approx(-0.5e-2 * 8 * 25)
    e1, e2 = AntEnv(seed=0), AntEnv(seed=0)
    e1.reset(seed=3)
    e2.reset(seed=3)
    o1 = e1.step(np.full(8, 5.0))[0]
    o2 = e2.step(np.full(8, 1.0))[0]
    np.testing.assert_array_equal(o1, o2)  # ... but applied clamped to [-1, 1]


def test_step_before_reset():
    with pytest.raises(RuntimeError, match="before reset"):
        AntEnv().step(np.zeros(8))


@pytest.mark.parametrize("kwargs,match", [
    ({"horizon": 0}, "horizon must be a positive integer"),
    ({"horizon": 2.5}, "horizon must be a positive integer"),
    ({"frame_skip": 0}, "frame_skip must be a positive integer"),
    ({"frame_skip": True}, "frame_skip must be a positive integer"),
    ({"action_scale": 0.0}, "action_scale must be a positive finite number"),
    ({"action_scale": float("inf")}, "action_scale must be a positive finite number"),
    ({"action_scale": "150"}, r"action_scale must be a positive finite number.*got '150'"),
    ({"ctrl_cost_weight": -1.0}, r"ctrl_cost_weight must be a finite number >= 0"),
    ({"contact_cost_weight": float("nan")}, r"contact_cost_weight must be a finite number"),
    ({"contact_cost_weight": "x"}, r"contact_cost_weight must be a finite number"),
    ({"render_mode": "human"}, r"render_mode must be None or one of \['rgb_array'\]"),
    ({"seed": -1}, "seed must be a non-negative integer or None"),
    ({"seed": 1.5}, "seed must be a non-negative integer or None"),
])
def test_bad_constructor_args(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AntEnv(**kwargs)


def test_bad_reset_option(env):
    with pytest.raises(ValueError, match=r"unknown reset options \['speed'\]; allowed"):
        env.reset(options={"speed": 1})


def test_missing_mjcf(tmp_path):
    with pytest.raises(FileNotFoundError, match="MJCF file not found"):
        AntEnv(model_path=tmp_path / "missing.xml")
    with pytest.raises(FileNotFoundError):
        Physics.from_xml_path(tmp_path / "missing.xml")


def test_malformed_mjcf(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='torso'></worldbody></mujoco>")
    with pytest.raises(MJCFError, match="malformed MJCF file"):
        AntEnv(model_path=bad)
    with pytest.raises(ValueError):  # MJCFError is a ValueError
        Physics.from_xml_path(bad)


def test_mjcf_without_ant_parts(tmp_path):
    other = tmp_path / "box.xml"
    other.write_text("<mujoco><worldbody><body name='torso'><freejoint name='root'/>"
                     "<geom type='box' size='.1 .1 .1'/></body></worldbody></mujoco>")
    with pytest.raises(MJCFError, match="lacks a required element.*hip_fl"):
        AntEnv(model_path=other)


def test_frame_skip_changes_dt():
    env = AntEnv(frame_skip=2, seed=0)
    assert env.dt == pytest.approx(0.02) and env.metadata["render_fps"] == 50
    env.reset(seed=0)
    t0 = env.physics.time
    env.step(np.zeros(8))
    assert env.physics.time - t0 == pytest.approx(0.02)


def test_model_file_opens_on_its_own():
    """mjcf/ant.xml compiles on its own (as MuJoCo's viewer loads it), set up as documented."""
    m = mujoco.MjModel.from_xml_path(str(XML))
    assert m.opt.timestep == pytest.approx(0.01)
    assert m.nu == 8 and m.nq == 15 and m.nv == 14
    ph = Physics(m)
    assert ph.names("actuator") == list(A.JOINTS)
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 150.0)
    np.testing.assert_array_equal(m.actuator_ctrlrange, [[-1.0, 1.0]] * 8)
    for j in A.JOINTS:
        jid = ph.id("joint", j)
        assert m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_HINGE and m.jnt_limited[jid]
        lo, hi = np.degrees(m.jnt_range[jid])
        assert (lo, hi) == pytest.approx((-30, 30) if j.startswith("hip") else (-20, 20))
    assert m.geom_size[ph.id("geom", "torso_geom"), 0] == pytest.approx(0.25)
    # the initial pose (all joints at 0) is inside every joint range
    assert np.all(m.jnt_range[1:, 0] <= 0) and np.all(m.jnt_range[1:, 1] >= 0)
