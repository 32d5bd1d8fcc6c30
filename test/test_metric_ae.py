"""AEDist and VAEDist on synthetic linear dynamics s' = A(theta) s + B a + noise."""
import numpy as np
import pytest
import torch

from aedist_ros.metric import AEDist, TransitionSet, VAEDist, make_metric
from aedist_ros.metric.synthetic import linear_family

torch.set_num_threads(1)

AE = dict(latent=6, hidden=(32,), epochs=60, batch_size=32, lr=3e-3)
SWEEP = [0.0, 0.15, 0.3, 0.6, 1.2, 2.4]


@pytest.fixture(scope="module")
def source():
    return linear_family(0.0, seed=10)


@pytest.fixture(scope="module")
def targets():
    return {th: linear_family(th, seed=100) for th in SWEEP}


@pytest.fixture(scope="module")
def ae(source):
    return AEDist(**AE).fit(source)


def test_same_dynamics_closer_than_different(ae, targets):
    same, diff = ae.score(targets[0.0]).value, ae.score(targets[1.2]).value
    assert same < 0.5 * diff


def test_distance_grows_with_parameter_gap(ae, targets):
    vals = [ae.score(targets[th]).value for th in SWEEP]
    assert all(b > a for a, b in zip(vals, vals[1:])), vals


def test_per_dim_points_at_the_shifted_dimension(ae, targets):
    tgt = targets[0.0]
    s_next = tgt.s_next.copy()
    s_next[:, 2] += 3.0 * ae.standardizer.scale[8]  # a 3-sigma offset on s_next[2]
    shifted = TransitionSet(s=tgt.s, a=tgt.a, s_next=s_next)
    r = ae.score(shifted)
    assert r.top_dims(1)[0][0] == "s_next[2]"
    assert r.value > ae.score(tgt).value


def test_heavily_weighted_task_reconstructs_better():
    a = linear_family(0.0, seed=1, n_episodes=10, task_id="a")
    b = linear_family(2.0, seed=2, n_episodes=10, task_id="b")
    both = TransitionSet.concat([a, b])
    a_test = linear_family(0.0, seed=3, n_episodes=5, task_id="a")
    b_test = linear_family(2.0, seed=4, n_episodes=5, task_id="b")
    is_a = both.task_id == "a"
    cfg = dict(AE, latent=4)  # too small for both manifolds: the weights decide
    fav_a = AEDist(**cfg).fit(both, sample_weight=np.where(is_a, 1.0, 0.02))
    fav_b = AEDist(**cfg).fit(both, sample_weight=np.where(is_a, 0.02, 1.0))
    assert fav_a.score(a_test).value < 0.5 * fav_b.score(a_test).value
    assert fav_b.score(b_test).value < 0.5 * fav_a.score(b_test).value


def test_encode_reconstruct_and_arch(ae, targets):
    tgt = targets[0.0]
    assert ae.encode(tgt).shape == (len(tgt), 6)
    rec = ae.reconstruct(tgt)
    assert rec.shape == tgt.tuple_shape
    st = ae.standardizer
    z = st.transform(rec, np.float64) - st.transform(tgt.tuples(), np.float64)
    assert np.mean(z ** 2) == pytest.approx(ae.score(tgt).value, rel=1e-4)
    assert AEDist(hidden=(8,)).fit(tgt, epochs=1).arch["latent"] == 2  # round(10 / 4)


@pytest.mark.parametrize("distance", ["recon", "elbo"])
def test_vae_same_closer_than_different(distance, source, targets):
    m = make_metric("vae", **dict(AE, epochs=40), beta=0.1, distance=distance).fit(source)
    vals = [m.score(targets[th]).value for th in (0.0, 0.6, 2.4)]
    assert vals[0] < vals[1] < vals[2], vals


def test_vae_elbo_adds_kl_to_recon(source, targets):
    m = VAEDist(**dict(AE, epochs=10), beta=1.0, distance="elbo").fit(source)
    tgt = targets[0.3]
    r = m.score(tgt)
    # per_dim is the expected squared error; the ELBO adds 0.5 * it plus a KL term >= 0
    assert r.value >= 0.5 * float(r.per_dim.mean()) - 1e-9
    assert m.encode(tgt).shape == (len(tgt), 6)
