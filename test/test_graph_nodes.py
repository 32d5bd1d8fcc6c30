"""Node behaviour over real DDS, in process: free-running mode, pause/reset services,
malformed input dropped with a counter, lockstep timeout fallback, score_bag on a damaged bag."""
import json
import os
import shutil
import time

import numpy as np
from rclpy.parameter import Parameter

from graph_utils import ros_graph, run_exe, wait_for

POINT = ["point_goal:goal=(0.3,-0.2)", "point_goal:goal=(-0.3,0.2)"]


def _call(node, srv_type, name, request, timeout=10):
    cli = node.create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), name
    fut = cli.call_async(request)
    wait_for(fut.done, timeout, what=f"{name} reply")
    return fut.result()


def _reader_of_states(g, name, got):
    """A node reading the sim's observations (into ``got``) and transitions, acting never."""
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.common import qos
    from aedist_ros.ros import topics as T

    node = g.node(name)
    node.create_subscription(Float64MultiArray, T.OBSERVATION, got.append, qos("reliable_deep"))
    node.create_subscription(Float64MultiArray, T.TRANSITION, lambda m: None,
                             qos("reliable_deep"))
    return node


def test_free_mode_pause_and_reset_services():
    from std_srvs.srv import SetBool, Trigger
    from aedist_ros.nodes.sim_node import SimNode
    from aedist_ros.ros import topics as T

    with ros_graph() as g:
        sim = g.add(SimNode(context=g.context, parameter_overrides=[
            Parameter("task_ids", value=["a", "b"]), Parameter("task_specs", value=POINT),
            Parameter("mode", value="free"), Parameter("real_time_factor", value=0.0),
            Parameter("horizon", value=20)]))
        wait_for(lambda: sim.counters["steps"] > 100, 20, what="free-running steps")
        client = g.node("client")
        assert _call(client, SetBool, T.SRV_SIM_PAUSE, SetBool.Request(data=True)).message \
            == "paused"
        n = sim.counters["steps"]
        time.sleep(0.3)
        assert sim.counters["steps"] == n
        assert _call(client, Trigger, T.SRV_SIM_RESET, Trigger.Request()).success
        assert all(s.episode == 0 for s in sim.slots)
        _call(client, SetBool, T.SRV_SIM_PAUSE, SetBool.Request(data=False))
        wait_for(lambda: sim.counters["steps"] > n + 50, 20, what="steps after unpause")
        assert sim.counters["lockstep_timeouts"] == 0


def test_lockstep_timeout_applies_the_fallback_and_counts_it():
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.common import qos
    from aedist_ros.nodes.sim_node import SimNode
    from aedist_ros.ros import codec, topics as T

    with ros_graph() as g:
        sim = g.add(SimNode(context=g.context, parameter_overrides=[
            Parameter("task_ids", value=["a"]), Parameter("task_specs", value=POINT[:1]),
            Parameter("action_timeout_s", value=0.1), Parameter("fallback", value="zero"),
            Parameter("min_subscribers", value=1)]))
        got = []
        listener = _reader_of_states(g, "silent_policy", got)
        wait_for(lambda: sim.counters["lockstep_timeouts"] >= 3, 20, what="timeouts")
        trs = []
        listener.create_subscription(Float64MultiArray, T.TRANSITION,
                                     lambda m: trs.append(codec.decode_transition(m)),
                                     qos("reliable_deep"))
        wait_for(lambda: len(trs) >= 2, 20, what="fallback transitions")
        assert all(t.policy == "fallback" and not t.a.any() for t in trs)


def test_lockstep_waits_for_the_policys_action_writer_before_the_first_state():
    """min_action_publishers: readers of the observations and transitions are not enough; the
    sim starts once a writer of actions is matched, so no first action is lost."""
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.common import qos
    from aedist_ros.nodes.sim_node import SimNode
    from aedist_ros.ros import topics as T

    with ros_graph() as g:
        sim = g.add(SimNode(context=g.context, parameter_overrides=[
            Parameter("task_ids", value=["a"]), Parameter("task_specs", value=POINT[:1]),
            Parameter("min_subscribers", value=1), Parameter("min_action_publishers", value=1)]))
        got = []
        policy = _reader_of_states(g, "late_policy", got)
        wait_for(lambda: sim.pubs["observation"].get_subscription_count() >= 1 and
                 sim.pubs["transition"].get_subscription_count() >= 1, 20, what="readers")
        with sim.lock:
            assert not sim._ready() and not sim.started and not got
        policy.create_publisher(Float64MultiArray, T.ACTION, qos("reliable_deep"))
        wait_for(lambda: sim.started and got, 20, what="the first state after the writer")
        assert sim.counters["lockstep_timeouts"] == 0


def test_lockstep_waits_until_the_action_writers_node_reads_the_observations():
    """Another reader of the observations (a recorder) does not stand in for the policy's:
    the sim starts once the node that writes actions has a matched observation reader, so
    the policy's first observation is never published before it can be received."""
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.common import qos
    from aedist_ros.nodes.sim_node import SimNode
    from aedist_ros.ros import topics as T

    with ros_graph() as g:
        sim = g.add(SimNode(context=g.context, parameter_overrides=[
            Parameter("task_ids", value=["a"]), Parameter("task_specs", value=POINT[:1]),
            Parameter("min_subscribers", value=1), Parameter("min_action_publishers", value=1),
            Parameter("start_delay_s", value=0.0)]))
        _reader_of_states(g, "recorder_like", [])
        policy = g.node("policy_like")
        policy.create_publisher(Float64MultiArray, T.ACTION, qos("reliable_deep"))
        wait_for(lambda: sim.sub_action.get_publisher_count() >= 1 and
                 sim.pubs["observation"].get_subscription_count() >= 1, 20,
                 what="the action writer and a reader of the observations")
        with sim.lock:
            assert not sim._ready() and not sim.started
        got = []
        policy.create_subscription(Float64MultiArray, T.OBSERVATION, got.append,
                                   qos("reliable_deep"))
        wait_for(lambda: sim.started and got, 20, what="the first state after the policy reads")


def test_aedist_node_drops_malformed_and_mismatched_transitions_and_keeps_scoring():
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.aedist_node import AEDistNode
    from aedist_ros.nodes.common import qos
    from aedist_ros.ros import codec, topics as T

    with ros_graph() as g:
        ae = g.add(AEDistNode(context=g.context, parameter_overrides=[
            Parameter("source", value="a"), Parameter("min_source_samples", value=30),
            Parameter("min_target_samples", value=10), Parameter("score_on_timer", value=False),
            Parameter("score_unannounced", value=True),
            Parameter("metric_config", value=json.dumps({"epochs": 5}))]))
        pub = g.node("feeder").create_publisher(Float64MultiArray, T.TRANSITION,
                                                qos("reliable_deep"))
        wait_for(lambda: pub.get_subscription_count() >= 1, 10, what="aedist subscription")
        rng = np.random.default_rng(0)
        for ep in range(4):
            for k in range(20):
                t = codec.Transition("a", ep, k, 0.05 * k, 0.0, k == 19, rng.normal(size=3),
                                     rng.normal(size=2), rng.normal(size=3), "meta")
                pub.publish(codec.to_msg(*codec.encode_transition(t)))
        pub.publish(codec.to_msg("garbage", np.zeros(3)))                     # bad label
        pub.publish(codec.to_msg("aedist/transition/1;task=a;s=3;a=2", np.zeros(4)))  # short
        bad = codec.Transition("a", 9, 0, 0.0, 0.0, False, np.zeros(4), np.zeros(2),
                               np.zeros(4))                                   # wrong dims
        pub.publish(codec.to_msg(*codec.encode_transition(bad)))
        wait_for(lambda: ae.received + ae.dropped >= 83, 20, what="all messages handled")
        assert (ae.received, ae.dropped) == (80, 3)
        table = ae.score_round()
        assert table.status == "ok" and table.scores[0].task == "a"


def test_score_bag_reports_what_it_read_and_skipped_on_a_truncated_bag(tmp_path):
    from aedist_ros.bag import BagWriter
    from aedist_ros.ros import codec, topics as T
    from rclpy.serialization import serialize_message

    bag = tmp_path / "b"
    rng = np.random.default_rng(1)
    topic = T.full_name(T.TRANSITION)
    with BagWriter(str(bag), chunk_size=4096) as w:
        w.add_topic(topic, T.F64_ARRAY)
        t_ns = 1
        for task in ("a", "b"):
            for ep in range(6):
                for k in range(30):
                    t = codec.Transition(task, ep, k, 0.05 * k, 0.0, k == 29,
                                         rng.normal(size=3), rng.normal(size=2),
                                         rng.normal(size=3), "meta")
                    w.write(topic, serialize_message(codec.to_msg(
                        *codec.encode_transition(t))), t_ns)
                    t_ns += 1000
    mcap = bag / "b_0.mcap"
    damaged = tmp_path / "damaged.mcap"
    shutil.copy(mcap, damaged)
    size = os.path.getsize(damaged)
    with open(damaged, "r+b") as f:
        f.truncate(int(size * 0.6))
    res = run_exe("score_bag", str(damaged), "--source", "a", "--out", str(tmp_path / "o"),
                  "--metric-config", json.dumps({"epochs": 3}), "--no-matrix", timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    report = json.loads((tmp_path / "o" / "scores.json").read_text())["read"]
    assert report["truncated"] is True
    assert 0 < report["messages_read"] < 360
    assert "truncated: True" in res.stdout
    res = run_exe("score_bag", str(tmp_path / "missing"), timeout=60)
    assert res.returncode == 2 and "no bag" in res.stderr


def test_aedist_node_scores_only_announced_tasks_and_survives_1e300_transitions():
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import Float64MultiArray
    from aedist_ros.nodes.aedist_node import AEDistNode
    from aedist_ros.nodes.common import qos
    from aedist_ros.ros import codec, topics as T

    with ros_graph() as g:
        ae = g.add(AEDistNode(context=g.context, parameter_overrides=[
            Parameter("source", value="a"), Parameter("min_source_samples", value=30),
            Parameter("min_target_samples", value=10), Parameter("score_on_timer", value=False),
            Parameter("metric_config", value=json.dumps({"epochs": 5}))]))
        feeder = g.node("feeder")
        status = {}
        feeder.create_subscription(DiagnosticArray, T.METRIC_STATUS,
                                   lambda m: status.update(m=m), qos("reliable_latched"))
        tasks = feeder.create_publisher(Float64MultiArray, T.SIM_TASKS, qos("task_list"))
        tasks.publish(codec.to_msg(*codec.encode_task_list(codec.TaskList(["a", "b"],
                                                                          [(3, 2)] * 2))))
        pub = feeder.create_publisher(Float64MultiArray, T.TRANSITION, qos("reliable_deep"))
        wait_for(lambda: pub.get_subscription_count() >= 1 and ae.intake.announced, 10,
                 what="aedist subscription and the task list")
        rng = np.random.default_rng(0)
        for task, n in (("a", 80), ("b", 40), ("forged", 20)):
            for i in range(n):
                ep, k = divmod(i, 20)
                s = np.full(3, 1e300) if task == "b" and i < 5 else rng.normal(size=3)
                t = codec.Transition(task, ep, k, 0.05 * k, 0.0, k == 19, s,
                                     rng.normal(size=2), rng.normal(size=3), "meta")
                pub.publish(codec.to_msg(*codec.encode_transition(t)))
        c = ae.intake.counts
        wait_for(lambda: c["received"] + c["dropped"] + c["unannounced"] >= 140, 20,
                 what="all transitions handled")
        assert (c["received"], c["out_of_range"], c["unannounced"]) == (115, 5, 20)
        table = ae.score_round()
        assert [s.task for s in table.scores] == ["a", "b"]
        assert all(s.status == "ok" for s in table.scores), table.to_dict()

        def counted():
            m = status.get("m")
            kv = {v.key: v.value for v in m.status[0].values} if m else {}
            return kv.get("out_of_range") == "5" and kv.get("unannounced") == "20"
        wait_for(counted, 10, what="the counts on /aedist/metric/status")
