"""Meta-SGD (``learn_inner_lr``, aedist_ros/learn/maml.py): the inner step size is a per-entry
meta-parameter. Its meta-gradient matches finite differences, the exact 'fisher' curvature
(with the step size's block) equals autograd's, the TRPO step moves it, checkpoints keep it,
a resumed run continues it, and the adaptation protocol (train_maml's evaluation, adapt_maml,
evaluate_policy, the online adapter) steps with it; bad values are clear errors."""
import copy
import json
from collections import OrderedDict
from types import SimpleNamespace

import pytest
import torch

from aedist_ros.learn.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from aedist_ros.learn.config import ConfigError, MAMLConfig
from aedist_ros.learn.maml import MAMLTRPO, adapt, adapt_stacked, check_step_size
from aedist_ros.learn.trpo import flat, flat_grad
from test_learn_curvature import episodes  # the same toy episodes
from test_learn_inner_params import check_curvature_equals_autograd, policy

torch.set_num_threads(1)


def meta_sgd(pol, subset, steps=1, first_order=False, seed=0, **kw):
    """A Meta-SGD MAMLTRPO whose step size is no longer uniform (so tests see its shape)."""
    maml = MAMLTRPO(pol, fast_lr=0.3, num_inner_steps=steps, first_order=first_order,
                    inner_params=subset, learn_inner_lr=True, **kw)
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for a in maml.inner_lr.values():
            a.add_(0.2 * torch.rand(a.shape, generator=gen, dtype=a.dtype))
    return maml


def test_default_is_off_and_init_is_fast_lr():
    assert MAMLConfig().learn_inner_lr is False
    pol = policy()
    assert MAMLTRPO(pol).inner_lr is None
    maml = MAMLTRPO(pol, fast_lr=0.25, inner_params="mu_bias", learn_inner_lr=True)
    assert list(maml.inner_lr) == ["mu.bias"]
    assert torch.equal(maml.inner_lr["mu.bias"], torch.full((2,), 0.25, dtype=torch.float64))
    assert maml.meta_parameters()[-1] is maml.inner_lr["mu.bias"]
    # without inner steps (the pretrained baseline) there is nothing to learn
    assert MAMLTRPO(pol, num_inner_steps=0, learn_inner_lr=True).inner_lr is None
    cfg = MAMLConfig(learn_inner_lr=True, inner_params="mu_bias")
    assert MAMLTRPO.from_config(pol, cfg).inner_lr is not None


def test_a_per_entry_step_is_elementwise():
    pol = policy()
    train, _ = episodes(1)
    lr = {"mu.bias": torch.tensor([0.0, 0.7], dtype=torch.float64)}
    new = adapt(pol, None, train[0][0], lr, inner_params="mu_bias")
    ref = adapt(pol, None, train[0][0], 0.7, inner_params="mu_bias")
    b = pol.mu.bias.detach()
    assert torch.equal(new["mu.bias"][0].detach(), b[0])
    assert torch.allclose(new["mu.bias"][1], ref["mu.bias"][1], rtol=0, atol=1e-14)
    st = adapt_stacked(pol, pol.expand_params(3), train[0], lr, inner_params="mu_bias")
    assert torch.allclose(st["mu.bias"][0], new["mu.bias"], rtol=0, atol=1e-14)


@pytest.mark.parametrize("subset", ["mu_bias", "all"])
def test_meta_gradient_matches_finite_differences(subset):
    pol = policy(1)
    maml = meta_sgd(pol, subset, seed=1)
    train, valid = episodes(1, seed=1)
    with torch.enable_grad():
        ad = maml.adapt_tasks(train, None, first_order=True)
    old = maml.surrogate(OrderedDict((k, v.detach()) for k, v in ad.items()), valid)[3]
    params = maml.meta_parameters()

    def f():
        return maml.surrogate(maml.adapt_tasks(train), valid, old=old)[0]
    grad = flat_grad(f(), params)
    theta = flat(p.detach() for p in params).clone()
    from aedist_ros.learn.trpo import set_flat_params
    n_pol = sum(p.numel() for p in pol.parameters())
    # every step-size entry, and a few policy entries
    idx = list(range(n_pol, theta.numel())) + [0, n_pol - 3, n_pol - 1]
    eps = 1e-6
    for j in idx:
        vals = []
        for sgn in (1.0, -1.0):
            th = theta.clone()
            th[j] += sgn * eps
            set_flat_params(params, th)
            vals.append(float(f().detach()))
        set_flat_params(params, theta)
        fd = (vals[0] - vals[1]) / (2 * eps)
        assert grad[j].item() == pytest.approx(fd, rel=1e-5, abs=1e-8), j
    assert grad[n_pol:].abs().max() > 1e-4      # the step size does get a gradient


@pytest.mark.parametrize("subset", ["mu_bias", "mu_bias_log_std", "all"])
@pytest.mark.parametrize("steps,first_order", [(1, False), (1, True), (2, False), (2, True)])
@pytest.mark.parametrize("activation", ["relu", "tanh"])
def test_fisher_curvature_equals_autograd_with_the_step_size(subset, steps, first_order,
                                                             activation):
    pol = policy(2, activation)
    maml = meta_sgd(pol, subset, steps, first_order, seed=3, cg_damping=0.0)
    train, valid = episodes(steps, seed=2)
    check_curvature_equals_autograd(maml, train, valid, maml.meta_parameters(),
                                    given_adapted=(False, True))


def test_trpo_step_same_with_fisher_and_fisher_autograd_and_moves_the_step_size():
    pol = policy(3)
    train, valid = episodes(1, seed=4)
    out = {}
    for method in ("fisher", "fisher_autograd"):
        p = copy.deepcopy(pol)
        maml = meta_sgd(p, "mu_bias", seed=5, hvp_method=method)
        before = maml.inner_lr["mu.bias"].detach().clone()
        assert maml.uses_curvature == (method == "fisher")
        stats = maml.step(train, valid)
        lr = maml.inner_lr["mu.bias"].detach().clone()
        out[method] = (stats, flat(x.detach() for x in p.parameters()), lr)
    (s1, p1, a1), (s2, p2, a2) = out["fisher"], out["fisher_autograd"]
    assert s1["accepted"] and torch.allclose(p1, p2, rtol=0, atol=1e-10)
    assert torch.allclose(a1, a2, rtol=0, atol=1e-10)
    assert not torch.allclose(a1, before)
    assert s1["loss_after"] == pytest.approx(s2["loss_after"], rel=1e-8, abs=1e-12)


def test_bad_values_are_clear_errors():
    pol = policy()
    train, _ = episodes(1)
    with pytest.raises(ConfigError, match="learn_inner_lr"):
        MAMLConfig(learn_inner_lr="yes").check()
    with pytest.raises(ValueError, match="learn_inner_lr must be true or false, got 1"):
        MAMLTRPO(pol, learn_inner_lr=1)
    with pytest.raises(ValueError, match="inner_lr .* needs learn_inner_lr=True"):
        MAMLTRPO(pol, inner_lr={"mu.bias": torch.zeros(2)})
    with pytest.raises(ValueError, match=r"one tensor for each adapted parameter \(mu.bias\), "
                                         r"got log_std"):
        adapt(pol, None, train[0][0], {"log_std": torch.zeros(2)}, inner_params="mu_bias")
    with pytest.raises(ValueError, match=r"step size of 'mu.bias' has shape \(3,\), the "
                                         r"parameter \(2,\)"):
        adapt(pol, None, train[0][0], {"mu.bias": torch.zeros(3)}, inner_params="mu_bias")
    with pytest.raises(ValueError, match="'mu.bias' must be a finite tensor"):
        check_step_size({"mu.bias": torch.tensor([1.0, float("nan")])}, ["mu.bias"])
    with pytest.raises(ValueError, match="step_size must be a finite number >= 0"):
        adapt(pol, None, train[0][0], -0.1)


def test_checkpoint_keeps_the_step_size(tmp_path):
    pol = policy()
    lr = OrderedDict([("mu.bias", torch.tensor([0.1, 0.9], dtype=torch.float64))])
    path = save_checkpoint(tmp_path / "c.safetensors", pol, inner_lr=lr)
    ck = load_checkpoint(path)
    assert list(ck.inner_lr) == ["mu.bias"] and torch.equal(ck.inner_lr["mu.bias"],
                                                            lr["mu.bias"])
    assert load_checkpoint(save_checkpoint(tmp_path / "d.safetensors", pol)).inner_lr == {}
    with pytest.raises(CheckpointError, match="inner_lr entry 'mu.bias' of shape"):
        save_checkpoint(tmp_path / "e.safetensors", pol, inner_lr={"mu.bias": torch.ones(5)})


def test_trainer_saves_resumes_and_the_protocols_use_it(tmp_path, capsys):
    from aedist_ros.learn.adapt import main as adapt_main
    from aedist_ros.learn.evaluate import adapt_params
    from aedist_ros.learn.online import OnlineAdapter
    from aedist_ros.learn.train import Trainer
    from aedist_ros.sim import make_env
    cfg = MAMLConfig(inner_params="mu_bias", learn_inner_lr=True, fast_lr=0.2,
                     meta_batch_size=2, trajs_per_task=2, horizon=5, hidden_sizes=(8,),
                     num_iterations=2, checkpoint_interval=0, eval_interval=1,
                     eval_num_tasks=2, eval_trajs_per_task=2, eval_inner_steps=1)
    run = tmp_path / "run"
    tr = Trainer(cfg, run)
    tr.train(1)
    ck_path = run / "checkpoints" / "last.safetensors"
    ck = load_checkpoint(ck_path)
    assert torch.allclose(ck.inner_lr["mu.bias"], tr.maml.inner_lr["mu.bias"].detach().float())
    assert "inner_lr_mean" in json.loads((run / "curve.json").read_text())[0]
    # resume continues from the saved step size, and its iteration is that of a straight run
    straight = Trainer(cfg, tmp_path / "straight")
    straight.train(2)
    resumed = Trainer(cfg, run, resume=True)
    assert torch.equal(resumed.maml.inner_lr["mu.bias"].detach(),
                       ck.inner_lr["mu.bias"].to(torch.float32))
    resumed.train(2)
    assert torch.allclose(resumed.maml.inner_lr["mu.bias"], straight.maml.inner_lr["mu.bias"])
    # a resume of a fixed-step checkpoint as Meta-SGD is refused (config differs)
    fixed = Trainer(cfg.replace(learn_inner_lr=False), tmp_path / "fixed")
    fixed.train(1)
    with pytest.raises(CheckpointError, match="learn_inner_lr"):
        Trainer(cfg, tmp_path / "fixed", resume=True)
    # init_checkpoint of a Meta-SGD run carries its step size over
    ck = load_checkpoint(ck_path)       # (now the resumed run's, at iteration 2)
    warm = Trainer(cfg.replace(init_checkpoint=str(ck_path)), tmp_path / "warm")
    assert torch.equal(warm.maml.inner_lr["mu.bias"].detach(),
                       ck.inner_lr["mu.bias"].to(torch.float32))
    # evaluate_policy --adapt-steps steps with the learned size, not eval_step_sizes
    with torch.no_grad():
        ck.inner_lr["mu.bias"][0] = 0.0
    pol = ck.make_policy()
    env = make_env("point_goal")
    env.set_task(tr.eval_tasks[0])
    after = adapt_params(pol, ck, env, 1, 0)
    plain = adapt_params(pol, SimpleNamespace(config=ck.config), env, 1, 0)
    env.close()
    assert after["mu.bias"][0] == pol.mu.bias[0]
    assert after["mu.bias"][1] != pol.mu.bias[1] and plain["mu.bias"][0] != pol.mu.bias[0]
    # adapt_maml's MAML row: the learned step size, recorded in the settings
    assert adapt_main(["--checkpoint", str(ck_path), "--tasks", "2", "--steps", "1",
                       "--trajs", "2", "--out", str(tmp_path / "p"), "--quiet"]) == 0
    saved = json.loads((tmp_path / "p" / "adapt.json").read_text())
    assert saved["settings"]["main_learned_step_size_mean"] == pytest.approx(
        float(load_checkpoint(ck_path).inner_lr["mu.bias"].mean()))
    capsys.readouterr()
    # the online adapter (policy_node's core)
    oa = OnlineAdapter(pol, adapt_after=0, inner_params="mu_bias", inner_lr=ck.inner_lr)
    assert torch.equal(oa.inner_lr["mu.bias"], ck.inner_lr["mu.bias"].to(pol.dtype))
    with pytest.raises(ValueError, match="one tensor for each adapted parameter"):
        OnlineAdapter(pol, inner_params="mu_bias", inner_lr={"log_std": torch.zeros(2)})
