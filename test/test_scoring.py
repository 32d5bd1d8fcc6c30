"""The shared scoring core (aedist_node and score_bag)."""
import numpy as np
import pytest

from aedist_ros.ros.codec import Transition
from aedist_ros.scoring import DimensionMismatch, TaskBuffers, score_tasks


def _stream(task, slope, episodes=6, steps=40, seed=0, policy="meta", ds=3, da=2, ep0=0):
    rng = np.random.default_rng(seed)
    out = []
    for ep in range(ep0, ep0 + episodes):
        s = rng.normal(size=ds)
        for k in range(steps):
            a = rng.normal(size=da)
            s2 = 0.9 * s + slope * np.concatenate([a, a])[:ds] + 0.01 * rng.normal(size=ds)
            out.append(Transition(task, ep, k, 0.05 * k, 0.0, k == steps - 1, s, a, s2, policy))
            s = s2
    return out


CFG = {"epochs": 40, "hidden": [32], "latent": 3}


def test_scores_rank_targets_by_dynamics_and_hold_out_source_episodes():
    buf = TaskBuffers()
    for task, slope, seed in (("src", 0.1, 0), ("near", 0.15, 1), ("far", 1.0, 2)):
        buf.extend(_stream(task, slope, seed=seed))
    table = score_tasks(buf, "src", "ae", CFG, seed=0, min_source_samples=100,
                        min_target_samples=32)
    d = {s.task: s for s in table.scores}
    assert table.status == "ok"
    assert d["src"].n_samples == 40   # one held-out episode of six (holdout 0.25 -> 1)
    assert table.n_source == 200
    assert d["src"].distance < d["far"].distance
    assert d["near"].distance < d["far"].distance
    again = score_tasks(buf, "src", "ae", CFG, seed=0, min_source_samples=100,
                        min_target_samples=32)
    assert [s.distance for s in again.scores] == [s.distance for s in table.scores]
    assert "| far |" in table.to_markdown()


def test_meta_source_uses_only_meta_tagged_transitions():
    buf = TaskBuffers()
    buf.extend(_stream("a", 0.1, policy="meta"))
    buf.extend(_stream("a", 0.1, seed=5, policy="adapted", ep0=6))
    table = score_tasks(buf, "meta", "ae", CFG, min_source_samples=100, min_target_samples=32)
    assert table.n_source == 200   # 5 of the 6 meta episodes; adapted ones are targets
    assert table.scores[0].n_samples == 240 + 40


def test_insufficient_data_and_dimension_mismatch():
    buf = TaskBuffers()
    buf.extend(_stream("src", 0.1, episodes=1, steps=20))
    table = score_tasks(buf, "src", "ae", CFG, min_source_samples=100)
    assert table.status == "insufficient_data" and "need 100" in table.message
    assert all(s.distance is None for s in table.scores)
    missing = score_tasks(buf, "nope", "ae", CFG, min_source_samples=10)
    assert missing.status == "insufficient_data" and "no transitions" in missing.message
    with pytest.raises(DimensionMismatch, match="s=4, a=2.*s=3, a=2"):
        buf.add(_stream("src", 0.1, episodes=1, steps=1, ds=4)[0])
    buf2 = TaskBuffers()
    buf2.extend(_stream("src", 0.1))
    buf2.extend(_stream("wide", 0.1, ds=4))
    buf2.extend(_stream("few", 0.1, episodes=1, steps=10))
    t = {s.task: s for s in score_tasks(buf2, "src", "ae", CFG, min_source_samples=100,
                                        min_target_samples=32).scores}
    assert t["wide"].status == "dimension_mismatch" and "s=4" in t["wide"].message
    assert t["few"].status == "insufficient_data"


def test_buffers_are_bounded():
    buf = TaskBuffers(max_per_task=50)
    buf.extend(_stream("a", 0.1, episodes=2, steps=40))
    assert buf.count("a") == 50 and buf.rows("a")[0].episode == 0 and buf.rows("a")[0].step == 30
    with pytest.raises(ValueError):
        TaskBuffers(0)
