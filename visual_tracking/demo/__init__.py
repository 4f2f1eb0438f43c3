"""
The demo and the tools that drive the nodes: everything that starts, records or measures them.

* :mod:`.run` -- ``vt-demo`` (also ``python -m visual_tracking.demo``): the closed loop on the
  simulated rig, every node in a process of its own (``--robots 3``: the soccer team);
* :mod:`.processes` -- starting the nodes as ``ros2 run`` would, and stopping them;
* :mod:`.params_file` -- reading a node's parameter from the rig's ROS parameter file;
* :mod:`.observer` -- the demo's observer node, which records the run and starts it;
* :mod:`.record` -- ``vt-record``: recording a run, simulated or real, to MCAP;
* :mod:`.report` -- ``vt-report``: the metrics and figure of a recording (also vt-demo's);
* :mod:`.recording` -- MCAP files that Foxglove and rosbag2 open, and reading them back;
* :mod:`.recorded` -- metrics of a recorded run (eqs 64-65), ROS-free.

The benchmarks that drive the nodes are in :mod:`visual_tracking.bench`.

Nothing is imported here: the demo sets the ROS environment before anything imports rclpy.
"""
