"""The study's job graph without Ray: keys, cache, resumption, retries, failures, progress."""
import io
import json

import pytest

from aedist_ros.experiments.study import graph as g

TOY = "aedist_ros.experiments.study.toyjobs"


def _jobs(fail_times=0, tag="f"):
    return [g.Job("a/1", f"{TOY}:add", {"value": 1, "tag": "a1"}),
            g.Job("a/2", f"{TOY}:add", {"value": 2, "tag": "a2"}),
            g.Job("b/1", f"{TOY}:flaky", {"value": 10, "tag": tag, "fail_times": fail_times},
                  deps=("a/1", "a/2")),
            g.Job("c/1", f"{TOY}:add", {"value": 100, "tag": "c1"}, deps=("b/1",)),
            g.Job("report", f"{TOY}:add", {"value": 0, "tag": "r"}, deps=("a/1", "c/1"),
                  needs_all=False)]


def _calls(tmp_path, tag):
    p = tmp_path / "calls" / tag
    return len(p.read_text()) if p.exists() else 0


def test_keys_depend_on_inputs_and_upstream():
    k1 = g.job_keys(_jobs())
    k2 = g.job_keys(_jobs())
    assert k1 == k2 and len(set(k1.values())) == 5
    changed = _jobs()
    changed[0] = g.Job("a/1", f"{TOY}:add", {"value": 5, "tag": "a1"})
    k3 = g.job_keys(changed)
    assert k3["a/1"] != k1["a/1"] and k3["b/1"] != k1["b/1"] and k3["c/1"] != k1["c/1"]
    assert k3["a/2"] == k1["a/2"]


def test_bad_graphs_are_one_clear_error():
    with pytest.raises(g.GraphError, match="not in the graph"):
        g.check_graph([g.Job("x", f"{TOY}:add", {}, deps=("y",))])
    with pytest.raises(g.GraphError, match="cycle"):
        g.check_graph([g.Job("x", f"{TOY}:add", {}, deps=("y",)),
                       g.Job("y", f"{TOY}:add", {}, deps=("x",))])
    with pytest.raises(g.GraphError, match="unique"):
        g.check_graph([g.Job("x", f"{TOY}:add", {}), g.Job("x", f"{TOY}:add", {})])
    with pytest.raises(g.GraphError, match="executor"):
        g.run_graph([], "w", executor="spark")


def test_direct_run_caches_and_resumes(tmp_path):
    res = g.run_graph(_jobs(), tmp_path)
    assert res.results["c/1"]["value"] == 113
    assert res.results["report"]["value"] == 114
    assert not res.failed and not res.skipped and not res.cached
    keys = g.job_keys(_jobs())
    rec = json.loads(g.record_path(tmp_path, keys["b/1"]).read_text())
    assert rec["inputs"]["value"] == 10 and rec["result"]["value"] == 13
    again = g.run_graph(_jobs(), tmp_path)
    assert sorted(again.cached) == sorted(j.name for j in _jobs())
    assert again.results == res.results
    assert _calls(tmp_path, "a1") == 1 and _calls(tmp_path, "c1") == 1
    # an interrupted run: one record lost (or truncated) -> only that job runs again
    g.record_path(tmp_path, keys["c/1"]).write_text("{trunc")
    third = g.run_graph(_jobs(), tmp_path)
    assert "c/1" not in third.cached and _calls(tmp_path, "c1") == 2
    assert third.results["c/1"] == res.results["c/1"]


def test_failure_retried_once_then_reported(tmp_path):
    ok = g.run_graph(_jobs(fail_times=1, tag="once"), tmp_path / "w1")
    assert not ok.failed and ok.records["b/1"]["attempts"] == 2
    bad = g.run_graph(_jobs(fail_times=5, tag="always"), tmp_path / "w2")
    assert _calls(tmp_path / "w2", "always") == 2
    f = bad.failed["b/1"]
    assert f["attempts"] == 2 and "planned failure 2 of 5" in f["error"]
    assert f["inputs"]["value"] == 10
    assert "b/1" in bad.skipped["c/1"]
    # the report job still runs, with what finished
    assert bad.results["report"]["deps"] == ["a/1"]
    assert bad.results["a/2"]["value"] == 2
    s = bad.summary()
    assert s["failed"]["b/1"]["error"] == f["error"] and "c/1" in s["skipped"]
    # nothing of the failed job is cached: a later run tries it again
    g.run_graph(_jobs(fail_times=5, tag="always"), tmp_path / "w2")
    assert _calls(tmp_path / "w2", "always") == 4


def test_progress_line_and_estimate():
    jobs = _jobs()
    buf = io.StringIO()
    p = g.Progress(jobs, 2, buf, min_interval=0.0)
    assert p.estimate() is None
    p.start("a/1")
    p.finish("a/1", 4.0)
    p.finish("a/2", None, cached=True)
    # left: b/1, c/1, report; kind 'a' unknown for them -> overall mean 4 s each, 2 CPUs
    assert p.estimate() == pytest.approx(3 * 4.0 / 2)
    line = p.line()
    assert "2/5 done (1 cached)" in line and "0 running" in line and "3 waiting" in line
    assert buf.getvalue().count("\n") >= 3


def test_unreachable_address_is_one_clear_error():
    import socket
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()                      # nothing listens there now
    with pytest.raises(g.GraphError, match="cannot reach the Ray cluster"):
        g._check_address(f"127.0.0.1:{port}", timeout=2)
    with pytest.raises(g.GraphError, match="host:port"):
        g._check_address("nonsense")


def test_list_schedule_is_the_ideal_makespan():
    jobs = _jobs()
    secs = {"a/1": 2.0, "a/2": 3.0, "b/1": 1.0, "c/1": 4.0, "report": 1.0}
    # a/1 and a/2 in parallel (3 s), then b/1, c/1, report in a chain
    assert g.list_schedule(jobs, secs, 2) == pytest.approx(3 + 1 + 4 + 1)
    assert g.list_schedule(jobs, secs, 1) == pytest.approx(11.0)
    assert g.list_schedule(jobs, {}, 2) == 0.0


def test_rerun_keeps_the_timing_of_the_run_that_did_the_work(tmp_path):
    from aedist_ros.experiments.study import cli
    jobs = [g.Job("train/1", f"{TOY}:add", {"value": 1}),
            g.Job("x/1", f"{TOY}:add", {"value": 2}, deps=("train/1",))]
    first = {"executor": "ray", "num_cpus": 2, "cached": 1, "wall_s": 10.0, "failed": {}}
    (tmp_path / "arm_a.json").write_text(json.dumps(
        {"format": cli.RESULT_FORMAT, "size": "full", "graph": first, "load": "1 1 1"}))
    runs = cli._earlier_runs(tmp_path, "full", jobs)
    assert runs[0]["computed"] == ["x/1"] and runs[0]["load"] == "1 1 1"
    cli._add_ideal(runs[0], jobs, {"x/1": {"seconds": 8.0}, "train/1": {"seconds": 99.0}})
    assert runs[0]["ideal_wall_s"] == 8.0
    assert runs[0]["scheduler_cost_fraction"] == pytest.approx(0.2)
    assert cli._earlier_runs(tmp_path, "smoke", jobs) == []


def test_report_now_uses_the_cache_and_lists_the_rest(tmp_path):
    from aedist_ros.experiments.study import cli
    full = _jobs()
    g.run_graph(full[:2], tmp_path)                      # only a/1 and a/2 are done
    kept, left = cli.cached_only(full, tmp_path)
    assert [j.name for j in kept] == ["a/1", "a/2", "report"]
    assert left == ["b/1", "c/1"]
    rep = kept[-1]
    assert rep.deps == ("a/1",) and rep.inputs["not_run"] == ["c/1"]
    assert g.job_keys(kept)["report"] != g.job_keys(full)["report"]
    res = g.run_graph(kept, tmp_path)
    assert res.results["report"]["deps"] == ["a/1"] and sorted(res.cached) == ["a/1", "a/2"]


def test_cpu_seconds_count_the_jobs_child_processes(tmp_path):
    # a job whose work runs in a child process (as the sampler's workers do) is counted whole
    jobs = [g.Job("child", f"{TOY}:child_cpu", {"cpu_s": 0.4})]
    res = g.run_graph(jobs, tmp_path)
    rec = res.records["child"]
    assert rec["cpu_seconds"] >= 0.4
    assert res.summary()["job_cpu_seconds"] >= 0.4
