"""OnlineAdapter: per-task serving, adaptation after K episodes, meta-parameters untouched."""
import numpy as np
import pytest
import torch

from aedist_ros.learn.online import OnlineAdapter
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.sim import make_env
from aedist_ros.sim.base import Task


def _run_episode(adapter, env, task_id, episode, seed):
    obs, _ = env.reset(seed=seed)
    event, ret = None, 0.0
    for _ in range(1000):
        a = adapter.act(task_id, obs)
        nxt, r, term, trunc, _ = env.step(np.clip(a, -0.1, 0.1))
        ret += r
        ev = adapter.record(task_id, episode, obs, a, r, nxt, term or trunc, term)
        event = ev or event
        obs = nxt
        if term or trunc:
            return ret, event
    raise AssertionError("episode did not end")


def test_adapts_after_k_episodes_and_never_touches_meta_parameters():
    torch.manual_seed(0)
    policy = GaussianMLPPolicy(2, 2, hidden=(16, 16), init_std=0.3)
    before = {k: v.detach().clone() for k, v in policy.params().items()}
    adapter = OnlineAdapter(policy, adapt_after=3, max_steps=2, step_size=0.1, seed=1)
    env = make_env("point_goal", task=Task.make("point_goal", goal=(0.4, 0.4)), horizon=30,
                   goal_tolerance=0.0)
    events = []
    for ep in range(7):
        assert adapter.tag("g") == ("meta" if ep < 3 else "adapted")
        _, ev = _run_episode(adapter, env, "g", ep, seed=ep)
        if ev:
            events.append(ev)
    assert [e.step for e in events] == [1, 2]
    assert events[0].episodes_used == 3 and events[0].step_size == 0.1
    assert events[1].step_size == pytest.approx(0.05)
    for k, v in policy.params().items():
        torch.testing.assert_close(v.detach(), before[k])
    adapted = adapter.tasks["g"].params
    assert any(not torch.equal(adapted[k], before[k]) for k in before)
    adapter.reset("g")
    assert adapter.tag("g") == "meta"


def test_action_noise_is_per_task_and_order_free():
    policy = GaussianMLPPolicy(2, 2, hidden=(8,))
    obs = np.zeros(2)
    a1 = OnlineAdapter(policy, seed=3)
    first = [a1.act("x", obs), a1.act("y", obs)]
    a2 = OnlineAdapter(policy, seed=3)
    second_y = a2.act("y", obs)
    second_x = a2.act("x", obs)
    np.testing.assert_array_equal(first[0], second_x)
    np.testing.assert_array_equal(first[1], second_y)


def test_adapt_now_and_bad_arguments():
    policy = GaussianMLPPolicy(2, 2, hidden=(8,))
    adapter = OnlineAdapter(policy, adapt_after=0)
    assert adapter.adapt_now("t") is None
    adapter.record("t", 0, np.zeros(2), np.zeros(2), 1.0, np.ones(2), True)
    ev = adapter.adapt_now("t")
    assert ev is not None and ev.step == 1
    with pytest.raises(ValueError, match="step_size > 0"):
        OnlineAdapter(policy, step_size=-0.1)


def test_numpy_serving_matches_the_torch_policy():
    from aedist_ros.learn.online import NumpyGaussianMLP
    torch.manual_seed(3)
    for act in ("relu", "tanh"):
        policy = GaussianMLPPolicy(5, 3, hidden=(7, 6), activation=act, init_std=0.7)
        fast = NumpyGaussianMLP(policy)
        obs = np.random.default_rng(0).normal(size=(4, 5))
        with torch.no_grad():
            mean, log_std = policy.mean_log_std(torch.as_tensor(obs, dtype=policy.dtype))
        for i in range(4):
            np.testing.assert_allclose(fast.mean(obs[i]), mean[i].double().numpy(), rtol=1e-5,
                                       atol=1e-6)
        np.testing.assert_allclose(fast.std, np.exp(log_std.detach().double().numpy()), rtol=1e-6)
