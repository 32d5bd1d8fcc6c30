"""Start the aedist_ros graph as separate processes (for a full ROS 2 install with launch_ros).

    ros2 launch aedist_ros aedist_graph.launch.py checkpoint:=<policy> \\
        [params_file:=<graph.yaml or a name under params/>] [bag:=<bag dir>] \\
        [namespace:=/robot1] [use_sim_time:=true]

The nodes, their start order and their parameter overrides are bringup's
(:func:`aedist_ros.nodes.bringup.graph_plan`): the policy, aedist_node and (with ``bag``) the
recorder, then the sim, which waits until aedist_node (and the recorder) subscribe to its
transitions, the policy to its observations (``min_subscribers``) and the policy's action
writer is matched (``min_action_publishers``), plus ``start_delay_s`` before it steps, as in
bringup. ``namespace`` moves every node and topic; ``use_sim_time``
sets it on every node. The same graph runs without launch through the ``bringup`` executable
(one process), which is the tested way on this project's machines; the structure of this
file is tested against bringup's plan (test/test_launch_file.py).
"""
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: (name, default or None if required, description)
ARGUMENTS = (
    ("checkpoint", None, "meta-policy checkpoint (train_maml)"),
    ("params_file", "graph_tensegrity", "graph params file (a path, or a name under params/)"),
    ("bag", "", "bag directory to record (empty: no recorder)"),
    ("namespace", "", "namespace of every node and topic, e.g. /robot1 (empty: root)"),
    ("use_sim_time", "false", "use_sim_time on every node (they follow the sim's /clock)"),
)


def _truthy(text: str) -> bool:
    value = text.strip().lower()
    if value not in ("true", "false", "1", "0"):
        raise ValueError(f"use_sim_time:={text!r} is not a boolean; use true or false")
    return value in ("true", "1")


def graph_nodes(context):
    """The graph's Node actions for the launch arguments' values."""
    from aedist_ros.nodes.bringup import graph_plan
    from aedist_ros.resources import params_path
    from aedist_ros.ros.topics import check_namespace

    def arg(name):
        return LaunchConfiguration(name).perform(context)

    params_file = params_path(arg("params_file"))
    ns = arg("namespace")
    ns = "" if ns in ("", "/") else check_namespace(ns)
    sim_time = _truthy(arg("use_sim_time"))
    nodes = []
    for executable, overrides in graph_plan(arg("checkpoint"), params_file, arg("bag") or None):
        if sim_time:
            overrides = dict(overrides, use_sim_time=True)
        nodes.append(Node(package="aedist_ros", executable=executable, name=executable,
                          namespace=ns, parameters=[params_file, overrides], output="screen"))
    return nodes


def generate_launch_description():
    """The launch arguments, then the graph's nodes (:func:`graph_nodes`)."""
    declared = [DeclareLaunchArgument(name, description=text) if default is None else
                DeclareLaunchArgument(name, default_value=default, description=text)
                for name, default, text in ARGUMENTS]
    return LaunchDescription([*declared, OpaqueFunction(function=graph_nodes)])
