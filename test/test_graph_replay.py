"""Replay of large bags over real DDS: nothing is lost between replay_bag and aedist_node at
``--fast`` (reliable keep_all subscription, replay paced by acknowledgements), and the live
scores equal score_bag's exactly."""
import json

import numpy as np

from graph_utils import ros_graph, run_exe, spawn, wait_for

TASKS = ("src", "near", "far")
SLOPE = {"src": 0.1, "near": 0.15, "far": 1.0}


def write_bag(path, per_task, steps=100, seed=0, task_list=True):
    """A bag of ``per_task`` transitions for each of :data:`TASKS` (episodes of ``steps``),
    interleaved as a sim publishes them, 1 ms apart, with the sim's task list first."""
    from rclpy.serialization import serialize_message
    from aedist_ros.bag import BagWriter
    from aedist_ros.bag.qos import QosProfile
    from aedist_ros.ros import codec, topics as T

    rng = np.random.default_rng(seed)
    state = {t: rng.normal(size=3) for t in TASKS}
    with BagWriter(str(path)) as w:
        w.add_topic(T.TRANSITION, T.F64_ARRAY, [QosProfile(reliability="reliable")])
        t_ns = 1_000_000_000
        if task_list:
            w.add_topic(T.SIM_TASKS, T.F64_ARRAY,
                        [QosProfile(reliability="reliable", durability="transient_local")])
            msg = codec.to_msg(*codec.encode_task_list(codec.TaskList(list(TASKS),
                                                                      [(3, 2)] * 3)))
            w.write(T.SIM_TASKS, serialize_message(msg), t_ns)
        for i in range(per_task):
            ep, k = divmod(i, steps)
            for task in TASKS:
                s = state[task]
                a = rng.normal(size=2)
                s2 = 0.9 * s + SLOPE[task] * np.concatenate([a, a])[:3] \
                    + 0.01 * rng.normal(size=3)
                tr = codec.Transition(task, ep, k, 0.05 * k, 0.0, k == steps - 1, s, a, s2,
                                      "meta")
                t_ns += 1_000_000
                w.write(T.TRANSITION, serialize_message(codec.to_msg(
                    *codec.encode_transition(tr))), t_ns)
                state[task] = rng.normal(size=3) if k == steps - 1 else s2
    return path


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

    per_task = 7000
    total = per_task * len(TASKS)
    bag = write_bag(tmp_path / "big", per_task)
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
