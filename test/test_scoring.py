"""The shared scoring core (aedist_node and score_bag)."""
import json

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


# -- Intake: the one ingestion path of aedist_node and score_bag --------------------------------
def _tasks(*ids, ds=3, da=2):
    from aedist_ros.ros.codec import TaskList
    return TaskList(list(ids), [(ds, da)] * len(ids))


def test_intake_counts_and_holds_unannounced_tasks_until_announced():
    from aedist_ros.scoring import Intake
    from aedist_ros.ros import codec

    intake = Intake()
    intake.announce(_tasks("src"))
    rows = _stream("src", 0.1, episodes=1, steps=10) + _stream("forged", 0.1, 1, 5)
    for t in rows:
        assert intake.add(t) is None
    assert intake.add_message(codec.to_msg("garbage", np.zeros(3))) is not None
    buf, counts = intake.snapshot()
    assert buf.tasks == ["src"] and buf.count("src") == 10
    assert counts == {"received": 10, "dropped": 1, "malformed": 1, "dimension_mismatch": 0,
                      "out_of_range": 0, "unannounced": 5, "sequence_gaps": 0}
    # announced later: held transitions are adopted in arrival order
    intake.announce(_tasks("forged"))
    buf, counts = intake.snapshot()
    assert buf.tasks == ["src", "forged"] and [r.step for r in buf.rows("forged")] == \
        list(range(5))
    assert (counts["received"], counts["unannounced"]) == (15, 0)


def test_intake_orders_tasks_by_announcement_whatever_the_arrival_order():
    from aedist_ros.scoring import Intake

    a, b = Intake(score_unannounced=True), Intake(score_unannounced=True)
    rows_x, rows_y = _stream("x", 0.1, 1, 4), _stream("y", 0.2, 1, 4)
    a.announce(_tasks("y", "x"))
    for t in rows_x + rows_y:
        a.add(t)
        b.add(t)
    b.announce(_tasks("y", "x"))
    assert a.snapshot()[0].tasks == b.snapshot()[0].tasks == ["y", "x"]


def test_intake_rejects_out_of_range_and_mismatched_and_counts_gaps():
    from aedist_ros.scoring import Intake, MAX_ABS_VALUE

    intake = Intake(score_unannounced=True)
    rows = _stream("a", 0.1, episodes=2, steps=10)
    huge = _stream("a", 0.1, episodes=1, steps=1, ep0=5)[0]
    huge.s_next = np.full(3, 1e300)
    assert "exceeds" in intake.add(huge)
    edge = _stream("a", 0.1, episodes=1, steps=1, ep0=6)[0]
    edge.a = np.full(2, MAX_ABS_VALUE)
    for t in rows[:3] + rows[4:]:         # one lost message: one gap
        intake.add(t)
    assert intake.add(_stream("a", 0.1, 1, 1, ds=4)[0]) is not None
    c = intake.snapshot()[1]
    assert (c["out_of_range"], c["dimension_mismatch"], c["dropped"]) == (1, 1, 2)
    assert (c["received"], c["sequence_gaps"]) == (19, 1)
    # an episode number going down is a sim reset, not a gap
    for t in _stream("a", 0.1, episodes=1, steps=3):
        intake.add(t)
    assert intake.snapshot()[1]["sequence_gaps"] == 1
    assert intake.add(edge) is None      # the limit itself is accepted


def test_intake_snapshot_waits_for_received_atomically():
    import threading
    from aedist_ros.scoring import Intake

    intake = Intake(score_unannounced=True)
    rows = _stream("a", 0.1, episodes=2, steps=50)
    feeder = threading.Thread(target=lambda: [intake.add(t) for t in rows])
    feeder.start()
    reached, buf, counts = intake.wait_snapshot(60, timeout=30)
    feeder.join()
    assert reached and counts["received"] == buf.total() >= 60
    reached, buf, counts = intake.wait_snapshot(101, timeout=0.05)
    assert not reached and counts["received"] == buf.total() == 100


def test_score_bag_intake_without_task_list_scores_everything():
    from aedist_ros.scoring import Intake

    intake = Intake()
    for t in _stream("a", 0.1, 1, 5):
        intake.add(t)
    assert intake.snapshot()[1]["unannounced"] == 5
    intake.release_held()
    buf, c = intake.snapshot()
    assert buf.count("a") == 5 and (c["received"], c["unannounced"]) == (5, 0)


# -- the metric survives any finite input ----------------------------------------------------
def test_huge_finite_target_rows_are_left_out_and_counted_never_a_crash():
    from aedist_ros.scoring import Z_LIMIT

    buf = TaskBuffers()
    buf.extend(_stream("src", 0.1))
    far = _stream("far", 1.0, seed=2)
    for t in far[:5]:
        t.s = np.full(3, 1e11)            # finite, accepted at intake, 1e11 source std away
    buf.extend(far)
    table = score_tasks(buf, "src", "ae", CFG, min_source_samples=100, min_target_samples=32)
    d = {s.task: s for s in table.scores}
    assert table.status == "ok" and d["far"].status == "ok"
    assert d["far"].n_rejected == 5 and d["far"].n_samples == 235
    assert f"{Z_LIMIT:g} source std" in d["far"].message
    assert np.isfinite(d["far"].distance)


def test_training_that_diverges_is_a_status_not_an_exception():
    buf = TaskBuffers()
    buf.extend(_stream("src", 0.1))
    table = score_tasks(buf, "src", "ae", {"epochs": 3, "lr": 1e30}, min_source_samples=100)
    assert table.status == "training_diverged"
    assert "training on 'src' failed" in table.message and "loss became" in table.message
    assert all(s.distance is None for s in table.scores)


def test_score_bag_survives_1e300_transitions(tmp_path):
    from rclpy.serialization import serialize_message
    from aedist_ros.bag import BagWriter
    from aedist_ros.ros import codec, topics as T
    from aedist_ros.tools import score_bag

    rows = _stream("src", 0.1) + _stream("tgt", 0.2, seed=3)
    for t in rows[-5:]:
        t.s = np.full(3, 1e300)
    with BagWriter(str(tmp_path / "b")) as w:
        w.add_topic(T.full_name(T.TRANSITION), T.F64_ARRAY)
        for i, t in enumerate(rows):
            w.write(T.full_name(T.TRANSITION),
                    serialize_message(codec.to_msg(*codec.encode_transition(t))), 1000 + i)
    params = tmp_path / "p.yaml"
    params.write_text(json.dumps({"aedist_node": {"ros__parameters": {
        "min_source_samples": 100, "min_target_samples": 32}}}))
    code = score_bag.main([str(tmp_path / "b"), "--params", str(params), "--source", "src",
                           "--out",
                           str(tmp_path / "o"), "--no-matrix", "--metric-config",
                           json.dumps(CFG)])
    assert code == 0
    doc = json.loads((tmp_path / "o" / "scores.json").read_text())
    assert doc["read"]["intake"]["out_of_range"] == 5 and doc["read"]["task_list"] is None
    tgt = {s["task"]: s for s in doc["table"]["scores"]}["tgt"]
    assert tgt["status"] == "ok" and tgt["n_samples"] == 235


def test_a_stop_request_ends_training_and_waits_at_once():
    import threading
    from aedist_ros.scoring import Intake

    buf = TaskBuffers()
    buf.extend(_stream("src", 0.1))
    table = score_tasks(buf, "src", "ae", CFG, min_source_samples=100, stop=lambda: True)
    assert table.status == "interrupted" and "stopped before epoch 1" in table.message
    intake = Intake()
    threading.Timer(0.2, intake.interrupt).start()
    reached, _, counts = intake.wait_snapshot(10, timeout=60)   # returns at the interrupt
    assert not reached and counts["received"] == 0
