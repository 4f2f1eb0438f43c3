"""
The benchmarks: commands that measure and print a figure, one module each.

* :mod:`.controller` -- ``vt-bench-controller``: a controller step and a whole simulated run;
* :mod:`.detect` -- ``vt-bench-detect``: marker detection speed and accuracy, and a team's;
* :mod:`.latency` -- ``vt-bench-latency``: image stamp -> ``cmd_vel`` through the nodes;
* :mod:`.camera_rate` -- ``vt-bench-camera-rate``: control at 30 fps vs the paper's timer;
* :mod:`.team` -- ``vt-bench-team``: memory and command timing of a team in one process;
* :mod:`.goals` -- ``vt-bench-goals``: goal planning time and planned time to goal;
* :mod:`.report` -- the ending they share: the figures printed as JSON, ``--json OUT``.

Nothing is imported here: latency and team need ROS, the others do not.
"""
