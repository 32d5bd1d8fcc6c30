"""The study's generated block of results/REPORT.md: current, rewritten in place, bad input."""
import copy
import json
import os
import shutil
import subprocess
import sys

from aedist_ros.experiments.study import report as rep

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_committed_report_block_matches_the_arms_json(monkeypatch, capsys):
    """Every number of the REPORT's study block is the committed arms' JSON's (not stale)."""
    monkeypatch.chdir(ROOT)
    assert rep.main(["--check"]) == 0, capsys.readouterr().err


def _workspace(tmp_path):
    """A copy of the report and the committed arms' JSON under ``tmp_path/results``."""
    res = tmp_path / "results"
    for arm in rep.ARMS:
        src = os.path.join(ROOT, rep.DEFAULT_JSON[arm])
        if os.path.exists(src):
            dst = tmp_path / rep.DEFAULT_JSON[arm]
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(src, dst)
    shutil.copy(os.path.join(ROOT, rep.DEFAULT_REPORT), res / "REPORT.md")
    return res


def test_stale_block_is_detected_and_rewritten_alone(tmp_path, monkeypatch, capsys):
    res = _workspace(tmp_path)
    monkeypatch.chdir(tmp_path)
    arm_a = tmp_path / rep.DEFAULT_JSON["a"]
    doc = json.loads(arm_a.read_text())
    doc["stats"]["variants"]["oracle"]["per_kind"]["ae"]["rho"] = -0.123456
    arm_a.write_text(json.dumps(doc))
    before = (res / "REPORT.md").read_text()
    assert rep.main(["--check"]) == 1
    assert (res / "REPORT.md").read_text() == before          # --check writes nothing
    assert rep.main([]) == 0
    after = (res / "REPORT.md").read_text()
    assert "-0.123 [" in after
    head, tail = before.split(rep.BEGIN)[0], before.split(rep.END)[1]
    assert after.startswith(head) and after.endswith(tail)    # the prose is untouched
    assert rep.main(["--check"]) == 0
    capsys.readouterr()


def test_gate_failure_makes_later_arms_ae_not_interpretable():
    with open(os.path.join(ROOT, rep.DEFAULT_JSON["a"])) as f:
        a = json.load(f)
    c = copy.deepcopy(a)
    c["format"] = "aedist_ros.study.arm_c/1"
    a["stats"]["gate"] = {"ae_verdict": "wrong sign", "passes": False}
    text = rep.render({"a": a, "b": None, "c": c}, rep.DEFAULT_JSON)
    verdict = text.split("The study's verdict")[1]
    assert "Arm C: ae **not interpretable; computed:" in verdict
    assert "Arm B: not run" in verdict
    a["stats"]["gate"] = {"ae_verdict": "predicts", "passes": True}
    text = rep.render({"a": a, "b": None, "c": c}, rep.DEFAULT_JSON)
    assert "not interpretable" not in text
    ae = c["stats"]["variants"]["oracle"]["decision"]["ae"]["verdict"]
    assert f"Arm C: ae **{ae}**" in text


def _cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "aedist_ros.experiments.study.report", *args],
                          capture_output=True, text=True, cwd=cwd, timeout=120)


def test_bad_input_is_one_line_and_changes_nothing(tmp_path):
    res = _workspace(tmp_path)
    report = res / "REPORT.md"
    before = report.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps({"format": "aedist_ros.study.arm_c/1"}))
    for args, needle in ((["--arm-a", str(bad)], "not readable JSON"),
                         (["--arm-c", rep.DEFAULT_JSON["a"]], "expected 'aedist_ros.study."
                                                              "arm_c/1'"),
                         (["--arm-c", str(wrong)], "no stats.variants.oracle.decision"),
                         (["--report", str(tmp_path / "none.md")], "cannot read the report")):
        r = _cli(*args, cwd=tmp_path)
        assert r.returncode == 2, (args, r.stderr)
        assert needle in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
        assert report.read_text() == before
    plain = tmp_path / "plain.md"
    plain.write_text("# a report without the block\n")
    r = _cli("--report", str(plain), cwd=tmp_path)
    assert r.returncode == 2 and "expected exactly one" in r.stderr
    assert plain.read_text() == "# a report without the block\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".plain")]


def test_significant_verdict_with_an_interval_spanning_zero_is_flagged():
    with open(os.path.join(ROOT, rep.DEFAULT_JSON["a"])) as f:
        a = json.load(f)
    entry = a["stats"]["variants"]["oracle"]
    assert rep._interval_caveat(entry) == []           # arm A's intervals exclude 0
    entry["per_kind"]["vae"]["ci95"] = [-0.5, 0.01]
    line = " ".join(rep._interval_caveat(entry))
    assert "interval of VAEDist spans 0" in line and "no evidence either way" in line
