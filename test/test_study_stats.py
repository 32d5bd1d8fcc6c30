"""The study's statistics against scipy and hand-computed cases (aedist_ros.experiments.study)."""
import numpy as np
import pytest
from scipy import stats as sst

from aedist_ros.experiments.study import stats as st


def _data(n=40, rho=-0.6, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(n)
    y = rho * x + np.sqrt(1 - rho ** 2) * rng.standard_normal(n)
    return x, y


def test_spearman_matches_scipy_with_ties():
    rng = np.random.default_rng(1)
    x = rng.integers(0, 5, 30).astype(float)
    y = rng.integers(0, 4, 30).astype(float) + 0.1 * x
    assert st.spearman(x, y) == pytest.approx(sst.spearmanr(x, y).statistic, abs=1e-12)
    assert np.isnan(st.spearman(np.ones(5), np.arange(5)))


def test_spearman_rejects_bad_input():
    with pytest.raises(ValueError, match="same length"):
        st.spearman([1, 2, 3], [1, 2])
    with pytest.raises(ValueError, match="non-finite"):
        st.spearman([1, 2, np.nan], [1, 2, 3])


def test_bootstrap_is_deterministic_and_covers_rho():
    x, y = _data()
    a = st.bootstrap_rho(x, y, 2000, seed=3)
    b = st.bootstrap_rho(x, y, 2000, seed=3)
    assert a == b
    lo, hi = a["ci"]["0.95"]
    lo90, hi90 = a["ci"]["0.90"]
    assert lo < a["rho"] < hi and lo <= lo90 < hi90 <= hi
    assert a["half_width"]["0.95"] == pytest.approx((hi - lo) / 2)


def test_permutation_p_agrees_with_scipy_permutation_test():
    x, y = _data(n=25, rho=-0.4, seed=4)
    p = st.permutation_p(x, y, 5000, seed=0)
    ref = sst.permutation_test((x, y), lambda a, b: sst.spearmanr(a, b).statistic,
                               permutation_type="pairings", n_resamples=5000,
                               random_state=0).pvalue
    assert p == pytest.approx(ref, abs=0.02)
    # exact case: n = 4, perfect ordering; 2 of 24 permutations are as extreme
    x4 = np.arange(4.0)
    assert st.permutation_p(x4, x4, 20000, seed=0) == pytest.approx(2 / 24, abs=0.01)


def test_holm_hand_computed():
    # p sorted 0.01, 0.02, 0.04 -> 3*0.01, max(0.03, 2*0.02), max(0.04, 0.04)
    assert st.holm([0.04, 0.01, 0.02]) == pytest.approx([0.04, 0.03, 0.04])
    assert st.holm([0.5, 0.01]) == pytest.approx([0.5, 0.02])
    out = st.holm([0.01, float("nan"), 0.3])
    assert out[0] == pytest.approx(0.02) and np.isnan(out[1]) and out[2] == pytest.approx(0.3)
    assert st.holm([0.2, 0.3]) == pytest.approx([0.4, 0.4])
    assert st.holm([0.9, 0.6]) == pytest.approx([1.0, 1.0])


def test_tost():
    assert st.tost([-0.2, 0.25])
    assert not st.tost([-0.35, 0.1])
    assert not st.tost([0.1, 0.31])
    assert not st.tost([float("nan"), 0.1])


def test_partial_spearman_matches_residual_definition():
    rng = np.random.default_rng(5)
    z = rng.standard_normal(50)
    x = z + 0.5 * rng.standard_normal(50)
    y = z + 0.5 * rng.standard_normal(50)
    res = st.partial_spearman(x, y, z, 2000, seed=1)
    rx, ry, rz = (sst.rankdata(v) for v in (x, y, z))
    fit = np.column_stack([np.ones(50), rz])
    ex = rx - fit @ np.linalg.lstsq(fit, rx, rcond=None)[0]
    ey = ry - fit @ np.linalg.lstsq(fit, ry, rcond=None)[0]
    assert res["rho"] == pytest.approx(np.corrcoef(ex, ey)[0, 1], abs=1e-10)
    # x and y only share z: raw rho large, partial rho small and not significant
    assert st.spearman(x, y) > 0.5 and abs(res["rho"]) < 0.3 and res["p"] > 0.05
    assert st.partial_spearman(x, y, z, 2000, seed=1) == res


def test_incremental_r2_matches_two_regressions():
    rng = np.random.default_rng(6)
    b1, b2 = rng.standard_normal(60), rng.standard_normal(60)
    x = rng.standard_normal(60)
    y = b1 + x + 0.3 * rng.standard_normal(60)
    res = st.incremental_r2(x, y, [b1, b2], 2000, seed=0)
    ry = sst.rankdata(y)

    def r2(cols):
        a = np.column_stack([np.ones(60)] + [sst.rankdata(c) for c in cols])
        e = ry - a @ np.linalg.lstsq(a, ry, rcond=None)[0]
        return 1 - e @ e / ((ry - ry.mean()) ** 2).sum()
    assert res["r2_baselines"] == pytest.approx(r2([b1, b2]), abs=1e-10)
    assert res["delta_r2"] == pytest.approx(r2([b1, b2, x]) - r2([b1, b2]), abs=1e-10)
    assert res["p"] < 0.01


def test_mantel_permutes_labels_and_detects_structure():
    rng = np.random.default_rng(7)
    inc = np.linspace(-30, 30, 9)
    a = np.abs(inc[:, None] - inc[None, :]) + rng.standard_normal((9, 9))
    b = np.abs(inc[:, None] - inc[None, :])
    res = st.mantel(a, b, 2000, seed=0)
    assert res["n_cells"] == 72 and res["rho"] > 0.8 and res["p"] < 0.01
    noise = rng.standard_normal((9, 9))
    assert st.mantel(noise, b, 2000, seed=0)["p"] > 0.05
    # the null keeps rows and columns together: a matrix symmetric under relabelling gives
    # the same statistic for every permutation
    const = np.ones((5, 5)) + np.eye(5)
    with pytest.raises(ValueError, match="square"):
        st.mantel(np.ones((3, 4)), np.ones((3, 4)))
    assert np.isnan(st.mantel(const, b[:5, :5], 100)["rho"])


def test_bootstrap_labels_resamples_labels_not_pairs():
    rng = np.random.default_rng(8)
    inc = np.linspace(-30, 30, 9)
    b = np.abs(inc[:, None] - inc[None, :])
    a = b + 5 * rng.standard_normal((9, 9))
    res = st.bootstrap_labels(a, b, 500, seed=0)
    lo, hi = res["ci"]["0.95"]
    assert lo < res["rho"] < hi and res["n"] == 9
    assert st.bootstrap_labels(a, b, 500, seed=0) == res


def test_decide_rule():
    ci_wide = [-0.6, 0.1]
    assert st.decide(-0.5, 0.001, -0.4, 0.01, ci_wide) == st.PREDICTS
    assert st.decide(-0.5, 0.001, -0.1, 0.4, ci_wide) == st.ADDS_NOTHING
    assert st.decide(-0.5, 0.001, 0.3, 0.01, ci_wide) == st.ADDS_NOTHING
    assert st.decide(0.5, 0.001, 0.4, 0.01, ci_wide) == st.WRONG_SIGN
    assert st.decide(0.05, 0.6, 0.0, 0.9, [-0.2, 0.25]) == st.NO_USEFUL
    assert st.decide(-0.2, 0.08, 0.0, 0.9, [-0.4, 0.0]) == st.INCONCLUSIVE
    assert st.decide(float("nan"), float("nan"), None, None, [float("nan")] * 2) \
        == st.INCONCLUSIVE


def test_decide_arm_applies_holm_and_marks_missing():
    x, y = _data(n=40, rho=-0.7, seed=9)
    rng = np.random.default_rng(10)
    base = {"distance": rng.standard_normal(40), "zero_shot": rng.standard_normal(40)}
    good = st.evaluate_predictor(x, y, base, n_boot=500, n_perm=500, seed=0)
    noise = st.evaluate_predictor(rng.standard_normal(40), y, base, n_boot=500, n_perm=500)
    dec = st.decide_arm({"ae": good, "vae": noise, "rbm": None})
    assert dec["ae"]["verdict"] == st.PREDICTS
    assert dec["ae"]["p_holm"] == pytest.approx(min(1.0, 2 * good["p"]))
    assert dec["rbm"] == {"p_holm": None, "verdict": st.INCONCLUSIVE, "missing": True}
    assert dec["vae"]["verdict"] in (st.INCONCLUSIVE, st.NO_USEFUL)
    assert good["better_baseline"] in base
    assert set(good["partial"]) == set(base) and "incremental_r2" in good
