"""The inner step on a parameter subset (``inner_params``, aedist_ros/learn/maml.py): only the
named parameters move, the meta-gradient through it matches finite differences, the exact
'fisher' curvature equals autograd's for every subset, bad values are clear errors, and the
adaptation protocol (train_maml's evaluation, adapt_maml, evaluate_policy, the online adapter)
adapts the subset the checkpoint's config names."""
from collections import OrderedDict
from types import SimpleNamespace

import pytest
import torch

from aedist_ros.learn.config import INNER_PARAMS_NAMES, ConfigError, MAMLConfig
from aedist_ros.learn.curvature import MLPCurvature
from aedist_ros.learn.maml import (INNER_PARAMS, MAMLTRPO, StackedEpisodes, adapt,
                                   adapt_stacked, evaluate_adaptation, inner_param_names)
from aedist_ros.learn.policy import GaussianMLPPolicy
from test_learn_curvature import episodes  # the same toy episodes
from aedist_ros.learn.trpo import flat, flat_grad

torch.set_num_threads(1)
SUBSETS = ["mu_bias", "mu_bias_log_std"]


def policy(seed=0, activation="tanh"):
    torch.manual_seed(seed)
    return GaussianMLPPolicy(3, 2, hidden=(6, 5), activation=activation,
                             init_std=0.8).double()


def test_names_agree_and_default_is_all():
    assert INNER_PARAMS_NAMES == tuple(INNER_PARAMS)
    assert MAMLConfig().inner_params == "all"
    pol = policy()
    assert inner_param_names(pol.param_names(), "all") == tuple(pol.param_names())
    assert inner_param_names(pol.param_names(), "mu_bias") == ("mu.bias",)
    assert set(inner_param_names(pol.param_names(), "mu_bias_log_std")) == {"mu.bias",
                                                                            "log_std"}


@pytest.mark.parametrize("subset", SUBSETS)
def test_adapt_moves_only_the_subset_and_returns_new_tensors(subset):
    pol = policy()
    before = {k: v.detach().clone() for k, v in pol.params().items()}
    train, _ = episodes(1)
    new = adapt(pol, None, train[0][0], 0.3, inner_params=subset)
    moved = set(INNER_PARAMS[subset])
    for k, v in new.items():
        assert torch.equal(v.detach(), before[k]) != (k in moved), k
    for k, v in pol.params().items():          # the policy is untouched
        assert torch.equal(v.detach(), before[k])
    # the moved ones carry the graph of the step (second order), to every parameter
    assert new["mu.bias"].grad_fn is not None
    g = torch.autograd.grad(new["mu.bias"].sum(), [pol.layers[0].weight], allow_unused=True)
    assert g[0] is not None and g[0].abs().sum() > 0
    # stacked and per-task agree
    st = adapt_stacked(pol, pol.expand_params(3), train[0], 0.3, inner_params=subset)
    for i in range(3):
        one = adapt(pol, None, train[0][i], 0.3, inner_params=subset)
        for k in one:
            assert torch.allclose(st[k][i], one[k], rtol=0, atol=1e-12), k


def meta_gradient_and_finite_differences(maml, pol, train, valid, eps=1e-6):
    """The meta-gradient of ``maml``'s surrogate through its inner step at ``pol``'s
    parameters, by autograd and by central differences (flat vectors), plus the pieces a
    caller compares against (``params``, ``old``)."""
    with torch.enable_grad():
        ad = maml.adapt_tasks(train, None, first_order=True)
    old = maml.surrogate(OrderedDict((k, v.detach()) for k, v in ad.items()), valid)[3]

    def f(params):
        return maml.surrogate(maml.adapt_tasks(train, params), valid, old=old)[0]
    params = OrderedDict((k, v.detach().clone().requires_grad_())
                         for k, v in pol.params().items())
    grad = flat(torch.autograd.grad(f(params), list(params.values())))
    theta = flat(v.detach() for v in params.values())
    sizes = [v.numel() for v in params.values()]
    fd = torch.zeros_like(theta)
    for j in range(theta.numel()):
        vals = []
        for sgn in (1.0, -1.0):
            th = theta.clone()
            th[j] += sgn * eps
            p = OrderedDict((k, c.view_as(v).requires_grad_())
                            for (k, v), c in zip(params.items(), torch.split(th, sizes)))
            vals.append(float(f(p).detach()))
        fd[j] = (vals[0] - vals[1]) / (2 * eps)
    return grad, fd, params, old


@pytest.mark.parametrize("subset", SUBSETS)
def test_meta_gradient_matches_finite_differences(subset):
    pol = policy(1)
    maml = MAMLTRPO(pol, fast_lr=0.5, inner_params=subset)
    train, valid = episodes(1, seed=1)
    grad, fd, params, old = meta_gradient_and_finite_differences(maml, pol, train, valid)
    assert torch.allclose(grad, fd, rtol=1e-5, atol=1e-8), (grad - fd).abs().max()
    # and it differs from the all-parameter inner step's meta-gradient
    full = MAMLTRPO(pol, fast_lr=0.5)

    def f_all(params):
        return full.surrogate(full.adapt_tasks(train, params), valid, old=old)[0]
    g_all = flat(torch.autograd.grad(f_all(params), list(params.values())))
    assert (g_all - fd).norm() > 1e-3 * fd.norm()


@pytest.mark.parametrize("subset", SUBSETS)
@pytest.mark.parametrize("steps,first_order", [(1, False), (1, True), (2, False)])
@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_fisher_curvature_equals_autograd_for_the_subset(subset, steps, first_order,
                                                         activation):
    pol = policy(2, activation)
    maml = MAMLTRPO(pol, fast_lr=0.3, num_inner_steps=steps, first_order=first_order,
                    cg_damping=0.0, inner_params=subset)
    train, valid = episodes(steps, seed=2)
    check_curvature_equals_autograd(maml, train, valid, list(pol.parameters()))


def check_curvature_equals_autograd(maml, train, valid, params, given_adapted=(False,)):
    """MLPCurvature's adapted parameters, meta-gradient (task weights 1, 0.4, 2.5) and KL
    products in ``params`` equal autograd's (``fisher_autograd``) for ``maml`` on these
    episodes; with ``given_adapted`` True, also when it is handed the adapted parameters."""
    pol = maml.policy
    weights = torch.tensor([1.0, 0.4, 2.5], dtype=torch.float64)
    ad = maml.adapt_tasks(train, num_tasks=3)
    loss, _, _, _, post = maml._objective(ad, valid, None, weights)
    g_ref = flat_grad(loss, params, retain_graph=True)
    hvp_ref = maml.kl_hvp(ad, valid, params, "fisher_autograd", post=post)
    for given in given_adapted:
        cur = MLPCurvature(pol, [StackedEpisodes.from_list(e, torch.float64) for e in train],
                           StackedEpisodes.from_list(valid, torch.float64), maml.fast_lr,
                           maml.first_order,
                           adapted=OrderedDict((k, v.detach()) for k, v in ad.items())
                           if given else None,
                           moved=inner_param_names(pol.param_names(), maml.inner_params),
                           inner_lr=maml.inner_lr)
        for name, a in ad.items():
            assert torch.allclose(cur.adapted[name], a.detach(), rtol=0, atol=1e-13), name
        assert torch.allclose(cur.grad(weights), g_ref, rtol=1e-10, atol=1e-13)
        gen = torch.Generator().manual_seed(1)
        for _ in range(2):
            v = torch.randn(g_ref.numel(), dtype=torch.float64, generator=gen)
            assert torch.allclose(cur.fvp(v), hvp_ref(v), rtol=1e-10, atol=1e-12)


def test_trpo_step_same_with_fisher_and_fisher_autograd():
    import copy
    pol = policy(3)
    train, valid = episodes(1, seed=4)
    out = {}
    for method in ("fisher", "fisher_autograd"):
        p = copy.deepcopy(pol)
        maml = MAMLTRPO(p, fast_lr=0.2, hvp_method=method, inner_params="mu_bias")
        assert maml.uses_curvature == (method == "fisher")
        stats = maml.step(train, valid)
        out[method] = (stats, flat(x.detach() for x in p.parameters()))
    (s1, p1), (s2, p2) = out["fisher"], out["fisher_autograd"]
    assert s1["accepted"] and torch.allclose(p1, p2, rtol=0, atol=1e-10)
    assert s1["loss_after"] == pytest.approx(s2["loss_after"], rel=1e-8, abs=1e-12)


def test_bad_inner_params_name_the_allowed_values():
    pol = policy()
    train, _ = episodes(1)
    allowed = "allowed: all, mu_bias, mu_bias_log_std"
    with pytest.raises(ValueError, match=f"unknown inner_params 'bias'; {allowed}"):
        MAMLTRPO(pol, inner_params="bias")
    with pytest.raises(ValueError, match="unknown inner_params 'x'"):
        adapt(pol, None, train[0][0], 0.1, inner_params="x")
    with pytest.raises(ValueError, match="unknown inner_params 'x'"):
        adapt_stacked(pol, pol.expand_params(3), train[0], 0.1, inner_params="x")
    with pytest.raises(ConfigError, match=f"unknown inner_params 'everything'; {allowed}"):
        MAMLConfig(inner_params="everything").check()


def test_from_config_and_protocols_use_the_configs_subset(tmp_path, capsys):
    from aedist_ros.learn.adapt import main as adapt_main
    from aedist_ros.learn.evaluate import adapt_params
    from aedist_ros.learn.online import OnlineAdapter
    from aedist_ros.learn.sampler import BatchSampler
    from aedist_ros.learn.train import Trainer
    from aedist_ros.sim import make_env
    cfg = MAMLConfig(inner_params="mu_bias", meta_batch_size=2, trajs_per_task=2, horizon=5,
                     hidden_sizes=(8,), num_iterations=1, checkpoint_interval=0,
                     eval_interval=1, eval_num_tasks=2, eval_trajs_per_task=2,
                     eval_inner_steps=1)
    pol = GaussianMLPPolicy(2, 2, (8,))
    assert MAMLTRPO.from_config(pol, cfg).inner_params == "mu_bias"
    # evaluation in training: mu_bias steps (returns equal evaluate_adaptation's with it)
    tr = Trainer(cfg, tmp_path / "run")
    tr.train()
    ck = tmp_path / "run" / "checkpoints" / "last.safetensors"
    # evaluate_policy --adapt-steps: only mu.bias moves
    env = make_env("point_goal")
    env.set_task(tr.eval_tasks[0])
    policy_, ckpt = tr.policy, SimpleNamespace(config=cfg.to_dict())
    before = {k: v.detach().clone() for k, v in policy_.params().items()}
    after = adapt_params(policy_, ckpt, env, 2, 0)
    assert [k for k in after if not torch.equal(after[k], before[k])] == ["mu.bias"]
    # ... with the checkpoint's advantage settings (raw advantages: another step)
    raw = SimpleNamespace(config={**cfg.to_dict(), "normalize_advantages": False})
    after_raw = adapt_params(policy_, raw, env, 2, 0)
    env.close()
    assert not torch.allclose(after_raw["mu.bias"], after["mu.bias"])
    # the evaluate_adaptation path with the subset never moves the rest either
    s = BatchSampler("point_goal", 2, 5, seed=0)
    try:
        r = evaluate_adaptation(policy_, s, tr.eval_tasks, 1, (0.1,), inner_params="mu_bias")
    finally:
        s.close()
    assert r.shape == (2, 2)
    # adapt_maml takes the checkpoint's subset unless told otherwise; records it
    assert adapt_main(["--checkpoint", str(ck), "--tasks", "2", "--steps", "1", "--trajs", "2",
                       "--out", str(tmp_path / "p"), "--quiet"]) == 0
    import json
    saved = json.loads((tmp_path / "p" / "adapt.json").read_text())
    assert saved["settings"]["inner_params"] == "mu_bias"
    capsys.readouterr()
    assert adapt_main(["--checkpoint", str(ck), "--tasks", "2", "--steps", "1", "--trajs", "2",
                       "--inner-params", "nope", "--quiet"]) == 2
    assert "unknown inner_params 'nope'" in capsys.readouterr().err
    # the online adapter (policy_node's core)
    oa = OnlineAdapter(policy_, adapt_after=0, inner_params="mu_bias")
    assert oa.inner_params == "mu_bias"
    with pytest.raises(ValueError, match="unknown inner_params"):
        OnlineAdapter(policy_, inner_params="bogus")
