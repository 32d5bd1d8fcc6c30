"""Experiments built on the project's ROS-free cores (see :mod:`aedist_ros.experiments.sanity`)."""
