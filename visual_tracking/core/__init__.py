"""ROS-free mathematics of the paper: camera, robot, splines, linearisation, MPC, estimator."""
