"""
``vt-demo``: the full closed loop on the simulated rig, four nodes in four processes.

It starts ``sim_robot_node``, ``camera_node``, ``trajectory_node`` and ``controller_node`` as
``ros2 run`` would (their console scripts, with ``--ros-args --params-file``), records the run
to an MCAP file (opens in Foxglove), waits for one full trajectory, stops the nodes with
SIGINT, and prints the paper's metrics (eqs 64-65) computed from the robot's ground truth at
the control sample instants. Discovery stays on this machine (``LOCALHOST``) on a domain of
its own.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import signal
import sys
from typing import Sequence

from visual_tracking.core.controller import ControllerConfig
from visual_tracking.demo.processes import NODES, start_nodes, stop_nodes
from visual_tracking.demo.rig import node_parameter
from visual_tracking.paths import config_file


def _sample_time(rig: Path) -> float:
    """Return the controller's sample time Ts (s): the rig file's, else the default."""
    return float(node_parameter(rig, '/controller_node', 'sample_time',
                                ControllerConfig().sample_time))


def _image_size(rig: Path) -> tuple[int, int]:
    """Return the simulated camera's image size (px): the rig file's, else the node's."""
    from visual_tracking.nodes.sim_robot_node import SIM_PARAMETERS
    defaults = {spec.name: spec.default for spec in SIM_PARAMETERS}
    return tuple(int(node_parameter(rig, '/sim_robot_node', name, defaults[name]))
                 for name in ('image_width', 'image_height'))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; exit 0 when the loop ran the whole trajectory."""
    parser = argparse.ArgumentParser(prog='vt-demo',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--rig', default=None, help='ROS parameter file (default: sim_rig.yaml)')
    parser.add_argument('--output', default='demo_output', help='folder for plot, MCAP, logs')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: from the process id, 100..199)')
    parser.add_argument('--real-time-factor', type=float, default=1.0,
                        help='simulated seconds per wall second')
    parser.add_argument('--timeout', type=float, default=180.0, help='wall-clock limit (s)')
    args = parser.parse_args(argv)
    rig = Path(args.rig) if args.rig else config_file('sim_rig.yaml')
    output = Path(args.output)
    output.mkdir(parents=True, exist_ok=True)
    domain = args.domain_id if args.domain_id is not None else 100 + os.getpid() % 100
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    # Raw frames between processes need a shared-memory segment larger than one frame.
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                          str(config_file('fastdds_large_data.xml')))
    # rclpy reads the environment at import.
    from visual_tracking.demo.observer import observe
    sample_time = _sample_time(rig)
    print(f'vt-demo: starting {", ".join(NODES)} on ROS_DOMAIN_ID={domain} '
          f'(logs in {output}/)')
    processes = start_nodes(rig, dict(os.environ), output, args.real_time_factor)
    try:
        run = observe(output / 'run.mcap', processes, args.timeout, sample_time)
    finally:
        codes = stop_nodes(processes)
    failed = {name: code for name, code in codes.items() if code not in (0, -signal.SIGINT)}
    if failed or run is None:
        print(f'vt-demo: the loop did not complete (exit codes {codes}); see {output}/*.log',
              file=sys.stderr)
        return 1
    from visual_tracking.sim.plots import plot_recorded_run
    metrics = run.metrics()
    plot_recorded_run(run, output / 'demo.png', image_size=_image_size(rig))
    (output / 'metrics.json').write_text(json.dumps(metrics, indent=2))
    run.write_csv(output / 'samples.csv')
    print(f'vt-demo: tracked {run.duration:.1f} s of reference in '
          f'{run.wall_seconds:.1f} s wall time, {len(run.command_times)} commands')
    print('metrics (eqs 64-65, true robot vs reference at the sample instants):')
    for name, value in metrics.items():
        print(f'  {name:>20}: {value:.4g}')
    print(f'vt-demo: wrote {output / "demo.png"}, {output / "run.mcap"} (Foxglove), '
          f'{output / "metrics.json"}, {output / "samples.csv"}')
    return 0
