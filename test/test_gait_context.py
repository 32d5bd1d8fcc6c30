"""The gait-context policy (``policy_class: gait_context``, aedist_ros/learn/gait_policy.py) and
the inner step on its context (``inner_params: context``): a fresh one is the gait residual,
the per-sample and stacked forwards agree, the step moves only the context and so the mean only
along the basis, the meta-gradient through it matches finite differences, TRPO takes the
autograd curvature path for it, checkpoints round-trip, the warm start puts it on the line
between two gaits, and bad input is a clear error."""
import copy

import pytest
import torch

from aedist_ros.learn.checkpoint import load_checkpoint, save_checkpoint
from aedist_ros.learn.gait_policy import (GaitContextPolicy, GaitResidualPolicy, make_policy,
                                          policy_class_name)
from aedist_ros.learn.maml import MAMLTRPO, adapt, adapt_stacked
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.trpo import flat
from test_learn_curvature import episodes  # toy episodes: obs 3, act 2
from test_learn_inner_params import meta_gradient_and_finite_differences

torch.set_num_threads(1)


def policy(seed=0, k=1):
    torch.manual_seed(seed)
    pol = GaitContextPolicy(3, 2, hidden=(6, 5), activation="tanh", init_std=0.8,
                            control="landing", context_dim=k).double()
    with torch.no_grad():           # a trained-looking one: output layer, basis, context set
        for p in (pol.mu.weight, pol.mu.bias, pol.context_basis, pol.context):
            p.copy_(0.5 * torch.randn_like(p))
    return pol


def test_fresh_policy_is_the_gait_residual_and_names_extend_it():
    torch.manual_seed(0)
    ctx = GaitContextPolicy(3, 2, hidden=(6,), context_dim=2)
    torch.manual_seed(0)
    res = GaitResidualPolicy(3, 2, hidden=(6,))
    obs = torch.randn(7, 3)
    assert torch.equal(ctx.mean_log_std(obs)[0], res.mean_log_std(obs)[0])
    assert set(ctx.param_names()) == set(res.param_names()) | {"context", "context_basis"}
    assert tuple(ctx.context_basis.shape) == (2, 2) and policy_class_name(ctx) == "gait_context"
    assert ctx.spec()["context_dim"] == 2
    made = make_policy("gait_context", 3, 2, (6,), "tanh", 0.3, {"control": "landing"})
    assert isinstance(made, GaitContextPolicy) and made.control == "landing"


@pytest.mark.parametrize("k", [1, 3])
def test_mean_adds_basis_times_context_and_stacked_agrees(k):
    pol = policy(1, k)
    obs = torch.randn(4, 3, dtype=torch.float64)
    p = pol.params()
    plain = torch.nn.functional.linear(
        torch.tanh(torch.nn.functional.linear(
            torch.tanh(torch.nn.functional.linear(obs, p["layers.0.weight"], p["layers.0.bias"])),
            p["layers.1.weight"], p["layers.1.bias"])), p["mu.weight"], p["mu.bias"])
    mean, _ = pol.mean_log_std(obs)
    assert torch.allclose(mean, plain + p["context_basis"] @ p["context"], atol=1e-12)
    other = policy(2, k).params()
    st = pol.stack_params([p, other])
    m_st, ls_st = pol.mean_log_std_stacked(torch.stack([obs, obs]), st)
    for i, q in enumerate((p, other)):
        assert torch.allclose(m_st[i], pol.mean_log_std(obs, q)[0], rtol=0, atol=1e-12)
        assert torch.equal(ls_st[i, 0], q["log_std"])


def test_context_step_moves_only_the_context_along_the_basis():
    pol = policy(3)
    before = {k: v.detach().clone() for k, v in pol.params().items()}
    train, _ = episodes(1)
    new = adapt(pol, None, train[0][0], 0.3, inner_params="context")
    assert [k for k in new if not torch.equal(new[k].detach(), before[k])] == ["context"]
    obs = torch.randn(5, 3, dtype=torch.float64)
    shift = pol.mean_log_std(obs, new)[0] - pol.mean_log_std(obs)[0]
    dz = (new["context"] - before["context"]).detach()
    assert torch.allclose(shift, (before["context_basis"] @ dz).expand_as(shift), atol=1e-12)
    # the step is the bias gradient projected on the basis: dz = -alpha B^T g_bias
    g_bias = adapt(pol, None, train[0][0], 1.0, inner_params="mu_bias")["mu.bias"] - \
        before["mu.bias"]
    assert torch.allclose(dz, 0.3 * before["context_basis"].T @ g_bias.detach(), atol=1e-12)
    st = adapt_stacked(pol, pol.expand_params(3), train[0], 0.3, inner_params="context")
    for i in range(3):
        one = adapt(pol, None, train[0][i], 0.3, inner_params="context")
        assert torch.allclose(st["context"][i], one["context"], rtol=0, atol=1e-12)


def test_meta_gradient_through_the_context_step_matches_finite_differences():
    pol = policy(4)
    maml = MAMLTRPO(pol, fast_lr=0.4, inner_params="context")
    assert not maml.uses_curvature       # its forward is not the MLP's: the autograd path
    train, valid = episodes(1, seed=1)
    grad, fd, _, _ = meta_gradient_and_finite_differences(maml, pol, train, valid)
    assert torch.allclose(grad, fd, rtol=1e-5, atol=1e-8), (grad - fd).abs().max()


def test_trpo_step_improves_and_keeps_the_kl_bound():
    pol = policy(5)
    maml = MAMLTRPO(pol, fast_lr=0.3, inner_params="context", max_kl=0.01)
    train, valid = episodes(1, seed=2)
    before = flat(x.detach() for x in pol.parameters()).clone()
    stats = maml.step(train, valid)
    assert stats["accepted"] and stats["kl"] <= 0.01 * 1.5
    assert stats["loss_after"] < stats["loss_before"]
    assert not torch.equal(flat(x.detach() for x in pol.parameters()), before)


def test_checkpoint_round_trip(tmp_path):
    pol = policy(6, 2).float()
    path = save_checkpoint(tmp_path / "c.safetensors", pol, {"inner_params": "context"})
    ck = load_checkpoint(path)
    back = ck.make_policy()
    assert isinstance(back, GaitContextPolicy) and back.context_dim == 2
    for k, v in pol.params().items():
        assert torch.equal(back.params()[k], v.detach())
    # a gait-residual checkpoint does not load into a context policy (names differ)
    res = GaitResidualPolicy(3, 2, hidden=(6, 5))
    p2 = save_checkpoint(tmp_path / "r.safetensors", res, {})
    with pytest.raises(Exception, match="missing parameters"):
        load_checkpoint(p2, copy.deepcopy(pol))


def test_bad_input_is_a_clear_error():
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="context_dim must be a positive integer"):
            GaitContextPolicy(3, 2, context_dim=bad)
    train, _ = episodes(1)
    plain = GaussianMLPPolicy(3, 2, hidden=(4,)).double()
    with pytest.raises(ValueError, match="inner_params 'context' needs parameter"):
        adapt(plain, None, train[0][0], 0.1, inner_params="context")


def test_warm_start_puts_the_context_on_the_line_between_two_gaits(tmp_path, capsys):
    import importlib.util
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location(
        "warmstart", root / "scripts" / "tensegrity_maml_warmstart.py")
    ws = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ws)
    torch.manual_seed(0)
    a, b = GaitResidualPolicy(3, 2, hidden=(6, 5)), GaitResidualPolicy(3, 2, hidden=(6, 5))
    with torch.no_grad():
        a.mu.bias.copy_(torch.tensor([1.0, -1.0]))
        b.mu.bias.copy_(torch.tensor([3.0, 0.0]))
        a.log_std.fill_(-2.0)
    pa = save_checkpoint(tmp_path / "a.safetensors", a, {})
    pb = save_checkpoint(tmp_path / "b.safetensors", b, {})
    ctx = GaitContextPolicy(3, 2, hidden=(6, 5))
    ws.set_context_line(ctx, str(pa), [str(pb)], [0.25])
    mean, log_std = ctx.mean_log_std(torch.zeros(1, 3))
    assert torch.allclose(mean[0], torch.tensor([1.5, -0.75]))
    assert torch.allclose(log_std, torch.full((2,), -2.0))
    assert torch.equal(ctx.layers[0].weight, a.layers[0].weight)
    with pytest.raises(ValueError, match="one --start per --toward"):
        ws.set_context_line(ctx, str(pa), [str(pb)], [])
    with pytest.raises(ValueError, match="needs a preset with policy_class: gait_context"):
        ws.set_context_line(GaitResidualPolicy(3, 2, hidden=(6, 5)), str(pa), [str(pb)], [0.5])
    wide = GaitContextPolicy(3, 2, hidden=(7, 5))
    with pytest.raises(Exception, match="does not fit the preset's policy"):
        ws.set_context_line(wide, str(pa), [str(pb)], [0.5])


def test_random_basis_is_the_class_init_with_a_seeded_line_of_the_given_length():
    import importlib.util
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location(
        "warmstart", root / "scripts" / "tensegrity_maml_warmstart.py")
    ws = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ws)
    a, b = (GaitContextPolicy(3, 4, hidden=(6, 5), context_dim=2) for _ in range(2))
    with torch.no_grad():
        a.context.fill_(0.7)
    ws.set_random_basis(a, 3, norm=2.5)
    ws.set_random_basis(b, 3, norm=2.5)
    assert torch.equal(a.context_basis, b.context_basis)         # seeded
    assert torch.allclose(a.context_basis.norm(dim=0), torch.full((2,), 2.5))
    assert torch.equal(a.context, torch.zeros(2))
    mean, _ = a.mean_log_std(torch.zeros(1, 3))
    assert torch.equal(mean, torch.zeros(1, 4))                 # the class's own gait
    ws.set_random_basis(b, 4, norm=2.5)
    assert not torch.equal(a.context_basis, b.context_basis)
    with pytest.raises(ValueError, match="--basis-norm must be a positive number"):
        ws.set_random_basis(a, 3, norm=0.0)
    with pytest.raises(ValueError, match="needs a preset with policy_class: gait_context"):
        ws.set_random_basis(GaitResidualPolicy(3, 2, hidden=(6, 5)), 0)
