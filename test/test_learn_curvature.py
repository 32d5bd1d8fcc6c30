"""The hand-written curvature of MAML-TRPO's outer step (aedist_ros/learn/curvature.py): its
meta-gradient and KL Hessian-vector products equal autograd's (which the finite-difference
tests of test_learn_maml.py check) for 0, 1 and 2 inner steps, first and second order, relu
and tanh, task weights and early-ended episodes; the TRPO step takes the same step either way;
unsupported policies fall back to autograd."""
import copy
from collections import OrderedDict

import numpy as np
import pytest
import torch

from aedist_ros.learn.curvature import MLPCurvature, supports
from aedist_ros.learn.maml import MAMLTRPO, StackedEpisodes
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import EpisodeBatch
from aedist_ros.learn.trpo import flat, flat_grad

torch.set_num_threads(1)


def batch(rng, t=7, b=3, end=None):
    mask = np.ones((t, b))
    if end is not None:
        mask[end:, 0] = 0.0
    return EpisodeBatch.from_arrays(rng.normal(size=(t, b, 3)), rng.normal(size=(t, b, 2)),
                                    rng.normal(size=(t, b)), mask, dtype=torch.float64)


def episodes(steps, m=3, seed=0):
    rng = np.random.default_rng(seed)
    train = [[batch(rng, end=3 + k if i == 0 else None) for i in range(m)]
             for k in range(steps)]
    return train, [batch(rng, end=5 if i == 1 else None) for i in range(m)]


def policy(activation, seed=0):
    torch.manual_seed(seed)
    return GaussianMLPPolicy(3, 2, hidden=(6, 5), activation=activation,
                             init_std=0.8).double()


def stacked(eps):
    return StackedEpisodes.from_list(eps, torch.float64)


@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("steps,first_order", [(0, False), (1, False), (1, True), (2, False),
                                               (2, True)])
def test_gradient_and_products_equal_autograd(activation, steps, first_order):
    pol = policy(activation)
    maml = MAMLTRPO(pol, fast_lr=0.3, num_inner_steps=steps, first_order=first_order,
                    cg_damping=0.0)
    train, valid = episodes(steps)
    params = list(pol.parameters())
    weights = torch.tensor([1.0, 0.4, 2.5], dtype=torch.float64)
    ad = maml.adapt_tasks(train, num_tasks=3)
    loss, _, _, _, post = maml._objective(ad, valid, None, weights)
    g_ref = flat_grad(loss, params, retain_graph=True)
    hvp_ref = maml.kl_hvp(ad, valid, params, "fisher_autograd", post=post)
    cur = MLPCurvature(pol, [stacked(e) for e in train], stacked(valid), 0.3, first_order)
    for name, a in ad.items():       # the adapted parameters it computed itself
        assert torch.allclose(cur.adapted[name], a.detach(), rtol=0, atol=1e-13)
    assert torch.allclose(cur.grad(weights), g_ref, rtol=1e-10, atol=1e-13)
    gen = torch.Generator().manual_seed(1)
    for _ in range(2):
        v = torch.randn(g_ref.numel(), dtype=torch.float64, generator=gen)
        assert torch.allclose(cur.fvp(v), hvp_ref(v), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("first_order", [False, True])
def test_trpo_step_is_the_same_step_either_way(first_order):
    pol = policy("relu", seed=3)
    train, valid = episodes(1, seed=4)
    weights = np.array([0.5, 1.0, 1.5])
    results = {}
    for method in ("fisher", "fisher_autograd"):
        p = copy.deepcopy(pol)
        maml = MAMLTRPO(p, fast_lr=0.2, first_order=first_order, hvp_method=method)
        assert maml.uses_curvature == (method == "fisher")
        stats = maml.step(train, valid, task_weights=weights)
        results[method] = (stats, flat(x.detach() for x in p.parameters()))
    (s1, p1), (s2, p2) = results["fisher"], results["fisher_autograd"]
    assert s1["accepted"] and s1["ls_steps"] == s2["ls_steps"]
    # the two paths round differently, and 10 CG iterations plus the step scaling amplify
    # it: up to 4.3e-10 on one CPU model (AMD EPYC) against < 1e-10 on another, so the
    # check is relative to the step itself (a wrong product would differ by O(1) of it)
    p0 = flat(x.detach() for x in pol.parameters())
    step = (p1 - p0).abs().max()
    assert step > 1e-4
    assert (p1 - p2).abs().max() <= 1e-7 * step
    for key in ("loss_before", "loss_after", "kl", "grad_norm", "expected_improvement"):
        assert s1[key] == pytest.approx(s2[key], rel=1e-8, abs=1e-12), key


def test_given_adapted_parameters_are_used_without_their_graph():
    pol = policy("tanh", seed=5)
    train, valid = episodes(1, seed=6)
    maml = MAMLTRPO(copy.deepcopy(pol), fast_lr=0.2)
    with torch.enable_grad():
        ad = maml.adapt_step(maml.policy.expand_params(3), train[0], first_order=True)
    given = maml.step(train, valid, adapted=OrderedDict((k, v.detach()) for k, v in ad.items()))
    own = MAMLTRPO(copy.deepcopy(pol), fast_lr=0.2).step(train, valid)
    for key in ("loss_before", "loss_after", "kl", "grad_norm"):
        assert given[key] == pytest.approx(own[key], rel=1e-10, abs=1e-14), key


class _Shifted(GaussianMLPPolicy):
    """A policy whose stacked forward differs from the base class's: not supported."""

    def mean_log_std_stacked(self, obs, stacked):
        mean, log_std = super().mean_log_std_stacked(obs, stacked)
        return mean + 1.0, log_std


def test_unsupported_policies_fall_back_to_autograd():
    torch.manual_seed(0)
    pol = _Shifted(3, 2, hidden=(4,)).double()
    assert not supports(pol) and supports(policy("relu"))
    assert not MAMLTRPO(pol).uses_curvature
    assert not MAMLTRPO(policy("relu"), hvp_method="fisher_autograd").uses_curvature
    train, valid = episodes(1)
    with pytest.raises(ValueError, match="GaussianMLPPolicy with relu or tanh"):
        MLPCurvature(pol, [stacked(train[0])], stacked(valid), 0.1, False)
    assert MAMLTRPO(pol, fast_lr=0.2).step(train, valid)["accepted"]


def test_config_and_maml_name_the_same_methods():
    from aedist_ros.learn.config import HVP_METHOD_NAMES, MAMLConfig
    from aedist_ros.learn.maml import HVP_METHODS
    assert HVP_METHOD_NAMES == HVP_METHODS and MAMLConfig().hvp_method == "fisher"
