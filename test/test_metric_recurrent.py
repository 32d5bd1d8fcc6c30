"""RecurrentAEDist: windows from episode/step, insufficient windows, dynamics sensitivity."""
import numpy as np
import pytest
import torch

from aedist_ros.metric import RecurrentAEDist, TransitionSet, build_windows
from aedist_ros.metric.synthetic import linear_family

torch.set_num_threads(1)

REC = dict(window=4, hidden=32, latent=6, epochs=15, batch_size=32, lr=3e-3)


def test_windows_stay_inside_episodes_and_skip_gaps():
    ts = linear_family(0.0, n_episodes=3, horizon=10, seed=0)
    w = build_windows(ts, 4)
    assert w.shape == (3 * 7, 4)
    assert (ts.episode[w] == ts.episode[w[:, :1]]).all()
    assert (np.diff(ts.step[w], axis=1) == 1).all()
    gap = ts.subset(ts.step != 5)  # steps 0-4 and 6-9 in every episode
    wg = build_windows(gap, 4)
    assert wg.shape == (3 * (2 + 1), 4)
    assert (np.diff(gap.step[wg], axis=1) == 1).all()
    assert build_windows(ts, 4, stride=3).shape == (3 * 3, 4)
    assert build_windows(ts, 11).shape == (0, 11)
    # two tasks with the same episode index are kept apart
    two = TransitionSet.concat([linear_family(0.0, n_episodes=1, horizon=5, task_id="x"),
                                linear_family(0.0, n_episodes=1, horizon=5, task_id="y")])
    assert build_windows(two, 4).shape == (4, 4)


def test_windows_do_not_depend_on_row_order():
    ts = linear_family(0.0, n_episodes=3, horizon=10, seed=0)
    perm = np.random.default_rng(1).permutation(len(ts))
    shuffled = ts.subset(perm)
    np.testing.assert_array_equal(shuffled.tuples()[build_windows(shuffled, 4)],
                                  ts.tuples()[build_windows(ts, 4)])


@pytest.fixture(scope="module")
def rec():
    return RecurrentAEDist(**REC).fit(linear_family(0.0, seed=10))


def test_same_dynamics_closer_than_different(rec):
    vals = [rec.score(linear_family(th, seed=100)).value for th in (0.0, 0.4, 1.6)]
    assert vals[0] < vals[1] < vals[2], vals
    assert vals[0] < 0.5 * vals[2]


def test_too_few_windows_is_insufficient(rec):
    short = linear_family(0.0, n_episodes=10, horizon=3, seed=5)  # 30 tuples, 0 windows
    r = rec.score(short)
    assert r.status == "insufficient_data" and r.n == 0 and r.value is None
    assert "window" in r.message
    assert rec.per_sample(short).shape == (0,)
    ok = linear_family(0.0, n_episodes=4, horizon=11, seed=5)  # 4 * 8 = 32 windows
    r = rec.score(ok)
    assert r.ok and r.n == 32 and rec.per_sample(ok).shape == (32,)
    assert rec.windows(ok).shape == (32, 4)


def test_source_too_short_for_windows_raises():
    with pytest.raises(ValueError, match=r"0 training window\(s\)"):
        RecurrentAEDist(**REC).fit(linear_family(0.0, n_episodes=5, horizon=3))
