"""The scripted open-loop rolling gait and the ``tensegrity_demo`` CLI."""
import json

import numpy as np
import pytest

from aedist_ros.sim import gait
from aedist_ros.sim.tensegrity import TensegrityEnv


def test_symmetry_group_of_the_six_bar():
    syms = gait.symmetries()
    assert len(syms) == 24  # the pyritohedral group T_h acting on the 12 ends
    cables = set(gait.canonical_cables())
    for s in syms:
        assert sorted(s.values()) == sorted(s)  # a permutation of the ends
        assert {frozenset(s[e] for e in c) for c in cables} == cables


def test_phase_maps_reproduce_the_primary_cable_sequence():
    maps = gait.phase_maps()
    c0 = gait.PRIMARY_CABLES[0]
    for sigma, ck in zip(maps, gait.PRIMARY_CABLES):
        assert frozenset(sigma[e] for e in c0) == frozenset(ck)
    env = TensegrityEnv()
    index = [frozenset(n.split("_")) for n in env.layout.cables]
    plain = gait.phase_patterns(env.layout.cables, gait.PHASE0_PRIMARY)
    tuned = gait.phase_patterns(env.layout.cables)
    assert plain.shape == tuned.shape == (6, 24)
    for k, ck in enumerate(gait.PRIMARY_CABLES):
        i = index.index(frozenset(ck))
        assert plain[k, i] == -1.0 and np.count_nonzero(plain[k]) == 1
        assert tuned[k, i] == gait.PHASE0[("x0m", "z0m")] < 0  # primary reeled in
    # every phase pattern is a relabelling of phase 0
    for k in range(6):
        assert sorted(tuned[k]) == sorted(tuned[0])


def test_open_loop_gait_is_periodic():
    env = TensegrityEnv()
    g = gait.OpenLoopGait(env.layout.cables, env.dt)
    n = g.period_steps
    assert n == round((g.contract_s + g.release_s) / env.dt)
    np.testing.assert_array_equal(g.action(0), g.patterns[0])
    np.testing.assert_array_equal(g.action(n - 1), np.zeros(24))
    np.testing.assert_array_equal(g.action(n), g.patterns[1])
    np.testing.assert_array_equal(g.action(6 * n), g.patterns[0])
    with pytest.raises(ValueError, match="contract_s"):
        gait.OpenLoopGait(env.layout.cables, env.dt, contract_s=0.0)


@pytest.mark.parametrize("seed, name", [(0, "tuned"), (1, "tuned"), (0, "primary")])
def test_gait_rolls_a_bar_length_in_ten_seconds_on_flat_ground(seed, name):
    r = gait.gait_speed(0.0, 10.0, seed, gait=name)
    assert r["seconds"] == pytest.approx(10.0) and r["gait"] == name
    assert r["distance_m"] >= r["bar_length_m"] == pytest.approx(1.5)
    assert r["bar_lengths_per_s"] == pytest.approx(r["distance_m"] / 10.0 / 1.5)


def test_tuned_gait_climbs_ten_degrees():
    r = gait.gait_speed(10.0, 10.0, seed=2)
    assert r["distance_m"] >= r["bar_length_m"]


def test_without_actions_the_robot_stays():
    env = TensegrityEnv(seed=0)
    env.reset(seed=0)
    x0 = env.com_forward()
    for _ in range(200):
        env.step(np.zeros(24))
    assert abs(env.com_forward() - x0) < 0.1


def test_demo_cli_prints_table_and_json(capsys):
    assert gait.main(["--seconds", "2", "--inclines", "0", "10"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert "bar lengths/s" in out[0]
    assert len(out) == 4
    data = json.loads(out[-1])
    assert [r["incline_deg"] for r in data["results"]] == [0.0, 10.0]
    assert all(r["seconds"] == pytest.approx(2.0) for r in data["results"])


def test_demo_cli_rejects_bad_input(capsys):
    with pytest.raises(SystemExit) as exc:
        gait.main(["--seconds", "-1"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        gait.main(["--inclines", "45"])
    assert "incline must be in [-30, 30]" in capsys.readouterr().err
    with pytest.raises(ValueError, match="seconds"):
        gait.gait_speed(0.0, 0.0)
    with pytest.raises(ValueError, match="unknown gait"):
        gait.gait_speed(0.0, 1.0, gait="moonwalk")
