"""
``vt-bench-team``: what a simulated team costs in one process (``vt-rig``) and in many.

``vt-bench-rig`` is its old name, kept for one release.

For each team size N (default 1, 3 and 6 robots) it writes a parameter file: sim_rig.yaml's
camera and simulator for N robots ``r1`` ... ``rN``, each carrying DICT_4X4_50 tag ``k`` (ids
1..N: unlike the three disc colours they tell six robots apart), 12 cm wide; robot k follows
the circle lap of config/soccer_r1.yaml turned by ``(k - 1) 360/N`` deg about the circle's
centre, from its start; every ``/N/controller_node`` has sim_rig.yaml's tuning (one
``/**/controller_node`` section). The team runs twice, each for ``--seconds`` of wall time
once every robot is commanded, the simulator at real-time factor 1:

* ``vt-rig --sim``: one process, one multi-threaded executor. Resident memory (VmRSS) at
  the end and its peak (VmHWM) from ``/proc/PID/status``, in MiB (1024 KiB);
  per added robot = (RSS(N) - RSS(1)) / (N - 1), the issue's goal is at most 40 MiB;
* a process per node, as vt-demo starts them: the sum of their RSS (which counts the
  libraries they share once per process) and of their PSS (``/proc/PID/smaps_rollup``:
  shared pages divided among the processes that map them).

A probe (a node of this process, on its own context, on simulated time) records each robot's
``/N/cmd_vel`` arrivals and its ``/N/tracking_error`` (Vector3Stamped: z = |e| px, stamped
with the controller's clock when it steps). Per robot: the median and largest interval (s of
simulated time) between commands as they arrive, against ``sample_time``; the largest
interval between the controller's own steps (the stamps: free of the probe's delays); and
the mean |e| over the second half of the run. The simulator advances one step per timer tick,
so on a loaded machine simulated time runs slower than the wall clock: the rate is printed.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from typing import Sequence

from visual_tracking.bench.report import add_json_option, report, run_renamed
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.demo.params_file import node_parameter
from visual_tracking.demo.processes import (node_command, robot_prefixes, start_nodes,
                                            stop_nodes, use_ros_domain)
from visual_tracking.parameter_files import PARAMETERS_KEY
from visual_tracking.paths import config_file
import yaml

#: The issue's goal: each robot beyond the first costs at most this in one process (MiB).
GOAL_MIB = 40.0
#: Half the side of each robot's tag (m): 12 cm tags, ~26 px in the simulated image.
TAG_RADIUS = 0.06
#: Simulated seconds per wall second: the team runs as it would on the real rig.
REAL_TIME_FACTOR = 1.0
#: Wall seconds the team may take to come up before every robot is commanded.
STARTUP_TIMEOUT = 120.0
#: The parameters of sim_rig.yaml's simulator that describe its one robot.
SINGLE_ROBOT_KEYS = ('initial_pose', 'marker_colour_bgr')


def turned_lap(scenario: dict, phase: float) -> dict:
    """
    Return the scenario's lap turned by ``phase`` rad about its circle's centre.

    The lap's waypoints are its quarter points (the last repeats the first), so their mean
    is the centre c; each position p becomes c + R(phase) (p - c) and each heading grows by
    ``phase``. Speeds and durations are unchanged.
    """
    trajectory = scenario['trajectory']
    points = [waypoint['position'] for waypoint in trajectory['waypoints'][:-1]]
    centre = [sum(point[axis] for point in points) / len(points) for axis in (0, 1)]
    cos, sin = math.cos(phase), math.sin(phase)
    waypoints = []
    for waypoint in trajectory['waypoints']:
        dx, dy = (waypoint['position'][axis] - centre[axis] for axis in (0, 1))
        waypoints.append(dict(waypoint,
                              position=[round(centre[0] + cos * dx - sin * dy, 6),
                                        round(centre[1] + sin * dx + cos * dy, 6)],
                              heading=round(waypoint['heading'] + phase, 6)))
    return {'trajectory': dict(trajectory, waypoints=waypoints)}


def team_rig(folder: Path, count: int) -> Path:
    """Write the parameter file (and each robot's lap) of a ``count``-robot team into folder."""
    base = yaml.safe_load(config_file('sim_rig.yaml').read_text(encoding='utf-8'))
    lap = yaml.safe_load(config_file('soccer_r1.yaml').read_text(encoding='utf-8'))
    robots = [f'r{number}' for number in range(1, count + 1)]
    simulator = {key: value for key, value in base['sim_robot_node'][PARAMETERS_KEY].items()
                 if key not in SINGLE_ROBOT_KEYS}
    # Copies of the list: yaml would write one list twice as an anchor, which rcl refuses.
    simulator.update(robots=list(robots), real_time_factor=REAL_TIME_FACTOR)
    camera = dict(base['camera_node'][PARAMETERS_KEY], robots=list(robots))
    rig = {'/**': base['/**'], 'sim_robot_node': {PARAMETERS_KEY: simulator},
           'camera_node': {PARAMETERS_KEY: camera},
           '/**/controller_node': base['controller_node'],
           '/**/trajectory_node': base['trajectory_node']}
    for index, robot in enumerate(robots):
        scenario = turned_lap(lap, 2.0 * math.pi * index / count)
        lap_file = folder / f'{robot}_lap.yaml'
        lap_file.write_text(yaml.safe_dump(scenario), encoding='utf-8')
        start = scenario['trajectory']['waypoints'][0]
        simulator[robot] = {'initial_pose': [*start['position'], start['heading']],
                            'aruco_id': index + 1, 'marker_radius': TAG_RADIUS}
        camera[robot] = {'marker_type': 'aruco', 'aruco_id': index + 1}
        rig[f'/{robot}/trajectory_node'] = {PARAMETERS_KEY: {'trajectory_file': str(lap_file)}}
    path = folder / f'team_{count}.yaml'
    path.write_text(yaml.safe_dump(rig, sort_keys=False), encoding='utf-8')
    return path


def memory_kib(pid: int, key: str, table: str = 'status') -> int:
    """Return the field ``key`` (``VmRSS``, ``VmHWM``; ``Pss`` of ``smaps_rollup``), KiB."""
    for line in Path(f'/proc/{pid}/{table}').read_text().splitlines():
        if line.startswith(f'{key}:'):
            return int(line.split()[1])
    raise KeyError(f'{key} not in /proc/{pid}/{table}')


def cpu_seconds(pid: int) -> float:
    """Return the CPU time (user + system, s) process ``pid`` has used: /proc/PID/stat."""
    # Fields after the parenthesised command name: utime and stime are the 12th and 13th.
    fields = Path(f'/proc/{pid}/stat').read_text().rpartition(')')[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class Probe:
    """A node on its own context and simulated time: each robot's commands and errors."""

    def __init__(self, robots: Sequence[str]) -> None:
        # Imported here: rclpy reads the discovery environment main() sets.
        from geometry_msgs.msg import TwistStamped, Vector3Stamped
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from std_srvs.srv import Trigger

        self.context = Context()
        rclpy.init(args=[], context=self.context)
        self.node = rclpy.create_node('team_bench_probe', context=self.context,
                                      parameter_overrides=[Parameter('use_sim_time',
                                                                     value=True)])
        self.robots = list(robots)
        #: Per robot: the simulated time (s) of each cmd_vel's arrival.
        self.commands: dict[str, list[float]] = {robot: [] for robot in robots}
        #: Per robot: (controller's stamp, simulated s; |e| px) of each tracking_error.
        self.errors: dict[str, list[tuple[float, float]]] = {robot: [] for robot in robots}
        self.starts = {robot: self.node.create_client(Trigger, f'/{robot}/trajectory_node/start')
                       for robot in robots}
        self._trigger = Trigger.Request
        for robot in robots:
            self.node.create_subscription(TwistStamped, f'/{robot}/cmd_vel',
                                          lambda _, robot=robot: self.commands[robot].append(
                                              self.now()), 10)
            self.node.create_subscription(Vector3Stamped, f'/{robot}/tracking_error',
                                          lambda message, robot=robot: self._error(robot,
                                                                                   message), 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def now(self) -> float:
        """Return the simulated time (s): the newest /clock received."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _error(self, robot: str, message) -> None:
        stamp = message.header.stamp
        self.errors[robot].append((stamp.sec + stamp.nanosec * 1e-9, message.vector.z))

    def connected(self) -> bool:
        """Whether every robot's trajectory service, controller, camera and simulator are up."""
        node = self.node
        return all(self.starts[robot].service_is_ready()
                   and node.count_publishers(f'/{robot}/cmd_vel') >= 1
                   and node.count_subscribers(f'/{robot}/cmd_vel') >= 2  # simulator, probe
                   and node.count_publishers(f'/{robot}/marker_pose') >= 1
                   for robot in self.robots)

    def start_references(self) -> None:
        """Start every robot's reference at once (``/N/trajectory_node/start``)."""
        for client in self.starts.values():
            client.call_async(self._trigger())

    def spin_until(self, predicate, timeout: float,
                   processes: Sequence[subprocess.Popen]) -> bool:
        """Spin until ``predicate()``; False after ``timeout`` s or once a process ended."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline or any(process.poll() is not None
                                                  for process in processes):
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def run_team(processes: dict[str, subprocess.Popen], robots: Sequence[str], seconds: float,
             start_references: bool) -> dict:
    """
    Watch the running team for ``seconds`` once every robot is commanded; stop it.

    With ``start_references`` the probe starts them once every node is connected (the nodes
    were started with autostart off). Returns the summed VmRSS, VmHWM and Pss (KiB) read at
    the end, the probe's records, the window's (wall s, simulated s, CPU s of the team), the
    exit codes and whether the whole run happened.
    """
    probe = Probe(robots)
    alive = list(processes.values())
    window = None
    try:
        complete = (not start_references
                    or probe.spin_until(probe.connected, STARTUP_TIMEOUT, alive))
        if complete and start_references:
            probe.start_references()
        complete = complete and probe.spin_until(lambda: all(probe.commands.values()),
                                                 STARTUP_TIMEOUT, alive)
        if complete:
            begin, end = _usage(probe, alive), time.monotonic() + seconds
            complete = probe.spin_until(lambda: time.monotonic() > end, seconds + 1.0, alive)
        if complete:
            window = [later - earlier for earlier, later in zip(begin, _usage(probe, alive))]
        memory = {key: sum(memory_kib(process.pid, key, table) for process in alive
                           if process.poll() is None)
                  for key, table in (('VmRSS', 'status'), ('VmHWM', 'status'),
                                     ('Pss', 'smaps_rollup'))}
    finally:
        codes = stop_nodes(processes)
        probe.close()
    complete = complete and all(code in (0, -signal.SIGINT) for code in codes.values())
    return dict(memory, commands=probe.commands, errors=probe.errors, window=window,
                codes=codes, complete=complete)


def _usage(probe: Probe, processes: Sequence[subprocess.Popen]) -> tuple[float, float, float]:
    """Return the wall clock, the simulated clock and the CPU time the processes used (s)."""
    return (time.monotonic(), probe.now(),
            sum(cpu_seconds(process.pid) for process in processes))


def timing_table(run: dict, rig: Path) -> list[str]:
    """Return the team's pace and, per robot, Ts, command intervals (s simulated), steps, |e|."""
    lines = ['  the team never ran']
    if run['window'] is not None:
        wall, simulated, cpu = run['window']
        lines = [f'  over {wall:.1f} s: simulated time ran at {simulated / wall:.2f} x the wall '
                 f'clock; the team used {cpu / wall:.2f} cores, {cpu / simulated:.2f} CPU s per '
                 'simulated s']
    lines.append(f'  {"robot":<6}{"Ts (s)":>8}{"commands":>10}{"interval median":>17}'
                 f'{"max (s)":>9}{"step max (s)":>14}{"|e| 2nd half (px)":>19}')
    for robot, arrivals in run['commands'].items():
        sample_time = node_parameter(rig, f'/{robot}/controller_node', 'sample_time',
                                     ControllerConfig().sample_time)
        intervals = [later - earlier for earlier, later in zip(arrivals, arrivals[1:])] or [0.0]
        stamps = [stamp for stamp, _ in run['errors'][robot]]
        steps = [later - earlier for earlier, later in zip(stamps, stamps[1:])] or [0.0]
        errors = [error for _, error in run['errors'][robot]]
        second_half = errors[len(errors) // 2:] or [math.nan]
        lines.append(f'  {robot:<6}{sample_time:>8.3f}{len(arrivals):>10}'
                     f'{statistics.median(intervals):>17.3f}{max(intervals):>9.3f}'
                     f'{max(steps):>14.3f}{statistics.fmean(second_half):>19.2f}')
    return lines


def bench(folder: Path, count: int, seconds: float) -> tuple[dict, dict]:
    """Run the ``count``-robot team in one process, then a process per node; print timing."""
    rig = team_rig(folder, count)
    robots = [prefix.rstrip('/') for prefix in robot_prefixes(rig)]
    logs = folder / f'team_{count}'
    logs.mkdir(exist_ok=True)
    with open(logs / 'vt-rig.log', 'w') as log:
        rig_process = subprocess.Popen(node_command('vt-rig') + [
            '--sim', '--ros-args', '--params-file', str(rig)], stdout=log,
            stderr=subprocess.STDOUT)
    together = run_team({'vt-rig': rig_process}, robots, seconds, start_references=False)
    print(f'{count} robots, one process (vt-rig --sim):')
    print('\n'.join(timing_table(together, rig)))
    processes = start_nodes(rig, dict(os.environ), logs, REAL_TIME_FACTOR,
                            robot_prefixes(rig))
    apart = run_team(processes, robots, seconds, start_references=True)
    print(f'{count} robots, {len(processes)} processes:')
    print('\n'.join(timing_table(apart, rig)))
    return together, apart


def per_added_robot(runs: dict[int, tuple[dict, dict]]) -> dict[int, float]:
    """Return, per team size N > 1, (RSS(N) - RSS(1)) / (N - 1) of the one process (MiB)."""
    if 1 not in runs:
        return {}
    single = runs[1][0]['VmRSS']
    return {count: (together['VmRSS'] - single) / (count - 1) / 1024
            for count, (together, _) in runs.items() if count > 1}


def memory_table(runs: dict[int, tuple[dict, dict]]) -> list[str]:
    """Return the memory table: one process's RSS, peak, cost per added robot; the others'."""
    lines = [f'{"robots":>6}{"one process RSS":>17}{"peak":>8}{"per added robot":>17}'
             f'{"processes RSS":>15}{"PSS":>8}   (MiB)']
    costs = per_added_robot(runs)
    for count, (together, apart) in sorted(runs.items()):
        added = f'{costs[count]:.1f}' if count in costs else '-'
        lines.append(f'{count:>6}{together["VmRSS"] / 1024:>17.1f}'
                     f'{together["VmHWM"] / 1024:>8.1f}{added:>17}'
                     f'{apart["VmRSS"] / 1024:>15.1f}{apart["Pss"] / 1024:>8.1f}')
    return lines


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='vt-bench-team',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--robots', type=int, nargs='+', default=[1, 3, 6],
                        help='team sizes (1 is needed for the cost per added robot)')
    parser.add_argument('--seconds', type=float, default=15.0,
                        help='wall seconds of each run once every robot is commanded')
    parser.add_argument('--domain-id', type=int, default=None,
                        help='ROS_DOMAIN_ID (default: from the process id, 100..199)')
    parser.add_argument('--output', default=None,
                        help='folder for parameter files and logs (default: a temporary one)')
    add_json_option(parser)
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; exit 0 when every run completed (the goal is reported, not enforced)."""
    args = _arguments(argv)
    use_ros_domain(args.domain_id)
    with tempfile.TemporaryDirectory(prefix='vt-bench-team-') as temporary:
        folder = Path(args.output or temporary)
        folder.mkdir(parents=True, exist_ok=True)
        runs = {count: bench(folder, count, args.seconds) for count in args.robots}
    print('\n'.join(memory_table(runs)))
    costs = per_added_robot(runs)
    if costs:
        worst = max(costs.values())
        print(f'goal (one process, each robot beyond the first <= {GOAL_MIB:.0f} MiB): '
              f'{"met" if worst <= GOAL_MIB else "NOT met"} ({worst:.1f} MiB at most)')
    failed = [count for count, pair in runs.items() if not all(run['complete'] for run in pair)]
    if failed:
        print(f'vt-bench-team: incomplete runs for {failed} robots (exit codes: '
              + '; '.join(f'{run["codes"]}' for count in failed for run in runs[count])
              + '); --output DIR keeps the logs', file=sys.stderr)
    figures = {str(count): {'one_process_rss_mib': together['VmRSS'] / 1024,
                            'one_process_peak_mib': together['VmHWM'] / 1024,
                            'per_added_robot_mib': costs.get(count),
                            'processes_rss_mib': apart['VmRSS'] / 1024,
                            'processes_pss_mib': apart['Pss'] / 1024,
                            'complete': count not in failed}
               for count, (together, apart) in sorted(runs.items())}
    written = report('vt-bench-team', figures, args.json)
    return 1 if failed else written


def old_name_main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``vt-bench-rig``, the old name of ``vt-bench-team``."""
    return run_renamed('vt-bench-rig', 'vt-bench-team', main, argv)


if __name__ == '__main__':
    sys.exit(main())
