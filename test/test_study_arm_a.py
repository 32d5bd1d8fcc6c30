"""Arm A of the study: targets, oracle, position-free tuples, and the smoke study on Ray."""
import json

import numpy as np
import pytest

from aedist_ros.experiments.study import analysis, arm_a
from aedist_ros.experiments.study.cli import main


def test_targets_inside_and_outside():
    t = arm_a.make_targets(50, 50)
    assert t == arm_a.make_targets(50, 50) and len(t) == 100
    d = np.array([arm_a.region_distance(g) for g in t])
    assert np.all(d[:50] == 0.0)
    assert d[50:] == pytest.approx(3.0 * np.arange(1, 51) / 50, abs=1e-6)
    assert max(abs(v) for g in t for v in g) < 5.0      # inside the env's goal bound


def test_oracle_is_the_exact_optimum():
    cfg = arm_a.train_config("point_goal", {}, 0)
    rets, tr = arm_a.oracle_rollouts(cfg, (0.3, 0.1), 1)
    # (0.1, 0.1) -> 0.2 away, (0.2, 0.1) -> 0.1, (0.3, 0.1) -> 0 and the episode ends
    assert rets[0] == pytest.approx(-0.3, abs=1e-9) and len(tr["s"]) == 3
    # no other action sequence does better: compare with straight lines at max speed
    for goal in [(0.3, 0.1), (-2.0, 1.2), (0.05, -0.4)]:
        best = arm_a.oracle_rollouts(cfg, goal, 1)[0][0]
        g = np.asarray(goal)
        pos, total = np.zeros(2), 0.0
        u = g / np.abs(g).max() * 0.1
        for _ in range(cfg.horizon):
            frac = min(1.0, np.linalg.norm(g - pos) / np.linalg.norm(u))
            pos = pos + np.clip(u, -0.1, 0.1) * frac
            total -= float(np.linalg.norm(pos - g))
        assert best >= total - 1e-9


def test_position_free_tuples_ignore_translation():
    rng = np.random.default_rng(0)
    a = rng.standard_normal((6, 2)) * 0.1
    s = np.cumsum(np.vstack([np.zeros((1, 2)), a[:-1]]), axis=0)
    s2 = s + a
    tr = {"s": s, "a": a, "s_next": s2, "episode": np.zeros(6, int), "step": np.arange(6)}
    ts = arm_a.transition_set(tr, "t", positions=False)
    moved = dict(tr, s=s + 7.0, s_next=s2 + 7.0)
    assert np.allclose(ts.tuples(), arm_a.transition_set(moved, "t", False).tuples(),
                       atol=1e-12)
    assert np.allclose(ts.s_next, a) and np.allclose(ts.s[1:], a[:-1])
    assert np.all(ts.s[0] == 0)
    assert np.allclose(arm_a.transition_set(tr, "t", positions=True).s, s)


def test_smoke_study_on_local_ray_with_two_cpus(tmp_path, capsys):
    pytest.importorskip("ray")
    work, out = tmp_path / "work", tmp_path / "out"
    rc = main(["--size", "smoke", "--work", str(work), "--out", str(out), "--num-cpus", "2",
               "--no-progress"])
    assert rc == 0
    doc = json.loads((out / "arm_a.json").read_text())
    assert doc["graph"]["executor"] == "ray" and doc["graph"]["num_cpus"] == 2
    assert doc["graph"]["failed"] == {} and doc["graph"]["done"] == doc["graph"]["jobs"]
    st = doc["stats"]
    # the decision is read on the seed's definition (docs/study_design.md, 15:20 amendment)
    assert analysis.PRIMARY == "oracle"
    assert set(st["variants"]["oracle"]["decision"]) == set(arm_a.METRIC_KINDS)
    assert "decision" not in st["variants"]["expert_free"]
    md = (out / "arm_a.md").read_text()
    assert "Verdict" in md
    assert md.index("## Primary endpoint: seed's definition") < md.index("## Variant")
    # a second run (direct, no Ray) finds every job in the cache and gives the same numbers
    rc = main(["--size", "smoke", "--work", str(work), "--out", str(out), "--executor",
               "direct", "--no-progress"])
    again = json.loads((out / "arm_a.json").read_text())
    assert rc == 0 and again["graph"]["cached"] == again["graph"]["jobs"]
    assert again["stats"] == st


def test_bad_input_exits_2_with_one_line(tmp_path, capsys):
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    rc = main(["--size", "smoke", "--work", str(tmp_path / "w"), "--out", str(tmp_path / "o"),
               "--address", f"127.0.0.1:{port}", "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "cannot reach the Ray cluster" in err[0]
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    rc = main(["--size", "smoke", "--work", str(tmp_path / "w"), "--out", str(foreign)])
    assert rc == 2 and (foreign / "notes.txt").read_text() == "keep"
    assert not (foreign / "arm_a.json").exists()


def test_train_config_uses_the_cpus_the_job_declared():
    # the trainer's default is every core; a job declared with 1 CPU must not take 2
    assert arm_a.train_config("point_goal", {}, 0).num_workers == 1
    assert arm_a.train_config("point_goal", {}, 0, num_workers=2).num_workers == 2
