"""aedist_ros: transferability metrics (AEDist) for RL policies, MAML, MuJoCo and ROS 2.

Subpackages:
  sim     MuJoCo worlds (6-bar tensegrity, Ant), task families, Gymnasium envs (ROS-free)
  learn   Gaussian policy, sampler, MAML-TRPO, adaptation, experts, transfer metrics (ROS-free)
  metric  AEDist, VAEDist, recurrent AEDist, RBMDist, pairwise matrices (ROS-free)
  bag     rosbag2-compatible MCAP writing and reading (ROS-free)
  ros     topic names, QoS, message codec and parameter defaults shared by the nodes
  nodes   thin rclpy nodes and their console scripts

Importing the package registers the Gymnasium ids (``aedist_ros/Tensegrity-v0``,
``aedist_ros/Ant-v0``, ``aedist_ros/PointGoal-v0``; :mod:`aedist_ros.gym_ids`) without
importing gymnasium itself: they are registered as soon as gymnasium is imported.
"""
from aedist_ros.gym_ids import register_when_imported as _register_when_imported

__version__ = "0.1.0"

_register_when_imported()
