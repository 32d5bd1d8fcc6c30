"""The node graph end to end over real DDS: every node its own process via its console
script; scores come out; the bag holds every message; replayed scores equal score_bag's.

Point-goal tasks keep the physics cost negligible; the graph, codec, recorder and scorer are
the same ones the tensegrity and Ant graphs use.
"""
import json
import os

import numpy as np
import pytest
import yaml

from graph_utils import ros_graph, run_exe, spawn, wait_for

POINT_TASKS = {"near_a": "point_goal:goal=(0.3,-0.2)", "near_b": "point_goal:goal=(0.3,-0.15)",
               "far": "point_goal:goal=(-0.45,0.45)"}


def _checkpoint(path):
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.policy import GaussianMLPPolicy
    import torch
    torch.manual_seed(0)
    save_checkpoint(path, GaussianMLPPolicy(2, 2, hidden=(16, 16), init_std=0.5),
                    config={"family": "point_goal", "gamma": 0.99, "gae_lambda": 1.0})
    return path


def _params(path, **aedist):
    doc = {
        "sim_node": {"ros__parameters": {
            "task_ids": list(POINT_TASKS), "task_specs": list(POINT_TASKS.values()),
            "mode": "lockstep", "horizon": 40, "max_episodes": 6, "seed": 3,
            "env_kwargs": json.dumps({"goal_tolerance": 0.0}), "min_subscribers": 2,
            "min_action_publishers": 1, "start_delay_s": 1.5}},
        "policy_node": {"ros__parameters": {"adapt_after_episodes": 3, "seed": 1}},
        "aedist_node": {"ros__parameters": dict({
            "metric": "ae", "source": "near_a", "min_source_samples": 60,
            "min_target_samples": 32, "score_period_s": 1.0, "seed": 0,
            "metric_config": json.dumps({"epochs": 15, "hidden": [32], "latent": 4})},
            **aedist)},
        "recorder_node": {"ros__parameters": {"discovery_period_s": 0.1}},
    }
    with open(path, "w") as f:
        yaml.safe_dump(doc, f)
    return path


def _scores_from(msg):
    out = {}
    for st in msg.status:
        kv = {v.key: v.value for v in st.values}
        out[st.name] = (float(kv["distance"]) if kv["distance"] else None, int(kv["n_samples"]),
                        kv["status"], int(kv["received"]))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """Run sim, policy, aedist and recorder as four processes until the sim finishes."""
    from diagnostic_msgs.msg import DiagnosticArray
    from aedist_ros.nodes.common import qos
    from aedist_ros.ros import topics as T

    d = tmp_path_factory.mktemp("graph")
    params = _params(str(d / "graph.yaml"))
    ckpt = _checkpoint(str(d / "policy.safetensors"))
    bag = str(d / "run_bag")
    status, scores = {}, {}
    with ros_graph() as g:
        n = g.node("observer")
        n.create_subscription(DiagnosticArray, T.SIM_STATUS,
                              lambda m: status.update(m=m), qos("reliable_latched"))
        n.create_subscription(DiagnosticArray, T.SCORES, lambda m: scores.update(m=m),
                              qos("reliable_latched"))
        procs = [spawn("recorder_node", "--ros-args", "--params-file", params,
                       "-p", f"output:={bag}", log_dir=str(d), name="recorder"),
                 spawn("aedist_node", "--ros-args", "--params-file", params, log_dir=str(d)),
                 spawn("policy_node", "--ros-args", "--params-file", params,
                       "-p", f"checkpoint:={ckpt}", log_dir=str(d))]
        try:
            # the sim starts last, once the recorder records the policy's action topic (the
            # sim itself waits for its own topics' subscribers: min_subscribers)
            wait_for(lambda: "recording /aedist/action" in procs[0].stderr(), 60,
                     what="recorder subscribed to the policy's actions")
            procs.append(spawn("sim_node", "--ros-args", "--params-file", params,
                               log_dir=str(d)))

            def finished():
                m = status.get("m")
                return m is not None and m.status[0].message == "finished"
            wait_for(finished, 90, what="sim_node to finish every episode: "
                     + " ".join(p.output() for p in procs[-1:]))
            sim = {v.key: v.value for v in status["m"].status[0].values}
            total = int(sim["steps"])

            def scored_everything():
                m = scores.get("m")
                return m is not None and len(m.status) == len(POINT_TASKS) and all(
                    v[3] == total and v[2] == "ok" for v in _scores_from(m).values())
            wait_for(scored_everything, 30, what="aedist_node scores over every transition")
        finally:
            codes = [p.stop(timeout=15) for p in procs]
    return {"bag": bag, "params": params, "steps": total, "sim": sim, "codes": codes,
            "scores": _scores_from(scores["m"]), "dir": d, "ckpt": ckpt}


def test_graph_publishes_scores_for_every_task(recorded):
    sc = recorded["scores"]
    assert set(sc) == set(POINT_TASKS)
    assert all(v[2] == "ok" for v in sc.values()), sc
    # point-goal dynamics do not depend on the goal, so no ordering is asserted here (the
    # metric's sanity ordering is tested on the tensegrity and Ant in the metric tests)
    assert all(np.isfinite(v[0]) and v[0] > 0 for v in sc.values()), sc
    assert recorded["sim"]["lockstep_timeouts"] == "0"
    assert recorded["sim"]["dropped_actions"] == "0"


def test_every_node_exits_cleanly_on_sigint(recorded):
    assert recorded["codes"] == [0, 0, 0, 0], recorded["codes"]


def test_bag_holds_every_message_readable_by_independent_readers(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    from aedist_ros.ros import codec, topics as T

    steps = recorded["steps"]
    assert steps == len(POINT_TASKS) * 6 * 40
    tr = T.full_name(T.TRANSITION)
    with AnyReader([Path(recorded["bag"])]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        n_tr = 0
        for conn, _, raw in reader.messages([c for c in reader.connections
                                             if c.topic == tr]):
            msg = reader.deserialize(raw, conn.msgtype)
            assert msg.layout.dim[0].label.startswith("aedist/transition/1;")
            n_tr += 1
    assert counts[tr] == steps == n_tr
    # one observation per step plus every episode's final state
    assert counts[T.full_name(T.OBSERVATION)] == steps + len(POINT_TASKS) * 6
    assert counts[T.full_name(T.ACTION)] == steps
    assert counts[T.full_name(T.REWARD)] == steps
    assert counts[T.full_name(T.EPISODE_RETURN)] == len(POINT_TASKS) * 6
    mcap_file = os.path.join(recorded["bag"], os.path.basename(recorded["bag"]) + "_0.mcap")
    with open(mcap_file, "rb") as f:
        decoded = [codec.decode_transition(m) for _, _, _, m in make_reader(
            f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(topics=[tr])]
    assert len(decoded) == steps
    per_task = {t: sorted((x.episode, x.step) for x in decoded if x.task == t)
                for t in POINT_TASKS}
    for t, keys in per_task.items():
        assert keys == [(e, s) for e in range(6) for s in range(40)], t
    tags = {x.policy for x in decoded}
    assert tags == {"meta", "adapted"}


def test_score_bag_then_replay_gives_identical_scores(recorded, tmp_path):
    from aedist_ros.ros import topics as T
    from std_srvs.srv import Trigger

    out = tmp_path / "offline"
    res = run_exe("score_bag", recorded["bag"], "--params", recorded["params"], "--out",
                  str(out), timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    offline = json.loads((out / "scores.json").read_text())
    off = {s["task"]: s["distance"] for s in offline["table"]["scores"]}
    assert set(off) == set(POINT_TASKS) and all(v is not None for v in off.values())
    assert (out / "matrix.png").stat().st_size > 1000
    m = np.array(offline["matrix"]["values"])
    assert m.shape == (3, 3)

    # aedist_node is asked for what is checked: score_now waits until every recorded
    # transition arrived and scores exactly that snapshot
    steps = recorded["steps"]
    ae = spawn("aedist_node", "--ros-args", "--params-file", recorded["params"],
               "-p", "score_on_timer:=false", "-p", f"expect_received:={steps}",
               "-p", "score_now_timeout_s:=120.0", log_dir=str(tmp_path))
    try:
        rep = spawn("replay_bag", recorded["bag"], "--fast", "--topics",
                    T.full_name(T.SIM_TASKS), T.full_name(T.TRANSITION),
                    "--wait-subscribers", "1", log_dir=str(tmp_path))
        assert rep.wait(90) == 0, rep.output()
        with ros_graph() as g:
            cli = g.node("asker").create_client(Trigger, T.SRV_SCORE_NOW)
            assert cli.wait_for_service(timeout_sec=20)
            fut = cli.call_async(Trigger.Request())
            wait_for(fut.done, 180, what="score_now reply")
            reply = json.loads(fut.result().message)
    finally:
        ae.stop()
    assert (reply["received"], reply["dropped"], reply["unannounced"],
            reply["sequence_gaps"]) == (steps, 0, 0, 0), reply
    assert reply["status"] == "ok", reply
    assert offline["read"]["task_list"] == list(POINT_TASKS)
    live = {s["task"]: (s["distance"], s["n_samples"]) for s in reply["scores"]}
    assert live == {s["task"]: (s["distance"], s["n_samples"])
                    for s in offline["table"]["scores"]}


def test_invalid_params_exit_nonzero_before_publishing(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"sim_node": {"ros__parameters": {
        "task_ids": ["steep"], "task_specs": ["point_goal:goal=(9,9)"]}}}))
    res = run_exe("sim_node", "--ros-args", "--params-file", str(bad), timeout=60)
    assert res.returncode == 2
    assert "invalid configuration" in res.stderr + res.stdout
    res = run_exe("policy_node", "--ros-args", "-p", "checkpoint:=/nonexistent.safetensors",
                  timeout=60)
    assert res.returncode == 2 and "file not found" in (res.stderr + res.stdout)
    res = run_exe("aedist_node", "--ros-args", "-p", "metric:=pca", timeout=60)
    assert res.returncode == 2 and "one of ae, vae, recurrent, rbm" in (res.stderr + res.stdout)
    res = run_exe("sim_node", "--ros-args", "-p", "horizon:=ten", timeout=60)
    assert res.returncode != 0
