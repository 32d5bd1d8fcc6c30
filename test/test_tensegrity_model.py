"""The 6-bar tensegrity MJCF: structure, tension-only cables, stability on every incline."""
import itertools
import math

import mujoco
from mujoco import rollout
import numpy as np
import pytest

from aedist_ros.sim import gait
from aedist_ros.sim.physics import MJCFError, Physics
from aedist_ros.sim.tensegrity import (BARS, DEFAULT_MODEL_PATH, ENDS, TensegrityEnv,
                                       TensegrityLayout, gravity_vector, load_physics,
                                       make_task)

#: Tested tolerance on end-cap penetration into the ground (m).
SINK_TOLERANCE = 0.02


@pytest.fixture(scope="module")
def physics():
    return load_physics()


def test_model_compiles_with_the_robot(physics):
    m = physics.model
    assert DEFAULT_MODEL_PATH.is_file()
    assert m.nu == 24 and m.ntendon == 24 and m.njnt == 6 and m.nbody == 7
    assert all(int(t) == int(mujoco.mjtJoint.mjJNT_FREE) for t in m.jnt_type)
    assert m.opt.timestep == pytest.approx(0.00125)
    assert m.opt.cone == int(mujoco.mjtCone.mjCONE_ELLIPTIC)  # isotropic: heading-invariant
    assert m.opt.density == pytest.approx(1.2)  # air drag
    lay = TensegrityLayout(physics)
    assert lay.bar_length == pytest.approx(1.5)
    assert lay.cap_radius == pytest.approx(0.05)
    assert float(m.body_mass.sum()) == pytest.approx(21.0)  # 6 struts x 3.5 kg
    for b in BARS:
        assert m.body_mass[physics.id("body", f"bar_{b}")] == pytest.approx(3.5)


def test_cables_join_each_end_to_four_nearest_ends_of_other_pairs(physics):
    cables = [tuple(n[len("cable_"):].split("_")) for n in physics.names("actuator")]
    assert {frozenset(c) for c in cables} == set(gait.canonical_cables())
    degree = {e: 0 for e in ENDS}
    for a, b in cables:
        assert a[0] != b[0], "no cable joins two parallel struts"
        degree[a] += 1
        degree[b] += 1
    assert set(degree.values()) == {4}
    # every actuator drives the tendon of the same name
    for i, name in enumerate(physics.names("actuator")):
        assert physics.names("tendon")[physics.model.actuator_trnid[i, 0]] == name


def test_actuators_are_tension_only_rest_length_controls(physics):
    m = physics.model
    assert m.actuator_forcelimited.all() and m.actuator_ctrllimited.all()
    assert (m.actuator_forcerange[:, 1] == 0).all() and (m.actuator_forcerange[:, 0] < 0).all()
    k = m.actuator_gainprm[:, 0]
    assert (k > 0).all()
    np.testing.assert_allclose(m.actuator_biasprm[:, 1], -k)  # F = k u - k L - c dL/dt
    assert (m.actuator_biasprm[:, 2] < 0).all()
    lo, hi = m.actuator_ctrlrange.T
    assert (0 < lo).all() and (lo < hi).all()


def test_cable_force_never_pushes(physics):
    """Slack cables (rest length above length) pull nothing; random actions never push."""
    m, d = physics.model, physics.data
    mujoco.mj_resetData(m, d)
    d.ctrl[:] = m.actuator_ctrlrange[:, 1]  # every cable paid out: slack
    mujoco.mj_forward(m, d)
    assert (d.ten_length < d.ctrl).all()
    np.testing.assert_array_equal(d.actuator_force, 0.0)
    rng = np.random.default_rng(0)
    lo, hi = m.actuator_ctrlrange.T
    worst_push, worst_pull = -np.inf, 0.0
    for _ in range(200):
        d.ctrl[:] = rng.uniform(lo, hi)
        for _ in range(10):
            mujoco.mj_step(m, d)
            worst_push = max(worst_push, float(d.actuator_force.max()))
            worst_pull = min(worst_pull, float(d.actuator_force.min()))
    assert worst_push <= 0.0
    assert worst_pull >= m.actuator_forcerange[0, 0] - 1e-9
    assert worst_pull < -1.0  # cables do pull


def test_only_end_caps_touch_the_floor(physics):
    m = physics.model
    assert (m.geom_contype == 0).all() and (m.geom_conaffinity == 0).all()
    assert m.npair == 12
    floor = physics.id("geom", "floor")
    caps = {physics.id("geom", f"cap_{e}") for e in ENDS}
    pairs = {frozenset((int(a), int(b))) for a, b in zip(m.pair_geom1, m.pair_geom2)}
    assert pairs == {frozenset((c, floor)) for c in caps}


def test_sensors(physics):
    m = physics.model
    mujoco.mj_resetData(m, physics.data)
    mujoco.mj_forward(m, physics.data)
    lay = TensegrityLayout(physics)
    d = physics.data
    np.testing.assert_allclose(d.sensordata[lay.len_idx], d.ten_length)
    for i, e in enumerate(ENDS):
        np.testing.assert_allclose(d.sensordata[lay.pos_idx].reshape(12, 3)[i],
                                   physics.site_xpos(f"end_{e}"))


def test_robot_rests_on_its_closed_triangle():
    env = TensegrityEnv(seed=0)
    env.reset(seed=0)
    for _ in range(20):  # 1 s of neutral actions
        env.step(np.zeros(24))
    z = env.end_positions()[:, 2]
    low = {ENDS[i] for i in np.argsort(z)[:3]}
    assert low == {"x0m", "y0m", "z0m"}
    assert z[np.argsort(z)[:3]].max() < 0.051
    assert np.linalg.norm(env.com()[:2]) < 0.05
    env.close()


@pytest.mark.parametrize("incline", [-30.0, 0.0, 15.0, 30.0])
def test_sixty_seconds_of_random_actions_stay_sound(incline):
    """No NaN, no divergence, no end cap sinking more than 2 cm, 60 s of simulated time."""
    env = TensegrityEnv(task=make_task(incline), seed=1, horizon=10 ** 9)
    env.reset(seed=1)
    m, d = env.physics.model, env.physics.data
    np.testing.assert_allclose(m.opt.gravity, gravity_vector(incline, 0.0))
    z_idx = env.layout.pos_idx.reshape(12, 3)[:, 2]
    r = env.layout.cap_radius
    lo, hi = m.actuator_ctrlrange.T
    rng = np.random.default_rng(int(incline) + 100)
    n_ctrl = int(round(60.0 / env.dt))
    # zero-order hold of one random rest-length command per control step, every substep
    # checked (MuJoCo's rollout runs the substeps in C and records the sensors of each)
    ctrl = np.repeat(rng.uniform(lo, hi, size=(n_ctrl, m.nu)), env.frame_skip, axis=0)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    states, sensors = rollout.rollout(m, d, state0, ctrl[None])
    zmin = float(sensors[0][:, z_idx].min())
    mujoco.mj_setState(m, d, states[0, -1], spec)
    assert d.time == pytest.approx(60.0, abs=1e-6)
    assert np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()
    assert sum(d.warning[i].number for i in range(len(d.warning))) == 0
    assert r - zmin < SINK_TOLERANCE, f"end cap sank {100 * (r - zmin):.2f} cm"
    env.close()


def test_missing_and_malformed_mjcf(tmp_path):
    with pytest.raises(FileNotFoundError, match="not found"):
        Physics.from_xml_path(tmp_path / "nope.xml")
    with pytest.raises(FileNotFoundError):
        TensegrityEnv(model_path=tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><geom type='sphere'></worldbody>")
    with pytest.raises(MJCFError, match="malformed"):
        Physics.from_xml_path(bad)
    with pytest.raises(MJCFError):
        TensegrityEnv(model_path=bad)
    other = tmp_path / "other.xml"
    other.write_text("<mujoco><worldbody><geom type='plane' size='1 1 1'/></worldbody></mujoco>")
    with pytest.raises(MJCFError, match="24 actuators"):
        TensegrityEnv(model_path=other)


def test_model_lacking_a_sensor_is_rejected(tmp_path):
    xml = DEFAULT_MODEL_PATH.read_text().replace('<framepos name="pos_x0m"',
                                                 '<framepos name="renamed"')
    path = tmp_path / "t.xml"
    path.write_text(xml)
    with pytest.raises(MJCFError, match="pos_x0m"):
        TensegrityEnv(model_path=path)


def test_gravity_vector_makes_the_slope():
    g = gravity_vector(10.0, 90.0)
    assert np.linalg.norm(g) == pytest.approx(9.81)
    # uphill along +y: gravity pulls towards -y with g sin(10 deg)
    assert g[1] == pytest.approx(-9.81 * math.sin(math.radians(10)))
    assert abs(g[0]) < 1e-12
    assert g[2] == pytest.approx(-9.81 * math.cos(math.radians(10)))
    for inc, head in itertools.product((-30, 0, 30), (-180, 45)):
        g = gravity_vector(inc, head)
        assert np.linalg.norm(g) == pytest.approx(9.81)
