"""Tests of the ``reproduce`` pipeline (the aedist_ros/experiments/reproduce/ package).

One module-scoped fixture runs the whole smoke preset end to end in a subprocess, as a job
graph on a local Ray with 2 CPUs (about 2-3 min on the loaded 2-core dev machine); the other
tests read its outputs, check the job graph and the preset validation in-process (no
training) or run a few cheap jobs directly.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from aedist_ros.experiments.reproduce import (PARTS, ReproduceConfigError, load_reproduce_config,
                                              main, spearman_bootstrap, task_id)

REPO = Path(__file__).resolve().parents[1]
SECTIONS = PARTS + ("budget", "bags", "machine", "config", "experts")


def _env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    env.setdefault("OMP_NUM_THREADS", "1")
    return env


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "smoke"
    proc = subprocess.run([sys.executable, "-m", "aedist_ros.experiments.reproduce",
                           "--preset", "smoke", "--out", str(out), "--quiet",
                           "--num-cpus", "2"],
                          cwd=REPO, env=_env(), capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    summary = json.loads(proc.stdout.strip().splitlines()[-1])
    report = json.loads((out / "report.json").read_text())
    return out, report, summary


def _numbers(x, path=""):
    """Every number in a JSON tree as (path, value)."""
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _numbers(v, f"{path}.{k}")
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _numbers(v, f"{path}[{i}]")
    elif isinstance(x, (int, float)) and not isinstance(x, bool):
        yield path, x


def test_smoke_writes_every_section(smoke):
    out, rep, summary = smoke
    assert rep["format"] == "aedist_ros.reproduce/1" and rep["smoke"] is True
    assert rep["complete"] is True and summary["failed_parts"] == []
    for sec in SECTIONS:
        assert sec in rep, sec
    for part in PARTS:
        assert not rep[part].get("skipped"), (part, rep[part].get("reason"))
    assert all(math.isfinite(v) for _, v in _numbers(rep))
    md = (out / "REPORT.md").read_text()
    assert "NOT evidence" in md and "reproduce --preset smoke" in md
    for name in ("fig2_vanilla_transfer.png", "fig3_guided_ae_transfer.png",
                 "fig4_aedist_guided_maml.png", "fig5_mutual.png", "incline_dendrogram.png",
                 "incline_aedist_matrix.png", "incline_transfer_matrix.png",
                 "many_tasks_scatter.png"):
        assert (out / name).stat().st_size > 1000, name
        assert name in md, name


def test_smoke_tables_and_curves_are_filled(smoke):
    _, rep, _ = smoke
    for part in ("vanilla", "guided_ae"):
        tab = rep[part]
        assert [r["task"] for r in tab["rows"]] and len(tab["rows"]) == 2
        ae = [r["aedist"] for r in tab["rows"]]
        assert all(v is not None and v > 0 for v in ae) and ae[0] <= ae[1]   # lower first
        for r in tab["rows"]:
            m = r["metrics"]
            for key in ("jumpstart", "asymptotic_performance", "total_reward_with",
                        "total_reward_difference"):
                assert isinstance(m[key], float), (part, key)
            assert len(r["curve_with"]["y"]) == tab["steps"] + 1
            assert r["expert_return"] is not None
        pair = tab["pair"]["shift"]
        assert pair["jumpstart_delta"] == pytest.approx(
            tab["rows"][0]["metrics"]["initial_with"] - tab["rows"][1]["metrics"]["initial_with"])
        sc = tab["seed_comparison"]
        assert len(sc["seed_rows"]) == 2 and sc["checks"]
    assert rep["vanilla"]["seed_comparison"]["seed_pair"]["transfer_ratio"] == 5.03
    assert rep["guided_ae"]["seed_comparison"]["seed_pair"]["transfer_ratio"] == 1.04
    g = rep["guided_maml"]
    for mode in ("vanilla", "aedist_guided_maml", "mutual"):
        rows = g["curves"][mode]
        assert len(rows) == g["iterations"]
        assert all(isinstance(r["post_return"], float) for r in rows)
    # the guided AE weights the meta-loss: its rows carry the hook's AEDist
    assert any(r["a1_aedist_mean"] is not None for r in g["curves"]["aedist_guided_maml"])


def test_smoke_beyond_the_paper(smoke):
    _, rep, _ = smoke
    mt = rep["many_tasks"]
    assert set(mt["groups"]) == {"ant", "tensegrity"}
    for gname, gr in mt["groups"].items():
        assert len(gr["per_seed"]) == len(rep["seeds"]) == 2
        n = len(gr["tasks"])
        for s in gr["per_seed"]:
            for kind in ("ae", "vae", "recurrent", "rbm"):
                assert len(s["distance"][kind]) == n
                assert all(v is not None and v > 0 for v in s["distance"][kind]), (gname, kind)
            c = s["correlations"]["ae"]["jumpstart"]
            assert c["n"] == n and -1 <= c["rho"] <= 1
    assert "correlations" in mt["pooled"] and mt["pooled"]["n_tasks"] == 7
    assert mt["pooled_by_family"]["n_tasks"] == 7
    assert mt["pooled_by_family"]["strata"] == ["ant/ant_direction", "ant/ant_velocity",
                                                "tensegrity/tensegrity_incline"]
    ic = rep["incline_study"]
    n = len(ic["inclines"])
    rel = ic["mean_relative_k"]
    assert len(rel) == n and all(abs(rel[i][i]) < 1e-9 for i in range(n))
    assert all(v is not None for row in ic["mean_aedist"] for v in row)
    assert set(ic["clusters"]["aedist"]) == {f"{v:g}" for v in ic["inclines"]}
    b = rep["budget"]
    assert b["env_steps_total"] == sum(b["env_steps"].values()) > 0
    assert set(b["wall_s"]) == set(PARTS)
    # every expert used is listed with its training budget (all trained here in the smoke)
    assert set(rep["experts"]) == {"ant_direction", "ant_velocity", "tensegrity_incline"}
    for fam, e in rep["experts"].items():
        assert e["n_used"] == e["n_trained_here"] == len(e["used"]) >= 2, fam
        assert e["training_env_steps_used"] == sum(v["training_env_steps"]
                                                   for v in e["used"].values()) > 0


def test_smoke_bag_is_rescored_by_score_bag(smoke, tmp_path):
    out, rep, _ = smoke
    bags = {b["section"]: b for b in rep["bags"]}
    assert {"vanilla", "guided_ae", "guided_maml", "incline_study"} <= set(bags)
    bag = bags["vanilla"]
    assert bag["messages"] > 500 and any(t.startswith("meta_") for t in bag["task_ids"])
    path = out / bag["path"]
    assert (path / "metadata.yaml").is_file()
    proc = subprocess.run([sys.executable, "-m", "aedist_ros.tools.score_bag", str(path),
                           "--no-matrix", "--out", str(tmp_path / "scores")],
                          cwd=REPO, env=_env(), capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    scores = json.loads((tmp_path / "scores" / "scores.json").read_text())
    assert scores["read"]["messages_read"] == bag["messages"]
    assert scores["read"]["malformed_transitions"] == 0
    ok = [r for r in scores["table"]["scores"] if r["status"] == "ok"]
    assert ok and all(r["distance"] > 0 for r in ok)


# ------------------------------------------------------------------------ preset validation
def _yaml(tmp_path, text: str) -> str:
    p = tmp_path / "p.yaml"
    p.write_text(text)
    return str(p)


def test_presets_load():
    s = load_reproduce_config("smoke")
    f = load_reproduce_config("full")
    assert s.smoke and not f.smoke and len(f.seeds) >= 3
    n_full = (len(f.many_tasks.ant_directions) + len(f.many_tasks.ant_velocities)
              + len(f.many_tasks.tensegrity_inclines))
    assert n_full >= 16
    assert load_reproduce_config("smoke", {"transfer.steps": 2}).transfer.steps == 2
    r = load_reproduce_config("report")
    assert not r.smoke and len(r.seeds) >= 3
    n_report = (len(r.many_tasks.ant_directions) + len(r.many_tasks.ant_velocities)
                + len(r.many_tasks.tensegrity_inclines))
    assert n_report >= 16 and r.many_tasks.trajs_per_task == 10
    # every incline of the report's studies has an expert of its own on the grid
    grid = r.experts.expert_config("tensegrity_incline").grid["incline"]
    assert set(r.many_tasks.tensegrity_inclines) <= set(grid)
    assert set(r.incline_study.inclines) <= set(grid)


@pytest.mark.parametrize("text, words", [
    ("bogus: 1\n", ["bogus", "allowed", "seeds"]),
    ("transfer: {stepz: 3}\n", ["stepz", "transfer", "allowed", "steps"]),
    ("transfer: {steps: 0}\n", ["transfer.steps", ">= 1"]),
    ("many_tasks: {trajs_per_task: 0}\n", ["many_tasks.trajs_per_task", ">= 1"]),
    ("seeds: nope\n", ["seeds", "list"]),
    ("aedist: {score_on: nowhere}\n", ["score_on", "expert", "adapted"]),
    ("ant: {overrides: {seed: 3}}\n", ["seed", "seeds"]),
    ("ant: {overrides: {not_a_maml_key: 3}}\n", ["not_a_maml_key", "allowed"]),
    ("ant: {preset: tensegrity_incline}\n", ["ant_direction"]),
    ("many_tasks: {metrics: [ae, lstm]}\n", ["lstm", "rbm"]),
    ("experts: {families: {ant_direction: {iterationz: 2}}}\n", ["iterationz"]),
    ("- a\n- b\n", ["mapping"]),
    ("transfer: [1\n", ["not valid YAML"]),
])
def test_bad_preset_content(tmp_path, text, words):
    with pytest.raises(ReproduceConfigError) as exc:
        load_reproduce_config(_yaml(tmp_path, text))
    for w in words:
        assert w in str(exc.value), (w, str(exc.value))


def test_bad_preset_names_and_cli(tmp_path, capsys):
    with pytest.raises(ReproduceConfigError, match="available: .*smoke"):
        load_reproduce_config("no_such_preset")
    with pytest.raises(FileNotFoundError):
        load_reproduce_config(str(tmp_path / "missing.yaml"))
    out = str(tmp_path / "o")
    assert main(["--preset", "no_such_preset", "--out", out, "--quiet"]) == 2
    assert "unknown reproduce preset" in capsys.readouterr().err
    assert main(["--preset", "smoke", "--out", out, "--set", "transfer.bogus=1"]) == 2
    assert "bogus" in capsys.readouterr().err
    assert main(["--preset", "smoke", "--out", out, "--set", "novalue"]) == 2
    assert "key=value" in capsys.readouterr().err
    assert main(["--preset", "smoke", "--out", out,
                 "--checkpoint", str(tmp_path / "none.safetensors")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert not (tmp_path / "o" / "report.json").exists()


# ------------------------------------------------------------------------ helpers
def test_spearman_bootstrap():
    x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    up = spearman_bootstrap(x, [10, 20, 30, 40, 50, 60], 200, seed=0)
    assert up["rho"] == pytest.approx(1.0) and up["low"] == pytest.approx(1.0)
    down = spearman_bootstrap(x, [6, 5, 4, 3, 2, 1], 200, seed=0)
    assert down["rho"] == pytest.approx(-1.0) and down["high"] == pytest.approx(-1.0)
    noisy = spearman_bootstrap(x, [2, 1, 4, 3, 6, 5], 500, seed=1)
    assert noisy["low"] < noisy["rho"] < noisy["high"] and noisy["n_boot_valid"] > 400
    assert noisy == spearman_bootstrap(x, [2, 1, 4, 3, 6, 5], 500, seed=1)   # seeded
    few = spearman_bootstrap([1, 2, None], [1, 2, 3], 100, seed=0)
    assert few["rho"] is None and few["n"] == 2
    flat = spearman_bootstrap([1, 1, 1, 1], [1, 2, 3, 4], 100, seed=0)
    assert flat["rho"] is None


def test_pooling_by_family_puts_each_reward_function_on_its_own_scale():
    """Within a group, two families' transfer metrics live on different scales: z-scored per
    group the ordering inside each family is drowned by the offset, per family it is kept."""
    from aedist_ros.experiments.reproduce import TRANSFER_METRICS, ManyTasksSection
    from aedist_ros.experiments.reproduce.statistics import _pooled

    def group(tasks, dist, js):
        tr = {m: list(js) for m in TRANSFER_METRICS}
        return {"tasks": tasks, "mean": {"distance": {"ae": list(dist)}, "transfer": tr}}

    groups = {"ant": group(["ant_direction[direction=1]", "ant_direction[direction=-1]",
                            "ant_velocity[velocity=0]", "ant_velocity[velocity=0.5]",
                            "ant_velocity[velocity=1]"],
                           [1.0, 2.0, 1.5, 2.5, 3.5], [100.0, 90.0, 10.0, 5.0, 0.0]),
              "tensegrity": group([f"tensegrity_incline[incline={i}]" for i in range(4)],
                                  [1.0, 2.0, 3.0, 4.0], [4.0, 3.0, 2.0, 1.0])}
    mt = ManyTasksSection(metrics=["ae"], bootstrap=0)
    by_group = _pooled(groups, mt, 0)["correlations"]["ae"]["jumpstart"]["rho"]
    by_family = _pooled(groups, mt, 0, by="family")
    assert by_family["strata"] == ["ant/ant_direction", "ant/ant_velocity",
                                   "tensegrity/tensegrity_incline"]
    assert by_family["correlations"]["ae"]["jumpstart"]["rho"] < by_group < 0
    assert by_family["correlations"]["ae"]["jumpstart"]["rho"] < -0.9
    single = _pooled({"t": groups["tensegrity"]}, mt, 0, by="family")
    assert "correlations" not in single and "only one family" in single["note"]


def test_task_ids_are_codec_ids():
    from aedist_ros.ros.topics import check_task_id
    from aedist_ros.sim import Task
    tasks = [Task.make("ant_direction", direction=-1.0), Task.make("ant_velocity", velocity=2.5),
             Task.make("tensegrity_incline", incline=-15.0, heading=0.0),
             Task.make("ant_goal", goal=(1.5, -2.0))]
    ids = [task_id(t) for t in tasks]
    assert ids == ["dir_m1", "vel_2p5", "incline_m15", "goal_1p5_m2"]
    for i in ids:
        check_task_id(f"maml_k20_{i}")


def test_train_meta_resumes_an_interrupted_run(tmp_path):
    """A reproduce run restarted with the same --work continues its MAML runs from their last
    checkpoint (extending them if asked), and never reuses a longer or different run."""
    import torch

    from aedist_ros.experiments.reproduce import Run, train_meta
    from aedist_ros.learn.config import load_preset

    run = Run(load_reproduce_config("smoke"), tmp_path / "out", tmp_path / "work",
              progress=False)
    small = {"meta_batch_size": 2, "trajs_per_task": 3, "horizon": 8, "seed": 0,
             "eval_interval": 0}
    cfg2 = load_preset("point_goal", {**small, "num_iterations": 2})
    run_dir = tmp_path / "work" / "runs" / "r"
    first = train_meta(cfg2, run_dir, run)
    assert len(first.history) == 2 and "resumed" not in first.source
    params = [p.detach().clone() for p in first.policy.parameters()]

    again = train_meta(cfg2, run_dir, run)  # finished: loaded, not retrained
    assert "resumed at iteration 2" in again.source and len(again.history) == 2
    assert all(torch.equal(a, b) for a, b in zip(params, again.policy.parameters()))

    longer = train_meta(load_preset("point_goal", {**small, "num_iterations": 3}), run_dir, run)
    assert "resumed at iteration 2" in longer.source and len(longer.history) == 3
    assert [r["iteration"] for r in longer.history] == [0, 1, 2]
    assert [r["pre_return"] for r in longer.history[:2]] == \
        [r["pre_return"] for r in first.history]

    shorter = train_meta(cfg2, run_dir, run)  # 3 done > 2 wanted: retrained from scratch
    assert "resumed" not in shorter.source and len(shorter.history) == 2
    assert all(torch.equal(a, b) for a, b in zip(params, shorter.policy.parameters()))

    other = train_meta(load_preset("point_goal", {**small, "num_iterations": 2,
                                                  "fast_lr": 0.05}), run_dir, run)
    assert "resumed" not in other.source


def test_train_meta_never_resumes_a_run_made_with_other_hooks(tmp_path):
    """The MAMLConfig alone does not tell a guided run from a vanilla one: the run tag does."""
    from aedist_ros.experiments.reproduce import (RUN_TAG_FILE, read_run_tag, run_tag,
                                                  train_meta)
    from aedist_ros.learn.config import load_preset

    cfg = load_preset("point_goal", {"meta_batch_size": 2, "trajs_per_task": 3, "horizon": 8,
                                     "seed": 0, "eval_interval": 0, "num_iterations": 1})
    run_dir = tmp_path / "r"
    train_meta(cfg, run_dir)
    assert read_run_tag(run_dir) == run_tag()
    mutual = run_tag("mutual", {"c": 1.0, "b": 1.0})
    first = train_meta(cfg, run_dir, tag=mutual)  # a vanilla run is no mutual run
    assert "resumed" not in first.source and read_run_tag(run_dir) == mutual
    assert "resumed at iteration 1" in train_meta(cfg, run_dir, tag=mutual).source
    other = run_tag("mutual", {"c": 2.0, "b": 1.0})
    assert "resumed" not in train_meta(cfg, run_dir, tag=other).source
    (run_dir / RUN_TAG_FILE).write_text("{broken")
    assert read_run_tag(run_dir) is None
    assert "resumed" not in train_meta(cfg, run_dir, tag=other).source
    (run_dir / RUN_TAG_FILE).unlink()  # a directory without a tag holds a vanilla run
    assert "resumed" in train_meta(cfg, run_dir).source


def test_checkpoint_meta_policy_carries_its_earlier_training_budget(tmp_path):
    from aedist_ros.experiments.reproduce import load_meta_checkpoint, train_meta
    from aedist_ros.learn.config import load_preset

    cfg = load_preset("ant_direction", {"meta_batch_size": 2, "trajs_per_task": 2,
                                        "horizon": 5, "num_iterations": 2, "eval_interval": 0,
                                        "hidden_sizes": [8, 8], "checkpoint_interval": 1})
    made = train_meta(cfg, tmp_path / "r")
    mp = load_meta_checkpoint(tmp_path / "r" / "checkpoints" / "last.safetensors",
                              "ant_direction")
    assert mp.env_steps == 0 and mp.earlier["iterations"] == 2
    assert mp.earlier["env_steps"] == made.env_steps == made.history[-1]["env_steps"] > 0
    assert mp.earlier["wall_s"] > 0


def test_smoke_ran_as_a_job_graph_on_ray(smoke):
    """Every training and part was a job of one graph on the local 2-CPU Ray, none failed."""
    out, _, _ = smoke
    graph = json.loads((out / "jobs.json").read_text())
    assert graph["executor"] == "ray" and graph["num_cpus"] == 2.0
    assert graph["failed"] == {} and graph["skipped"] == {}
    assert graph["done"] == graph["jobs"] == 16 and graph["cached"] == 0
    assert sorted((out / "work" / "jobs").glob("*.json")) and graph["cpu_utilisation"] > 0


def test_job_graph_of_the_smoke_preset():
    """The graph names every training and part with its edges (built, nothing run)."""
    from aedist_ros.experiments.reproduce import build_jobs
    from aedist_ros.experiments.study.graph import check_graph, job_keys

    cfg = load_reproduce_config("smoke")
    jobs = {j.name: j for j in build_jobs(cfg, cfg.parts, work="w")}
    metas = {f"meta/{g}/s{s}" for g in ("ant", "tensegrity") for s in (0, 1)}
    experts = {f"expert/{n}" for n in (
        "ant_direction/dir_p1", "ant_direction/dir_m1", "ant_velocity/vel_0p5",
        "ant_velocity/vel_2", "tensegrity_incline/incline_0", "tensegrity_incline/incline_15",
        "tensegrity_incline/incline_30")}
    parts = {f"part/{p}" for p in PARTS}
    assert set(jobs) == metas | experts | parts, sorted(jobs)
    assert all(not jobs[n].deps and jobs[n].num_cpus == 1 for n in metas | experts)
    direction = {"expert/ant_direction/dir_p1", "expert/ant_direction/dir_m1"}
    inclines = {n for n in experts if "tensegrity" in n}
    for p in ("vanilla", "guided_ae"):
        assert set(jobs[f"part/{p}"].deps) == {"meta/ant/s0"} | direction
    assert set(jobs["part/guided_maml"].deps) == {"meta/ant/s0", "part/guided_ae"} | direction
    assert jobs["part/guided_maml"].optional == ("part/guided_ae",)
    assert set(jobs["part/many_tasks"].deps) == metas | experts
    assert set(jobs["part/incline_study"].deps) == inclines
    # the first part using a training counts it; later ones see it as used before them
    assert jobs["part/vanilla"].inputs["owns"] == [["ant", 0]]
    assert jobs["part/guided_ae"].inputs["owns"] == []
    assert set(jobs["part/incline_study"].inputs["prior"]) == inclines
    assert jobs["part/guided_ae"].inputs["vanilla_elsewhere"] is True
    check_graph(list(jobs.values()))
    # checkpoints replace the Ant meta-policy jobs; the keys do not depend on --out
    few = {j.name for j in build_jobs(cfg, ["vanilla", "incline_study"], ["a", "b"],
                                      work="w")}
    assert few == direction | inclines | {"part/vanilla", "part/incline_study"}
    assert job_keys(list(jobs.values())) == job_keys(build_jobs(cfg, cfg.parts, work="w"))


def test_meta_and_expert_jobs_are_what_the_parts_load(tmp_path):
    """A meta-policy job's run is loaded by the part (not retrained), with the job's source
    and steps; expert jobs fill the cache; a second run finds every job cached."""
    from aedist_ros.experiments.reproduce import Run, build_jobs
    from aedist_ros.experiments.study.graph import run_graph
    from aedist_ros.sim import Task

    cfg = load_reproduce_config("smoke")
    work = tmp_path / "work"
    jobs = [j for j in build_jobs(cfg, ["many_tasks", "incline_study"], work=work)
            if j.name in ("meta/tensegrity/s1",) or j.name.startswith("expert/tensegrity")]
    assert len(jobs) == 4
    res = run_graph(jobs, work, executor="direct", context={"work": str(work)})
    assert not res.failed and len(res.records) == 4
    meta = res.results["meta/tensegrity/s1"]
    assert meta["resumed_at"] is None and meta["env_steps"] > 0
    run = Run(cfg, tmp_path / "out", work, progress=False)
    run.job_metas[("tensegrity", 1)] = meta
    run.owned_metas = {("tensegrity", 1)}
    run.section = "many_tasks"
    mp = run.meta("tensegrity", 1)
    assert mp.source == "trained here (" + str(work / "runs" / "tensegrity_vanilla_s1") + ")"
    assert mp.env_steps == meta["env_steps"] == run.env_steps["many_tasks"]
    assert len(mp.history) == cfg.tensegrity.maml_config(cfg.seeds[1]).num_iterations
    for inc in cfg.incline_study.inclines:
        assert run.library("tensegrity_incline").is_cached(
            Task.make("tensegrity_incline", incline=inc, heading=0.0))
    run.close()
    again = run_graph(jobs, work, executor="direct", context={"work": str(work)})
    assert sorted(again.cached) == sorted(j.name for j in jobs)


def test_a_failing_part_is_retried_reported_and_the_rest_goes_on(tmp_path):
    """A part whose job raises twice is marked in report.json (exit 1); the other parts and
    the report are written."""
    bad = tmp_path / "not_a_checkpoint.safetensors"
    bad.write_bytes(b"not a checkpoint")
    out = tmp_path / "out"
    rc = main(["--preset", "smoke", "--out", str(out), "--quiet", "--executor", "direct",
               "--parts", "vanilla", "--checkpoint", str(bad)])
    assert rc == 1
    rep = json.loads((out / "report.json").read_text())
    assert rep["complete"] is True and rep["vanilla"]["attempts"] == 2
    assert "error" in rep["vanilla"] and rep["vanilla"]["skipped"] is True
    graph = json.loads((out / "jobs.json").read_text())
    assert list(graph["failed"]) == ["part/vanilla"] and graph["done"] == 2  # the 2 experts


def test_unreachable_cluster_is_one_clear_error(tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["--preset", "smoke", "--out", str(out), "--quiet", "--address", "127.0.0.1:9"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "cannot reach the Ray cluster" in err[0]
    assert not out.exists()
    assert main(["--preset", "smoke", "--out", str(out), "--executor", "direct",
                 "--address", "127.0.0.1:9"]) == 2
    assert "needs --executor ray" in capsys.readouterr().err


def test_resume_keeps_finished_parts_and_runs_the_rest(smoke, tmp_path):
    import shutil
    src, report, _ = smoke
    out = tmp_path / "out"
    shutil.copytree(src, out)
    prev = json.loads((out / "report.json").read_text())
    prev["guided_ae"] = {"skipped": True, "reason": "failed: RuntimeError()", "error": "x"}
    (out / "report.json").write_text(json.dumps(prev))
    proc = subprocess.run([sys.executable, "-m", "aedist_ros.experiments.reproduce",
                           "--preset", "smoke", "--out", str(out), "--resume", "--quiet",
                           "--executor", "direct"],
                          cwd=REPO, env=_env(), capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    new = json.loads((out / "report.json").read_text())
    kept = [p for p in PARTS if p != "guided_ae"]
    assert new["resumed_parts"] == kept and new["complete"] is True
    for p in kept:
        assert new[p] == report[p]
        assert new["budget"]["env_steps"][p] == report["budget"]["env_steps"][p]
    assert "error" not in new["guided_ae"] and not new["guided_ae"].get("skipped")
    assert new["budget"]["env_steps"]["guided_ae"] > 0
    assert sorted(b["path"] for b in new["bags"]) == sorted(b["path"] for b in report["bags"])
    assert new["experts"] == report["experts"]  # the kept parts' experts stay listed


def test_resume_refuses_another_configuration(smoke, tmp_path, capsys):
    import shutil
    src, _, _ = smoke
    out = tmp_path / "out"
    out.mkdir()
    shutil.copy(src / "report.json", out / "report.json")
    rc = main(["--preset", "smoke", "--out", str(out), "--resume", "--quiet",
               "--set", "transfer.steps=2"])
    assert rc == 2
    err = capsys.readouterr().err
    assert "cannot resume" in err and "different transfer" in err and "fresh --out" in err
    (out / "report.json").write_text("{not json")
    assert main(["--preset", "smoke", "--out", str(out), "--resume", "--quiet"]) == 2
    assert "not a readable report" in capsys.readouterr().err


def test_resume_refuses_a_rewritten_checkpoint(smoke, tmp_path):
    """A best.safetensors that a still-running training replaced is another meta-policy."""
    from aedist_ros.experiments.reproduce import previous_report
    from aedist_ros.experiments.reproduce.resume import file_digests
    _, report, _ = smoke
    ck = tmp_path / "best.safetensors"
    ck.write_bytes(b"meta-policy one")
    prev = dict(report, checkpoints=[str(ck)],
                checkpoint_digests={"checkpoints": file_digests([str(ck)]),
                                    "tensegrity_checkpoints": []})
    out = tmp_path / "out"
    out.mkdir()
    (out / "report.json").write_text(json.dumps(prev))
    config = load_reproduce_config("smoke")
    assert previous_report(out, config, [str(ck)])["checkpoints"] == [str(ck)]
    ck.write_bytes(b"meta-policy two")
    with pytest.raises(ReproduceConfigError, match=r"--checkpoint \(paths or file contents\)"):
        previous_report(out, config, [str(ck)])
    assert previous_report(tmp_path / "nothing", config) is None
