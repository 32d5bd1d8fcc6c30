"""BatchSampler / EpisodeBatch / baseline: shapes, masks, returns, advantages, transitions."""
from collections import OrderedDict

import numpy as np
import pytest
import torch

from aedist_ros.learn.baseline import LinearFeatureBaseline, features, fit_predict
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler, EpisodeBatch, discount_cumsum
from aedist_ros.sim import Task

torch.set_num_threads(1)


def policy():
    torch.manual_seed(0)
    return GaussianMLPPolicy(2, 2, hidden=(16,))


def test_sample_shapes_and_tasks():
    s = BatchSampler("point_goal", trajs_per_task=4, horizon=30, seed=0)
    tasks = s.sample_tasks(3, np.random.default_rng(0))
    eps = s.sample(policy(), tasks)
    assert len(eps) == 3
    for e, t in zip(eps, tasks):
        assert e.task == t
        assert e.obs.shape == (30, 4, 2) and e.next_obs.shape == (30, 4, 2)
        assert e.actions.shape == (30, 4, 2)
        for name in ("rewards", "mask", "returns", "advantages", "values", "terminated"):
            assert getattr(e, name).shape == (30, 4)
        assert e.horizon == 30 and e.batch_size == 4


def test_rewards_match_the_task_goal():
    s = BatchSampler("point_goal", trajs_per_task=2, horizon=10, seed=0,
                     env_kwargs={"goal_tolerance": 0.0})
    goal = (0.4, -0.3)
    e = s.sample(policy(), [Task.make("point_goal", goal=goal)])[0]
    dist = np.linalg.norm(e.next_obs.numpy() - np.array(goal), axis=-1)
    assert np.allclose(e.rewards.numpy(), -dist, atol=1e-5)
    assert np.all(e.mask.numpy() == 1.0)
    # positions move by the clipped actions
    step = np.clip(e.actions.numpy(), -0.1, 0.1)
    assert np.allclose(e.next_obs.numpy() - e.obs.numpy(), step, atol=1e-5)


def test_mask_after_termination_and_returns():
    # goal at the origin-adjacent point so that a deterministic policy pushing +x terminates
    pol = policy()
    with torch.no_grad():
        for p in pol.parameters():
            p.zero_()
        pol.mu.bias.copy_(torch.tensor([1.0, 0.0]))
    s = BatchSampler("point_goal", trajs_per_task=2, horizon=12, seed=0, gamma=0.9)
    e = s.sample(pol, [Task.make("point_goal", goal=(0.3, 0.0))], deterministic=True)[0]
    assert e.lengths.tolist() == [3, 3]
    assert e.terminated[2].all() and not e.terminated[:2].any()
    assert float(e.mask[3:].sum()) == 0.0 and float(e.rewards[3:].abs().sum()) == 0.0
    r = e.rewards.numpy()[:, 0].astype(np.float64)
    ret = [sum(0.9 ** k * r[t + k] for k in range(3 - t)) for t in range(3)]
    assert np.allclose(e.returns.numpy()[:3, 0], ret, atol=1e-5)
    assert e.mean_return() == pytest.approx(float(r.sum()), rel=1e-6)
    assert e.num_steps == 6


def test_advantages_normalised_over_valid_steps():
    s = BatchSampler("point_goal", trajs_per_task=5, horizon=20, seed=1)
    for e in s.sample(policy(), s.sample_tasks(2, np.random.default_rng(1))):
        m = e.mask.numpy() > 0
        adv = e.advantages.numpy()
        assert abs(adv[m].mean()) < 1e-5 and abs(adv[m].std() - 1.0) < 1e-3
        assert np.all(adv[~m] == 0.0)


def test_per_task_params_list_and_validation():
    pol = policy()
    s = BatchSampler("point_goal", trajs_per_task=3, horizon=8, seed=0)
    tasks = s.sample_tasks(2, np.random.default_rng(0))
    far = OrderedDict((k, v.detach().clone()) for k, v in pol.params().items())
    far["log_std"] = torch.full((2,), -20.0)      # nearly deterministic
    eps = s.sample(pol, tasks, params=[pol.params(), far])
    a0 = eps[0].actions.numpy()
    a1 = eps[1].actions.numpy()
    assert a0.std() > 0.5 and a1.std(axis=1).max() < 1e-6
    with pytest.raises(ValueError, match="parameter dicts"):
        s.sample(pol, tasks, params=[far])
    with pytest.raises(ValueError, match="at least one task"):
        s.sample(pol, [])
    with pytest.raises(ValueError, match="obs/act dims"):
        s.sample(GaussianMLPPolicy(3, 2), tasks)


def test_seeded_sampling_is_reproducible_and_chunking_equal():
    tasks = BatchSampler("point_goal", 2, 5).sample_tasks(4, np.random.default_rng(0))
    a = BatchSampler("point_goal", 3, 15, seed=7).sample(policy(), tasks)
    b = BatchSampler("point_goal", 3, 15, seed=7).sample(policy(), tasks)
    assert all(torch.equal(x.actions, y.actions) for x, y in zip(a, b))
    c = BatchSampler("point_goal", 3, 15, seed=7, max_envs=6).sample(policy(), tasks)
    assert all(x.obs.shape == y.obs.shape for x, y in zip(a, c))


def test_to_transitions_order_and_consistency():
    s = BatchSampler("point_goal", trajs_per_task=3, horizon=6, seed=0)
    e = s.sample(policy(), s.sample_tasks(1, np.random.default_rng(2)))[0]
    tr = e.to_transitions()
    n = e.num_steps
    assert tr["s"].shape == (n, 2) and tr["a"].shape == (n, 2) and tr["s_next"].shape == (n, 2)
    assert tr["s"].dtype == np.float64 and tr["episode"].dtype == np.int64
    order = tr["episode"] * 1000 + tr["step"]
    assert np.all(np.diff(order) > 0)                     # episode-major, time ascending
    same = (tr["episode"][1:] == tr["episode"][:-1])
    assert np.allclose(tr["s_next"][:-1][same], tr["s"][1:][same])
    assert np.allclose(tr["reward"].sum(), e.episode_returns().sum(), atol=1e-4)


def test_discount_cumsum():
    x = np.array([[1.0, 2.0, 3.0]]).T
    assert np.allclose(discount_cumsum(x, 0.5)[:, 0], [1 + 1 + 0.75, 2 + 1.5, 3])


def test_linear_baseline_fits_linear_targets_exactly():
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(1, 15, 4, 2))
    w = rng.normal(size=8)
    target = features(obs) @ w
    mask = np.ones((1, 15, 4))
    pred = fit_predict(obs, target, mask)
    assert np.allclose(pred, target, atol=1e-3)
    mask[0, 10:, 2] = 0.0
    mask[0, 3:, 0] = 0.0
    noisy = target + np.random.default_rng(1).normal(size=target.shape)
    pred = fit_predict(obs, noisy, mask)
    assert np.all(pred[0, 10:, 2] == 0.0) and np.all(pred[0, 3:, 0] == 0.0)
    ref = LinearFeatureBaseline()
    ref.fit(obs[0], noisy[0], mask[0])         # unbatched fit over the same valid rows
    valid = mask[0] > 0
    assert np.allclose(pred[0][valid], ref.predict(obs[0])[valid], atol=1e-6)
    b = LinearFeatureBaseline()
    assert np.all(b.predict(obs[0]) == 0.0)
    b.fit(obs[0], target[0], np.ones((15, 4)))
    assert np.allclose(b.predict(obs[0]), target[0], atol=1e-3)
    with pytest.raises(ValueError, match="reg_coeff"):
        LinearFeatureBaseline(reg_coeff=-1.0)


def _reference_fit_predict(obs, returns, mask, reg=1e-5):
    # the fit as first written (features concatenated from their parts, the mask product
    # always taken): the fast path must give these values bit for bit
    o = np.clip(obs, -10.0, 10.0)
    u = np.broadcast_to((np.arange(obs.shape[1]) / 100.0)[:, None, None], obs.shape[:-1] + (1,))
    x = torch.from_numpy(np.concatenate([o, o * o, u, u * u, u ** 3, np.ones_like(u)], -1))
    m, y = torch.from_numpy(mask), torch.from_numpy(returns)
    n, f = x.shape[0], x.shape[-1]
    xf, mf, yf = x.reshape(n, -1, f), m.reshape(n, -1), y.reshape(n, -1)
    xp, mp, yp = xf, mf, yf
    valid = mf > 0
    n_max = max(int(valid.sum(1).max()), 1)
    if n_max < mf.shape[1]:
        order = torch.argsort((~valid).to(torch.int8), dim=1, stable=True)[:, :n_max]
        xp = torch.gather(xf, 1, order[..., None].expand(-1, -1, f))
        mp, yp = torch.gather(mf, 1, order), torch.gather(yf, 1, order)
    xmt = (xp * mp[..., None]).transpose(1, 2)
    w = torch.linalg.solve(xmt @ xp + reg * torch.eye(f, dtype=torch.float64),
                           (xmt @ yp[..., None])[..., 0])
    return ((xf @ w[..., None])[..., 0].reshape(y.shape) * m).numpy(), x.numpy()


@pytest.mark.parametrize("shape", [(3, 40, 6, 5), (1, 7, 1, 2), (2, 200, 40, 29)])
def test_features_and_baseline_fit_are_the_reference_bit_for_bit(shape):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=shape) * 6.0                    # some entries beyond the clip
    returns = rng.normal(size=shape[:-1])
    for ended in (False, True):
        mask = np.ones(shape[:-1])
        if ended:
            mask[:, shape[1] // 2:, 0] = 0.0
            mask[-1, 2:, :] = 0.0
        ref, ref_x = _reference_fit_predict(obs, returns, mask)
        assert features(obs).tobytes() == ref_x.tobytes()
        assert fit_predict(obs, returns, mask).tobytes() == ref.tobytes()


def test_episode_batch_from_arrays_validation():
    obs = np.zeros((5, 2, 3))
    with pytest.raises(ValueError, match="actions"):
        EpisodeBatch.from_arrays(obs, np.zeros((4, 2, 1)), np.zeros((5, 2)), np.ones((5, 2)))
    with pytest.raises(ValueError, match="mask"):
        EpisodeBatch.from_arrays(obs, np.zeros((5, 2, 1)), np.zeros((5, 2)), np.ones((5, 3)))
    e = EpisodeBatch.from_arrays(obs, np.zeros((5, 2, 1)), np.ones((5, 2)), np.ones((5, 2)),
                                 dtype=torch.float64)
    assert e.obs.dtype == torch.float64 and e.mean_return() == 5.0


def test_bad_sampler_args():
    with pytest.raises(ValueError, match="trajs_per_task"):
        BatchSampler("point_goal", 0, 10)
    with pytest.raises(ValueError, match="horizon"):
        BatchSampler("point_goal", 2, 0)
    with pytest.raises(ValueError, match="unknown task family"):
        BatchSampler("pointy", 2, 10)
    with pytest.raises(ValueError, match="gamma"):
        BatchSampler("point_goal", 2, 10, gamma=1.5)


def test_worker_rollouts_leave_torch_the_free_cores_and_restore_its_threads(monkeypatch):
    from aedist_ros.learn import sampler as sampler_module
    monkeypatch.setattr(sampler_module, "available_cores", lambda: 2)
    old = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        with sampler_module._rollout_threads(2):    # the worker process takes the other core
            assert torch.get_num_threads() == 1
        assert torch.get_num_threads() == 2
        with sampler_module._rollout_threads(1):    # no workers: torch keeps its threads
            assert torch.get_num_threads() == 2
        with pytest.raises(RuntimeError), sampler_module._rollout_threads(2):
            raise RuntimeError("a failed rollout")
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(old)


# -- fill_steps: rllab's step budget per task -------------------------------------------------
#: a goal box a random walk of 0.1 steps enters after a varying number of steps
NEAR = {"goal_tolerance": 0.12}


def _near_goal_tasks(n):
    """point_goal tasks whose goals a random policy reaches at varying times (episodes end
    early, each at its own step)."""
    return [Task.make("point_goal", goal=(0.15 * (k % 3 - 1), 0.1 + 0.05 * k)) for k in range(n)]


def _valid_prefixes(e):
    m = e.mask.numpy()
    lengths = m.sum(0).astype(int)
    return all(m[:n, b].all() and not m[n:, b].any() for b, n in enumerate(lengths))


def test_fill_steps_tops_every_task_up_to_its_step_budget_with_whole_episodes():
    tasks = _near_goal_tasks(4)
    plain = BatchSampler("point_goal", 3, 25, NEAR, seed=3).sample(policy(), tasks)
    assert any(e.num_steps < 3 * 25 for e in plain)     # the test needs early ends
    filled = BatchSampler("point_goal", 3, 25, NEAR, seed=3, fill_steps=True).sample(
        policy(), tasks)
    for p, f, task in zip(plain, filled, tasks):
        assert f.task == task and f.horizon == 25 and _valid_prefixes(f)
        lengths = f.lengths
        # at least the budget, and no episode more than the one that reached it
        assert lengths.sum() >= 75 and lengths[:-1].sum() < 75
        # the first round is the plain sampler's, bit for bit (same stream)
        assert f.batch_size >= 3
        assert torch.equal(f.actions[:, :3], p.actions) and torch.equal(f.obs[:, :3], p.obs)
        assert f.num_steps == int(lengths.sum())
        assert f.advantages.shape == f.mask.shape
        valid = f.mask > 0
        assert abs(float(f.advantages[valid].mean())) < 1e-5     # normalised per task
    assert len({f.batch_size for f in filled}) > 1 or any(f.batch_size > 3 for f in filled)


def test_fill_steps_changes_nothing_when_episodes_last_the_horizon():
    tasks = [Task.make("point_goal", goal=(0.9, 0.9)), Task.make("point_goal", goal=(-0.9, 0.8))]
    pol = policy()
    with torch.no_grad():
        for p in pol.parameters():
            p.zero_()
    a = BatchSampler("point_goal", 2, 6, seed=1).sample(pol, tasks, deterministic=True)
    b = BatchSampler("point_goal", 2, 6, seed=1, fill_steps=True).sample(
        pol, tasks, deterministic=True)
    for x, y in zip(a, b):
        assert x.batch_size == y.batch_size == 2
        for name in ("obs", "actions", "rewards", "mask", "advantages", "values"):
            assert torch.equal(getattr(x, name), getattr(y, name))


def test_fill_steps_is_the_same_with_workers_and_chunks():
    tasks = _near_goal_tasks(4)
    base = BatchSampler("point_goal", 3, 20, NEAR, seed=9, fill_steps=True).sample(policy(), tasks)
    for kw in ({"num_workers": 2}, {"num_workers": 2, "pipeline": False}, {"max_envs": 6}):
        s = BatchSampler("point_goal", 3, 20, NEAR, seed=9, fill_steps=True, **kw)
        try:
            other = s.sample(policy(), tasks)
        finally:
            s.close()
        for x, y in zip(base, other):
            if "max_envs" in kw:      # chunks draw their own streams: same rule, other episodes
                assert y.lengths.sum() >= 60 and y.lengths[:-1].sum() < 60
                continue
            assert torch.equal(x.actions, y.actions) and torch.equal(x.mask, y.mask)


def test_stacked_episodes_of_unequal_trajectory_counts_give_the_per_task_losses():
    from aedist_ros.learn.maml import StackedEpisodes, inner_loss, inner_losses_stacked
    tasks = _near_goal_tasks(3)
    pol = policy()
    eps = BatchSampler("point_goal", 3, 20, NEAR, seed=4, fill_steps=True).sample(pol, tasks)
    assert len({e.batch_size for e in eps}) > 1
    st = StackedEpisodes.from_list(eps)
    stacked = pol.expand_params(len(eps))
    with torch.no_grad():
        got = inner_losses_stacked(pol, stacked, st)
        want = torch.stack([inner_loss(pol, None, e) for e in eps])
    assert torch.allclose(got, want, atol=1e-6)
    assert st.count.tolist() == [float(e.num_steps) for e in eps]
    with pytest.raises(ValueError, match="share T"):
        StackedEpisodes.from_list([eps[0], BatchSampler("point_goal", 2, 7, seed=0).sample(
            pol, tasks[:1])[0]])


def test_fill_steps_bad_value():
    with pytest.raises(ValueError, match="fill_steps must be true or false"):
        BatchSampler("point_goal", 2, 5, fill_steps="yes")
