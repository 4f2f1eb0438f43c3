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
import shutil
import signal
import subprocess
import sys
from typing import Sequence

from visual_tracking.paths import config_file

NODES = ('controller_node', 'camera_node', 'trajectory_node', 'sim_robot_node')
RECORDED_TOPICS = ('cmd_vel', 'marker_pose', 'ground_truth', 'ground_truth_image',
                   'tracking_error', 'reference', 'reference_path')


def _executable(name: str) -> list[str]:
    """
    Find how to start a node, as ``ros2 run`` would.

    Next to this interpreter (pip install), in the package's lib folder (colcon install
    space), or on PATH.
    """
    candidates = [Path(sys.executable).with_name(name)]
    try:
        from ament_index_python.packages import get_package_prefix
        candidates.append(Path(get_package_prefix('visual_tracking')) / 'lib' / 'visual_tracking'
                          / name)
    except (ImportError, LookupError, OSError):
        pass
    for candidate in candidates:
        if candidate.exists():
            return [str(candidate)]
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'{name} is not installed (pip install . or colcon build)')
    return [found]


def _start_nodes(rig: Path, environment: dict, log_directory: Path,
                 real_time_factor: float) -> dict[str, subprocess.Popen]:
    processes = {}
    for name in NODES:
        arguments = _executable(name) + ['--ros-args', '--params-file', str(rig)]
        if name == 'sim_robot_node':
            arguments += ['-p', f'real_time_factor:={real_time_factor}']
        if name == 'trajectory_node':
            # The observer starts the reference once every node is connected.
            arguments += ['-p', 'autostart:=false']
        log = open(log_directory / f'{name}.log', 'w')
        processes[name] = subprocess.Popen(arguments, env=environment, stdout=log,
                                           stderr=subprocess.STDOUT)
    return processes


def _stop_nodes(processes: dict[str, subprocess.Popen]) -> dict[str, int]:
    for process in processes.values():
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    codes = {}
    for name, process in processes.items():
        try:
            codes[name] = process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            codes[name] = process.wait()
    return codes


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; exit 0 when the loop ran the whole trajectory."""
    parser = argparse.ArgumentParser(prog='vt-demo', description=__doc__.splitlines()[0])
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
    from visual_tracking.demo_observer import observe  # rclpy reads the environment at import
    print(f'vt-demo: starting {", ".join(NODES)} on ROS_DOMAIN_ID={domain} '
          f'(logs in {output}/)')
    processes = _start_nodes(rig, dict(os.environ), output, args.real_time_factor)
    try:
        run = observe(output / 'run.mcap', processes, args.timeout)
    finally:
        codes = _stop_nodes(processes)
    failed = {name: code for name, code in codes.items() if code not in (0, -signal.SIGINT)}
    if failed or run is None:
        print(f'vt-demo: the loop did not complete (exit codes {codes}); see {output}/*.log',
              file=sys.stderr)
        return 1
    from visual_tracking.sim.plots import plot_recorded_run
    metrics = run.metrics()
    plot_recorded_run(run, output / 'demo.png')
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


if __name__ == '__main__':
    sys.exit(main())
