"""
``vt-report``: the paper's metrics (eqs 64-65) of a recorded run, per robot, and its figure.

It reads an MCAP file of ``vt-record`` (or ``vt-demo``) and compares each robot's measured
image position (``marker_pose``, at its capture stamp) with its running reference at the
control sample instants ``t_k = start + k Ts``. These are measured figures, not ground truth:
they include the detector's error. A simulated run's ``ground_truth_image``, when recorded,
is reported beside them. ``vt-demo`` computes its metrics here too.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import sys
from typing import Mapping, Sequence

from mcap.exceptions import McapError
import numpy as np

from visual_tracking.demo.recorded import GROUND_TRUTH, MEASURED, RecordedRun
from visual_tracking.demo.recording import read_messages
from visual_tracking.nodes.messages import (reference_from_message, reference_start,
                                            stamp_to_seconds)

#: Each robot's position topics (under its prefix) and the source they give.
POSITION_TOPICS = {'marker_pose': MEASURED, 'ground_truth_image': GROUND_TRUTH}
#: What each source's metrics compare, for the printed heading.
_COMPARED = {MEASURED: 'measured marker_pose (not ground truth)',
             GROUND_TRUTH: 'true robot (ground truth)'}


@dataclass
class _RobotRecording:
    """One robot's messages in a recording, by what the metrics need."""

    reference: object = None
    start: float = 0.0
    positions: dict = field(default_factory=lambda: {source: [] for source in
                                                     POSITION_TOPICS.values()})
    commands: list = field(default_factory=list)
    sample_time: float | None = None

    def add(self, name: str, message, log_time: float) -> None:
        """Keep what the metrics need of ``message`` on the robot's topic ``name``."""
        if name == 'reference':
            start = reference_start(message)
            if start is not None:  # a restart replaces the run
                self.reference, self.start = reference_from_message(message), start
        elif name in POSITION_TOPICS:
            point = message.pose.pose.position if name == 'marker_pose' else message.point
            if math.isfinite(point.x) and math.isfinite(point.y):
                self.positions[POSITION_TOPICS[name]].append(
                    (stamp_to_seconds(message.header.stamp), point.x, point.y))
        elif name == 'cmd_vel':
            # A TwistStamped says when it was sent; a Twist only when it was received.
            stamp = getattr(message, 'header', None)
            twist = getattr(message, 'twist', message)
            time = stamp_to_seconds(stamp.stamp) if stamp is not None else log_time
            self.commands.append((time, twist.linear.x, twist.angular.z))

    def runs(self, sample_time: float | None) -> dict[str, RecordedRun]:
        """
        Return a run per source whose positions cover a sample of the reference.

        None without a running reference, or without commands to tell Ts by when it is
        neither given nor recorded.
        """
        if sample_time is None:
            sample_time = self.sample_time
        if self.reference is None or len(self.commands) < (1 if sample_time else 2):
            return {}
        commands = np.array(sorted(self.commands))
        if sample_time is None:
            sample_time = float(np.median(np.diff(commands[:, 0])))
        if not (math.isfinite(sample_time) and sample_time > 0.0):
            raise ValueError(f'Ts is {sample_time} s by the recording (no controller status, '
                             'commands not apart in time); give --sample-time')
        runs = {}
        for source, positions in self.positions.items():
            if len(positions) >= 2:
                positions = np.array(sorted(positions))
                run = RecordedRun(self.reference, self.start, sample_time, positions[:, 0],
                                  positions[:, 1:], commands[:, 0], commands[:, 1:], source)
                if len(run.sample_instants()):
                    runs[source] = run
        return runs


def _controller_prefix(status_name: str) -> str | None:
    """Return the robot prefix of a controller's status name (``/r1/controller_node...``)."""
    node = status_name.split(':')[0].strip().strip('/')
    namespace, _, name = node.rpartition('/')
    if name != 'controller_node':
        return None
    return f'{namespace}/' if namespace else ''


def _commanded_robot(prefix: str, robots: Mapping[str, _RobotRecording]) -> str:
    """
    Return the robot whose commands a ``cmd_vel`` under ``prefix`` (``r1/``, ``''``) are.

    ``vt-record --cmd-vel-topic diff_drive_controller/cmd_vel`` records a real base's
    ``/r1/diff_drive_controller/cmd_vel``: it is r1's, the deepest robot (a prefix with a
    reference or poses) whose namespace holds it.
    """
    owners = [robot for robot, recording in robots.items()
              if prefix.startswith(robot)
              and (recording.reference is not None or any(recording.positions.values()))]
    return max(owners, key=len, default=prefix)


def read_runs(path: str | Path, sample_time: float | Mapping[str, float] | None = None
              ) -> dict[str, dict[str, RecordedRun]]:
    """
    Return the runs of an MCAP recording: by robot prefix (``'r1/'``, ``''``), then by source.

    ``sample_time`` is Ts (s), for every robot or by prefix; without it, each robot's
    controller's ``sample_time`` from its recorded status, else the median interval between
    its commands (``ValueError`` when that is not positive).
    """
    robots: dict[str, _RobotRecording] = {}
    # Assigned once every robot is known: a base's command topic may be deeper in its namespace.
    commands = []
    for topic, message, log_time in read_messages(path):
        if type(message).__name__ == 'DiagnosticArray':
            for status in message.status:
                prefix = _controller_prefix(status.name)
                values = {entry.key: entry.value for entry in status.values}
                if prefix is not None and 'sample_time' in values:
                    robots.setdefault(prefix, _RobotRecording()).sample_time = float(
                        values['sample_time'])
            continue
        namespace, _, name = topic.strip('/').rpartition('/')
        prefix = f'{namespace}/' if namespace else ''
        if name == 'cmd_vel':
            commands.append((prefix, message, log_time))
            continue
        robots.setdefault(prefix, _RobotRecording()).add(name, message, log_time * 1e-9)
    for prefix, message, log_time in commands:
        robots.setdefault(_commanded_robot(prefix, robots), _RobotRecording()).add(
            'cmd_vel', message, log_time * 1e-9)
    found = {prefix: robot.runs(sample_time.get(prefix) if isinstance(sample_time, Mapping)
                                else sample_time)
             for prefix, robot in sorted(robots.items())}
    return {prefix: runs for prefix, runs in found.items() if runs}


def write_run(run: RecordedRun, folder: Path, robot: str, program: str,
              suffix: str = '') -> dict[str, float]:
    """
    Print the run's metrics, labelled by what they compare; return them.

    Writes ``metrics{suffix}.json`` and ``samples{suffix}.csv`` to ``folder``.
    """
    metrics = run.metrics()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f'metrics{suffix}.json').write_text(json.dumps(metrics, indent=2))
    run.write_csv(folder / f'samples{suffix}.csv')
    of = f' of {robot}' if robot else ''
    samples = len(run.sample_instants())
    print(f'{program}: metrics{of} (eqs 64-65, {_COMPARED[run.source]} vs reference at '
          f'{samples} sample instants, Ts {run.sample_time:g} s):')
    for name, value in metrics.items():
        print(f'  {name:>20}: {value:.4g}')
    return metrics


def _arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='vt-report',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('recording', help='MCAP file of vt-record or vt-demo (DIR/run.mcap)')
    parser.add_argument('--output', default=None,
                        help='folder for report.png, metrics and samples (default: report/ '
                        'beside the recording)')
    parser.add_argument('--sample-time', type=float, default=None,
                        help="Ts (s); default: the controller's, from its recorded status")
    parser.add_argument('--image-size', default=None, metavar='WxH',
                        help='camera image size (px) for the figure; default: fit the data')
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Report a recording; exit 2 when it holds no robot with a running reference."""
    args = _arguments(argv)
    recording = Path(args.recording)
    output = Path(args.output) if args.output else recording.parent / 'report'
    if args.sample_time is not None and not (math.isfinite(args.sample_time)
                                             and args.sample_time > 0.0):
        print(f'vt-report: --sample-time must be a positive number of s, got '
              f'{args.sample_time}', file=sys.stderr)
        return 2
    try:
        image_size = (tuple(int(size) for size in args.image_size.split('x'))
                      if args.image_size else None)
    except ValueError:
        print(f'vt-report: --image-size must be WxH in px, got {args.image_size}',
              file=sys.stderr)
        return 2
    try:
        robots = read_runs(recording, args.sample_time)
    except (OSError, ValueError, McapError) as error:
        # A recorder killed before it closed the file leaves it without its end.
        print(f'vt-report: cannot read {recording} (a complete MCAP file, as vt-record '
              f'writes on Ctrl-C): {error}', file=sys.stderr)
        return 2
    measured = {prefix: runs[MEASURED] for prefix, runs in robots.items() if MEASURED in runs}
    if not measured:
        print(f'vt-report: {recording} holds no robot with a running reference, commands and '
              'marker_pose', file=sys.stderr)
        return 2
    from visual_tracking.sim.plots import plot_recorded_run
    output.mkdir(parents=True, exist_ok=True)
    plot_recorded_run(measured, output / 'report.png', image_size=image_size)
    for prefix, runs in robots.items():
        for source, suffix in ((MEASURED, ''), (GROUND_TRUTH, '_ground_truth')):
            if source in runs:
                write_run(runs[source], output / prefix, prefix.rstrip('/'), 'vt-report', suffix)
    print(f'vt-report: wrote {output / "report.png"} and per robot metrics.json, samples.csv '
          f'in {output}/')
    return 0
