"""The params loader against rclpy itself (rcl's section matching and order), parameter
descriptors (ranges, read_only), run-time changes applied or rejected with a reason, and a
type error per parameter type at start."""
from __future__ import annotations

import json

import pytest

import graph_utils  # noqa: F401 - isolated ROS domain, localhost discovery
from aedist_ros.ros import params as P

WILD = {"/**": {"a": 1, "b": 1, "c": 1, "d": 1},
        "/**/n1": {"b": 2}, "/ns/n1": {"c": 3}, "n1": {"d": 4}, "/*/n1": {"e": 5}}
LATE_WILD = {"/ns/n1": {"b": 3}, "/**/n1": {"b": 2}, "/**": {"b": 1, "x": 1}}
WILD_THEN_NODE = {"/**": {"x": 7}, "n1": {"x": 8}}
NODE_ONLY = {"n1": {"x": 8}}
DEEP = {"/*/n1": {"one": 1}, "/**/n1": {"any": 1}, "/a/*": {"star": 1},
        "/a/b/n1": {"exact": 1}, "/a/**": {"below_a": 1}}

# (files, extra ROS arguments, namespace): every case is also run through rclpy
CASES = [
    ([WILD], [], ""),
    ([WILD], [], "/ns"),
    ([WILD], [], "/other"),
    ([WILD], ["-p", "d:=9"], "/ns"),
    ([LATE_WILD], [], "/ns"),
    ([WILD_THEN_NODE], [], ""),
    ([WILD_THEN_NODE, LATE_WILD], [], ""),
    ([LATE_WILD, WILD_THEN_NODE], [], ""),
    ([WILD_THEN_NODE], ["-p", "x:=5"], ""),     # the file's node section beats -p
    ([NODE_ONLY], ["-p", "x:=5"], ""),          # -p's /** comes later: it wins
    ([DEEP], [], "/a/b"),
    ([DEEP], [], "/a"),
    ([DEEP], [], ""),
    ([{"/**": {"r": 1e3, "s": "1e3", "t": [1.5, 2.0], "u": ["x", "y"], "v": True}}], [], ""),
]


def _write(tmp_path, files):
    paths = []
    for i, doc in enumerate(files):
        p = tmp_path / f"p{i}.yaml"
        p.write_text(json.dumps({k: {"ros__parameters": v} for k, v in doc.items()}))
        paths.append(str(p))
    return paths


def _rclpy_overrides(args, namespace):
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(args=["x", *args], context=ctx, domain_id=graph_utils.DOMAIN_ID)
    try:
        node = rclpy.create_node("n1", namespace=namespace, context=ctx,
                                 start_parameter_services=False, enable_rosout=False)
        got = {k: v.value for k, v in node._parameter_overrides.items()}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    return {k: list(v) if not isinstance(v, (str, bytes)) and hasattr(v, "__len__") else v
            for k, v in got.items()}


@pytest.mark.parametrize("files,extra,namespace", CASES)
def test_loader_gives_what_rclpy_gives(tmp_path, files, extra, namespace):
    args = ["--ros-args"]
    for path in _write(tmp_path, files):
        args += ["--params-file", path]
    args += extra
    ours, _ = P.resolve(P.parse_ros_args(args).sources, P.fqn("n1", namespace or "/"))
    assert {k: v for k, (v, _) in ours.items()} == _rclpy_overrides(args, namespace)


def test_section_matching_rules():
    m = P.section_matches
    assert m("/**", "/sim_node") and m("/**", "/a/b/sim_node")
    assert m("/**/sim_node", "/sim_node") and m("/**/sim_node", "/r1/x/sim_node")
    assert m("sim_node", "/sim_node") and not m("sim_node", "/r1/sim_node")
    assert m("/*/sim_node", "/r1/sim_node") and not m("/*/sim_node", "/sim_node")
    assert not m("/**/sim_node", "/sim_node2") and not m("/r1/sim_node", "/r2/sim_node")


def test_graph_params_follow_the_namespace():
    got = P.load_node_params("graph_tensegrity", "sim_node", namespace="/robot1")
    assert got["horizon"] == 100 and got["max_episodes"] == 4


def test_unmatched_and_typo_sections(tmp_path):
    (path,) = _write(tmp_path, [{"/**/sim_nod": {"horizon": 3}, "/**/sim_node": {"seed": 1}}])
    configs, warnings = P.preflight(["--ros-args", "--params-file", path], ["sim_node"])
    assert configs["sim_node"]["seed"] == 1 and configs["sim_node"]["horizon"] == 200
    assert len(warnings) == 1 and "'/**/sim_nod'" in warnings[0] and "'sim_node'" in warnings[0]
    (other,) = _write(tmp_path, [{"/**/policy_node": {"seed": 1}}])
    with pytest.raises(P.ParamError, match="none of its sections.*applies to /sim_node"):
        P.preflight(["--ros-args", "--params-file", other], ["sim_node"])


# ------------------------------------------------------------------ type errors at start
TYPE_ERRORS = [   # one per parameter type: (node, name, -p value, expected type words)
    ("sim_node", "start_paused", "maybe", "a bool"),
    ("sim_node", "horizon", "abc", "an integer"),
    ("sim_node", "horizon", "2.5", "an integer"),
    ("sim_node", "action_timeout_s", "fast", "a number"),
    ("sim_node", "mode", "[1, 2]", "a string"),
    ("sim_node", "task_ids", "[1, 2]", "a list of strings"),
    ("sim_node", "task_ids", "incline_00", "a list of strings"),
    ("aedist_node", "score_on_timer", "1", "a bool"),
]


@pytest.mark.parametrize("node,name,value,words", TYPE_ERRORS)
def test_type_error_per_parameter_type_is_one_line(node, name, value, words):
    with pytest.raises(P.ParamError) as err:
        P.preflight(["--ros-args", "-p", f"{name}:={value}"], [node])
    msg = str(err.value)
    assert f"parameter {name!r}" in msg and f"expected {words}" in msg and "\n" not in msg


def test_int_for_double_is_taken_as_the_double():
    configs, _ = P.preflight(["--ros-args", "-p", "action_timeout_s:=3"], ["sim_node"])
    assert configs["sim_node"]["action_timeout_s"] == 3.0
    assert isinstance(configs["sim_node"]["action_timeout_s"], float)


# ------------------------------------------------------------------ descriptors, run time
@pytest.fixture
def ros_context():
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(args=["x"], context=ctx, domain_id=graph_utils.DOMAIN_ID)
    yield ctx
    rclpy.shutdown(context=ctx)


def test_descriptors_ranges_read_only_and_run_time_changes(ros_context):
    from rclpy.parameter import Parameter

    from aedist_ros.nodes.aedist_node import AEDistNode

    node = AEDistNode(context=ros_context, parameter_overrides=[
        Parameter("score_period_s", value=4)])   # an int for a double
    try:
        assert node.cfg["score_period_s"] == 4.0
        d = node.describe_parameter("max_samples_per_task")
        assert d.read_only and d.integer_range[0].from_value == 1
        d = node.describe_parameter("holdout_fraction")
        assert not d.read_only and d.floating_point_range[0].to_value == 1.0
        assert "allowed" in d.additional_constraints
        # dynamic: applied (the timer's period changes)
        res = node.set_parameters([Parameter("score_period_s", value=2.0)])[0]
        assert res.successful and node.cfg["score_period_s"] == 2.0
        assert node._score_timer.timer_period_ns == 2_000_000_000
        res = node.set_parameters([Parameter("min_target_samples", value=10)])[0]
        assert res.successful and node.cfg["min_target_samples"] == 10
        # rejected with a reason, nothing changed
        for param, why in ((Parameter("holdout_fraction", value=1.0), "below 1"),
                           (Parameter("metric_config", value='{"epochs": -1}'), "epochs"),
                           (Parameter("source", value="no such task!"), "task id"),
                           (Parameter("max_samples_per_task", value=5), "read-only"),
                           (Parameter("score_period_s", value="soon"), "type")):
            res = node.set_parameters([param])[0]
            assert not res.successful and why in res.reason, (param.name, res.reason)
        assert node.cfg["holdout_fraction"] == 0.25 and node.cfg["metric_config"] == "{}"
        assert node.cfg["max_samples_per_task"] == 20000
    finally:
        node.destroy_node()


def test_wrong_type_override_is_a_startup_error_not_a_traceback(ros_context):
    from rclpy.parameter import Parameter

    from aedist_ros.nodes.aedist_node import AEDistNode
    from aedist_ros.nodes.common import StartupError

    with pytest.raises(StartupError, match="min_source_samples"):
        AEDistNode(context=ros_context,
                   parameter_overrides=[Parameter("min_source_samples", value="many")])


def test_dynamic_parameters_are_listed():
    assert set(P.dynamic_names("sim_node")) == {"action_timeout_s", "fallback",
                                                "real_time_factor"}
    assert "score_period_s" in P.dynamic_names("aedist_node")
    assert P.dynamic_names("policy_node") == []


def test_plain_scalars_are_typed_as_rcl_types_them(tmp_path):
    path = tmp_path / "raw.yaml"
    path.write_text("n1:\n  ros__parameters:\n    r: 1e3\n    q: -1.5e-3\n    y: true\n"
                    "    i: 42\n    f: 2.5\n    s: abc\n    qs: '12'\n    l: [1, 2]\n")
    args = ["--ros-args", "--params-file", str(path)]
    ours, _ = P.resolve(P.parse_ros_args(args).sources, "/n1")
    assert {k: v for k, (v, _) in ours.items()} == _rclpy_overrides(args, "")


def test_sim_node_applies_its_rate_and_refuses_the_rest(ros_context):
    from rclpy.parameter import Parameter

    from aedist_ros.nodes.sim_node import SimNode

    node = SimNode(context=ros_context, parameter_overrides=[
        Parameter("task_ids", value=["a"]), Parameter("task_specs", value=[
            "point_goal:goal=(1,1)"]), Parameter("mode", value="free"),
        Parameter("start_paused", value=True)])
    try:
        period = node._free_timer.timer_period_ns
        res = node.set_parameters([Parameter("real_time_factor", value=2.0)])[0]
        assert res.successful and node._free_timer.timer_period_ns == period // 2
        res = node.set_parameters([Parameter("action_timeout_s", value=0.5)])[0]
        assert res.successful and node.cfg["action_timeout_s"] == 0.5
        res = node.set_parameters([Parameter("horizon", value=7)])[0]
        assert not res.successful and "read-only" in res.reason
        res = node.set_parameters([Parameter("real_time_factor", value=-1.0)])[0]
        assert not res.successful and node.cfg["real_time_factor"] == 2.0
        d = node.describe_parameter("horizon")
        assert d.read_only and (d.integer_range[0].from_value, d.integer_range[0].to_value) \
            == (1, 1_000_000)
    finally:
        node.destroy_node()
