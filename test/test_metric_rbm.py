"""RBMDist: CD-k training lowers the reconstruction error; distance follows the dynamics gap."""
import numpy as np
import pytest
import torch

from aedist_ros.metric import RBMDist, TransitionSet, make_metric
from aedist_ros.metric.synthetic import linear_family

torch.set_num_threads(1)

RBM = dict(n_hidden=32, epochs=30, batch_size=32)
SWEEP = [0.0, 0.1, 0.2, 0.4, 0.8]


@pytest.fixture(scope="module")
def source():
    return linear_family(0.0, seed=10)


@pytest.fixture(scope="module")
def rbm(source):
    return RBMDist(**RBM).fit(source)


def test_reconstruction_error_falls_with_training(rbm):
    curve = rbm.recon_curve
    assert curve.shape == (len(rbm.history),) and len(curve) >= 10
    assert curve[-1] < 0.5 * curve[0]
    assert np.mean(curve[-3:]) < np.mean(curve[:3])
    untrained = RBMDist(**dict(RBM, epochs=1)).fit(linear_family(0.0, seed=10))
    assert rbm.score(linear_family(0.0, seed=11)).value < \
        untrained.score(linear_family(0.0, seed=11)).value


def test_distance_grows_with_parameter_gap(rbm):
    vals = [rbm.score(linear_family(th, seed=100, n_episodes=40)).value for th in SWEEP]
    assert all(b > a for a, b in zip(vals, vals[1:])), vals
    assert vals[0] < 0.5 * vals[2]


def test_cd_k_and_sample_visible_variants_train(source):
    for extra in (dict(cd_k=3), dict(sample_visible=True), dict(momentum_warmup_epochs=0)):
        m = make_metric("rbm", **dict(RBM, epochs=8), **extra).fit(source)
        assert m.recon_curve[-1] < m.recon_curve[0], extra


def test_weights_steer_the_rbm():
    a = linear_family(0.0, seed=1, n_episodes=10, task_id="a")
    b = linear_family(2.0, seed=2, n_episodes=10, task_id="b")
    both = TransitionSet.concat([a, b])
    a_test = linear_family(0.0, seed=3, n_episodes=5, task_id="a")
    is_a = both.task_id == "a"
    cfg = dict(RBM, n_hidden=8)
    fav_a = RBMDist(**cfg).fit(both, sample_weight=np.where(is_a, 1.0, 0.02))
    fav_b = RBMDist(**cfg).fit(both, sample_weight=np.where(is_a, 0.02, 1.0))
    assert fav_a.score(a_test).value < 0.8 * fav_b.score(a_test).value


def test_rbm_config_validation():
    with pytest.raises(ValueError, match=r"momentum must be a finite number in \[0.0, 1.0\)"):
        RBMDist(momentum=1.0)
    with pytest.raises(ValueError, match="cd_k must be an integer >= 1"):
        RBMDist(cd_k=0)
    with pytest.raises(ValueError, match="sample_visible must be true or false"):
        RBMDist(sample_visible="yes")
