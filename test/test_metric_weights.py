"""Algorithm 1 weights: transfer-loss factors (line 14) and AEDist meta-weights (line 16)."""
import numpy as np
import pytest

from aedist_ros.metric import TransitionSet
from aedist_ros.metric.weights import (RunningReference, aedist_task_weights,
                                       sample_weights_for, transfer_loss_weights)
from aedist_ros.metric.synthetic import linear_family

PAPER = {"fwd": 1.135, "bwd": 1.442}  # the seed paper's AEDist values


def test_transfer_clip_rule():
    w = transfer_loss_weights({"a": 100.0, "b": -20.0, "c": 50.0}, c=0.5)
    assert w == {"a": 50.0, "b": 0.0, "c": 25.0}
    with pytest.warns(UserWarning, match="no task has a positive transfer loss"):
        w = transfer_loss_weights({"a": -1.0, "b": 0.0}, c=0.3)
    assert w == {"a": 0.3, "b": 0.3}


def test_transfer_shift_rule_and_normalize():
    w = transfer_loss_weights({"a": 100.0, "b": -20.0, "c": 40.0}, c=1.0, rule="shift",
                              floor=0.1)
    # spread 120: a = 120 + 12, b = 0 + 12, c = 60 + 12
    assert w == pytest.approx({"a": 132.0, "b": 12.0, "c": 72.0})
    assert transfer_loss_weights({"a": 5.0, "b": 5.0}, rule="shift") == {"a": 1.0, "b": 1.0}
    wn = transfer_loss_weights({"a": 100.0, "b": 300.0}, c=0.5, normalize=True)
    assert np.mean(list(wn.values())) == pytest.approx(0.5)
    assert wn["b"] == pytest.approx(3 * wn["a"])


def test_transfer_bad_input():
    with pytest.raises(ValueError, match="c must be a finite number > 0"):
        transfer_loss_weights({"a": 1.0}, c=0.0)
    with pytest.raises(ValueError, match="finite numbers"):
        transfer_loss_weights({"a": float("nan")})
    with pytest.raises(ValueError, match="non-empty dict"):
        transfer_loss_weights({})
    with pytest.raises(ValueError, match="rule must be one of"):
        transfer_loss_weights({"a": 1.0}, rule="abs")


def test_sample_weights_for_spreads_task_factors():
    ts = TransitionSet.concat([linear_family(0.0, n_episodes=1, horizon=3, task_id="a"),
                               linear_family(1.0, n_episodes=1, horizon=2, task_id="b")])
    np.testing.assert_array_equal(sample_weights_for(ts, {"a": 2.0, "b": 0.5}),
                                  [2.0, 2.0, 2.0, 0.5, 0.5])
    with pytest.raises(ValueError, match=r"lacks task\(s\) \['b'\]"):
        sample_weights_for(ts, {"a": 1.0})
    with pytest.raises(ValueError, match=">= 0"):
        sample_weights_for(ts, {"a": 1.0, "b": -1.0})


def test_raw_is_literal_and_warns_on_paper_values():
    with pytest.warns(UserWarning, match="flips that task's meta-gradient"):
        w = aedist_task_weights(PAPER, b=1.0, normalisation="raw")
    assert w["fwd"] == pytest.approx(-0.135) and w["bwd"] == pytest.approx(-0.442)
    assert aedist_task_weights({"a": 0.2}, b=2.0, normalisation="raw") == \
        pytest.approx({"a": 1.6})


def test_rank_normalisation():
    w = aedist_task_weights({"a": 1.1, "b": 1.4, "c": 0.9, "d": 1.4}, b=2.0)
    # ranks 2, 3.5, 1, 3.5 -> r = 1/3, 5/6, 0, 5/6
    assert w == pytest.approx({"a": 2 * (1 - 1 / 3), "b": 2 / 6, "c": 2.0, "d": 2 / 6})
    paper = aedist_task_weights(PAPER, normalisation="rank")
    assert paper == {"fwd": 1.0, "bwd": 0.0}
    assert aedist_task_weights({"only": 5.0}) == {"only": 1.0}


def test_ratio_normalisation():
    w = aedist_task_weights(PAPER, b=1.0, normalisation="ratio")
    ref = (1.135 + 1.442) / 2
    assert w["fwd"] == pytest.approx(1 - 1.135 / (2 * ref))
    assert w["bwd"] == pytest.approx(1 - 1.442 / (2 * ref))
    assert 0 < w["bwd"] < w["fwd"] < 1
    w = aedist_task_weights({"a": 1.0, "b": 5.0}, normalisation="ratio", reference=1.0)
    assert w == pytest.approx({"a": 0.5, "b": 0.0})
    with pytest.warns(UserWarning, match="ratio_cap"):
        w = aedist_task_weights({"a": 3.0, "b": 5.0}, normalisation="ratio", reference=1.0)
    assert w == {"a": 1.0, "b": 1.0}
    assert aedist_task_weights({"a": 0.0, "b": 0.0}, normalisation="ratio") == \
        {"a": 1.0, "b": 1.0}


def test_softmax_normalisation():
    w = aedist_task_weights(PAPER, b=1.0, normalisation="softmax", tau=0.5)
    e = np.exp(-np.array([1.135, 1.442]) / 0.5)
    exp = 2 * e / e.sum()
    assert [w["fwd"], w["bwd"]] == pytest.approx(list(exp))
    assert np.mean(list(w.values())) == pytest.approx(1.0)
    w = aedist_task_weights({"a": 1.0, "b": 1.0}, b=3.0, normalisation="softmax")
    assert w == pytest.approx({"a": 3.0, "b": 3.0})
    big = aedist_task_weights({"a": 1000.0, "b": 1001.0}, normalisation="softmax", tau=1e-3)
    assert np.isfinite(list(big.values())).all() and big["a"] == pytest.approx(2.0)


@pytest.mark.parametrize("norm", ["rank", "ratio", "softmax"])
def test_normalised_weights_nonnegative_not_all_zero_and_decreasing(norm):
    rng = np.random.default_rng(0)
    d = {f"t{i}": float(v) for i, v in enumerate(rng.uniform(0.5, 3.0, 8))}
    w = aedist_task_weights(d, b=1.5, normalisation=norm)
    vals = np.array([w[k] for k in d])
    assert (vals >= 0).all() and (vals > 0).any()
    order = np.argsort([d[k] for k in d])
    assert (np.diff(vals[order]) <= 1e-12).all()  # weight never rises with AEDist


def test_aedist_bad_input():
    with pytest.raises(ValueError, match="normalisation must be one of"):
        aedist_task_weights(PAPER, normalisation="zscore")
    with pytest.raises(ValueError, match=">= 0"):
        aedist_task_weights({"a": -0.1})
    with pytest.raises(ValueError, match="b must be"):
        aedist_task_weights(PAPER, b=-1.0)
    with pytest.raises(ValueError, match="tau must be"):
        aedist_task_weights(PAPER, normalisation="softmax", tau=0.0)
    with pytest.raises(ValueError, match="reference must be"):
        aedist_task_weights(PAPER, normalisation="ratio", reference=float("inf"))


def test_running_reference():
    ref = RunningReference(momentum=0.5)
    assert ref.update({"a": 1.0, "b": 3.0}) == 2.0
    assert ref.update({"a": 4.0}) == 3.0
    with pytest.raises(ValueError, match="momentum"):
        RunningReference(1.0)
