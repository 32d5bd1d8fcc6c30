"""run_nodes: a SIGINT's context shutdown that reaches the executor as rcl's 'context is not
valid' error (the race seen in test_graph_recorder) is a normal stop; other errors are not."""
import pytest
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node

import graph_utils  # noqa: F401  (isolated ROS_DOMAIN_ID, localhost discovery)
from aedist_ros.nodes import common

closed = []


class _Probe(Node):
    def __init__(self):
        super().__init__("run_nodes_probe")

    def close(self):
        closed.append(True)


def _spin_then(exc_factory, shutdown):
    def spin(self):
        if shutdown:
            rclpy.shutdown()
        raise exc_factory()
    return spin


def test_shutdown_race_in_spin_is_a_normal_stop(monkeypatch):
    closed.clear()
    monkeypatch.setattr(common.MultiThreadedExecutor, "spin",
                        _spin_then(lambda: RCLError("failed to initialize wait set: the given "
                                                    "context is not valid"), True))
    assert common.run_nodes([_Probe], ["probe"]) == 0
    assert closed == [True] and not rclpy.ok()


def test_an_rcl_error_while_the_context_is_valid_is_raised(monkeypatch):
    closed.clear()
    monkeypatch.setattr(common.MultiThreadedExecutor, "spin",
                        _spin_then(lambda: RCLError("something else"), False))
    with pytest.raises(RCLError, match="something else"):
        common.run_nodes([_Probe], ["probe"])
    assert closed == [True] and not rclpy.ok()
