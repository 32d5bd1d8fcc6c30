"""ROS 2 conventions over real DDS: namespaced graphs side by side on one domain, sim time,
the use_sim_time conflict warning, /diagnostics, and one-line errors for invalid namespaces.

Two graphs (``bringup --namespace /g1`` and ``/g2``, different task ids) run at the same time
on this run's ROS_DOMAIN_ID; each bag must hold only its own graph's topics and messages, and
each graph's live scores must equal ``score_bag``'s on its own bag.
"""
import json

import numpy as np
import pytest
import yaml
from rclpy.parameter import Parameter

from graph_utils import ros_graph, run_exe, spawn, wait_for

GRAPHS = {
    "/g1": {"g1_near": "point_goal:goal=(0.3,-0.2)", "g1_far": "point_goal:goal=(-0.45,0.45)"},
    "/g2": {"g2_near": "point_goal:goal=(0.3,-0.15)", "g2_far": "point_goal:goal=(-0.4,0.4)"},
}
HORIZON, EPISODES = 30, 4


def _checkpoint(path):
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.policy import GaussianMLPPolicy
    import torch
    torch.manual_seed(0)
    save_checkpoint(path, GaussianMLPPolicy(2, 2, hidden=(16, 16), init_std=0.5),
                    config={"family": "point_goal", "gamma": 0.99, "gae_lambda": 1.0})
    return path


def _sections(tasks, seed):
    return {
        "sim_node": {"ros__parameters": {
            "task_ids": list(tasks), "task_specs": list(tasks.values()), "mode": "lockstep",
            "horizon": HORIZON, "max_episodes": EPISODES, "seed": seed}},
        "policy_node": {"ros__parameters": {"adapt_after_episodes": 2, "seed": seed}},
        "aedist_node": {"ros__parameters": {
            "metric": "ae", "source": list(tasks)[0], "min_source_samples": 30,
            "min_target_samples": 16, "score_period_s": 1.0, "seed": 0,
            "metric_config": json.dumps({"epochs": 5, "hidden": [16], "latent": 2})}},
        "recorder_node": {"ros__parameters": {"discovery_period_s": 0.1}},
    }


def _params(d, name, tasks, seed):
    """The graph's params file (``/**/node`` sections: they match under any namespace) and
    the same settings with bare node sections, as score_bag --params reads them."""
    sections = _sections(tasks, seed)
    live, offline = d / f"{name}.yaml", d / f"{name}_offline.yaml"
    live.write_text(yaml.safe_dump({f"/**/{k}": v for k, v in sections.items()}))
    offline.write_text(yaml.safe_dump(sections))
    return str(live), str(offline)


def _bag_topics(bag):
    from aedist_ros.bag import bag_info
    return {t["name"]: t["message_count"] for t in bag_info(bag)["topics"]}


def _bag_messages(bag, topic):
    from aedist_ros.bag import open_bag
    return [m for m in open_bag(bag).decoded_messages([topic])]


def test_two_namespaced_graphs_share_a_domain_without_mixing(tmp_path):
    from aedist_ros.ros import codec, topics as T

    ckpt = _checkpoint(str(tmp_path / "policy.safetensors"))
    runs = {}
    for i, (ns, tasks) in enumerate(GRAPHS.items()):
        name = ns.strip("/")
        live, offline = _params(tmp_path, name, tasks, seed=i + 1)
        runs[ns] = {"live": live, "offline": offline, "bag": str(tmp_path / f"{name}_bag"),
                    "json": str(tmp_path / f"{name}_scores.json")}
    procs = {ns: spawn("bringup", "--params", r["live"], "--checkpoint", ckpt, "--bag", r["bag"],
                       "--until-finished", "--timeout", "240", "--scores-json", r["json"],
                       "--namespace", ns, log_dir=str(tmp_path), name=f"bringup{ns[1:]}")
             for ns, r in runs.items()}
    try:
        codes = {ns: p.wait(300) for ns, p in procs.items()}
    finally:
        for p in procs.values():
            p.stop()
    for ns, p in procs.items():
        assert codes[ns] == 0, p.output()
    steps = len(GRAPHS["/g1"]) * EPISODES * HORIZON
    for ns, r in runs.items():
        tasks = set(GRAPHS[ns])
        topics = _bag_topics(r["bag"])
        # every recorded topic is this graph's, and it holds the whole run
        assert topics and all(t.startswith(ns + "/") for t in topics), topics
        tr_topic = T.full_name(T.TRANSITION, ns)
        assert topics[tr_topic] == steps
        assert topics[T.full_name(T.ACTION, ns)] == steps
        for topic in (T.TRANSITION, T.OBSERVATION, T.ACTION):
            for m in _bag_messages(r["bag"], T.full_name(topic, ns)):
                label = m.message.layout.dim[0].label
                assert codec.parse_label(label)[1]["task"] in tasks, (ns, label)
        # the graph's live scores are its own bag's offline scores
        out = tmp_path / f"{ns[1:]}_offline"
        res = run_exe("score_bag", r["bag"], "--params", r["offline"], "--out", str(out),
                      "--no-matrix", timeout=120)
        assert res.returncode == 0, res.stdout + res.stderr
        offline = json.loads((out / "scores.json").read_text())
        assert offline["read"]["topic"] == tr_topic
        live = json.loads(open(r["json"]).read())
        lv = {s["task"]: s["distance"] for s in live["scores"]}
        ov = {s["task"]: s["distance"] for s in offline["table"]["scores"]}
        assert set(lv) == tasks and all(v is not None for v in lv.values()), lv
        assert lv == ov


def test_graph_runs_on_sim_time(tmp_path):
    """use_sim_time:=true on every node (bringup --use-sim-time): the sim steps on the steady
    clock and publishes /clock, the recorder discovers on the steady clock, aedist_node's
    score timer and every header stamp follow /clock."""
    from aedist_ros.ros import topics as T

    tasks = GRAPHS["/g1"]
    live, _ = _params(tmp_path, "st", tasks, seed=1)
    ckpt = _checkpoint(str(tmp_path / "policy.safetensors"))
    bag = str(tmp_path / "st_bag")
    res = run_exe("bringup", "--params", live, "--checkpoint", ckpt, "--bag", bag,
                  "--until-finished", "--timeout", "240", "--namespace", "/st",
                  "--use-sim-time", timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    steps = len(tasks) * EPISODES * HORIZON
    assert f"sim: {steps} steps" in res.stdout and "0 lockstep timeouts" in res.stdout
    assert "use_sim_time conflict" not in res.stderr
    sim_end = EPISODES * HORIZON * 0.05          # the point env's control step
    status = _bag_messages(bag, T.full_name(T.SIM_STATUS, "/st"))
    scores = _bag_messages(bag, T.full_name(T.SCORES, "/st"))
    assert status and scores
    for m in status + scores:
        stamp = m.message.header.stamp.sec + m.message.header.stamp.nanosec * 1e-9
        assert 0.0 <= stamp <= sim_end + 1e-6, stamp     # sim time, not wall time
    # the score timer ran on sim time: rounds came out while the sim was stepping
    assert max(m.message.header.stamp.sec + m.message.header.stamp.nanosec * 1e-9
               for m in scores) > 0


def test_use_sim_time_conflict_is_warned_about(tmp_path):
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.common import qos
    from aedist_ros.ros import topics as T

    sim = spawn("sim_node", "--ros-args", "-r", "__ns:=/cf", "-p", "use_sim_time:=true",
                "-p", "task_ids:=[a]", "-p", "task_specs:=['point_goal:goal=(0.3,-0.2)']",
                log_dir=str(tmp_path))
    try:
        with ros_graph() as g:
            wall = g.node("wall_clock_listener", namespace="/cf")   # use_sim_time false
            wall.create_subscription(Float64MultiArray, T.TRANSITION, lambda m: None,
                                     qos("reliable_deep"))
            wait_for(lambda: "use_sim_time conflict" in sim.stderr(), 60,
                     what="the conflict warning: " + sim.output())
    finally:
        assert sim.stop() == 0, sim.output()
    line = [x for x in sim.stderr().splitlines() if "use_sim_time conflict" in x]
    assert len(line) == 1 and "/cf/wall_clock_listener has use_sim_time=False" in line[0]


def test_diagnostics_one_status_per_node_and_task():
    from diagnostic_msgs.msg import DiagnosticArray
    from aedist_ros.nodes.aedist_node import AEDistNode
    from aedist_ros.nodes.common import qos
    from aedist_ros.nodes.sim_node import SimNode
    from aedist_ros.ros import codec, topics as T

    with ros_graph() as g:
        got = {}

        def on_diag(msg):
            for st in msg.status:
                got[st.name] = st
        g.node("monitor").create_subscription(DiagnosticArray, T.DIAGNOSTICS, on_diag,
                                              qos("reliable_deep"))
        g.add(SimNode(context=g.context, namespace="/dg", parameter_overrides=[
            Parameter("task_ids", value=["a", "b"]),
            Parameter("task_specs", value=["point_goal:goal=(0.3,-0.2)",
                                           "point_goal:goal=(-0.3,0.2)"])]))
        ae = g.add(AEDistNode(context=g.context, namespace="/dg", parameter_overrides=[
            Parameter("source", value="a"), Parameter("min_source_samples", value=20),
            Parameter("min_target_samples", value=10), Parameter("score_on_timer", value=False),
            Parameter("score_unannounced", value=True),
            Parameter("metric_config", value=json.dumps({"epochs": 2}))]))
        rng = np.random.default_rng(0)
        for task, n in (("a", 40), ("b", 5)):
            for k in range(n):
                ae.intake.add(codec.Transition(task, k // 10, k % 10, 0.0, 0.0, k % 10 == 9,
                                               rng.normal(size=2), rng.normal(size=2),
                                               rng.normal(size=2), "meta"))
        ae.score_round()
        names = {"dg/sim_node: a", "dg/sim_node: b", "dg/sim_node: summary",
                 "dg/aedist_node: a", "dg/aedist_node: b", "dg/aedist_node: summary"}
        wait_for(lambda: names <= set(got), 30, what=f"diagnostics {names}, got {set(got)}")
    assert got["dg/sim_node: a"].hardware_id == "/dg/sim_node"
    assert got["dg/sim_node: a"].level == b"\x00"
    assert got["dg/sim_node: a"].message == "waiting for subscribers"
    assert got["dg/aedist_node: b"].hardware_id == "/dg/aedist_node"
    assert got["dg/aedist_node: b"].level == b"\x01"          # insufficient data: WARN
    assert {v.key for v in got["dg/aedist_node: a"].values} >= {"distance", "n_samples"}


@pytest.mark.parametrize("argv", [
    ("bringup", "--checkpoint", "none.safetensors", "--namespace", "/1robot"),
    ("bringup", "--checkpoint", "none.safetensors", "--namespace", "robot-1"),
    ("sim_node", "--ros-args", "-r", "__ns:=/robot/"),
    ("aedist_node", "--ros-args", "-r", "__ns:=robot1"),
    ("score_bag", "nobag", "--namespace", "/a b"),
    ("watch_scores", "--once", "--ros-args", "-r", "__ns:=/a.b"),
])
def test_invalid_namespace_is_one_line_and_exit_2(argv):
    res = run_exe(*argv, timeout=60)
    out = res.stdout + res.stderr
    assert res.returncode == 2, out
    assert "invalid namespace" in out and "Traceback" not in out, out
    assert len(out.strip().splitlines()) == 1, out
