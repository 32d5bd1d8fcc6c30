"""The arm A diagnosis of the plain AE's sign (``aedist_ros.experiments.study.why_ae``)."""
import json

import numpy as np

from aedist_ros.experiments.study import arm_a, why_ae


def _tr():
    s = np.array([[0.0, 0.0], [0.1, 0.1], [0.2, 0.15]])
    a = np.array([[0.7, 0.3], [0.4, 0.05], [-0.02, 0.01]])
    s2 = s + np.clip(a, -0.1, 0.1)
    return {"s": s, "a": a, "s_next": s2, "episode": np.zeros(3, dtype=np.int64),
            "step": np.arange(3), "reward": np.zeros(3)}


def test_tuple_stats_count_clipped_actions_and_saturated_displacements():
    st = why_ae.tuple_stats(_tr(), 0.1)
    assert st["n"] == 3
    assert st["frac_action_clipped"] == 3 / 6
    assert st["frac_displacement_saturated"] == 3 / 6
    assert st["frac_tuples_all_saturated"] == 1 / 3


def test_action_block_variants():
    tr = _tr()
    applied = why_ae._tuples(tr, "applied", 0.1)
    np.testing.assert_allclose(applied.a, np.clip(tr["a"], -0.1, 0.1))
    np.testing.assert_allclose(applied.a, applied.s_next)   # the point moves by it
    assert not why_ae._tuples(tr, "no_action", 0.1).a.any()
    np.testing.assert_allclose(why_ae._tuples(tr, "sampled", 0.1).a, tr["a"])


def test_diagnose_seed_smoke_on_a_random_policy():
    from aedist_ros.learn.policy import GaussianMLPPolicy
    cfg = arm_a.train_config("point_goal", arm_a.SIZES["smoke"]["train_overrides"], 0)
    pol = GaussianMLPPolicy(2, 2, hidden=(8,), init_std=1.0)
    train = {"config": cfg.to_dict(), "policy": arm_a.policy_to_json(pol)}
    targets = arm_a.make_targets(1, 1)
    out = why_ae.diagnose_seed(0, train, targets, [0, 1], size="smoke")
    assert set(out["variants"]) == {v[0] for v in why_ae.VARIANTS}
    for v in out["variants"].values():
        for row in v["targets"].values():
            if row["value"] is not None:
                assert abs(sum(row["blocks"].values()) - 1) < 1e-9
    corr = why_ae.correlations([out], [0, 1], np.array([0.0, 3.0]), np.array([0.5, 0.1]))
    assert "saturated_fraction" in corr and "ae" in corr
    summ = why_ae.summary([out], [0, 1], np.array([0.0, 3.0]))
    assert abs(sum(summ["variants"]["ae"]["target_block_shares"].values()) - 1) < 1e-9


def test_bad_input_exits_2(tmp_path, capsys):
    assert why_ae.main(["--work", str(tmp_path), "--out", str(tmp_path / "o.json"),
                        "--targets", "0,100"]) == 2
    assert "0..99" in capsys.readouterr().err
    foreign = tmp_path / "f.json"
    foreign.write_text(json.dumps({"format": "something else"}))
    assert why_ae.main(["--work", str(tmp_path), "--out", str(foreign), "--targets", "0"]) == 2
    assert json.loads(foreign.read_text()) == {"format": "something else"}


def test_rounded_keeps_structure_and_maps_nonfinite_to_none():
    doc = why_ae._rounded({"a": [0.123456789, float("nan")], "b": {"c": 12345.678}, "d": 3})
    assert doc == {"a": [0.1235, None], "b": {"c": 12350.0}, "d": 3}
