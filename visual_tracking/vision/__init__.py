"""Marker detection, synthetic camera images and image conversion (ROS-free)."""
