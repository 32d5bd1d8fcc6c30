"""Start the aedist_ros graph as separate processes (for a full ROS 2 install with launch_ros).

    ros2 launch aedist_ros aedist_graph.launch.py params:=<graph.yaml> checkpoint:=<policy>

The same graph runs without launch through the ``bringup`` executable (one process,
MultiThreadedExecutor), which is what this project's machines use.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory("aedist_ros")
    params = LaunchConfiguration("params")
    checkpoint = LaunchConfiguration("checkpoint")
    bag = LaunchConfiguration("bag")
    return LaunchDescription([
        DeclareLaunchArgument("params",
                              default_value=os.path.join(share, "params",
                                                         "graph_tensegrity.yaml"),
                              description="graph params file"),
        DeclareLaunchArgument("checkpoint", description="meta-policy checkpoint"),
        DeclareLaunchArgument("bag", default_value="", description="bag directory to record"),
        Node(package="aedist_ros", executable="sim_node", parameters=[params]),
        Node(package="aedist_ros", executable="policy_node",
             parameters=[params, {"checkpoint": checkpoint}]),
        Node(package="aedist_ros", executable="aedist_node", parameters=[params]),
        Node(package="aedist_ros", executable="recorder_node",
             parameters=[params, {"output": bag}]),
    ])
