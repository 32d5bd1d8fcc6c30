"""ParallelVectorEnv and the parallel BatchSampler: bitwise results for every worker count,
bad worker counts, and failing workers (killed, non-finite env, raising env) reported with
the environment and its seed, never a hang."""
import os
import signal

import numpy as np
import pytest
import torch

from aedist_ros.learn.config import ConfigError, load_preset
from aedist_ros.learn.policy import GaussianMLPPolicy
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.sim import FAMILIES, Task, env_class, make_vector_env
from aedist_ros.sim.parallel import (ParallelVectorEnv, WorkerError, available_cores,
                                     check_num_workers)

torch.set_num_threads(1)

#: worker counts to compare (every count this machine allows, at most 3; 2 needs 2 cores)
COUNTS = list(range(1, min(3, available_cores()) + 1))
needs_two = pytest.mark.skipif(available_cores() < 2, reason="needs 2 cores for 2 workers")

CASES = [("point_goal", {}, 3, 4, 20),
         ("ant_direction", {"action_scale": 150.0, "frame_skip": 2}, 2, 3, 12),
         ("tensegrity_incline", {}, 2, 2, 4)]


def _policy(sampler):
    torch.manual_seed(0)
    return GaussianMLPPolicy(sampler.obs_dim, sampler.act_dim, hidden=(16,))


@pytest.mark.parametrize("family,kwargs,tasks,trajs,horizon", CASES)
def test_sampler_results_are_bitwise_equal_for_every_worker_count(
        family, kwargs, tasks, trajs, horizon):
    out = []
    for w in COUNTS:
        s = BatchSampler(family, trajs, horizon, kwargs, seed=3, num_workers=w)
        try:
            ts = s.sample_tasks(tasks, np.random.default_rng(1))
            pol = _policy(s)
            out.append([s.sample(pol, ts), s.sample(pol, ts)])   # reused envs too
        finally:
            s.close()
    for other in out[1:]:
        for rounds_a, rounds_b in zip(out[0], other):
            for a, b in zip(rounds_a, rounds_b):
                for name in ("obs", "actions", "rewards", "mask", "next_obs", "terminated",
                             "advantages"):
                    assert torch.equal(getattr(a, name), getattr(b, name)), name


def test_training_is_bitwise_the_same_for_every_worker_count():
    from aedist_ros.learn.train import Trainer
    from aedist_ros.learn.trpo import get_flat_params
    runs = []
    for w in COUNTS:
        cfg = load_preset("ant_direction", {
            "meta_batch_size": 2, "trajs_per_task": 2, "horizon": 10, "hidden_sizes": [16],
            "num_workers": w, "eval_interval": 0, "checkpoint_interval": 0})
        tr = Trainer(cfg)
        rows = [tr.run_iteration() for _ in range(2)]
        tr.sampler.close()
        runs.append((get_flat_params(list(tr.policy.parameters())),
                     [{k: v for k, v in r.items() if not k.startswith(("time", "wall"))}
                      for r in rows]))
    for params, rows in runs[1:]:
        assert torch.equal(params, runs[0][0]) and rows == runs[0][1]


def test_parallel_env_matches_vector_task_env_step_by_step():
    kw = {"action_scale": 150.0, "frame_skip": 2}
    n = 5
    ref = make_vector_env("ant_direction", n, **kw)
    par = ParallelVectorEnv(FAMILIES["ant_direction"], "ant_direction", kw, n, COUNTS[-1])
    try:
        tasks = ref.envs[0].sample_tasks(n, np.random.default_rng(0))
        ref.set_tasks(tasks)
        par.set_tasks(tasks)
        assert np.array_equal(ref.reset(seed=11), par.reset(seed=11))
        rng = np.random.default_rng(2)
        for _ in range(15):
            a = rng.standard_normal((n, 8))
            for x, y in zip(ref.step(a)[:4], par.step(a)[:4]):
                assert np.array_equal(x, y)
            assert np.array_equal(ref.active, par.active)
    finally:
        par.close()
        ref.close()


@pytest.mark.parametrize("bad", [0, -1, available_cores() + 1, 1.5, True, "2", None])
def test_bad_worker_counts_are_one_line_errors(bad):
    msg = f"num_workers must be an integer in [1, {available_cores()}]"
    with pytest.raises(ValueError, match=msg.replace("[", r"\[").replace("]", r"\]")):
        check_num_workers(bad)
    with pytest.raises(ValueError, match="num_workers"):
        BatchSampler("point_goal", 2, 5, num_workers=bad)
    if bad is not None:
        with pytest.raises(ConfigError, match="num_workers") as exc:
            load_preset("smoke", {"num_workers": bad})
        assert "\n" not in str(exc.value) and repr(bad) in str(exc.value)


def test_presets_default_to_every_core():
    assert load_preset("ant_direction").num_workers is None       # None: all cores
    assert load_preset("smoke").num_workers == 1


def _procs(venv):
    return [w.proc for w in venv.workers]


@needs_two
def test_killed_worker_is_reported_with_its_envs_and_seeds_and_stops_cleanly():
    s = BatchSampler("point_goal", 2, 10, seed=0, num_workers=2)
    tasks = s.sample_tasks(2, np.random.default_rng(0))
    pol = _policy(s)
    s.sample(pol, tasks)
    venv = s.vector_env(2)
    procs = _procs(venv)
    os.kill(procs[0].pid, signal.SIGKILL)
    procs[0].wait()
    with pytest.raises(WorkerError) as exc:
        s.sample(pol, tasks)
    msg = str(exc.value)
    idx = venv._index[1]            # the pipelined sampler keeps fewer envs in this process
    assert "worker 1" in msg and "killed by signal 9" in msg
    assert f"{len(idx)} envs in {idx[0]}..{idx[-1]}" in msg
    assert "point_goal[goal=" in msg and "reset seeds" in msg
    assert all(p.poll() is not None for p in procs)          # every worker is gone
    eps = s.sample(pol, tasks)                                # a fresh pool afterwards
    assert len(eps) == 2
    s.close()


@needs_two
def test_worker_killed_between_steps_is_reported_during_step():
    par = ParallelVectorEnv(FAMILIES["point_goal"], "point_goal", {}, 4, 2)
    par.set_tasks([Task.make("point_goal", goal=(0.1 * i, 0.0)) for i in range(4)])
    par.reset(seed=100)
    par.step(np.zeros((4, 2)))
    p = _procs(par)[0]
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    with pytest.raises(WorkerError, match=r"during step") as exc:
        par.step(np.zeros((4, 2)))
    assert "reset seeds 101..103" in str(exc.value)
    with pytest.raises(WorkerError, match="closed after a worker failure"):
        par.step(np.zeros((4, 2)))


@pytest.mark.filterwarnings("ignore:overflow encountered")
@pytest.mark.parametrize("bad_env", [0, 1])
def test_non_finite_env_is_reported_with_env_task_and_seed(bad_env):
    # max_action 1e308: two steps of 1e308 overflow the position to inf
    w = 2 if available_cores() >= 2 else 1
    par = ParallelVectorEnv(FAMILIES["point_goal"], "point_goal", {"max_action": 1e308}, 3, w)
    procs = _procs(par)
    goals = [Task.make("point_goal", goal=(0.0, 0.1 * i)) for i in range(3)]
    par.set_tasks(goals)
    par.reset(seed=40)
    a = np.zeros((3, 2))
    a[bad_env, 0] = 1e308
    par.step(a)
    with pytest.raises(WorkerError) as exc:
        par.step(a)
    msg = str(exc.value)
    assert f"env {bad_env} (task {goals[bad_env].name}, reset seed {40 + bad_env}) at step 1"\
        in msg and "non-finite" in msg
    assert all(p.poll() is not None for p in procs)


def test_env_that_raises_stops_the_sampler_with_env_and_seed():
    s = BatchSampler("point_goal", 2, 5, seed=0, num_workers=COUNTS[-1])
    pol = _policy(s)
    with torch.no_grad():
        pol.mu.bias.fill_(float("nan"))                   # NaN actions: the env refuses them
    tasks = s.sample_tasks(2, np.random.default_rng(0))
    with pytest.raises(WorkerError, match=r"env \d \(task point_goal\[goal=.*reset seed \d+\) "
                                          r"at step 0: ValueError: action has 2 NaN"):
        s.sample(pol, tasks)
    s.close()


@pytest.mark.parametrize("bad", [-1.0, 1e6, True, "50", None])
def test_bad_spin_is_a_one_line_error(bad):
    with pytest.raises(ValueError, match=r"spin_us must be a number in \[0, 100000\]"):
        ParallelVectorEnv(FAMILIES["point_goal"], "point_goal", {}, 2, 1, spin_us=bad)


@needs_two
def test_blocking_and_spinning_waits_give_the_same_steps():
    # the wait is spin-then-block by default; spin_us=0 always blocks: only speed differs
    out = []
    for spin in (0.0, 50.0, 1e5):
        par = ParallelVectorEnv(FAMILIES["point_goal"], "point_goal", {}, 5, 2, spin_us=spin)
        try:
            par.set_tasks([Task.make("point_goal", goal=(0.1 * i, 0.2)) for i in range(5)])
            rng = np.random.default_rng(4)
            rows = [par.reset(seed=7)]
            for _ in range(12):
                rows.extend(par.step(rng.uniform(-1, 1, (5, 2)))[:4])
            out.append(rows)
        finally:
            par.close()
    for other in out[1:]:
        assert all(np.array_equal(x, y) for x, y in zip(out[0], other))


@needs_two
@pytest.mark.parametrize("family,kwargs,tasks,trajs,horizon,hidden,act", [
    ("ant_direction", {}, 3, 5, 60, (100, 100), "relu"),    # normalised: early terminations
    ("ant_direction", {"action_scale": 150.0, "frame_skip": 2}, 4, 3, 12, (16,), "relu"),
    ("point_goal", {}, 5, 2, 15, (16, 16), "tanh"),
    ("point_goal", {}, 2, 3, 10, (), "relu")])
def test_pipelined_rollouts_are_the_plain_ones_bit_for_bit(family, kwargs, tasks, trajs,
                                                           horizon, hidden, act):
    # two halves of the tasks in flight (this process computing one half's actions while the
    # workers step the other, fewer envs in this process) against the plain loop: the same
    # episodes, noise and reset seeds; also with deterministic actions and adapted params
    out = []
    for pipe in (False, True):
        s = BatchSampler(family, trajs, horizon, kwargs, seed=5, num_workers=2, pipeline=pipe)
        try:
            ts = s.sample_tasks(tasks, np.random.default_rng(2))
            torch.manual_seed(0)
            pol = GaussianMLPPolicy(s.obs_dim, s.act_dim, hidden=hidden, activation=act)
            adapted = {k: v + 0.01 * torch.randn_like(v)
                       for k, v in pol.expand_params(tasks).items()}
            out.append([s.sample(pol, ts), s.sample(pol, ts, params=adapted),
                        s.sample(pol, ts, deterministic=True)])
            if pipe:                                      # at most its share of the envs
                assert len(s.vector_env(tasks)._own.envs) <= tasks * trajs / 2
                r = s.serial_ratio()
                assert 0.0 <= r <= 0.3 and s.serial_ratio(pol, 10) == r   # measured once
        finally:
            s.close()
    ended = 0
    for rounds_a, rounds_b in zip(*out):
        for a, b in zip(rounds_a, rounds_b):
            ended += int((a.mask[-1] == 0).sum())
            for name in ("obs", "actions", "rewards", "mask", "next_obs", "terminated",
                         "advantages"):
                assert torch.equal(getattr(a, name), getattr(b, name)), name
    if family == "ant_direction" and not kwargs:
        assert ended > 0                                  # the early-end paths were taken


def test_uneven_env_assignment_and_parts_in_flight():
    from aedist_ros.sim.parallel import assign_envs
    idx = assign_envs(10, 2, 0.4)
    assert sorted(np.concatenate(idx).tolist()) == list(range(10)) and len(idx[0]) == 4
    assert [len(i) for i in assign_envs(9, 3)] == [3, 3, 3]        # round-robin by default
    assert len(assign_envs(7, 3, 0.2)[0]) == 1
    with pytest.raises(ValueError, match=r"own_share must be a number in \(0, 1\]"):
        ParallelVectorEnv(FAMILIES["point_goal"], "point_goal", {}, 2, 1, own_share=1.5)
    kw = {"action_scale": 150.0, "frame_skip": 2}
    n = 6
    ref = make_vector_env("ant_direction", n, **kw)
    par = ParallelVectorEnv(FAMILIES["ant_direction"], "ant_direction", kw, n, COUNTS[-1],
                            own_share=0.3 if COUNTS[-1] > 1 else None)
    try:
        tasks = ref.envs[0].sample_tasks(n, np.random.default_rng(0))
        ref.set_tasks(tasks)
        par.set_tasks(tasks)
        assert np.array_equal(ref.reset(seed=3), par.reset(seed=3))
        rng = np.random.default_rng(1)
        for _ in range(8):
            a = rng.standard_normal((n, 8))
            par.step_send(a[:2], 0, 2)
            par.step_send(a[2:], 2, n)
            with pytest.raises(ValueError, match="overlap a part"):
                par.step_send(a[:3], 0, 3)
            with pytest.raises(RuntimeError, match="still in flight"):
                par.reset(seed=1)
            assert par.in_flight == 2
            first, second = par.step_finish(), par.step_finish()
            for x, y, z in zip(ref.step(a)[:4], first, second):
                assert np.array_equal(x, np.concatenate([y, z]))
        with pytest.raises(RuntimeError, match="without a part in flight"):
            par.step_finish()
        par.step_send(np.zeros((n, 8)))
        par.drain()
        assert par.in_flight == 0
    finally:
        par.close()
        ref.close()


@needs_two
def test_pipelined_rollouts_of_a_float64_policy_are_the_plain_ones():
    out = []
    for pipe in (False, True):
        s = BatchSampler("point_goal", 3, 12, seed=2, num_workers=2, pipeline=pipe)
        try:
            torch.manual_seed(1)
            pol = GaussianMLPPolicy(s.obs_dim, s.act_dim, hidden=(8,)).double()
            ts = s.sample_tasks(4, np.random.default_rng(0))
            out.append(s.sample(pol, ts) + s.sample(pol, ts, deterministic=True))
        finally:
            s.close()
    for a, b in zip(*out):
        assert torch.equal(a.obs, b.obs) and torch.equal(a.actions, b.actions)


@pytest.mark.parametrize("workers", COUNTS)
def test_reset_with_start_flags_leaves_the_unflagged_envs_out(workers):
    cls = env_class("point_goal")
    venv = ParallelVectorEnv(f"{cls.__module__}:{cls.__qualname__}", "point_goal", {}, 5, workers)
    try:
        venv.set_tasks([Task.make("point_goal", goal=(0.5, 0.5))] * 5)
        full = venv.reset(seed=3)
        start = np.array([True, False, True, False, False])
        obs = venv.reset(seed=3, start=start)
        assert venv.active.tolist() == start.tolist()
        assert np.array_equal(obs[start], full[start]) and not obs[~start].any()
        o, rew, term, trunc, _ = venv.step(np.full((5, 2), 0.05))
        assert not o[~start].any() and not rew[~start].any()   # never stepped
        assert rew[start].all()
        with pytest.raises(ValueError, match="one flag per environment"):
            venv.reset(seed=0, start=[True, False])
    finally:
        venv.close()
