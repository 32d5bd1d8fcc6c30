"""README command 1 end to end: train a tensegrity meta-policy, run the incline graph with
recording, score the bag offline; live and offline scores agree."""
import json
import os

from graph_utils import run_exe


def test_main_job_runs_end_to_end(tmp_path):
    out = tmp_path / "mj"
    res = run_exe("main_job", "--out", str(out), timeout=1200)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    live = json.loads((out / "live_scores.json").read_text())
    offline = json.loads((out / "offline_scores" / "scores.json").read_text())
    assert live["status"] == "ok" and len(live["scores"]) == 4
    lv = {s["task"]: s["distance"] for s in live["scores"]}
    ov = {s["task"]: s["distance"] for s in offline["table"]["scores"]}
    assert lv == ov
    # the flat source scores itself (held-out episodes) lower than the steepest incline
    assert lv["incline_00"] < lv["incline_30"]
    assert offline["read"]["messages_skipped"] == 0
    assert (out / "offline_scores" / "matrix.png").exists()
    bags = [p for p in os.listdir(out) if p.startswith("bag_")]
    assert len(bags) == 1
    assert (out / bags[0] / "metadata.yaml").exists()
