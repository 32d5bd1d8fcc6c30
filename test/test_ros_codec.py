"""The graph's message codec, topic table and parameter specs (no DDS needed)."""
import glob
import os

import numpy as np
import pytest

from aedist_ros.graph_tasks import format_task_spec, parse_task_spec
from aedist_ros.ros import codec, params as P, topics as T

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _transition(ds=4, da=2):
    rng = np.random.default_rng(0)
    return codec.Transition("incline_10", 3, 7, 0.35, -1.25, True, rng.normal(size=ds),
                            rng.normal(size=da), rng.normal(size=ds), "meta")


def test_transition_round_trip_through_rclpy_message_and_cdr():
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray
    t = _transition()
    msg = codec.to_msg(*codec.encode_transition(t))
    back = codec.decode_transition(deserialize_message(serialize_message(msg), Float64MultiArray))
    assert (back.task, back.episode, back.step, back.done, back.policy) == \
        ("incline_10", 3, 7, True, "meta")
    assert back.sim_time == pytest.approx(0.35) and back.reward == pytest.approx(-1.25)
    np.testing.assert_array_equal(back.s, t.s)
    np.testing.assert_array_equal(back.a, t.a)
    np.testing.assert_array_equal(back.s_next, t.s_next)


def test_every_kind_round_trips():
    o = codec.Observation("a1", 1, 2, 0.1, np.arange(5.0), -0.5, codec.TRUNCATED)
    back = codec.decode_observation(codec.to_msg(*codec.encode_observation(o)))
    assert back.obs.tolist() == list(range(5))
    assert (back.reward, back.done) == (-0.5, codec.TRUNCATED)
    bad = codec.to_msg("aedist/observation/1;task=a1;s=1", np.array([0, 0, 0, 0, 7, 1.0]))
    with pytest.raises(codec.CodecError, match="done flag must be 0, 1 or 2"):
        codec.decode_observation(bad)
    a = codec.Action("a1", 1, 2, np.array([0.5, -0.5]), "adapted")
    back = codec.decode_action(codec.to_msg(*codec.encode_action(a)))
    assert back.policy == "adapted" and back.action.tolist() == [0.5, -0.5]
    r = codec.RewardTerms("a1", 0, 4, 1.5, {"forward": 2.0, "ctrl": -0.5})
    assert codec.decode_reward(codec.to_msg(*codec.encode_reward(r))).terms == r.terms
    e = codec.EpisodeReturn("a1", 2, 12.5, 200, "meta")
    assert codec.decode_episode_return(codec.to_msg(*codec.encode_episode_return(e))) == e


@pytest.mark.parametrize("label,data,match", [
    ("foo", [1.0], "does not start"),
    ("aedist/transition/9;task=a;s=1;a=1", [0.0] * 8, "version 9 unsupported"),
    ("aedist/transition/1;task=a;s=1;a=1", [0.0] * 7, "data length 7"),
    ("aedist/transition/1;task=1bad;s=1;a=1", [0.0] * 8, "task id"),
    ("aedist/transition/1;task=a;a=1", [0.0] * 8, "integer field 's'"),
    ("aedist/observation/1;task=a;s=1", [0.0] * 4, "expected a transition"),
])
def test_malformed_transitions_raise_codec_error(label, data, match):
    msg = codec.to_msg(label, np.array(data))
    with pytest.raises(codec.CodecError, match=match):
        codec.decode_transition(msg)


def test_non_finite_payload_is_rejected_with_count():
    t = _transition()
    label, data = codec.encode_transition(t)
    data[6] = np.nan
    data[7] = np.inf
    with pytest.raises(codec.CodecError, match="2 non-finite"):
        codec.decode_transition(codec.to_msg(label, data))


def test_decoding_works_on_duck_typed_messages():
    label, data = codec.encode_transition(_transition())

    class Dim:
        pass

    class Layout:
        pass

    class Msg:
        pass

    d, lay, m = Dim(), Layout(), Msg()
    d.label, d.size = label, len(data)
    lay.dim = [d]
    m.layout, m.data = lay, list(data)
    assert codec.decode_transition(m).task == "incline_10"


def test_task_specs_parse_and_reject_bad_input():
    task = parse_task_spec("tensegrity_incline:incline=10,heading=0")
    assert task.p == {"incline": 10.0, "heading": 0.0}
    assert parse_task_spec(format_task_spec(task)) == task
    with pytest.raises(ValueError, match="unknown task family 'walker'"):
        parse_task_spec("walker:speed=1")
    with pytest.raises(ValueError, match="must be a number"):
        parse_task_spec("ant_direction:direction=left")
    with pytest.raises(ValueError, match="is not key=value"):
        parse_task_spec("ant_direction:direction")


def test_task_ids_are_checked():
    assert T.score_topic("incline_10") == "aedist/score/incline_10"
    assert T.full_name(T.score_topic("incline_10")) == "/aedist/score/incline_10"
    assert T.full_name(T.score_topic("incline_10"), "/robot1") == \
        "/robot1/aedist/score/incline_10"
    for bad in ("", "10deg", "a-b", "a" * 64):
        with pytest.raises(ValueError, match="task id"):
            T.check_task_id(bad)


def test_param_validation_messages_name_parameter_and_allowed_values():
    spec = {s.name: s for s in P.SIM}
    with pytest.raises(P.ParamError, match="'mode'.*one of lockstep, free"):
        P.validate(spec["mode"], "turbo")
    with pytest.raises(P.ParamError, match="'horizon'='200': expected an integer"):
        P.validate(spec["horizon"], "200")
    with pytest.raises(P.ParamError, match=r"out of range: allowed a number in \(0, 3600\]"):
        P.validate(spec["action_timeout_s"], -1.0)
    assert P.validate(spec["action_timeout_s"], 3) == 3.0
    with pytest.raises(P.ParamError, match="unknown task family"):
        P.validate(spec["task_specs"], ["nope:x=1"])


def test_every_graph_params_file_validates_for_every_node():
    """Every params/graph_*.yaml uses /**/<node> sections and passes the start-up checks of
    every node (unknown names, types, ranges) with rcl's section rules, in any namespace."""
    files = glob.glob(os.path.join(ROOT, "params", "graph_*.yaml"))
    assert files, "expected at least one params/graph_*.yaml"
    for path in files:
        sections = [s for s, _ in P.load_params_file(path)]
        assert all(s.startswith("/**/") or s == "/**" for s in sections), (path, sections)
        for ns in ("/", "/robot1"):
            argv = ["--ros-args", "--params-file", path, "-r", f"__ns:={ns}"]
            over = {"policy_node": {"checkpoint": path}}  # any existing file
            configs, warnings = P.preflight(argv, list(P.NODES), over)
            assert not warnings, warnings
            assert set(configs) == set(P.NODES)


def test_topic_table_lists_every_topic():
    table = T.markdown_table()
    for t in T.TOPICS:
        assert f"`{t.name}`" in table


def test_task_list_round_trip_and_bad_ones():
    from types import SimpleNamespace

    tl = codec.TaskList(["incline_00", "incline_10"], [(100, 24), (100, 24)])
    got = codec.decode_task_list(codec.to_msg(*codec.encode_task_list(tl)))
    assert got == tl
    with pytest.raises(ValueError, match="one \\(s, a\\) pair per id"):
        codec.encode_task_list(codec.TaskList(["a", "a"], [(1, 1), (1, 1)]))

    def msg(label, data):
        dim = SimpleNamespace(label=label, size=len(data))
        return SimpleNamespace(layout=SimpleNamespace(dim=[dim]), data=data)
    for label, data, why in (("aedist/tasks/1;ids=", [], "non-empty"),
                             ("aedist/tasks/1;ids=a,a", [1, 1, 1, 1], "unique"),
                             ("aedist/tasks/1;ids=9x", [1, 1], "invalid"),
                             ("aedist/tasks/1;ids=a", [1, 1, 1], "data length"),
                             ("aedist/tasks/1;ids=a", [1.5, 1], "non-negative integers")):
        with pytest.raises(codec.CodecError, match=why):
            codec.decode_task_list(msg(label, data))


def test_type_names_resolve_only_from_the_interface_allow_list():
    assert T.check_type_name("std_msgs/msg/Float64MultiArray") == ("std_msgs",
                                                                   "Float64MultiArray")
    for bad, why in (("unittest/__main__/Evil", "not of the form"),
                     ("os/msg/System", "not an interface package"),
                     ("std_msgs/msg/__class__", "not of the form"),
                     ("std_msgs/srv/Trigger", "not of the form"),
                     ("std_msgs/msg/String/x", "not of the form"), (None, "not of the form")):
        with pytest.raises(ValueError, match=why):
            T.check_type_name(bad)


def test_interface_allow_list_is_the_interface_dependencies_of_package_xml():
    import xml.etree.ElementTree as ET
    root = ET.parse(os.path.join(os.path.dirname(__file__), "..", "package.xml")).getroot()
    deps = {e.text.strip() for e in root if e.tag.endswith("depend") and e.text}
    interfaces = {d for d in deps if d.endswith(("_msgs", "_srvs", "_interfaces"))}
    # rcl_interfaces: the nodes' parameter descriptors; its topics (/rosout,
    # /parameter_events) are never recorded or replayed, so its types stay off the list
    assert set(T.INTERFACE_PACKAGES) == interfaces - {"rcl_interfaces"}


def test_subscribers_of_per_step_topics_keep_all():
    from rclpy.qos import HistoryPolicy
    from aedist_ros.nodes.common import qos

    assert qos("reliable_deep", subscriber=True).history == HistoryPolicy.KEEP_ALL
    assert qos("reliable_deep").history == HistoryPolicy.KEEP_LAST
    assert qos("reliable_deep").depth == 1000
    assert "subscribers keep_all" in T.markdown_table()


def test_refilled_message_serialises_like_a_fresh_one():
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Float64MultiArray
    reused = None
    for label, data in (("aedist/observation/1;task=a", np.arange(5.0)),
                        ("aedist/reward/1;task=b;terms=x,y", np.array([1.0, 2.0, -0.5])),
                        ("aedist/observation/1;task=a", np.zeros(0))):
        reused = codec.to_msg(label, data, reused)
        fresh = codec.to_msg(label, data)
        # compared decoded, not byte for byte: the CDR alignment padding before the float64
        # array is whatever was in Fast-CDR's buffer (not zeroed), so two serialisations of
        # one message may differ there
        wire = serialize_message(reused)
        assert len(wire) == len(serialize_message(fresh))
        assert deserialize_message(wire, Float64MultiArray) == fresh
        assert len(reused.layout.dim) == 1
