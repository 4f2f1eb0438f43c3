"""Closed-loop simulation of the robot, the camera and the controller (no ROS)."""
