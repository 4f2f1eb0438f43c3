"""
Start the rig's nodes in processes of their own, as ``ros2 run`` would; stop them.

A rig whose ``camera_node`` names ``robots`` runs a team: the camera and the simulated rig
once, in the root namespace, and a controller and a trajectory node per robot ``N`` in
namespace ``/N`` (``-r __ns:=/N``), so their topics are ``N/cmd_vel``, ``N/reference`` ...
Each robot is known by its topic prefix: ``'N/'``, or ``''`` for the single robot of a rig
without ``robots``, whose nodes stay in the root namespace.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
from typing import Optional, Sequence

from visual_tracking.demo.params_file import node_parameter
from visual_tracking.nodes.team_start import TEAM_START_REMAP
from visual_tracking.nodes.unknown_parameters import NODE_NAMES
from visual_tracking.parameter_files import PARAMETERS_KEY
from visual_tracking.paths import config_file
import yaml

#: The rig's nodes, in the order they are started: controller_node first, sim_robot_node
#: (the camera and the clock) last.
NODES = tuple(sorted(NODE_NAMES, key=lambda node: (node != 'controller_node',
                                                   node == 'sim_robot_node')))
#: Those of :data:`NODES` that run once per robot, in the robot's namespace.
ROBOT_NODES = ('controller_node', 'trajectory_node')


def use_ros_domain(domain_id: Optional[int], discovery: str = 'LOCALHOST') -> int:
    """
    Set this process's ROS environment for a run on one domain; return its ROS_DOMAIN_ID.

    ``domain_id`` None takes one from the process id (100..199), so that runs side by side
    stay apart. ``LOCALHOST`` lets the node processes started here find each other (they
    inherit the environment), ``OFF`` keeps the nodes to this process. Call it before rclpy
    is imported: rclpy reads the environment at import.
    """
    domain = domain_id if domain_id is not None else 100 + os.getpid() % 100
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    if discovery == 'LOCALHOST':
        # Raw frames between processes need a shared-memory segment larger than one frame.
        os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                              str(config_file('fastdds_large_data.xml')))
    return domain


def node_command(name: str) -> list[str]:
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


def robot_prefixes(rig: Path) -> list[str]:
    """Return the topic prefixes of the rig's robots: ``N/`` per name in camera_node's robots."""
    names = node_parameter(rig, '/camera_node', 'robots', [])
    return [f'{name}/' for name in names] or ['']


def node_names(prefixes: Sequence[str]) -> list[str]:
    """Return the rig's nodes by fully qualified name less the ``/``: ``r1/controller_node``."""
    return [prefix + node for node in NODES
            for prefix in (prefixes if node in ROBOT_NODES else [''])]


def start_nodes(rig: Path, environment: dict, log_directory: Path, real_time_factor: float,
                prefixes: Sequence[str] = ('',), idle: bool = False
                ) -> dict[str, subprocess.Popen]:
    """
    Start the nodes of :func:`node_names` on the parameter file ``rig``.

    Each logs to ``<log_directory>/<name>.log`` (a robot's in its folder: ``r1/...``).
    ``idle``: every trajectory_node starts without its ``trajectory_file``, waiting for goals.
    """
    idle_file = log_directory / 'idle_trajectory_nodes.yaml'
    if idle:
        # A later file beats the rig's own section for the node; a -p value would not.
        idle_file.write_text(yaml.safe_dump({
            f'/{prefix}trajectory_node': {PARAMETERS_KEY: {'trajectory_file': ''}}
            for prefix in prefixes}))
    processes = {}
    for name in node_names(prefixes):
        namespace, _, node = name.rpartition('/')
        arguments = node_command(node) + ['--ros-args']
        if namespace:
            arguments += ['-r', f'__ns:=/{namespace}']
            if node == 'trajectory_node':
                arguments += TEAM_START_REMAP
        arguments += ['--params-file', str(rig)]
        if node == 'sim_robot_node':
            arguments += ['-p', f'real_time_factor:={real_time_factor}']
        if node == 'trajectory_node':
            # The observer starts the references once every node is connected.
            arguments += ['-p', 'autostart:=false']
            if idle:
                arguments += ['--params-file', str(idle_file)]
        log_path = log_directory / f'{name}.log'
        log_path.parent.mkdir(parents=True, exist_ok=True)
        log = open(log_path, 'w')
        processes[name] = subprocess.Popen(arguments, env=environment, stdout=log,
                                           stderr=subprocess.STDOUT)
    return processes


def stop_nodes(processes: dict[str, subprocess.Popen]) -> dict[str, int]:
    """SIGINT every node still running (SIGKILL after 10 s); return their exit codes."""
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
