"""Algorithm 1 hooks: every mode in a real Trainer, line-14 sample weights, line-16 task weights,
normalisations, vanilla AEDist after training, logging, resume and bad input."""
import json

import numpy as np
import pytest
import torch

from aedist_ros.learn.algorithm1 import (MODES, Algorithm1Config, Algorithm1Hook,
                                         VanillaAEDistHook, cap_samples,
                                         episodes_to_transitions, expert_protocol,
                                         load_algorithm1_config, make_hooks, vanilla_aedist)
from aedist_ros.learn.config import ConfigError, MAMLConfig
from aedist_ros.learn.hooks import MetaHook
from aedist_ros.learn.sampler import BatchSampler
from aedist_ros.learn.train import Trainer
from aedist_ros.metric import AEDist, DistanceResult, TransitionSet
from aedist_ros.metric.weights import aedist_task_weights
from aedist_ros.sim import Task
from aedist_ros.sim.point import PointEnv

torch.set_num_threads(1)

AE_TINY = {"hidden": [16], "latent": 2, "batch_size": 64, "min_samples": 4, "epochs": 10}
PAPER = (1.135, 1.442)   # the seed paper's AEDist values (Table 1)


def tiny(**kw):
    base = dict(meta_batch_size=3, trajs_per_task=4, horizon=10, num_iterations=2,
                hidden_sizes=(8,), seed=1, checkpoint_interval=0, eval_num_tasks=2,
                eval_trajs_per_task=2, eval_inner_steps=1)
    base.update(kw)
    return MAMLConfig(**base)


def a1(mode, **kw):
    base = dict(mode=mode, metric_config=dict(AE_TINY), ae_epochs=2, vanilla_num_tasks=3,
                vanilla_epochs=10)
    base.update(kw)
    return Algorithm1Config(**base)


def expert_return(task):
    """Fake expert: above every point_goal return (those are <= 0), different per task."""
    return 5.0 + 10.0 * task.p["goal"][0]


def scripted_rollouts(task, n=3, horizon=10, shift=0.0):
    """Straight-to-the-goal rollouts on PointEnv (a stand-in expert), states shifted."""
    env = PointEnv(task=task, horizon=horizon, goal_tolerance=0.0)
    goal = np.asarray(task.p["goal"])
    obs, act = np.zeros((horizon + 1, n, 2)), np.zeros((horizon, n, 2))
    for b in range(n):
        o, _ = env.reset(seed=b)
        obs[0, b] = o
        for t in range(horizon):
            a = np.clip(goal - o, -0.1, 0.1)
            o, _, _, _, _ = env.step(a)
            act[t, b], obs[t + 1, b] = a, o
    return TransitionSet.from_rollouts(obs + shift, act, task_id=task.name)


class Capture(MetaHook):
    """Registered after the Algorithm 1 hook: keeps what the trainer passed each iteration."""

    def __init__(self):
        self.data = []

    def on_iteration_end(self, iteration, tasks, train_episodes, valid_episodes, stats):
        self.data.append((list(tasks), list(train_episodes), list(valid_episodes), stats))


class SpyAE(AEDist):
    """A real AEDist that records what every fit received."""

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.fits = []

    def fit(self, source, **kw):
        sw = kw.get("sample_weight")
        self.fits.append((source, None if sw is None else np.array(sw), kw))
        return super().fit(source, **kw)


class FixedMetric:
    """Metric stand-in: task i of the meta-batch (row label 'i:name') scores values[i]."""

    kind = "fixed"

    def __init__(self, values):
        self.values = list(values)
        self.fits = []
        self.is_fitted = False
        self.history = []

    def fit(self, source, sample_weight=None, epochs=None, warm_start=False):
        self.fits.append((source, sample_weight, epochs, warm_start))
        self.is_fitted = True
        return self

    def score(self, target):
        i = int(target.tasks[0].split(":")[0])
        return DistanceResult(value=self.values[i], per_dim=np.zeros(target.tuple_dim),
                              dim_names=target.dim_names, n=len(target))


def spy_objective(trainer):
    """Record the task weights that reach MAMLTRPO's weighted outer loss."""
    seen = []
    orig = trainer.maml._objective

    def spy(adapted, valid, old, task_weights):
        if task_weights is not None:
            seen.append(np.asarray(task_weights, dtype=np.float64).copy())
        return orig(adapted, valid, old, task_weights)
    trainer.maml._objective = spy
    return seen


# --------------------------------------------------------------------------- every mode
@pytest.mark.parametrize("mode", MODES)
def test_each_mode_runs_two_iterations_in_a_real_trainer(mode):
    hooks = make_hooks(a1(mode), expert_return=expert_return)
    trainer = Trainer(tiny(), hooks=hooks)
    trainer.train()
    assert len(trainer.history) == 2
    if mode == "vanilla":
        assert isinstance(hooks[0], VanillaAEDistHook) and hooks[0].result is None
        assert not any(k.startswith("a1_") for k in trainer.history[-1])
        return
    hook = hooks[0]
    assert isinstance(hook, Algorithm1Hook) and len(hook.log) == 2
    for row in trainer.history:
        assert row["a1_mode"] == mode and len(row["a1_aedist"]) == 3
        assert all(v is not None and np.isfinite(v) and v >= 0 for v in row["a1_aedist"])
        assert row["a1_ae_samples"] > 0 and row["a1_ae_train_loss"] > 0
        assert len(row["a1_t_loss"]) == 3                    # expert known: t is logged
    assert trainer.last_stats["algorithm1"]["mode"] == mode
    assert hook.metric.is_fitted
    if hook.config.guides_maml:
        w = trainer.history[-1]["a1_meta_weights"]
        assert trainer.history[-1]["weight_mean"] == pytest.approx(np.mean(w))
    else:
        assert trainer.history[-1]["a1_meta_weights"] is None
        assert trainer.history[-1]["weight_mean"] == 1.0


def test_vanilla_and_guided_ae_leave_the_meta_update_unchanged():
    plain = Trainer(tiny())
    plain.train()
    for mode in ("vanilla", "guided_ae"):
        trainer = Trainer(tiny(), hooks=make_hooks(a1(mode), expert_return=expert_return))
        trainer.train()
        for p, q in zip(plain.policy.parameters(), trainer.policy.parameters()):
            assert torch.equal(p, q), mode
    # while AEDist-guided MAML does change it
    trainer = Trainer(tiny(), hooks=make_hooks(a1("aedist_guided_maml")))
    trainer.train()
    pairs = zip(plain.policy.parameters(), trainer.policy.parameters())
    assert not all(torch.equal(p, q) for p, q in pairs)


# --------------------------------------------------------------------------- line 14
def test_guided_ae_sample_weights_are_c_times_t_of_each_samples_task():
    spy = SpyAE(**AE_TINY)
    cap = Capture()
    cfg = a1("guided_ae", c=0.5, max_samples=None)
    trainer = Trainer(tiny(), hooks=make_hooks(cfg, expert_return, metric=spy) + [cap])
    trainer.train()
    assert len(spy.fits) == 2
    assert [kw["warm_start"] for _, _, kw in spy.fits] == [True, True]
    assert all(kw["epochs"] == 2 for _, _, kw in spy.fits)
    for (source, sw, _), (tasks, train, valid, stats) in zip(spy.fits, cap.data):
        # D is the union of the pre-adaptation rollouts D_Ti (line 11), nothing else
        want = np.concatenate([e.to_transitions()["s"] for e in train])
        np.testing.assert_array_equal(source.s, want)
        assert len(source) == sum(e.num_steps for e in train)
        for i, task in enumerate(tasks):
            t_i = expert_return(task) - valid[i].mean_return()          # line 13
            assert t_i > 0
            rows = source.task_id == f"{i}:{task.name}"
            assert rows.sum() == train[i].num_steps
            np.testing.assert_allclose(sw[rows], 0.5 * t_i, rtol=1e-12)  # line 14
        np.testing.assert_allclose(stats["a1_t_loss"],
                                   [expert_return(t) - r for t, r in
                                    zip(tasks, stats["post_returns"])], rtol=1e-12)
        assert stats["a1_ae_weights"] == pytest.approx([0.5 * t for t in stats["a1_t_loss"]])


def test_guided_ae_clip_rule_zeroes_tasks_that_beat_the_expert():
    current = []

    def expert(task):     # task 0 of the batch: expert far below the adapted policy
        return -1e6 if task == current[0] else 5.0

    class Track(MetaHook):
        def on_iteration_start(self, iteration, tasks):
            current[:] = list(tasks)
    spy = SpyAE(**AE_TINY)
    trainer = Trainer(tiny(num_iterations=1),
                      hooks=[Track()] + make_hooks(a1("guided_ae"), expert, metric=spy))
    trainer.train()
    source, sw, _ = spy.fits[0]
    rows0 = source.task_id == f"0:{current[0].name}"
    assert np.all(sw[rows0] == 0.0) and np.all(sw[~rows0] > 0)
    assert trainer.history[0]["a1_t_loss"][0] < 0


# --------------------------------------------------------------------------- line 16
def test_aedist_weights_reach_each_task_term_and_stay_nonnegative_above_one():
    fake = FixedMetric([PAPER[0], PAPER[1], 2.5])     # every AEDist > 1
    trainer = Trainer(tiny(), hooks=make_hooks(a1("aedist_guided_maml"), metric=fake))
    seen = spy_objective(trainer)
    trainer.train()
    expected = aedist_task_weights({"a": PAPER[0], "b": PAPER[1], "c": 2.5}, b=1.0,
                                   normalisation="ratio")
    expected = np.array(list(expected.values()))
    assert np.all(expected >= 0) and expected[0] > expected[1] > expected[2]
    assert len(seen) >= 2             # the outer loss of both iterations (+ line search)
    for w in seen:
        np.testing.assert_allclose(w, expected, rtol=1e-6)
    for row in trainer.history:
        np.testing.assert_allclose(row["a1_meta_weights"], expected, rtol=1e-12)
        assert row["a1_weight_min"] >= 0 and row["a1_normalisation"] == "ratio"
    assert all(s is None for _, s, _, _ in fake.fits)        # plain AE loss in this mode


def test_aedist_is_scored_on_post_adaptation_rollouts_not_on_the_training_data():
    fake = FixedMetric([0.1, 0.2, 0.3])
    scored = []
    orig = fake.score
    fake.score = lambda t: scored.append(t) or orig(t)
    cap = Capture()
    trainer = Trainer(tiny(num_iterations=1),
                      hooks=make_hooks(a1("aedist_guided_maml"), metric=fake) + [cap])
    trainer.train()
    _, train, valid, _ = cap.data[0]
    for i, t in enumerate(scored):
        np.testing.assert_array_equal(t.s, valid[i].to_transitions()["s"])
    assert trainer.history[0]["a1_score_on"] == "post"


@pytest.mark.parametrize("norm", ["ratio", "rank", "softmax"])
def test_normalisations_keep_weights_nonnegative_and_decreasing(norm):
    fake = FixedMetric([1.9, PAPER[0], PAPER[1]])
    trainer = Trainer(tiny(num_iterations=1),
                      hooks=make_hooks(a1("aedist_guided_maml", normalisation=norm),
                                       metric=fake))
    trainer.train()
    w = np.array(trainer.history[0]["a1_meta_weights"])
    assert np.all(w >= 0)
    assert w[1] > w[2] > w[0]          # order follows 1.135 < 1.442 < 1.9


def test_raw_normalisation_is_the_literal_formula_and_warns():
    fake = FixedMetric([0.5, PAPER[0], PAPER[1]])
    trainer = Trainer(tiny(num_iterations=1),
                      hooks=make_hooks(a1("aedist_guided_maml", normalisation="raw", b=0.7),
                                       metric=fake))
    seen = spy_objective(trainer)
    with pytest.warns(UserWarning, match="flips"):
        trainer.train()
    literal = 0.7 * (1.0 - np.array([0.5, PAPER[0], PAPER[1]]))
    np.testing.assert_allclose(trainer.history[0]["a1_meta_weights"], literal, rtol=1e-12)
    assert literal[1] < 0 and literal[2] < 0          # the sign flip the default avoids
    np.testing.assert_allclose(seen[0], literal, rtol=1e-6)


def test_running_reference_and_missing_aedist_fill():
    fake = FixedMetric([1.0, 2.0, None])

    def score(target):
        i = int(target.tasks[0].split(":")[0])
        if i == 2:
            return DistanceResult(value=None, per_dim=None, dim_names=[], n=1,
                                  status="insufficient_data")
        return DistanceResult(value=fake.values[i], per_dim=None, dim_names=[], n=9)
    fake.score = score
    cfg = a1("aedist_guided_maml", ratio_reference="running", reference_momentum=0.5)
    trainer = Trainer(tiny(), hooks=make_hooks(cfg, metric=fake))
    trainer.train()
    row = trainer.history[-1]
    assert row["a1_aedist"] == [1.0, 2.0, None]
    assert row["a1_aedist_status"][2] == "insufficient_data"
    assert row["a1_reference"] == pytest.approx(1.5)
    w = row["a1_meta_weights"]
    assert w[0] == pytest.approx(1 - 1.0 / 3.0) and w[1] == pytest.approx(1 - 2.0 / 3.0)
    assert w[2] == pytest.approx((w[0] + w[1]) / 2)       # unknown AEDist: mean weight


# --------------------------------------------------------------------------- mutual
def test_mutual_has_both_effects():
    spy = SpyAE(**AE_TINY)
    cap = Capture()
    trainer = Trainer(tiny(), hooks=make_hooks(a1("mutual", c=0.25), expert_return,
                                               metric=spy) + [cap])
    seen = spy_objective(trainer)
    trainer.train()
    n_obj = []
    for (source, sw, _), (tasks, train, valid, stats) in zip(spy.fits, cap.data):
        for i, task in enumerate(tasks):                            # line 14 effect
            rows = source.task_id == f"{i}:{task.name}"
            t_i = expert_return(task) - valid[i].mean_return()
            np.testing.assert_allclose(sw[rows], 0.25 * t_i, rtol=1e-12)
        aed = dict(zip("abc", stats["a1_aedist"]))                   # line 16 effect
        want = np.array(list(aedist_task_weights(aed, normalisation="ratio").values()))
        np.testing.assert_allclose(stats["a1_meta_weights"], want, rtol=1e-12)
        np.testing.assert_allclose(stats["task_weights"], want, rtol=1e-12)
        n_obj.append(want)
    assert any(np.allclose(s, n_obj[0], rtol=1e-6) for s in seen)
    assert any(np.allclose(s, n_obj[1], rtol=1e-6) for s in seen)
    assert not np.allclose(n_obj[0], 1.0 / 2)            # weights differ between tasks


# --------------------------------------------------------------------------- vanilla
def test_vanilla_aedist_scores_each_tasks_expert_rollouts():
    trainer = Trainer(tiny())
    trainer.train()
    near = Task.make("point_goal", goal=(0.3, 0.2))
    far = Task.make("point_goal", goal=(-0.3, 0.1))
    sampler = BatchSampler("point_goal", 4, 10, seed=3, env_kwargs={"goal_tolerance": 0.0})

    def expert_rollouts(task):
        if task == near:       # looks like the meta-policy's own rollouts: low AEDist
            return sampler.sample(trainer.policy, [task])[0]
        return scripted_rollouts(task, n=4, shift=3.0)     # far from D: high AEDist
    res = vanilla_aedist(trainer, expert_rollouts, [near, far], config=a1("vanilla"))
    assert res.names == [near.name, far.name]
    assert all(isinstance(r, DistanceResult) and r.ok for r in res.results)
    assert res.results[0].per_dim.shape == (6,) and res.results[0].n == 40
    assert res.values[1] > 5 * res.values[0]
    assert len(res.source_tasks) == 3 and res.n_source > 0 and res.metric.is_fitted
    json.dumps(res.to_dict())
    # the same from a policy + sampler; and the trainer's own streams were not touched
    s2 = BatchSampler("point_goal", 4, 10, seed=0)
    res2 = vanilla_aedist(trainer.policy, expert_rollouts, [far], sampler=s2,
                          config=a1("vanilla"))
    assert res2.values[0] > 5 * res.values[0]
    with pytest.raises(ValueError, match="sampler="):
        vanilla_aedist(trainer.policy, expert_rollouts, [far])
    with pytest.raises(TypeError, match="Trainer or a GaussianMLPPolicy"):
        vanilla_aedist(object(), expert_rollouts, [far], sampler=s2)


def test_vanilla_hook_runs_after_training_and_writes_json(tmp_path):
    tasks = [Task.make("point_goal", goal=(0.2, 0.2))]
    hooks = make_hooks(a1("vanilla"), expert_rollouts=lambda t: scripted_rollouts(t),
                       eval_tasks=tasks)
    trainer = Trainer(tiny(), tmp_path / "run", hooks=hooks)
    trainer.train()
    res = hooks[0].result
    assert res is not None and res.results[0].ok
    saved = json.loads((tmp_path / "run" / "algorithm1" / "vanilla_aedist.json").read_text())
    assert saved["aedist"] == pytest.approx(res.values)
    assert trainer.last_stats["algorithm1_vanilla"]["tasks"] == [tasks[0].name]


# --------------------------------------------------------------------------- logging, resume
def test_curve_json_holds_the_log_and_resume_reloads_the_ae(tmp_path):
    out = tmp_path / "run"
    hooks = make_hooks(a1("mutual"), expert_return)
    Trainer(tiny(num_iterations=1), out, hooks=hooks).train()
    curve = json.loads((out / "curve.json").read_text())
    assert len(curve[0]["a1_aedist"]) == 3 and curve[0]["a1_mode"] == "mutual"
    assert curve[0]["a1_meta_weights"] == pytest.approx(hooks[0].log[0]["meta_weights"])
    assert (out / "algorithm1" / "ae.safetensors").is_file()
    assert json.loads((out / "algorithm1" / "config.json").read_text())["mode"] == "mutual"
    n_fits = hooks[0].metric._n_fits
    hooks2 = make_hooks(a1("mutual"), expert_return)
    t2 = Trainer(tiny(num_iterations=2), out, hooks=hooks2, resume=True)
    t2.train()
    assert hooks2[0].metric._n_fits == n_fits + 1             # continued the saved AE
    curve = json.loads((out / "curve.json").read_text())
    assert [r["iteration"] for r in curve] == [0, 1] and "a1_aedist" in curve[0]


def test_pretrain_has_no_post_rollouts_so_aedist_uses_heldout_episodes():
    spy = SpyAE(**AE_TINY)
    trainer = Trainer(tiny(algo="pretrain", num_iterations=1),
                      hooks=make_hooks(a1("aedist_guided_maml"), metric=spy))
    with pytest.warns(UserWarning, match="held-out"):
        trainer.train()
    row = trainer.history[0]
    assert row["a1_score_on"] == "heldout" and row["a1_ae_samples"] < row["a1_d_samples"]
    assert all(v is not None for v in row["a1_aedist"])


def test_score_on_expert_and_heldout():
    calls = []

    def rollouts(task):
        calls.append(task)
        return scripted_rollouts(task, n=2)
    trainer = Trainer(tiny(num_iterations=1), hooks=make_hooks(
        a1("aedist_guided_maml", score_on="expert"), expert_rollouts=rollouts))
    trainer.train()
    assert len(calls) == 3 and trainer.history[0]["a1_score_on"] == "expert"
    trainer = Trainer(tiny(num_iterations=1), hooks=make_hooks(
        a1("aedist_guided_maml", score_on="heldout", heldout_fraction=0.5)))
    trainer.train()
    row = trainer.history[0]
    assert row["a1_score_on"] == "heldout" and row["a1_ae_samples"] < row["a1_d_samples"]


# --------------------------------------------------------------------------- helpers
def test_cap_samples_keeps_whole_episodes_per_task():
    sampler = BatchSampler("point_goal", 6, 10, seed=0, env_kwargs={"goal_tolerance": 0.0})
    pol = Trainer(tiny(num_iterations=0)).policy
    tasks = sampler.sample_tasks(2, np.random.default_rng(0))
    eps = sampler.sample(pol, tasks)
    d = TransitionSet.concat([episodes_to_transitions(e, f"{i}:x") for i, e in enumerate(eps)])
    assert len(d) == 120
    small = cap_samples(d, 40, np.random.default_rng(0))
    assert len(small) == 40
    for t in d.tasks:
        rows = small.task_id == t
        assert rows.sum() == 20 and np.unique(small.episode[rows]).size == 2
    assert cap_samples(d, None, np.random.default_rng(0)) is d
    tiny_cap = cap_samples(d, 2, np.random.default_rng(0))     # at least one episode each
    assert sorted(np.unique(tiny_cap.task_id)) == sorted(d.tasks) and len(tiny_cap) == 20


def test_expert_protocol_adapts_a_library():
    sampler = BatchSampler("point_goal", 2, 5, seed=0)
    pol = Trainer(tiny(num_iterations=0)).policy

    class Library:
        def expert_return(self, task):
            return -1.5

        def rollouts(self, task, n_trajs, seed):
            assert (n_trajs, seed) == (2, 7)
            return sampler.sample(pol, [task])[0]
    ret, roll = expert_protocol(Library(), n_trajs=2, seed=7)
    task = Task.make("point_goal", goal=(0.1, 0.1))
    assert ret(task) == -1.5
    ts = roll(task)
    assert isinstance(ts, TransitionSet) and ts.tasks == [task.name] and len(ts) > 0
    with pytest.raises(TypeError, match="ExpertLibrary"):
        expert_protocol(object())


def test_load_config_from_yaml_overrides_and_mode(tmp_path):
    p = tmp_path / "a1.yaml"
    p.write_text("c: 0.3\nnormalisation: rank\nmetric_config:\n  latent: 2\n")
    cfg = load_algorithm1_config(p, {"b": 0.5, "metric_config.hidden": [8]}, mode="mutual")
    assert (cfg.mode, cfg.c, cfg.b, cfg.normalisation) == ("mutual", 0.3, 0.5, "rank")
    assert cfg.metric_config == {"latent": 2, "hidden": [8]}
    assert Algorithm1Config.from_dict(cfg.to_dict()).to_dict() == cfg.to_dict()
    assert cfg.replace(c=0.9).c == 0.9
    with pytest.raises(FileNotFoundError):
        load_algorithm1_config(tmp_path / "missing.yaml")
    with pytest.raises(ConfigError, match="unknown Algorithm 1 config key 'cc'"):
        load_algorithm1_config(None, {"cc": 1})
    p.write_text("[1, 2]\n")
    with pytest.raises(ConfigError, match="mapping"):
        load_algorithm1_config(p)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("kw, match", [
    ({"mode": "guided"}, "unknown mode 'guided'; allowed: vanilla, guided_ae, "
                         "aedist_guided_maml, mutual"),
    ({"c": 0.0}, "c must be a finite number > 0"),
    ({"b": -1.0}, "b must be a finite number > 0"),
    ({"c": float("nan")}, "c must be a finite number > 0"),
    ({"normalisation": "minmax"}, "unknown normalisation 'minmax'; allowed: rank, ratio"),
    ({"transfer_rule": "abs"}, "unknown transfer_rule 'abs'; allowed: clip, shift"),
    ({"score_on": "pre"}, "unknown score_on 'pre'; allowed: post, heldout, expert"),
    ({"ratio_reference": "ema"}, "unknown ratio_reference"),
    ({"metric_kind": "pca"}, "unknown metric_kind 'pca'; allowed: ae"),
    ({"metric_config": {"latnet": 2}}, "metric_config is invalid.*latnet"),
    ({"metric_config": [1]}, "metric_config must be a mapping"),
    ({"ae_epochs": 0}, "ae_epochs must be an integer >= 1"),
    ({"max_samples": 1}, "max_samples must be an integer >= 2 or null"),
    ({"vanilla_epochs": 0}, "vanilla_epochs must be an integer >= 1 or null"),
    ({"heldout_fraction": 1.0}, r"heldout_fraction must be a number in \(0, 1\)"),
    ({"reference_momentum": 1.0}, r"reference_momentum must be a number in \[0, 1\)"),
    ({"softmax_tau": 0.0}, "softmax_tau must be a finite number > 0"),
    ({"warm_start": "yes"}, "warm_start must be true or false"),
    ({"seed": -1}, "seed must be an integer >= 0"),
    ({"mode": 3}, "mode must be a string"),
])
def test_bad_config_values(kw, match):
    with pytest.raises(ConfigError, match=match):
        Algorithm1Config(**kw)


def test_bad_hook_setup():
    with pytest.raises(ConfigError, match="needs expert_return.*line 13"):
        make_hooks(a1("guided_ae"))
    with pytest.raises(ConfigError, match="needs expert_return"):
        make_hooks("mutual")
    with pytest.raises(ConfigError, match="score_on 'expert' needs expert_rollouts"):
        make_hooks(a1("aedist_guided_maml", score_on="expert"))
    with pytest.raises(TypeError, match="expert_return must be a callable"):
        make_hooks(a1("guided_ae"), expert_return=5.0)
    with pytest.raises(TypeError, match="Algorithm1Config, a dict"):
        make_hooks(42)
    with pytest.raises(ConfigError, match="unknown Algorithm 1 config key"):
        make_hooks({"mode": "mutual", "d": 1})
    with pytest.raises(ConfigError, match="VanillaAEDistHook"):
        Algorithm1Hook(a1("vanilla"))
    with pytest.raises(ConfigError, match="for mode 'vanilla'"):
        VanillaAEDistHook(a1("mutual"))
    assert isinstance(make_hooks({"mode": "aedist_guided_maml"})[0], Algorithm1Hook)


def test_bad_expert_outputs_raise_clearly():
    trainer = Trainer(tiny(num_iterations=1),
                      hooks=make_hooks(a1("guided_ae"), lambda t: float("nan")))
    with pytest.raises(ValueError, match="returned nan; it must return a finite number"):
        trainer.train()
    trainer = Trainer(tiny(num_iterations=1), hooks=make_hooks(
        a1("aedist_guided_maml", score_on="expert"), expert_rollouts=lambda t: [1, 2]))
    with pytest.raises(TypeError, match="must return a TransitionSet or an EpisodeBatch"):
        trainer.train()
    with pytest.raises(TypeError, match="EpisodeBatch"):
        episodes_to_transitions(np.zeros(3))
