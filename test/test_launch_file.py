"""launch/aedist_graph.launch.py against bringup, with a stub of the launch / launch_ros API
(neither is installable from PyPI): it declares the arguments, and for given argument values
the same nodes in the same order, with bringup's parameter overrides, namespace, use_sim_time
and (no) remappings as :func:`aedist_ros.nodes.bringup.graph_plan`."""
import importlib.util
import os
import sys
import types

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LAUNCH = os.path.join(ROOT, "launch", "aedist_graph.launch.py")


class _Recorded:
    """A stub action: keeps its constructor arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context.values[self.args[0]]


@pytest.fixture
def launch_module(monkeypatch):
    """Import the launch file with stub ``launch`` and ``launch_ros`` packages."""
    stubs = {
        "launch": {"LaunchDescription": type("LaunchDescription", (_Recorded,), {})},
        "launch.actions": {n: type(n, (_Recorded,), {})
                           for n in ("DeclareLaunchArgument", "OpaqueFunction")},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": type("Node", (_Recorded,), {})},
    }
    for name, attrs in stubs.items():
        mod = types.ModuleType(name)
        mod.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, mod)
    spec = importlib.util.spec_from_file_location("aedist_graph_launch", LAUNCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _checkpoint(path):
    from aedist_ros.learn.checkpoint import save_checkpoint
    from aedist_ros.learn.policy import GaussianMLPPolicy
    save_checkpoint(str(path), GaussianMLPPolicy(2, 2, hidden=(8,)),
                    config={"family": "point_goal"})
    return str(path)


def _nodes(module, **values):
    desc = module.generate_launch_description()
    entities = desc.args[0]
    declared = {e.args[0]: e.kwargs for e in entities if type(e).__name__ ==
                "DeclareLaunchArgument"}
    opaque = [e for e in entities if type(e).__name__ == "OpaqueFunction"]
    assert len(opaque) == 1
    args = {n: kw.get("default_value") for n, kw in declared.items()}
    args.update(values)
    context = types.SimpleNamespace(values=args)
    return declared, opaque[0].kwargs["function"](context)


def test_declares_the_arguments(launch_module):
    declared, _ = _nodes(launch_module, checkpoint="x")
    assert set(declared) == {"checkpoint", "params_file", "bag", "namespace", "use_sim_time"}
    assert "default_value" not in declared["checkpoint"]          # required
    assert declared["use_sim_time"]["default_value"] == "false"
    assert all(kw.get("description") for kw in declared.values())


@pytest.mark.parametrize("bag, namespace, sim_time", [
    ("", "", "false"), ("run_bag", "/robot1", "true"), ("b", "robot2", "false")])
def test_declares_bringups_nodes_parameters_and_remappings(launch_module, tmp_path, bag,
                                                           namespace, sim_time):
    from aedist_ros.nodes.bringup import graph_plan
    from aedist_ros.resources import params_path

    ckpt = _checkpoint(tmp_path / "p.safetensors")
    params = params_path("graph_tensegrity")
    _, nodes = _nodes(launch_module, checkpoint=ckpt, bag=bag, namespace=namespace,
                      use_sim_time=sim_time)
    plan = graph_plan(ckpt, params, bag or None)
    assert [n.kwargs["executable"] for n in nodes] == [e for e, _ in plan]
    want_ns = "" if not namespace else "/" + namespace.lstrip("/")
    for node, (executable, overrides) in zip(nodes, plan):
        kw = node.kwargs
        assert kw["package"] == "aedist_ros" and kw["name"] == executable
        assert kw["namespace"] == want_ns
        file_, given = kw["parameters"]
        assert file_ == params
        expected = dict(overrides, use_sim_time=True) if sim_time == "true" else overrides
        assert given == expected
        assert "remappings" not in kw and "arguments" not in kw     # bringup remaps nothing
    sim = nodes[-1].kwargs["parameters"][1]
    assert sim["min_subscribers"] == (2 if bag else 1) and sim["start_delay_s"] > 0
    assert sim["min_action_publishers"] == 1
    assert ("recorder_node" in [n.kwargs["executable"] for n in nodes]) == bool(bag)


def test_bringup_builds_the_same_plan(monkeypatch, tmp_path):
    """bringup constructs exactly graph_plan's nodes and overrides (node classes stubbed)."""
    import rclpy
    from aedist_ros.nodes import bringup, aedist_node, policy_node, recorder_node, sim_node

    built = []

    class Stop(Exception):
        pass

    def fake(executable):
        class Fake:
            def __init__(self, parameter_overrides):
                built.append((executable, {p.name: p.value for p in parameter_overrides}))
                if executable == "sim_node":
                    raise Stop
        return Fake
    for mod, cls, exe in ((policy_node, "PolicyNode", "policy_node"),
                          (aedist_node, "AEDistNode", "aedist_node"),
                          (recorder_node, "RecorderNode", "recorder_node"),
                          (sim_node, "SimNode", "sim_node")):
        monkeypatch.setattr(mod, cls, fake(exe))
    monkeypatch.setattr(rclpy, "init", lambda args=None: None)
    ckpt = _checkpoint(tmp_path / "p.safetensors")
    with pytest.raises(Stop):
        bringup.run(["--checkpoint", ckpt, "--bag", str(tmp_path / "bag")])
    from aedist_ros.resources import params_path
    assert built == bringup.graph_plan(ckpt, params_path("graph_tensegrity"),
                                       str(tmp_path / "bag"))


def test_invalid_namespace_and_use_sim_time_are_clear_errors(launch_module):
    with pytest.raises(ValueError, match="invalid namespace '/1robot'"):
        _nodes(launch_module, checkpoint="x", namespace="/1robot")
    with pytest.raises(ValueError, match="use_sim_time:='yes' is not a boolean"):
        _nodes(launch_module, checkpoint="x", use_sim_time="yes")
