"""Replay of large bags over real DDS: nothing is lost between replay_bag and aedist_node at
``--fast`` (reliable keep_all subscription, replay paced by acknowledgements), and the live
scores equal score_bag's exactly."""
import json

from graph_utils import TRANSITION_TASKS as TASKS, ros_graph, run_exe, spawn, wait_for
from graph_utils import write_transition_bag


def params_file(path, **extra):
    import yaml
    body = {"metric": "ae", "source": "src", "min_source_samples": 200,
            "min_target_samples": 32, "max_samples_per_task": 100000, "seed": 0,
            "metric_config": json.dumps({"epochs": 2, "hidden": [16], "latent": 3,
                                         "patience": 0})}
    body.update(extra)
    path.write_text(yaml.safe_dump({"aedist_node": {"ros__parameters": body}}))
    return path


def score_now(timeout=300):
    from std_srvs.srv import Trigger
    from aedist_ros.ros import topics as T

    with ros_graph() as g:
        cli = g.node("asker").create_client(Trigger, T.SRV_SCORE_NOW)
        assert cli.wait_for_service(timeout_sec=30)
        fut = cli.call_async(Trigger.Request())
        wait_for(fut.done, timeout, what="score_now reply")
        return fut.result().success, json.loads(fut.result().message)


def test_fast_replay_of_21000_transitions_loses_nothing_and_scores_like_score_bag(tmp_path):
    from aedist_ros.ros import topics as T

    total = 21000
    bag = write_transition_bag(tmp_path / "big", total)
    params = params_file(tmp_path / "p.yaml")
    res = run_exe("score_bag", str(bag), "--params", str(params), "--out",
                  str(tmp_path / "offline"), "--no-matrix", timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    offline = json.loads((tmp_path / "offline" / "scores.json").read_text())
    assert offline["read"]["intake"]["received"] == total
    assert offline["read"]["task_list"] == list(TASKS)

    ae = spawn("aedist_node", "--ros-args", "--params-file", str(params),
               "-p", "score_on_timer:=false", "-p", f"expect_received:={total}",
               "-p", "score_now_timeout_s:=300.0", log_dir=str(tmp_path))
    try:
        rep = spawn("replay_bag", str(bag), "--fast", "--wait-subscribers", "1",
                    log_dir=str(tmp_path), name="replay")
        assert rep.wait(300) == 0, rep.output()
        assert f"{T.TRANSITION}: {total}" in rep.stderr()
        ok, reply = score_now()
    finally:
        ae.stop()
    assert ok, reply
    assert (reply["received"], reply["dropped"], reply["unannounced"],
            reply["sequence_gaps"]) == (total, 0, 0, 0), reply
    live = {s["task"]: (s["distance"], s["n_samples"]) for s in reply["scores"]}
    off = {s["task"]: (s["distance"], s["n_samples"]) for s in offline["table"]["scores"]}
    assert live == off
    assert all(d is not None for d, _ in live.values())


def test_score_now_times_out_with_the_counts_so_far(tmp_path):
    params = params_file(tmp_path / "p.yaml")
    ae = spawn("aedist_node", "--ros-args", "--params-file", str(params),
               "-p", "score_on_timer:=false", "-p", "expect_received:=10",
               "-p", "score_now_timeout_s:=0.5", log_dir=str(tmp_path))
    try:
        ok, reply = score_now(timeout=60)
    finally:
        ae.stop()
    assert not ok
    assert reply["status"] == "timeout" and reply["received"] == 0
    assert "received 0 of the 10 transitions" in reply["message"]
