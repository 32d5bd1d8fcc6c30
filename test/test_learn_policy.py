"""GaussianMLPPolicy: functional forward, stacked forward, act, bad input."""
import math
from collections import OrderedDict

import numpy as np
import pytest
import torch
from torch.distributions import Independent

from aedist_ros.learn.policy import GaussianMLPPolicy, gaussian_kl, gaussian_log_prob

torch.set_num_threads(1)


def make(**kw):
    torch.manual_seed(0)
    return GaussianMLPPolicy(3, 2, **kw)


def test_structure_and_init():
    pol = make()
    assert sorted(pol.param_names()) == sorted([
        "layers.0.weight", "layers.0.bias", "layers.1.weight", "layers.1.bias", "mu.weight",
        "mu.bias", "log_std"])
    assert pol.param_names() == [n for n, _ in pol.named_parameters()]
    assert pol.params()["layers.0.weight"].shape == (100, 3)
    assert torch.allclose(pol.log_std, torch.zeros(2))       # init_std 1.0
    assert torch.allclose(make(init_std=0.5).log_std.exp(), torch.full((2,), 0.5))


def test_forward_returns_independent_normal():
    pol = make()
    obs = torch.randn(7, 3)
    dist = pol(obs)
    assert isinstance(dist, Independent)
    a = dist.sample()
    assert a.shape == (7, 2)
    assert torch.allclose(dist.log_prob(a), pol.log_prob(obs, a), atol=1e-5)


def test_functional_params_do_not_touch_module():
    pol = make()
    before = {k: v.clone() for k, v in pol.params().items()}
    other = OrderedDict((k, v.detach() + 1.0) for k, v in pol.params().items())
    obs = torch.randn(4, 3)
    m_own, _ = pol.mean_log_std(obs)
    m_other, ls_other = pol.mean_log_std(obs, other)
    assert not torch.allclose(m_own, m_other)
    assert torch.allclose(ls_other, torch.ones(2))
    for k, v in pol.params().items():
        assert torch.equal(v, before[k])


def test_missing_param_raises():
    pol = make()
    p = pol.params()
    del p["mu.bias"]
    with pytest.raises(KeyError, match="mu.bias"):
        pol(torch.randn(2, 3), p)


def test_stacked_forward_equals_per_task():
    pol = make(activation="tanh")
    plist = [OrderedDict((k, v.detach() + 0.1 * i) for k, v in pol.params().items())
             for i in range(3)]
    st = pol.stack_params(plist)
    obs = torch.randn(3, 5, 3)
    mean, log_std = pol.mean_log_std_stacked(obs, st)
    for i in range(3):
        m_i, ls_i = pol.mean_log_std(obs[i], plist[i])
        assert torch.allclose(mean[i], m_i, atol=1e-5)
        assert torch.allclose(log_std[i, 0], ls_i)
    back = pol.unstack_params(st)
    assert all(torch.equal(back[1][k], plist[1][k]) for k in plist[1])
    ex = pol.expand_params(4)
    assert ex["mu.weight"].shape == (4, 2, 100)


def test_act_shapes_determinism_and_noise():
    pol = make()
    obs = np.zeros((6, 3))
    det = pol.act(obs, deterministic=True)
    assert det.shape == (6, 2) and det.dtype == np.float64
    assert np.allclose(det, det[0])
    a1 = pol.act(obs, generator=np.random.default_rng(1))
    a2 = pol.act(obs, generator=np.random.default_rng(1))
    assert np.array_equal(a1, a2) and not np.allclose(a1, det)
    single = pol.act(np.zeros(3), generator=torch.Generator().manual_seed(0))
    assert single.shape == (2,)


@pytest.mark.parametrize("obs", [np.zeros(4), np.zeros((2, 2)), np.zeros((1, 1, 3)),
                                 np.array([0.0, np.nan, 0.0])])
def test_act_bad_obs(obs):
    with pytest.raises(ValueError, match="obs"):
        make().act(obs)


def test_bad_constructor_args():
    with pytest.raises(ValueError, match="activation"):
        GaussianMLPPolicy(2, 2, activation="gelu")
    with pytest.raises(ValueError, match="init_std"):
        GaussianMLPPolicy(2, 2, init_std=0.0)
    with pytest.raises(ValueError, match="hidden"):
        GaussianMLPPolicy(2, 2, hidden=(0,))
    with pytest.raises(ValueError, match="obs_dim"):
        GaussianMLPPolicy(0, 2)
    with pytest.raises(TypeError, match="generator"):
        make().act(np.zeros(3), generator=3)


def test_gaussian_helpers():
    mean = torch.tensor([[0.5, -1.0]])
    log_std = torch.tensor([0.2, -0.3])
    a = torch.tensor([[0.1, 0.4]])
    ref = torch.distributions.Normal(mean, log_std.exp()).log_prob(a).sum(-1)
    assert torch.allclose(gaussian_log_prob(a, mean, log_std), ref)
    p = torch.distributions.Normal(mean, log_std.exp())
    q = torch.distributions.Normal(mean + 0.3, (log_std + 0.1).exp())
    ref_kl = torch.distributions.kl_divergence(p, q).sum(-1)
    assert torch.allclose(gaussian_kl(mean, log_std, mean + 0.3, log_std + 0.1), ref_kl)
    assert math.isclose(float(gaussian_kl(mean, log_std, mean, log_std)), 0.0, abs_tol=1e-7)
