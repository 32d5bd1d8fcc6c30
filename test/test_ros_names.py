"""Graph names (relative, resolved per namespace), namespace validation (the same verdicts as
rmw's validator), ``__ns`` remaps on a command line, and the ROS-free /diagnostics statuses."""
import os

import pytest

from aedist_ros.ros import diagnostics as D, topics as T

NAMESPACES = ["/", "/a", "/a__b", "/_a", "/a1/b_2", "/A", "/a/", "/a//b", "/1a", "/a/1",
              "/a-b", "/a.b", "/a b", "/ä", "/a/~", "//", "/" + "a" * 244, "/" + "a" * 245]


def test_graph_names_are_relative_except_clock_and_diagnostics():
    for t in T.TOPICS:
        if t.name in (T.CLOCK, T.DIAGNOSTICS):
            assert t.name.startswith("/")
        else:
            assert t.name.startswith("aedist/"), t.name
    for srv in (T.SRV_SIM_RESET, T.SRV_SIM_PAUSE, T.SRV_POLICY_ADAPT, T.SRV_POLICY_RESET,
                T.SRV_SCORE_NOW):
        assert srv.startswith("aedist/")
    assert T.full_name(T.TRANSITION) == "/aedist/transition"
    assert T.full_name(T.TRANSITION, "/robot1") == "/robot1/aedist/transition"
    assert T.full_name(T.TRANSITION, "robot1/arm") == "/robot1/arm/aedist/transition"
    assert T.full_name(T.CLOCK, "/robot1") == "/clock"


def test_full_name_is_what_rclpy_resolves():
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, args=["x", "--ros-args", "-r", "__ns:=/robot1"])
    try:
        node = rclpy.create_node("n", context=ctx)
        for name in (T.OBSERVATION, T.score_topic("t1"), T.CLOCK, T.DIAGNOSTICS):
            assert node.resolve_topic_name(name) == T.full_name(name, "/robot1")
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("ns", NAMESPACES)
def test_check_namespace_agrees_with_rmw(ns):
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace

    try:
        validate_namespace(ns)
        valid = True
    except InvalidNamespaceException:
        valid = False
    if valid:
        assert T.check_namespace(ns) == ns
    else:
        with pytest.raises(ValueError, match="invalid namespace") as exc:
            T.check_namespace(ns)
        assert "letters, digits and '_'" in str(exc.value)


def test_relative_namespace_gets_its_slash():
    assert T.check_namespace("robot1") == "/robot1"


def test_namespace_remaps_on_a_command_line():
    from aedist_ros.nodes.common import StartupError, check_namespace_args, namespace_remaps

    argv = ["x", "--ros-args", "-r", "__ns:=/a", "--remap", "sim_node:__ns:=/b",
            "--remap=__ns:=/c", "-r", "/clock:=/a/clock", "-p", "__ns:=/d"]
    assert namespace_remaps(argv) == ["/a", "/b", "/c"]
    check_namespace_args(argv)
    with pytest.raises(StartupError, match="must be absolute"):
        check_namespace_args(["--ros-args", "-r", "__ns:=robot1"])
    with pytest.raises(StartupError, match="invalid namespace '/robot-1'"):
        check_namespace_args(["--ros-args", "-r", "__ns:=/robot-1"])


def test_sim_statuses_one_per_task_and_a_summary():
    tasks = [{"id": "a", "episode": 2, "step": 5, "sim_time": 1.5, "lockstep_timeouts": 0,
              "finished": False},
             {"id": "b", "episode": 4, "step": 0, "sim_time": 2.0, "lockstep_timeouts": 3,
              "finished": True}]
    st = D.sim_statuses("/", "sim_node", tasks, {"steps": 9, "dropped_actions": 0}, "running")
    assert [s.name for s in st] == ["sim_node: a", "sim_node: b", "sim_node: summary"]
    assert [s.level for s in st] == [D.OK, D.WARN, D.WARN]
    assert st[1].message.startswith("finished; 3 lockstep timeouts")
    assert {s.hardware_id for s in st} == {"/sim_node"}
    ns = D.sim_statuses("/robot1", "sim_node", tasks[:1], {"dropped_actions": 2}, "paused")
    assert [s.name for s in ns] == ["robot1/sim_node: a", "robot1/sim_node: summary"]
    assert ns[1].level == D.WARN and "2 dropped actions" in ns[1].message
    assert ns[0].hardware_id == "/robot1/sim_node"


def test_score_statuses_levels_from_the_table():
    from aedist_ros.scoring import TaskBuffers, score_tasks
    from aedist_ros.ros import codec
    import numpy as np

    rng = np.random.default_rng(0)
    buf = TaskBuffers(1000)
    for task, n in (("a", 60), ("b", 5)):
        for k in range(n):
            buf.add(codec.Transition(task, k // 10, k % 10, 0.0, 0.0, k % 10 == 9,
                                     rng.normal(size=2), rng.normal(size=2),
                                     rng.normal(size=2), "meta"))
    table = score_tasks(buf, "a", "ae", {"epochs": 2}, seed=0, min_source_samples=20,
                        min_target_samples=10, holdout_fraction=0.25)
    st = D.score_statuses("/", "aedist_node", table, received=65, dropped=0)
    by = {s.name: s for s in st}
    assert by["aedist_node: a"].level == D.OK and by["aedist_node: a"].values["distance"]
    assert by["aedist_node: b"].level == D.WARN
    assert by["aedist_node: summary"].level == D.WARN       # the worst of the node's
    none = D.score_statuses("/", "aedist_node", None, received=0, dropped=1)
    assert [s.name for s in none] == ["aedist_node: summary"]
    assert none[0].message == "no score round yet; 1 dropped transitions"


def test_to_msg_builds_a_diagnostic_array():
    st = [D.Status("sim_node: a", D.WARN, "m", "/sim_node", {"k": "v"})]
    msg = D.to_msg(st)
    assert msg.status[0].level == b"\x01" and msg.status[0].values[0].key == "k"


def test_readme_interface_table_is_generated():
    readme = open(os.path.join(os.path.dirname(os.path.dirname(__file__)), "README.md")).read()
    assert T.markdown_table() in readme
