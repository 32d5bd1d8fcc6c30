"""Arm B of the study (the Ant velocity family on rllab's Ant): targets, distance, tuples,
the oracle input, and the smoke study end to end (its oracle trained inside the graph)."""
import json

import numpy as np
import pytest

from aedist_ros.experiments.study import arm_b
from aedist_ros.experiments.study.cli import main
from aedist_ros.experiments.study.graph import GraphError, job_keys


def test_targets_half_inside_the_meta_training_interval():
    t = arm_b.make_targets(40)
    assert len(t) == 40 and t[0] == 0.0 and t[-1] == 3.0
    inside = [arm_b.velocity_distance(v) == 0.0 for v in t]
    assert sum(inside) == 20 and all(inside[:20]) and not any(inside[20:])
    assert arm_b.velocity_distance(2.5) == pytest.approx(1.0)


def test_position_free_tuples_drop_positions_and_the_oracle_velocity():
    names = arm_b._obs_names()
    n = len(names)
    rng = np.random.default_rng(0)
    s = rng.standard_normal((5, n + 1))   # an oracle's observation: the velocity appended
    tr = {"s": s, "a": rng.standard_normal((5, 8)), "s_next": s + 1.0,
          "episode": np.zeros(5, dtype=np.int64), "step": np.arange(5)}
    free = arm_b.transition_set(tr, "x", positions=False)
    full = arm_b.transition_set(tr, "x", positions=True)
    assert free.s.shape == (5, n - 4) and full.s.shape == (5, n)
    kept = free.metadata["obs_names"]
    assert not set(arm_b.POSITION_NAMES) & set(kept) and "com_z" in kept
    np.testing.assert_array_equal(full.s, s[:, :n])
    # translating the robot changes nothing in the position-free tuple
    moved = dict(tr, s=s.copy(), s_next=s + 1.0)
    for name in arm_b.POSITION_NAMES:
        i = names.index(name)
        moved["s"][:, i] += 7.0
        moved["s_next"][:, i] += 7.0
    np.testing.assert_array_equal(arm_b.transition_set(moved, "x", False).s, free.s)


def test_full_graph_needs_the_committed_oracle_and_keys_it(tmp_path):
    with pytest.raises(GraphError) as err:
        arm_b.build_jobs("full", oracle=tmp_path / "none.safetensors")
    msg = str(err.value)
    assert "\n" not in msg and "ant_velocity_rllab_oracle" in msg
    with pytest.raises(GraphError, match="unknown size"):
        arm_b.build_jobs("huge")
    a, b = tmp_path / "a.safetensors", tmp_path / "b.safetensors"
    a.write_bytes(b"one")
    b.write_bytes(b"two")
    ka = job_keys(arm_b.build_jobs("full", oracle=a))
    kb = job_keys(arm_b.build_jobs("full", oracle=b))
    assert ka["oracle"] != kb["oracle"] and ka["finetune/seed0/c00"] != kb["finetune/seed0/c00"]
    assert ka["train/seed0"] == kb["train/seed0"]     # the meta-policies do not use it
    jobs = {j.name: j for j in arm_b.build_jobs("full", oracle=a)}
    assert len([n for n in jobs if n.startswith("train/")]) == 3
    env = jobs["train/seed0"].inputs["overrides"]["env_kwargs"]
    assert env == {"task_config": {"ant_velocity": {"velocity": [0.0, 1.5]}}}
    assert jobs["finetune/seed0/c00"].inputs["K"] == 3
    # the amendment of docs/study_design.md (2026-12-25, 08:20 UTC)
    over = jobs["train/seed0"].inputs["overrides"]
    assert over["num_iterations"] == 200 and over["eval_interval"] == 0
    assert jobs["train/seed0"].inputs["preset"] == "ant_velocity_rllab"
    m = jobs["metric/seed0/ae"].inputs
    assert (m["source_tasks"], m["source_trajs"], m["metric_config"]) == (20, 5, {"epochs": 50})
    b.write_bytes(b"changed")
    job = next(j for j in arm_b.build_jobs("full", oracle=b) if j.name == "oracle")
    b.write_bytes(b"changed again")
    with pytest.raises(ValueError, match="changed since the graph was built"):
        arm_b.oracle_job(job.inputs, {}, None)


def test_smoke_study_of_arm_b(tmp_path, capsys):
    work, out = tmp_path / "work", tmp_path / "out"
    base = ["--arm", "b", "--size", "smoke", "--work", str(work), "--out", str(out),
            "--executor", "direct", "--no-progress"]
    # part of the graph first (the meta-training), no report; then the rest from its cache
    assert main(base + ["--jobs", "train/*"]) == 0
    ran = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert ran["jobs"] == ["train/seed0"] and not out.exists()
    assert main(base + ["--jobs", "finetune/seed0/c00"]) == 0
    ran = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert ran["jobs"] == ["oracle", "train/seed0", "finetune/seed0/c00"]   # with its deps
    assert main(base + ["--jobs", "trian/*"]) == 2
    assert "matches no job" in capsys.readouterr().err
    rc = main(base)
    assert rc == 0
    doc = json.loads((out / "arm_b.json").read_text())
    assert doc["format"] == "aedist_ros.study.arm_b/1" and doc["graph"]["failed"] == {}
    assert doc["graph"]["cached"] == 3
    s = doc["stats"]
    assert s["n_targets"] == 6 and not s["missing_jobs"] and not s["excluded"]
    assert [t["velocity"] for t in s["per_target"]] == arm_b.make_targets(6)
    assert [t["distance"] for t in s["per_target"]][-1] == pytest.approx(1.5)
    prim = s["variants"]["oracle"]
    assert set(prim["decision"]) == set(arm_b.METRIC_KINDS)
    assert all(prim["per_kind"][k] is not None for k in arm_b.METRIC_KINDS)
    md = (out / "arm_b.md").read_text()
    assert md.startswith("# Arm B") and "inside the meta-training interval" in md
    assert "| ae |" in md and "Positive control" not in md


def test_study_cache_saves_and_restores_the_resumable_state(tmp_path, capsys):
    """scripts/study_cache.py: records and small scratch files out and back; a fresh work dir
    then finds the meta-training cached."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import study_cache
    work, cache, fresh = tmp_path / "work", tmp_path / "cache", tmp_path / "fresh"
    assert main(["--arm", "b", "--size", "smoke", "--work", str(work), "--executor", "direct",
                 "--no-progress", "--jobs", "train/*"]) == 0
    big = next((work / "scratch").iterdir()) / "train" / "checkpoints" / "iter_000001.bin"
    big.parent.mkdir(parents=True, exist_ok=True)
    big.write_bytes(b"x")                      # a periodic checkpoint: not committed
    assert study_cache.main(["save", "--arm", "b", "--work", str(work),
                             "--cache", str(cache)]) == 0
    assert len(list((cache / "jobs").glob("*.json"))) == 1
    assert list(cache.rglob("last.safetensors")) and not list(cache.rglob("iter_*"))
    assert study_cache.main(["restore", "--arm", "b", "--work", str(fresh),
                             "--cache", str(cache)]) == 0
    capsys.readouterr()
    assert main(["--arm", "b", "--size", "smoke", "--work", str(fresh), "--executor",
                 "direct", "--no-progress", "--jobs", "train/*"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["cached"] == 1
    assert study_cache.main(["save", "--arm", "b", "--work", str(tmp_path / "none"),
                             "--cache", str(cache)]) == 2
