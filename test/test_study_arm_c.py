"""Arm C of the study (tensegrity incline pairs): experts, the partial Mantel test, the
analysis of pair matrices, and the smoke study end to end on the committed experts."""
import json
import shutil

import numpy as np
import pytest

from aedist_ros.experiments.study import arm_c
from aedist_ros.experiments.study import stats as st
from aedist_ros.experiments.study.cli import main
from aedist_ros.experiments.study.graph import GraphError, job_keys


def test_partial_mantel_removes_what_the_baseline_explains():
    rng = np.random.default_rng(3)
    inc = np.linspace(-30, 30, 9)
    dist = np.abs(inc[:, None] - inc[None, :])
    y = dist + rng.standard_normal((9, 9))
    # x carries y only through the baseline: the partial rho is small, the plain one large
    x = dist + rng.standard_normal((9, 9))
    full = st.mantel(x, y, 1000, seed=0)
    part = st.partial_mantel(x, y, dist, 1000, seed=0)
    assert full["rho"] > 0.7 and full["p"] < 0.01
    assert abs(part["rho"]) < 0.3 and part["p"] > 0.05
    # x with its own signal in y: the partial rho stays
    own = rng.standard_normal((9, 9))
    part2 = st.partial_mantel(own, dist + 3 * own, dist, 1000, seed=0)
    assert part2["rho"] > 0.7 and part2["p"] < 0.01
    assert part2 == st.partial_mantel(own, dist + 3 * own, dist, 1000, seed=0)
    assert part2["n_cells"] == 72
    with pytest.raises(ValueError, match="same shape"):
        st.partial_mantel(x, y, dist[:5, :5])


def _deps(n, span, gain, seeds=(0,), k=1, missing=()):
    """Synthetic job results: R_random 0 on every target, R_ref = span[b]; the curve without
    transfer stays at 0, the one with transfer at gain[a][b] * span[b] on every step."""
    deps = {}
    for s in seeds:
        deps[f"random/seed{s}"] = {"without": np.zeros((k + 1, n)).tolist()}
        for a in range(n):
            name = f"pairs/seed{s}/a{a:02d}"
            if name in missing:
                continue
            w = np.tile(np.asarray(gain[a]) * np.asarray(span), (k + 1, 1))
            vals = {kind: {"oracle": list(-np.asarray(gain[a]) + 0.01 * a),
                           "expert_free": [1.0 + b for b in range(n)]}
                    for kind in ("ae", "vae")}
            deps[name] = {"with": w.tolist(), "R_ref_self": float(span[a]), "values": vals}
    return deps


def test_analyse_normalises_per_target_and_reads_off_diagonal_cells():
    n = 6
    inc = [float(x) for x in np.linspace(-25, 25, n)]
    rng = np.random.default_rng(0)
    gain = rng.uniform(-1, 1, (n, n))
    span = np.linspace(2.0, 7.0, n)
    inputs = {"inclines": inc, "seeds": [0], "kinds": ["ae", "vae"], "K": 1, "n_boot": 200,
              "n_perm": 200}
    out = arm_c.analyse(inputs, _deps(n, span, gain))
    G = np.asarray(out["G"], dtype=float)
    # G = mean over steps of the normalised difference = gain exactly (without stays at 0)
    assert np.allclose(G, gain)
    assert np.allclose(out["span"], span) and out["excluded"] == [] and not out["missing_jobs"]
    # the oracle values are -gain (plus a per-row shift smaller than the gaps): rho -1-ish
    r = out["variants"]["oracle"]["per_kind"]["ae"]
    assert r["n_labels"] == n and r["n_cells"] == n * (n - 1) and r["rho"] < -0.9
    assert set(out["variants"]["oracle"]["decision"]) == {"ae", "vae"}
    assert "decision" not in out["variants"]["expert_free"]
    json.dumps(out, allow_nan=False)        # the stats job's result is strict JSON


def test_analyse_excludes_targets_without_a_span_and_lists_missing_jobs():
    n = 5
    span = np.array([3.0, 3.0, 0.0, 3.0, 3.0])    # the scripted gait as good as the expert
    gain = np.ones((n, n))
    inputs = {"inclines": [0.0, 5.0, 10.0, 15.0, 20.0], "seeds": [0], "kinds": ["ae"], "K": 1,
              "n_boot": 50, "n_perm": 50}
    out = arm_c.analyse(inputs, _deps(n, span, gain, missing=("pairs/seed0/a04",)))
    assert [e["incline"] for e in out["excluded"]] == [10.0, 20.0]
    assert out["missing_jobs"] == ["pairs/seed0/a04"]
    json.dumps(out, allow_nan=False)
    # nothing finished at all: a report of what is missing, no crash
    empty = arm_c.analyse(inputs, {})
    assert len(empty["missing_jobs"]) == 1 + n
    json.dumps(empty, allow_nan=False)


def test_every_incline_has_its_own_expert_stream():
    # negative inclines too (a SeedSequence word must be non-negative)
    seeds = {arm_c.expert_stream(0, x) for x in arm_c.INCLINES}
    assert len(seeds) == len(arm_c.INCLINES)
    assert arm_c.expert_stream(0, -30.0) != arm_c.expert_stream(1, -30.0)


def test_pairs_job_on_a_downhill_source():
    """One pairs job whose source and targets include negative inclines (a tiny size)."""
    job = arm_c.build_jobs("full")[0]
    assert job.inputs["source"] == -30.0
    inputs = dict(job.inputs, inclines=[-30.0, 0.0], trajs=2, K=1, episode_seconds=8.0,
                  metric_config={"epochs": 1, "min_samples": 2})
    res = arm_c.pairs_job(inputs, {}, None)
    assert np.asarray(res["with"]).shape == (2, 2) and np.isfinite(res["R_ref_self"])
    json.dumps(res, allow_nan=False)


def test_build_jobs_names_the_missing_experts(tmp_path):
    with pytest.raises(GraphError) as err:
        arm_c.build_jobs("smoke", cache=tmp_path)
    msg = str(err.value)
    assert "\n" not in msg and "0, 10, 15 deg" in msg and "tensegrity_locomotion.sh" in msg
    with pytest.raises(GraphError, match="unknown size"):
        arm_c.build_jobs("huge")


def test_a_changed_expert_changes_the_keys(tmp_path):
    src = arm_c.find_experts([0.0, 10.0, 15.0])
    assert set(src) == {0.0, 10.0, 15.0}
    cache = tmp_path / "experts"
    for e in src.values():
        p = arm_c.Path(e["path"])
        dst = cache / arm_c.FAMILY / p.parent.name / p.name
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(p, dst)
    before = job_keys(arm_c.build_jobs("smoke", cache=cache))
    e10 = arm_c.find_experts([10.0], cache)[10.0]
    shutil.copy(arm_c.find_experts([0.0], cache)[0.0]["path"], e10["path"])  # retrained
    after = job_keys(arm_c.build_jobs("smoke", cache=cache))
    assert all(before[n] != after[n] for n in before if n.startswith("pairs/"))
    # a job given the old entry refuses the changed file
    with pytest.raises(ValueError, match="changed since the graph was built"):
        arm_c.load_expert(e10)
    # an unreadable expert file: one clear error naming it
    with open(e10["path"], "wb") as f:
        f.write(b"not a checkpoint")
    with pytest.raises(GraphError, match="unreadable"):
        arm_c.build_jobs("smoke", cache=cache)


def test_smoke_study_of_arm_c(tmp_path):
    work, out = tmp_path / "work", tmp_path / "out"
    rc = main(["--arm", "c", "--size", "smoke", "--work", str(work), "--out", str(out),
               "--executor", "direct", "--no-progress"])
    assert rc == 0
    doc = json.loads((out / "arm_c.json").read_text())
    assert doc["format"] == "aedist_ros.study.arm_c/1" and doc["graph"]["failed"] == {}
    s = doc["stats"]
    assert s["inclines"] == [0.0, 10.0, 15.0] and not s["missing_jobs"]
    assert set(s["variants"]["oracle"]["decision"]) == set(arm_c.METRIC_KINDS)
    G = np.asarray(s["G"], dtype=float)
    assert G.shape == (3, 3) and np.isfinite(G).all()
    md = (out / "arm_c.md").read_text()
    assert md.startswith("# Study arm C") and "| ae |" in md
    assert not (out / "arm_a.json").exists()
    # --overhead is arm A's measurement: a clear error for arm C
    rc = main(["--arm", "c", "--size", "smoke", "--work", str(work), "--out", str(out),
               "--executor", "direct", "--no-progress", "--overhead"])
    assert rc == 2


def test_arm_c_reading_regenerates_the_committed_json(tmp_path):
    """scripts/arm_c_reading.py (post-hoc descriptives) from the committed arm C output."""
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "reading.json"
    res = subprocess.run([sys.executable, str(root / "scripts" / "arm_c_reading.py"),
                          "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(out.read_text()) == json.loads(
        (root / "results" / "study" / "arm_c" / "reading.json").read_text())
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    res = subprocess.run([sys.executable, str(root / "scripts" / "arm_c_reading.py"),
                          "--arm-c", str(bad), "--out", str(tmp_path / "o.json")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "not an arm_c.json" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not (tmp_path / "o.json").exists()
