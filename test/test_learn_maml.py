"""MAML-TRPO: meta-gradients vs finite differences, first-order definition, adaptation,
conjugate gradient, exact KL Hessian-vector products, task weights, learning on point_goal."""
from collections import OrderedDict

import numpy as np
import pytest
import torch

from aedist_ros.learn.config import MAMLConfig
from aedist_ros.learn.maml import (MAMLTRPO, StackedEpisodes, adapt, adapt_stacked,
                                   evaluate_adaptation, inner_loss)
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler, EpisodeBatch
from aedist_ros.learn.train import Trainer
from aedist_ros.learn.trpo import conjugate_gradient, flat, flat_grad

torch.set_num_threads(1)


def tiny_policy(seed=0):
    torch.manual_seed(seed)
    return GaussianMLPPolicy(2, 2, hidden=(5,), activation="tanh", init_std=0.7).double()


def fake_batch(rng, t=6, b=3, terminate_at=None):
    obs = rng.normal(size=(t, b, 2))
    act = rng.normal(size=(t, b, 2))
    rew = rng.normal(size=(t, b))
    mask = np.ones((t, b))
    if terminate_at is not None:
        mask[terminate_at:, 0] = 0.0
    return EpisodeBatch.from_arrays(obs, act, rew, mask, dtype=torch.float64)


def fake_tasks(m=3, seed=0):
    rng = np.random.default_rng(seed)
    train = [fake_batch(rng, terminate_at=4 if i == 0 else None) for i in range(m)]
    valid = [fake_batch(rng) for _ in range(m)]
    return train, valid


def leaf_params(pol):
    return OrderedDict((k, v.detach().clone().requires_grad_()) for k, v in pol.params().items())


def post_loss_fn(maml, train, valid, old, first_order=False, weights=None):
    def f(params):
        ad = maml.adapt_tasks(train, params, first_order=first_order)
        return maml.surrogate(ad, valid, old=old, task_weights=weights)[0]
    return f


def reference_old(maml, train, valid):
    with torch.enable_grad():
        ad = maml.adapt_tasks(train, None, first_order=True)
    return maml.surrogate(OrderedDict((k, v.detach()) for k, v in ad.items()), valid)[3]


def test_meta_gradient_matches_finite_differences():
    pol = tiny_policy()
    maml = MAMLTRPO(pol, fast_lr=0.5)
    train, valid = fake_tasks()
    old = reference_old(maml, train, valid)
    f = post_loss_fn(maml, train, valid, old)
    params = leaf_params(pol)
    grad = flat(torch.autograd.grad(f(params), list(params.values())))
    theta = flat(v.detach() for v in params.values())
    eps = 1e-6
    fd = torch.zeros_like(theta)
    sizes = [v.numel() for v in params.values()]
    for j in range(theta.numel()):
        vals = []
        for sgn in (1.0, -1.0):
            th = theta.clone()
            th[j] += sgn * eps
            chunks = torch.split(th, sizes)
            p = OrderedDict((k, c.view_as(v).requires_grad_())
                            for (k, v), c in zip(params.items(), chunks))
            vals.append(float(f(p).detach()))
        fd[j] = (vals[0] - vals[1]) / (2 * eps)
    assert torch.allclose(grad, fd, rtol=1e-5, atol=1e-8), (grad - fd).abs().max()
    # the second-order terms matter here: the first-order gradient is measurably different
    fo = flat(torch.autograd.grad(post_loss_fn(maml, train, valid, old, True)(params),
                                  list(params.values())))
    assert (fo - fd).norm() > 1e-3 * fd.norm()


def test_first_order_equals_its_definition():
    pol = tiny_policy(1)
    maml = MAMLTRPO(pol, fast_lr=0.3, first_order=True)
    train, valid = fake_tasks(seed=1)
    old = reference_old(maml, train, valid)
    params = leaf_params(pol)
    g_fo = flat(torch.autograd.grad(post_loss_fn(maml, train, valid, old, True)(params),
                                    list(params.values())))
    # definition: gradient of the post-adaptation loss wrt the adapted parameters,
    # averaged over tasks, applied at the meta-parameters
    m = len(train)
    total = None
    for i in range(m):
        ad = adapt(pol, params, train[i], 0.3, first_order=True)
        ad = OrderedDict((k, v.detach().requires_grad_()) for k, v in ad.items())
        st = OrderedDict((k, v.unsqueeze(0)) for k, v in ad.items())
        old_i = tuple(o[i:i + 1] for o in old)
        loss_i = maml.surrogate(st, [valid[i]], old=old_i)[0]
        g = flat(torch.autograd.grad(loss_i, list(ad.values()))) / m
        total = g if total is None else total + g
    assert torch.allclose(g_fo, total, rtol=1e-9, atol=1e-12)


def test_adapt_returns_new_params_and_does_not_mutate():
    pol = tiny_policy()
    before = {k: v.detach().clone() for k, v in pol.params().items()}
    train, _ = fake_tasks()
    new = adapt(pol, None, train[0], 0.1)
    assert set(new) == set(before)
    assert all(not torch.equal(new[k].detach(), before[k]) for k in new)
    assert all(new[k].requires_grad and new[k].grad_fn is not None for k in new)
    for k, v in pol.params().items():
        assert torch.equal(v.detach(), before[k]) and v.grad is None
    maml = MAMLTRPO(pol)
    ad = maml.adapt_tasks(train)
    assert ad["log_std"].shape == (3, 2)
    for k, v in pol.params().items():
        assert torch.equal(v.detach(), before[k])
    # the log-std is adapted too (all parameters take the inner step)
    assert not torch.allclose(ad["log_std"].detach(), before["log_std"].expand(3, 2))


def test_stacked_adaptation_equals_per_task():
    pol = tiny_policy()
    train, _ = fake_tasks()
    st = adapt_stacked(pol, pol.expand_params(3), train, 0.2)
    for i in range(3):
        one = adapt(pol, None, train[i], 0.2)
        for k in one:
            assert torch.allclose(st[k][i], one[k], atol=1e-12)


def test_adaptation_lowers_inner_loss_on_point_goal():
    torch.manual_seed(0)
    pol = GaussianMLPPolicy(2, 2, hidden=(32, 32))
    s = BatchSampler("point_goal", 10, 30, seed=0)
    tasks = s.sample_tasks(3, np.random.default_rng(0))
    for eps in s.sample(pol, tasks):
        before = float(inner_loss(pol, None, eps).detach())
        adapted = adapt(pol, None, eps, 0.01, first_order=True)
        after = float(inner_loss(pol, adapted, eps).detach())
        assert after < before


def test_conjugate_gradient_solves_spd_system():
    g = torch.Generator().manual_seed(0)
    b_mat = torch.randn(6, 6, generator=g, dtype=torch.float64)
    a = b_mat @ b_mat.T + 0.5 * torch.eye(6, dtype=torch.float64)
    b = torch.randn(6, generator=g, dtype=torch.float64)
    x = conjugate_gradient(lambda v: a @ v, b, iters=10)
    assert torch.allclose(x, torch.linalg.solve(a, b), atol=1e-8)
    with pytest.raises(ValueError, match="iters"):
        conjugate_gradient(lambda v: a @ v, b, iters=0)
    for iters in (1, 3, 10):       # A x from the residual equals the explicit product
        x, ax = conjugate_gradient(lambda v: a @ v, b, iters=iters, return_product=True)
        assert torch.allclose(ax, a @ x, atol=1e-10)


@pytest.mark.parametrize("first_order", [False, True])
def test_kl_hvp_methods_agree_and_match_finite_differences(first_order):
    pol = tiny_policy(2)
    maml = MAMLTRPO(pol, fast_lr=0.4, first_order=first_order, cg_damping=0.0)
    train, valid = fake_tasks(seed=2)
    params = list(pol.parameters())
    ad = maml.adapt_tasks(train)
    v = torch.randn(sum(p.numel() for p in params), dtype=torch.float64,
                    generator=torch.Generator().manual_seed(3))
    h_f = maml.kl_hvp(ad, valid, params, "fisher")(v)
    h_a = maml.kl_hvp(maml.adapt_tasks(train), valid, params, "autograd")(v)
    assert torch.allclose(h_f, h_a, rtol=1e-8, atol=1e-12)
    # finite differences of the KL gradient (old policy fixed at the current parameters)
    old = maml.surrogate(maml.adapt_tasks(train), valid)[3]
    theta = flat(p.detach() for p in params).clone()
    sizes = [p.numel() for p in params]
    eps = 1e-5

    ad0 = OrderedDict((k, x.detach()) for k, x in maml.adapt_tasks(train).items())

    def grad_kl(th):
        ps = [c.view_as(p).clone().requires_grad_() for p, c in zip(params, th.split(sizes))]
        d = OrderedDict(zip(pol.param_names(), ps))
        if first_order:
            # first order: d theta' / d theta = I, so the curvature is the KL Hessian wrt the
            # adapted parameters: shift them all by (theta - theta_0)
            a2 = OrderedDict((k, ad0[k] + (d[k] - d[k].detach()) + (d[k].detach() - p0))
                             for (k, p0) in zip(pol.param_names(), p_split))
        else:
            a2 = maml.adapt_tasks(train, d)
        kl = maml.surrogate(a2, valid, old=old)[1]
        return flat_grad(kl, ps)
    p_split = [c.view_as(p) for p, c in zip(params, theta.split(sizes))]
    fd = (grad_kl(theta + eps * v) - grad_kl(theta - eps * v)) / (2 * eps)
    assert torch.allclose(h_f, fd, rtol=1e-5, atol=1e-9)


def test_task_weight_reaches_its_task_term():
    pol = tiny_policy()
    maml = MAMLTRPO(pol, fast_lr=0.3)
    train, valid = fake_tasks(seed=4)
    old = reference_old(maml, train, valid)
    params = leaf_params(pol)

    def grad(weights, valid_eps=valid):
        f = post_loss_fn(maml, train, valid_eps, old, weights=weights)
        return flat(torch.autograd.grad(f(params), list(params.values())))
    g_all = grad(None)
    g_no2 = grad(np.array([1.0, 1.0, 0.0]))
    assert not torch.allclose(g_all, g_no2)
    # weight 0: task 2's data no longer matter
    rng = np.random.default_rng(9)
    valid_changed = valid[:2] + [fake_batch(rng)]
    assert torch.allclose(g_no2, grad(np.array([1.0, 1.0, 0.0]), valid_changed), atol=1e-12)
    # contributions are linear in the weights: g(w) = sum_i w_i g(e_i)
    e = [grad(np.eye(3)[i]) for i in range(3)]
    w = np.array([0.5, 2.0, -1.0])
    assert torch.allclose(grad(w), sum(wi * ei for wi, ei in zip(w, e)), atol=1e-12)
    assert torch.allclose(g_all, e[0] + e[1] + e[2], atol=1e-12)


def test_bad_task_weights_raise():
    pol = tiny_policy()
    maml = MAMLTRPO(pol)
    train, valid = fake_tasks()
    with pytest.raises(ValueError, match="shape"):
        maml.step(train, valid, task_weights=np.ones(2))
    with pytest.raises(ValueError, match="finite"):
        maml.step(train, valid, task_weights=np.array([1.0, np.nan, 1.0]))


def test_trpo_step_respects_kl_and_improves_surrogate():
    pol = tiny_policy()
    maml = MAMLTRPO(pol, fast_lr=0.2, max_kl=0.01)
    train, valid = fake_tasks(seed=5)
    before = flat(p.detach() for p in pol.parameters()).clone()
    stats = maml.step(train, valid)
    after = flat(p.detach() for p in pol.parameters())
    assert stats["accepted"]
    assert 0.0 < stats["kl"] <= 0.01 and stats["surrogate_improvement"] > 0
    assert not torch.equal(before, after)
    # all-zero weights: zero gradient, no update
    stats = maml.step(train, valid, task_weights=np.zeros(3))
    assert not stats["accepted"] and torch.equal(after,
                                                 flat(p.detach() for p in pol.parameters()))


def test_stacked_episodes_need_same_shape():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="share"):
        StackedEpisodes.from_list([fake_batch(rng, t=5), fake_batch(rng, t=6)])


def test_bad_maml_args():
    pol = tiny_policy()
    with pytest.raises(ValueError, match="step_size"):
        MAMLTRPO(pol, fast_lr=-0.1)
    with pytest.raises(ValueError, match="max_kl"):
        MAMLTRPO(pol, max_kl=0.0)
    with pytest.raises(ValueError, match="hvp_method"):
        MAMLTRPO(pol, hvp_method="exact")
    with pytest.raises(ValueError, match="step_size"):
        adapt(pol, None, fake_tasks()[0][0], step_size=float("nan"))


def test_maml_raises_post_adaptation_return_on_point_goal():
    cfg = MAMLConfig(meta_batch_size=10, trajs_per_task=10, horizon=50, num_iterations=8,
                     hidden_sizes=(32, 32), seed=0, eval_num_tasks=10, eval_trajs_per_task=10,
                     eval_inner_steps=1, checkpoint_interval=0)
    trainer = Trainer(cfg)
    before = trainer.evaluate().mean(axis=1)
    trainer.train()
    after = trainer.evaluate().mean(axis=1)
    # measured for this seed: about -37 -> -17 after one adaptation step
    assert after[1] > before[1] + 8.0
    assert trainer.history[-1]["post_return"] > trainer.history[0]["post_return"] + 8.0
    assert all(0.0 <= r["kl"] <= cfg.max_kl for r in trainer.history)


def test_evaluate_adaptation_shape_and_errors():
    torch.manual_seed(0)
    pol = GaussianMLPPolicy(2, 2, hidden=(8,))
    s = BatchSampler("point_goal", 3, 10, seed=0)
    tasks = s.sample_tasks(2, np.random.default_rng(0))
    out = evaluate_adaptation(pol, s, tasks, num_steps=2)
    assert out.shape == (3, 2) and np.isfinite(out).all()
    with pytest.raises(ValueError, match="num_steps"):
        evaluate_adaptation(pol, s, tasks, num_steps=-1)


def test_packing_of_masked_rows_preserves_losses():
    rng = np.random.default_rng(11)
    batches = [fake_batch(rng, t=8, b=3) for _ in range(2)]
    for i, e in enumerate(batches):     # every trajectory ends early, at different times
        e.mask[5 - i:, 0] = 0.0
        e.mask[3 + i:, 1] = 0.0
        e.mask[6:, 2] = 0.0
    st = StackedEpisodes.from_list(batches, torch.float64)
    assert st.obs.shape[1] == max(int(e.mask.sum()) for e in batches) < 24
    assert torch.equal(st.count, torch.tensor([float(e.mask.sum()) for e in batches],
                                              dtype=torch.float64))
    pol = tiny_policy()
    from aedist_ros.learn.maml import inner_losses_stacked
    packed = inner_losses_stacked(pol, pol.expand_params(2), st)
    for i, e in enumerate(batches):
        assert torch.allclose(packed[i], inner_loss(pol, None, e), atol=1e-12)


def test_step_checks_number_of_inner_steps():
    pol = tiny_policy()
    train, valid = fake_tasks()
    with pytest.raises(ValueError, match="num_inner_steps=2"):
        MAMLTRPO(pol, num_inner_steps=2).step(train, valid)
    stats = MAMLTRPO(pol, num_inner_steps=0).step([], valid)    # multi-task TRPO
    assert stats["accepted"]


def test_from_config_takes_every_trpo_and_inner_setting():
    from aedist_ros.learn.experts import ExpertConfig
    policy = GaussianMLPPolicy(3, 2, (8,))
    cfg = MAMLConfig(fast_lr=0.05, num_inner_steps=2, first_order=True, max_kl=0.02,
                     cg_iters=7, cg_damping=1e-4, ls_backtrack_ratio=0.5, ls_max_steps=9,
                     hvp_method="autograd")
    m = MAMLTRPO.from_config(policy, cfg)
    assert (m.fast_lr, m.num_inner_steps, m.first_order, m.max_kl, m.cg_iters, m.cg_damping,
            m.ls_backtrack_ratio, m.ls_max_steps, m.hvp_method) == \
        (0.05, 2, True, 0.02, 7, 1e-4, 0.5, 9, "autograd")
    assert MAMLTRPO.from_config(policy, cfg, num_inner_steps=0).num_inner_steps == 0
    e = MAMLTRPO.from_config(policy, ExpertConfig(max_kl=0.03), num_inner_steps=0)
    assert e.num_inner_steps == 0 and e.max_kl == 0.03


def test_gradient_direction_steps_along_the_meta_gradient_within_the_trust_region():
    """outer_direction='gradient': the step is the meta-gradient itself, scaled to max_kl by
    the curvature along it (the step the reference's optimizer takes in effect)."""
    from aedist_ros.learn.trpo import flat_grad, gradient_step
    pol = tiny_policy()
    maml = MAMLTRPO(pol, fast_lr=0.2, max_kl=0.01, outer_direction="gradient")
    train, valid = fake_tasks(seed=5)
    params = list(pol.parameters())
    with torch.enable_grad():
        ad = maml.adapt_tasks(train, None, False)
        loss = maml.surrogate(ad, valid)[0]
        g = flat_grad(loss, params, retain_graph=True)
        hvp = maml.kl_hvp(ad, valid, params)
        step, expected = gradient_step(g, hvp, 0.01)
        shs = float(torch.dot(step, hvp(step)))
    assert float(torch.nn.functional.cosine_similarity(step, g, dim=0)) == pytest.approx(1.0)
    assert shs == pytest.approx(0.02, rel=1e-6) and expected > 0
    before = flat(p.detach() for p in pol.parameters()).clone()
    stats = maml.step(train, valid)
    moved = before - flat(p.detach() for p in pol.parameters())
    assert stats["accepted"] and 0.0 < stats["kl"] <= 0.01 and stats["surrogate_improvement"] > 0
    assert float(torch.nn.functional.cosine_similarity(moved, g, dim=0)) == pytest.approx(1.0)
    natural = MAMLTRPO(tiny_policy(), fast_lr=0.2, max_kl=0.01)
    assert natural.outer_direction == "natural"
    with pytest.raises(ValueError, match="outer_direction"):
        MAMLTRPO(tiny_policy(), outer_direction="adam")
    cfg = MAMLConfig(outer_direction="gradient")
    assert MAMLTRPO.from_config(GaussianMLPPolicy(3, 2, (8,)), cfg).outer_direction == "gradient"
    from aedist_ros.learn.config import ConfigError
    with pytest.raises(ConfigError, match="outer_direction"):
        MAMLConfig.from_dict({"outer_direction": "adam"})
