"""Tests for aedist_ros.learn.transfer against hand-computed learning curves.

Every expected number below is worked out by hand in the comment next to it.
"""
import json
import math

import numpy as np
import pytest

from aedist_ros.learn.transfer import (
    DEFAULT_END_FRACTION,
    LearningCurve,
    PairComparison,
    TransferRatioUndefinedError,
    TransferReport,
    asymptotic_performance,
    common_x_range,
    compare,
    compare_pair,
    default_k_end,
    final_performance,
    initial_performance,
    jumpstart,
    time_to_threshold,
    time_to_threshold_reduction,
    total_reward,
    total_reward_difference,
    transfer_loss,
    transfer_ratio,
)

X5 = [0, 1, 2, 3, 4]


def lin_fast():
    # y = 2x on x = 0..4
    return LearningCurve(X5, [0, 2, 4, 6, 8], label="fast")


def lin_slow():
    # y = x on x = 0..4
    return LearningCurve(X5, [0, 1, 2, 3, 4], label="slow")


def neg_with():
    return LearningCurve([0, 1, 2], [-10, 0, 10], label="with")


def neg_without():
    return LearningCurve([0, 1, 2], [-20, -10, 0], label="without")


# --------------------------------------------------------------------------- LearningCurve


def test_curve_converts_to_readonly_float_arrays():
    c = LearningCurve([0, 1, 2], [1, 2, 3], std=[0, 0.5, 1], label="c")
    assert c.x.dtype == np.float64 and c.y.dtype == np.float64 and c.std.dtype == np.float64
    assert len(c) == 3 and c.span == (0.0, 2.0)
    with pytest.raises(ValueError):
        c.y[0] = 5.0
    # a copy is taken: changing the source does not change the curve
    src = np.array([1.0, 2.0, 3.0])
    d = LearningCurve([0, 1, 2], src)
    src[0] = 99.0
    assert d.y[0] == 1.0


def test_curve_dict_round_trip_and_interp():
    c = LearningCurve([0, 2, 4], [0, 4, 8], std=[1, 1, 1], label="a")
    d = LearningCurve.from_dict(json.loads(json.dumps(c.to_dict())))
    assert np.array_equal(d.x, c.x) and np.array_equal(d.y, c.y)
    assert np.array_equal(d.std, c.std) and d.label == "a"
    assert c.interp([1, 3]).tolist() == [2.0, 6.0]
    with pytest.raises(ValueError, match="outside its x span"):
        c.interp(5)


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(x=[0, 1, 2], y=[0, 1]), ValueError, "same length"),
    (dict(x=[0], y=[1]), ValueError, "at least 2 points"),
    (dict(x=[], y=[]), ValueError, "at least 2 points"),
    (dict(x=[0, 1, 1], y=[0, 1, 2]), ValueError, "strictly increasing"),
    (dict(x=[0, 2, 1], y=[0, 1, 2]), ValueError, r"x\[1\] = 2 is followed by x\[2\] = 1"),
    (dict(x=[0, np.nan, 2], y=[0, 1, 2]), ValueError, r"finite.*x\[1\]"),
    (dict(x=[0, 1, 2], y=[0, np.inf, 2]), ValueError, r"finite.*y\[1\]"),
    (dict(x=[[0, 1], [2, 3]], y=[[0, 1], [2, 3]]), ValueError, "1-D"),
    (dict(x=5.0, y=1.0), ValueError, "1-D"),
    (dict(x="012", y=[0, 1, 2]), TypeError, "string"),
    (dict(x=[0, 1, 2], y=[0, None, 2]), TypeError, "non-numeric"),
    (dict(x=[0, 1, 2], y=[0, [1, 2], 3]), ValueError, "ragged"),
    (dict(x=[0, 1, 2], y=np.array([0, 1.5, True], dtype=object)), TypeError, "non-numeric"),
    (dict(x=[0, 1, 2], y=["a", "b", "c"]), TypeError, "real numbers"),
    (dict(x=[0, 1], y=[True, False]), TypeError, "booleans"),
    (dict(x=[0, 1], y=[1j, 2j]), TypeError, "real numbers"),
    (dict(x=[0, 1, 2], y=[0, 1, 2], std=[1, 1]), ValueError, "std must have the same length"),
    (dict(x=[0, 1, 2], y=[0, 1, 2], std=[1, -1, 1]), ValueError, "std must be >= 0"),
    (dict(x=[0, 1, 2], y=[0, 1, 2], std=[1, np.nan, 1]), ValueError, "finite"),
    (dict(x=[0, 1], y=[0, 1], label=3), TypeError, "label"),
])
def test_curve_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        LearningCurve(**kwargs)


def test_curve_from_dict_bad_input():
    with pytest.raises(ValueError, match="needs keys x and y"):
        LearningCurve.from_dict({"x": [0, 1]})
    with pytest.raises(ValueError, match="needs keys x and y"):
        LearningCurve.from_dict({"x": [0, 1], "y": [0, 1], "colour": "red"})
    with pytest.raises(TypeError):
        LearningCurve.from_dict([[0, 1], [0, 1]])


# --------------------------------------------------------------------------- jumpstart etc.


def test_jumpstart_default_and_k():
    assert jumpstart(lin_fast(), lin_slow()) == 0.0          # 0 - 0
    assert jumpstart(lin_fast(), lin_slow(), k=2) == 0.5     # mean(0,2) - mean(0,1) = 1 - 0.5
    assert jumpstart(neg_with(), neg_without()) == 10.0      # -10 - (-20)
    assert initial_performance(lin_fast(), 3) == 2.0         # mean(0, 2, 4)


def test_default_k_end():
    assert DEFAULT_END_FRACTION == 0.1
    for n, k in [(1, 1), (2, 1), (10, 1), (11, 2), (20, 2), (21, 3), (30, 3), (100, 10)]:
        assert default_k_end(n) == k, n
    with pytest.raises(ValueError):
        default_k_end(0)
    with pytest.raises(ValueError):
        default_k_end(True)


def test_asymptotic_performance():
    assert asymptotic_performance(lin_fast(), lin_slow()) == 4.0       # 5 points -> k=1: 8-4
    assert asymptotic_performance(lin_fast(), lin_slow(), k=2) == 3.5  # 7 - 3.5
    assert asymptotic_performance(neg_with(), neg_without()) == 10.0   # 10 - 0
    # 20 points: default k = 2 -> mean of the last two values 18, 19
    c = LearningCurve(np.arange(20), np.arange(20))
    assert final_performance(c) == 18.5


@pytest.mark.parametrize("k, exc", [(0, ValueError), (6, ValueError), (-1, ValueError),
                                    (1.0, TypeError), (True, TypeError), ("1", TypeError)])
def test_bad_k(k, exc):
    with pytest.raises(exc, match="k"):
        jumpstart(lin_fast(), lin_slow(), k=k)
    with pytest.raises(exc, match="k"):
        asymptotic_performance(lin_fast(), lin_slow(), k=k)


def test_not_a_curve():
    with pytest.raises(TypeError, match="LearningCurve"):
        jumpstart([0, 1], lin_slow())
    with pytest.raises(TypeError, match="LearningCurve"):
        total_reward({"x": [0, 1], "y": [0, 1]})
    with pytest.raises(TypeError, match="LearningCurve"):
        time_to_threshold(np.arange(3), 1.0)
    with pytest.raises(TypeError, match="LearningCurve"):
        compare(lin_fast(), None)


# --------------------------------------------------------------------------- areas


def test_total_reward_same_grid():
    assert total_reward(lin_fast()) == 16.0                 # integral of 2x on [0, 4]
    assert total_reward(lin_slow()) == 8.0
    assert total_reward_difference(lin_fast(), lin_slow()) == 8.0
    assert total_reward(lin_fast(), (1, 3)) == 8.0          # 3^2 - 1^2
    assert total_reward(lin_fast(), (0.5, 1.5)) == pytest.approx(2.0)  # 1.5^2 - 0.5^2
    assert total_reward(neg_with()) == 0.0                  # -5 + 5
    assert total_reward(neg_without()) == -20.0             # -15 + -5


def unequal_pair():
    # with: y = 2x sampled at 0, 2, 4. without: piecewise 1,1,3,3 at x = 1, 2, 3, 5.
    return (LearningCurve([0, 2, 4], [0, 4, 8], label="w"),
            LearningCurve([1, 2, 3, 5], [1, 1, 3, 3], label="wo"))


def test_total_reward_unequal_grids():
    w, wo = unequal_pair()
    assert common_x_range(w, wo) == (1.0, 4.0)              # max(0, 1), min(4, 5)
    # with over [1, 4]: integral of 2x = 16 - 1 = 15
    # without over [1, 4]: 1 (flat at 1) + 2 (1 -> 3) + 3 (flat at 3) = 6
    assert total_reward_difference(w, wo) == pytest.approx(9.0)
    # the same as interpolating both onto the union grid of the overlap
    grid = np.array([1.0, 2.0, 3.0, 4.0])
    yw, ywo = np.interp(grid, w.x, w.y), np.interp(grid, wo.x, wo.y)
    assert total_reward_difference(w, wo) == pytest.approx(
        np.trapezoid(yw, grid) - np.trapezoid(ywo, grid))
    # explicit sub-range [2, 3]: with 9 - 4 = 5, without 2
    assert total_reward_difference(w, wo, x_range=(2, 3)) == pytest.approx(3.0)


@pytest.mark.parametrize("x_range, exc, match", [
    ((0, 4), ValueError, "outside the curves' common x span"),
    ((3, 2), ValueError, "lo < hi"),
    ((2, 2), ValueError, "lo < hi"),
    ((1, 2, 3), TypeError, "pair"),
    ("13", TypeError, "pair"),
    (5, TypeError, "pair"),
    ((1, "b"), TypeError, "real number"),
    ((1, np.nan), ValueError, "finite"),
])
def test_bad_x_range(x_range, exc, match):
    w, wo = unequal_pair()
    with pytest.raises(exc, match=match):
        total_reward_difference(w, wo, x_range=x_range)


def test_non_overlapping_curves():
    a = LearningCurve([0, 1], [0, 1], label="a")
    b = LearningCurve([2, 3], [0, 1], label="b")
    touching = LearningCurve([1, 2], [0, 1], label="t")
    for other in (b, touching):
        with pytest.raises(ValueError, match="do not overlap"):
            total_reward_difference(a, other)
        with pytest.raises(ValueError, match="do not overlap"):
            compare(a, other)


# --------------------------------------------------------------------------- transfer ratio


def test_transfer_ratio_positive_curves():
    r = transfer_ratio(lin_fast(), lin_slow())
    assert r.rule == "shift" and r.offset == 0.0 and r.ratio == 2.0   # 16 / 8
    assert transfer_ratio(lin_fast(), lin_slow(), rule="raw").ratio == 2.0
    assert r.area_difference == 8.0 and r.note is None


def test_transfer_ratio_negative_rewards_worked_example():
    w, wo = neg_with(), neg_without()
    # shift by the shared minimum -20: [10, 20, 30] vs [0, 10, 20] -> 40 / 20
    r = transfer_ratio(w, wo)
    assert r.offset == -20.0
    assert (r.shifted_area_with, r.shifted_area_without, r.ratio) == (40.0, 20.0, 2.0)
    assert (r.area_with, r.area_without, r.area_difference) == (0.0, -20.0, 20.0)
    # shift by a random-policy baseline -30: 60 / 40
    rb = transfer_ratio(w, wo, baseline=-30)
    assert rb.offset == -30.0 and rb.ratio == 1.5 and rb.area_difference == 20.0
    # raw: denominator area -20 <= 0
    with pytest.raises(TransferRatioUndefinedError, match="raw ratio is meaningless"):
        transfer_ratio(w, wo, rule="raw")
    rr = transfer_ratio(w, wo, rule="raw", strict=False)
    assert rr.ratio is None and "<= 0" in rr.note and rr.area_difference == 20.0
    assert isinstance(TransferRatioUndefinedError("x"), ValueError)


def test_transfer_ratio_raw_flags_negative_values():
    # without area positive (4), with dips negative: ratio defined but flagged
    w = LearningCurve([0, 1, 2], [-2, 0, 6])        # area -1 + 3 = 2
    wo = LearningCurve([0, 1, 2], [2, 2, 2])        # area 4
    r = transfer_ratio(w, wo, rule="raw")
    assert r.ratio == 0.5 and "negative values" in r.note


def test_transfer_ratio_unequal_grids():
    w, wo = unequal_pair()
    # offset = min over the overlap [1, 4] = 1 (without's value); width 3
    r = transfer_ratio(w, wo)
    assert r.x_range == (1.0, 4.0) and r.offset == 1.0
    assert r.shifted_area_with == pytest.approx(12.0)      # 15 - 3
    assert r.shifted_area_without == pytest.approx(3.0)    # 6 - 3
    assert r.ratio == pytest.approx(4.0)
    assert transfer_ratio(w, wo, rule="raw").ratio == pytest.approx(2.5)   # 15 / 6


def test_transfer_ratio_undefined_shift():
    w = LearningCurve([0, 1, 2], [1, 2, 3])
    flat = LearningCurve([0, 1, 2], [1, 1, 1])
    with pytest.raises(TransferRatioUndefinedError, match="constant at the shared minimum"):
        transfer_ratio(w, flat)
    r = transfer_ratio(w, flat, strict=False)
    assert r.ratio is None and r.area_difference == 2.0    # 4 - 2
    # a baseline above the without curve: shifted denominator 2 - 5*2 = -8
    with pytest.raises(TransferRatioUndefinedError, match="above baseline"):
        transfer_ratio(w, flat, baseline=5)
    # a baseline below both: (4 + 2) / (2 + 2)
    assert transfer_ratio(w, flat, baseline=-1).ratio == 1.5


def test_transfer_ratio_baseline_notes():
    w = LearningCurve([0, 1, 2], [-4, 0, 0])      # area -2 -> shifted by baseline 0: -2
    wo = LearningCurve([0, 1, 2], [1, 1, 1])      # area 2
    r = transfer_ratio(w, wo, baseline=0.0)
    assert r.ratio == -1.0 and "dips below baseline" in r.note and "negative" in r.note


@pytest.mark.parametrize("kwargs, exc, match", [
    (dict(rule="log"), ValueError, "allowed: shift, raw"),
    (dict(rule="raw", baseline=0.0), ValueError, "only used by rule='shift'"),
    (dict(baseline="zero"), TypeError, "baseline"),
    (dict(baseline=np.inf), ValueError, "finite"),
    (dict(baseline=True), TypeError, "baseline"),
    (dict(strict="yes"), TypeError, "strict"),
])
def test_transfer_ratio_bad_input(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        transfer_ratio(lin_fast(), lin_slow(), **kwargs)


# --------------------------------------------------------------------------- thresholds


def test_time_to_threshold():
    assert time_to_threshold(lin_fast(), 3) == 1.5        # between (1, 2) and (2, 4)
    assert time_to_threshold(lin_slow(), 3) == 3.0        # exactly at a point
    assert time_to_threshold(lin_fast(), 0) == 0.0        # first point already there
    assert time_to_threshold(lin_fast(), -5) == 0.0
    assert time_to_threshold(lin_fast(), 8) == 4.0
    assert time_to_threshold(lin_fast(), 8.01) == math.inf
    # not monotone: the first crossing counts (2 -> 6 crosses 5 at 0.75)
    c = LearningCurve([0, 1, 2, 3], [2, 6, 0, 9])
    assert time_to_threshold(c, 5) == pytest.approx(0.75)
    # unequal spacing and absolute x: (100, 0) -> (300, 10) reaches 5 at 200
    d = LearningCurve([100, 300, 1000], [0, 10, 20])
    assert time_to_threshold(d, 5) == 200.0


def test_time_to_threshold_reduction():
    assert time_to_threshold_reduction(lin_fast(), lin_slow(), 3) == 1.5   # 3 - 1.5
    # only the transfer learner reaches 6 (at x = 3)
    assert time_to_threshold_reduction(lin_fast(), lin_slow(), 6) == math.inf
    # only the learner without transfer reaches it
    assert time_to_threshold_reduction(lin_slow(), lin_fast(), 6) == -math.inf
    # neither
    assert time_to_threshold_reduction(lin_fast(), lin_slow(), 100) is None


@pytest.mark.parametrize("thr, exc", [(np.nan, ValueError), (math.inf, ValueError),
                                      ("3", TypeError), (None, TypeError), (True, TypeError)])
def test_bad_threshold(thr, exc):
    with pytest.raises(exc, match="threshold"):
        time_to_threshold(lin_fast(), thr)
    with pytest.raises(exc, match="threshold"):
        time_to_threshold_reduction(lin_fast(), lin_slow(), thr)
    if thr is not None:     # threshold=None means "skip" in compare()
        with pytest.raises(exc, match="threshold"):
            compare(lin_fast(), lin_slow(), threshold=thr)


# --------------------------------------------------------------------------- transfer loss


def test_transfer_loss():
    assert transfer_loss(100.0, 80.0) == 20.0
    assert transfer_loss(-5, -20) == 15.0
    assert transfer_loss(np.float32(2.5), np.int64(3)) == -0.5   # adapted beats expert
    assert transfer_loss(np.array(4.0), 1) == 3.0


@pytest.mark.parametrize("args, exc", [
    ((True, 1.0), TypeError), (("1", 1.0), TypeError), ((None, 1.0), TypeError),
    ((1.0, [1.0]), TypeError), ((np.nan, 1.0), ValueError), ((1.0, -np.inf), ValueError),
])
def test_transfer_loss_bad_input(args, exc):
    with pytest.raises(exc, match="_return"):
        transfer_loss(*args)


# --------------------------------------------------------------------------- compare


def test_compare_report():
    rep = compare(lin_fast(), lin_slow(), threshold=3, k_start=2, k_end=2)
    assert isinstance(rep, TransferReport)
    assert (rep.label_with, rep.label_without) == ("fast", "slow")
    assert (rep.initial_with, rep.initial_without, rep.jumpstart) == (1.0, 0.5, 0.5)
    assert (rep.final_with, rep.final_without, rep.asymptotic_performance) == (7.0, 3.5, 3.5)
    assert rep.x_range == (0.0, 4.0)
    assert (rep.total_reward_with, rep.total_reward_without) == (16.0, 8.0)
    assert rep.total_reward_difference == 8.0 and rep.transfer_ratio == 2.0
    assert (rep.time_to_threshold_with, rep.time_to_threshold_without) == (1.5, 3.0)
    assert rep.time_to_threshold_reduction == 1.5
    d = rep.to_dict()
    assert "with_transfer" not in d and d["x_range"] == [0.0, 4.0] and d["jumpstart"] == 0.5
    json.dumps(d)


def test_compare_negative_rewards_and_no_threshold():
    rep = compare(neg_with(), neg_without())
    assert rep.jumpstart == 10.0 and rep.asymptotic_performance == 10.0
    assert rep.k_end_with == rep.k_end_without == 1
    assert rep.transfer_ratio == 2.0 and rep.ratio_offset == -20.0
    assert rep.total_reward_difference == 20.0
    assert rep.threshold is None and rep.time_to_threshold_reduction is None
    raw = compare(neg_with(), neg_without(), ratio_rule="raw")
    assert raw.transfer_ratio is None and "<= 0" in raw.ratio_note
    assert raw.total_reward_difference == 20.0


def test_compare_threshold_never_reached_and_unequal_lengths():
    w, wo = unequal_pair()
    rep = compare(w, wo, threshold=7)
    # with reaches 7 between (2, 4) and (4, 8): 2 + 3/4*2 = 3.5; without never
    assert rep.time_to_threshold_with == 3.5
    assert rep.time_to_threshold_without == math.inf
    assert rep.time_to_threshold_reduction == math.inf
    assert rep.transfer_ratio == pytest.approx(4.0)
    json.dumps(rep.to_dict())   # inf is written as Infinity


@pytest.mark.parametrize("kwargs, exc", [
    (dict(k_start=0), ValueError), (dict(k_start=4), ValueError), (dict(k_end=0), ValueError),
    (dict(k_end=4), ValueError), (dict(k_end=2.0), TypeError),
    (dict(ratio_rule="ratio"), ValueError),
    (dict(ratio_rule="raw", baseline=1.0), ValueError), (dict(x_range=(0, 9)), ValueError),
])
def test_compare_bad_input(kwargs, exc):
    # shortest curve has 3 points
    w, wo = unequal_pair()
    with pytest.raises(exc):
        compare(w, wo, **kwargs)


def pair_reports():
    # task a: with = 2x, without = x (x = 0..4)
    rep_a = compare(lin_fast(), lin_slow())
    # task b: with = 2x - 4, without constant -4
    c = LearningCurve(X5, [-4, -2, 0, 2, 4], label="b-with")
    d = LearningCurve(X5, [-4] * 5, label="b-without")
    rep_b = compare(c, d)
    return rep_a, rep_b


def test_compare_pair():
    rep_a, rep_b = pair_reports()
    # b's own ratio: offset -4, without shifted area 0 -> undefined, flagged, not raised
    assert rep_b.transfer_ratio is None and rep_b.ratio_note
    assert (rep_b.jumpstart, rep_b.asymptotic_performance) == (0.0, 8.0)
    assert (rep_b.total_reward_with, rep_b.total_reward_difference) == (0.0, 16.0)
    p = compare_pair(rep_a, rep_b)
    assert isinstance(p, PairComparison)
    assert (p.label_a, p.label_b) == ("fast", "b-with")
    assert p.jumpstart_delta == 4.0            # 0 - (-4)
    assert p.asymptotic_delta == 4.0           # 8 - 4
    assert (p.total_reward_a, p.total_reward_b, p.total_reward_delta) == (16.0, 0.0, 16.0)
    # shift by the min of both with-curves (-4): (16 + 16) / (0 + 16)
    assert p.ratio_offset == -4.0 and p.transfer_ratio == 2.0
    assert p.jumpstart_gain_delta == 0.0       # 0 - 0
    assert p.asymptotic_gain_delta == -4.0     # 4 - 8
    assert p.total_reward_gain_delta == -8.0   # 8 - 16
    raw = compare_pair(rep_a, rep_b, ratio_rule="raw")
    assert raw.transfer_ratio is None and "<= 0" in raw.ratio_note
    assert raw.total_reward_delta == 16.0
    # swapping a and b flips the deltas
    q = compare_pair(rep_b, rep_a)
    assert q.jumpstart_delta == -4.0 and q.total_reward_delta == -16.0
    assert q.transfer_ratio == 0.5
    json.dumps(p.to_dict())


def test_compare_pair_seed_style_negative_denominator():
    # The seed's Table 3 totals (88522.4 and -17584.2) as flat one-unit curves: the raw ratio of
    # the two transfers has a negative denominator, so it is refused (the seed printed 5.03,
    # i.e. |88522.4 / -17584.2|), while the delta (106106.6) is always available.
    a = compare(LearningCurve([0, 1], [88522.4] * 2), LearningCurve([0, 1], [0.0, 0.0]))
    b = compare(LearningCurve([0, 1], [-17584.2] * 2), LearningCurve([0, 1], [0.0, 0.0]))
    raw = compare_pair(a, b, ratio_rule="raw")
    assert raw.transfer_ratio is None
    assert raw.total_reward_delta == pytest.approx(106106.6)
    # the seed's Table 1 totals give its Table 4 ratio 1.04 and delta 412.93 under 'raw'
    a1 = compare(LearningCurve([0, 1], [11067.9] * 2), LearningCurve([0, 1], [0.0, 0.0]))
    b1 = compare(LearningCurve([0, 1], [10655.0] * 2), LearningCurve([0, 1], [0.0, 0.0]))
    r1 = compare_pair(a1, b1, ratio_rule="raw")
    assert round(r1.transfer_ratio, 2) == 1.04 and r1.total_reward_delta == pytest.approx(412.9)


def test_compare_pair_bad_input():
    rep_a, rep_b = pair_reports()
    with pytest.raises(TypeError, match="TransferReport"):
        compare_pair(rep_a, rep_b.to_dict())
    with pytest.raises(ValueError, match="allowed: shift, raw"):
        compare_pair(rep_a, rep_b, ratio_rule="mean")
    with pytest.raises(ValueError, match="only used by rule='shift'"):
        compare_pair(rep_a, rep_b, ratio_rule="raw", baseline=-10)
    with pytest.raises(ValueError, match="outside"):
        compare_pair(rep_a, rep_b, x_range=(-1, 2))
    stripped = TransferReport(**{**rep_a.__dict__, "with_transfer": None})
    with pytest.raises(ValueError, match="no with_transfer curve"):
        compare_pair(stripped, rep_b)
