"""scripts/report_checks.py: the REPORT's cited numbers and both readings of the seed tables."""
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
REPORT = os.path.join(ROOT, "results", "reproduce_report", "report.json")


def test_report_checks_regenerates_the_committed_json(tmp_path):
    out = tmp_path / "checks.json"
    res = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "report_checks.py"),
                          "--report", REPORT, "--out", str(out)], capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    doc = json.loads(out.read_text())
    with open(os.path.join(ROOT, "results", "reproduce_report", "report_checks.json")) as f:
        assert doc == json.load(f)
    with open(REPORT) as f:
        rep = json.load(f)
    # the printed reading is the one reproduce itself checks
    for part in ("vanilla", "guided_ae"):
        ours = doc["seed_readings"]["as_printed"][part]["checks"]
        assert ours == rep[part]["seed_comparison"]["checks"]
    # Table 1's row differences are Table 4's deltas, Table 3's are Table 2's
    t = doc["seed_tables"]
    assert t["table1"]["matches_table4"]["total_reward"]
    assert t["table3"]["matches_table2"]["total_reward"]
    assert not t["table1"]["matches_table2"]["total_reward"]


def test_report_checks_bad_report_is_one_line(tmp_path):
    bad = tmp_path / "r.json"
    bad.write_text("{not json")
    res = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "report_checks.py"),
                          "--report", str(bad), "--out", str(tmp_path / "o.json")],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "o.json").exists()
