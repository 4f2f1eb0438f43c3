"""
``vt-demo``: the full closed loop on the simulated rig, every node in a process of its own.

It starts ``sim_robot_node``, ``camera_node``, ``trajectory_node`` and ``controller_node`` as
``ros2 run`` would (their console scripts, with ``--ros-args --params-file``), records the run
to an MCAP file (opens in Foxglove), waits for one full trajectory, stops the nodes with
SIGINT, and prints the paper's metrics (eqs 64-65) at the control sample instants, computed
from the robot's ground truth and from its measured poses, both read back from the recording
as ``vt-report`` reads it. Discovery stays on this machine (``LOCALHOST``) on a domain of its
own.

A team rig (``--robots 3``: config/soccer_rig_3.yaml; or ``--rig FILE`` whose camera_node
names ``robots``) runs the camera and the simulator once and a controller and a trajectory
node per robot ``N`` in namespace ``/N``; all references start together, and each robot's
metrics, samples and node logs go to ``OUTPUT/N/``, beside one figure and one MCAP file.
``--robots 3 --goals`` drives the team by runtime goals instead
(:mod:`visual_tracking.demo.goals`), in one process on simulated time; with ``--processes``
through the nodes started as above, their camera_node's vision, on the wall clock.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import signal
import sys
from typing import Sequence

from visual_tracking.core.controller import ControllerConfig
from visual_tracking.demo.params_file import node_parameter
from visual_tracking.demo.processes import (node_names, robot_prefixes, start_nodes,
                                            stop_nodes, use_ros_domain)
from visual_tracking.paths import config_file

#: The shipped simulated rigs, by number of robots.
RIGS = {1: 'sim_rig.yaml', 3: 'soccer_rig_3.yaml'}
#: Wall-clock limits (s): of a run of the references; of four rounds of goals on wall time.
TIMEOUT = 180.0
GOALS_TIMEOUT = 400.0


def _sample_time(rig: Path, prefix: str) -> float:
    """Return the Ts (s) of the robot's controller: the rig file's, else the default."""
    return float(node_parameter(rig, f'/{prefix}controller_node', 'sample_time',
                                ControllerConfig().sample_time))


def _image_size(rig: Path) -> tuple[int, int]:
    """Return the simulated camera's image size (px): the rig file's, else the node's."""
    from visual_tracking.nodes.sim_robot_node import SIM_PARAMETERS
    defaults = {spec.name: spec.default for spec in SIM_PARAMETERS}
    return tuple(int(node_parameter(rig, '/sim_robot_node', name, defaults[name]))
                 for name in ('image_width', 'image_height'))


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'{value} is not a positive number')
    return value


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='vt-demo',
                                     description=__doc__.strip().splitlines()[0])
    rigs = parser.add_mutually_exclusive_group()
    rigs.add_argument('--robots', type=int, choices=sorted(RIGS), default=1,
                      help='robots on the shipped simulated rig: '
                      + ', '.join(f'{count} ({name})' for count, name in RIGS.items()))
    rigs.add_argument('--rig', default=None,
                      help="ROS parameter file; a team's robots are camera_node's robots")
    parser.add_argument('--output', default='demo_output', help='folder for plot, MCAP, logs')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: from the process id, 100..199)')
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='simulated seconds per wall second')
    parser.add_argument('--timeout', type=float, default=None,
                        help='wall-clock limit (s); default 180, with --goals --processes 400')
    parser.add_argument('--goals', action='store_true',
                        help='a team driven by runtime goals from a scripted strategy, in one '
                        'process on simulated time (demo/goals.py)')
    parser.add_argument('--processes', action='store_true',
                        help='with --goals: every node a process of its own, the markers seen '
                        "by camera_node's vision, on the wall clock (--real-time-factor)")
    parser.add_argument('--seed', type=int, default=0, help="the strategy's seed (--goals)")
    parser.add_argument('--rounds', type=_positive, default=None,
                        help="the strategy's first N rounds of goals (--goals; default all)")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; exit 0 when the loop ran every robot's whole trajectory."""
    args = _arguments(argv)
    rig = Path(args.rig) if args.rig else config_file(RIGS[args.robots])
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    if args.processes and not args.goals:
        print('vt-demo: --processes is for --goals (the other demos always run processes)',
              file=sys.stderr)
        return 2
    if args.goals:
        if not robot_prefixes(rig)[0]:
            print('vt-demo: --goals needs a team rig (--robots 3)', file=sys.stderr)
            return 2
        if not args.processes:
            # One process: its nodes talk to each other and to no one else.
            use_ros_domain(args.domain_id, 'OFF')
            from visual_tracking.demo.goals import run_goals, Team
            return run_goals(Team(rig), output, args.seed, args.rounds)
        domain = use_ros_domain(args.domain_id)
        from visual_tracking.demo.goals import ProcessTeam, run_goals
        print(f'vt-demo: starting {", ".join(node_names(robot_prefixes(rig)))} on '
              f'ROS_DOMAIN_ID={domain} (logs in {output}/)', flush=True)
        team = ProcessTeam(rig, output, args.real_time_factor,
                           GOALS_TIMEOUT if args.timeout is None else args.timeout)
        return run_goals(team, output, args.seed, args.rounds)
    domain = use_ros_domain(args.domain_id)
    # rclpy reads the environment at import.
    from visual_tracking.demo.observer import observe
    prefixes = robot_prefixes(rig)
    sample_times = {prefix: _sample_time(rig, prefix) for prefix in prefixes}
    print(f'vt-demo: starting {", ".join(node_names(prefixes))} on ROS_DOMAIN_ID={domain} '
          f'(logs in {output}/)')
    processes = start_nodes(rig, dict(os.environ), output, args.real_time_factor, prefixes)
    try:
        wall_seconds = observe(output / 'run.mcap', processes,
                               TIMEOUT if args.timeout is None else args.timeout, prefixes)
    finally:
        codes = stop_nodes(processes)
    failed = {name: code for name, code in codes.items() if code not in (0, -signal.SIGINT)}
    from visual_tracking.demo.recorded import GROUND_TRUTH, MEASURED
    from visual_tracking.demo.report import read_runs, write_run
    robots = {} if wall_seconds is None else read_runs(output / 'run.mcap', sample_times)
    if (failed or set(robots) != set(prefixes)
            or any(set(runs) != {GROUND_TRUTH, MEASURED} for runs in robots.values())):
        print(f'vt-demo: the loop did not complete (exit codes {codes}); see {output}/*.log',
              file=sys.stderr)
        return 1
    from visual_tracking.sim.plots import plot_recorded_run
    plot_recorded_run({prefix: runs[GROUND_TRUTH] for prefix, runs in robots.items()},
                      output / 'demo.png', image_size=_image_size(rig))
    for prefix, runs in robots.items():
        robot = prefix.rstrip('/')
        truth = runs[GROUND_TRUTH]
        print(f'vt-demo: {robot + ": " if robot else ""}tracked {truth.duration:.1f} s of '
              f'reference in {wall_seconds:.1f} s wall time, {len(truth.command_times)} commands')
        write_run(truth, output / prefix, robot, 'vt-demo')
        write_run(runs[MEASURED], output / prefix, robot, 'vt-demo', '_measured')
    print(f'vt-demo: wrote {output / "demo.png"}, {output / "run.mcap"} (Foxglove, vt-report), '
          + ', '.join(f'{output / prefix}/metrics[_measured].json, samples[_measured].csv'
                      for prefix in robots))
    return 0
