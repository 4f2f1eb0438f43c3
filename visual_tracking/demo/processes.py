"""Start the rig's four nodes in processes of their own, as ``ros2 run`` would; stop them."""

from __future__ import annotations

from pathlib import Path
import shutil
import signal
import subprocess
import sys

NODES = ('controller_node', 'camera_node', 'trajectory_node', 'sim_robot_node')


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


def start_nodes(rig: Path, environment: dict, log_directory: Path,
                real_time_factor: float) -> dict[str, subprocess.Popen]:
    """Start :data:`NODES` on the parameter file ``rig``, each logging to ``<name>.log``."""
    processes = {}
    for name in NODES:
        arguments = node_command(name) + ['--ros-args', '--params-file', str(rig)]
        if name == 'sim_robot_node':
            arguments += ['-p', f'real_time_factor:={real_time_factor}']
        if name == 'trajectory_node':
            # The observer starts the reference once every node is connected.
            arguments += ['-p', 'autostart:=false']
        log = open(log_directory / f'{name}.log', 'w')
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
