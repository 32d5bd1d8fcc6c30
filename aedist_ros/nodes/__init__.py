"""Thin rclpy nodes over the ROS-free cores; one node class per module plus ``main()``."""
