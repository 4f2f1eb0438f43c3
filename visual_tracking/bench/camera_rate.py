"""
``vt-bench-camera-rate``: control at the camera rate against the paper's timer, on one rig.

The rig is config/sim_rig_30fps.yaml's: a 30 fps camera, frames 50 ms late, the robot
displaced from the start of the paper's reference. Its controller runs three ways:

* ``timer``: the paper's loop, a step every 0.1 s, with sim_rig.yaml's tuning;
* ``measurement``: a step on each frame (``control_trigger: measurement``) at Ts = 1/30 s,
  with sim_rig_30fps.yaml's tuning for that Ts;
* ``measurement, old tuning``: the same, with sim_rig.yaml's per-sample tuning unchanged.

Each on the ROS-free simulated clock (:func:`visual_tracking.sim.live.run_live`, several
seeds), and with ``--wall-time`` as the real nodes (``vt-demo`` on a rig file per case, the
simulated robot paced by the wall clock at real-time factor 1; the robot's ground truth from
its ``samples.csv``). Figures (:func:`transient_figures`), true image point against the
reference, both read at ``t = 0.1 k`` s of the reference so that the loops at either Ts are
measured alike: the start transient's largest error and SAE (eq 64) over its first 5 s, the
largest error from 1 s on (what is left once the start offset is worked off), and the mean
error over the second half.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path
import subprocess
import sys
from typing import Any, Sequence

import numpy as np

from visual_tracking.bench.report import add_json_option, report
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.settings import refused_settings, settings_from
from visual_tracking.core.supervisor import refused_supervisor_settings, supervisor_settings
from visual_tracking.parameter_files import file_parameters
from visual_tracking.paths import config_file
from visual_tracking.sim.live import LiveRun, run_live
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulated_rig import CameraSettings, FrameFaults
import yaml

#: Figures are read at t = k GRID (s) of the reference: the paper's Ts.
GRID = 0.1
#: The start transient: the first this many seconds of the reference.
TRANSIENT = 5.0
#: The error left after the start offset: the transient's largest error from this on (s).
SETTLED = 1.0
#: Clock time (s) at which the simulated runs start the reference.
START_TIME = 1.0
#: The ROS parameter files: the paper's loop, and the loop at the camera rate.
PAPER_RIG, CAMERA_RATE_RIG = 'sim_rig.yaml', 'sim_rig_30fps.yaml'
#: controller_node's timing parameters: a case takes them from its timing rig.
TIMING = ('sample_time', 'control_trigger')
#: The camera of the simulated runs, unless a test injects faults.
FAULT_FREE = FrameFaults()
#: Simulated seconds between vt-demo starting the reference and its t = 0 (case_rig).
WALL_START_DELAY = 5.0


@dataclass(frozen=True)
class Case:
    """One way to run the controller on the camera rate rig: whose tuning, whose timing."""

    label: str
    name: str
    tuning: str
    timing: str


CASES = (Case('timer Ts=0.1 s, paper tuning', 'timer', PAPER_RIG, PAPER_RIG),
         Case('measurement Ts=1/30 s, 30 fps tuning', 'camera_rate', CAMERA_RATE_RIG,
              CAMERA_RATE_RIG),
         Case('measurement Ts=1/30 s, old tuning', 'camera_rate_old_tuning', PAPER_RIG,
              CAMERA_RATE_RIG))


@dataclass(frozen=True)
class Figures:
    """A run's start transient and settled tracking, px (module doc)."""

    start_max: float
    settled_max: float
    start_sae: float
    second_half_mean: float


FIGURE_NAMES = {'start_max': f'max |e| 0-{TRANSIENT:g} s',
                'settled_max': f'max |e| {SETTLED:g}-{TRANSIENT:g} s',
                'start_sae': f'SAE 0-{TRANSIENT:g} s',
                'second_half_mean': '2nd-half mean |e|'}


def transient_figures(times: np.ndarray, truth: np.ndarray, reference: np.ndarray,
                      duration: float) -> Figures:
    """
    Read the figures of a run: image points (px, N x 2) at ``times`` (s of the reference).

    The true point and the reference are interpolated at ``t_k = k GRID``, ``0 < t_k <=
    duration``; ``|e| = |r(t_k) - p(t_k)|``, SAE (eq 64) ``= sum |e|`` over ``t_k <=
    TRANSIENT``; the second half is ``t_k >= duration / 2``.
    """
    times = np.asarray(times, dtype=float)
    instants = GRID * np.arange(1, int(np.floor(duration / GRID + 1e-9)) + 1)

    def at_instants(points):
        points = np.asarray(points, dtype=float)
        return np.column_stack([np.interp(instants, times, points[:, axis])
                                for axis in range(2)])

    error = np.hypot(*(at_instants(reference) - at_instants(truth)).T)
    start = instants <= TRANSIENT + 1e-9
    return Figures(float(error[start].max()),
                   float(error[start & (instants >= SETTLED - 1e-9)].max()),
                   float(error[start].sum()),
                   float(error[instants >= duration / 2.0 - 1e-9].mean()))


def rig_parameters(name: str, node: str) -> dict[str, Any]:
    """Return what the shipped rig file ``name`` gives the node ``node`` (/**: included)."""
    return file_parameters([config_file(name)], f'/{node}')


def controller_parameters(case: Case) -> dict[str, Any]:
    """Return controller_node's parameters in ``case``: its tuning rig's, its timing rig's Ts."""
    values = rig_parameters(case.tuning, 'controller_node')
    timing = rig_parameters(case.timing, 'controller_node')
    values.update({name: timing.get(name, 'timer') for name in TIMING})
    return values


def case_rig(case: Case) -> dict:
    """
    Return the ROS parameter document of ``case``: the camera rate rig, its controller.

    The reference starts ``WALL_START_DELAY`` s after vt-demo asks: vt-demo asks once the
    topics are connected, and on a loaded machine camera_node's first detections can come
    seconds later, which would start the robot far behind a running reference.
    """
    document = yaml.safe_load(config_file(CAMERA_RATE_RIG).read_text(encoding='utf-8'))
    document['controller_node'] = {'ros__parameters': controller_parameters(case)}
    document['trajectory_node']['ros__parameters']['start_delay'] = WALL_START_DELAY
    return document


def run_case(case: Case, seed: int, faults: FrameFaults = FAULT_FREE) -> LiveRun:
    """
    Run ``case`` on the paper scenario with run_live, on the camera rate rig's camera.

    The controller believes the case's homography, and its tuning, limits, safety and rejoin
    settings are the case's controller_node parameters, checked and mapped to the
    supervisor's settings as the node maps them; the camera's rate and latency are the
    rig's sim_robot_node's. Raises ``ValueError`` naming a value the nodes would refuse.
    """
    values = controller_parameters(case)
    camera_values = rig_parameters(CAMERA_RATE_RIG, 'sim_robot_node')
    refused = (refused_supervisor_settings(values)
               + refused_settings(CameraSettings(), camera_values))
    if refused:
        raise ValueError(f'{case.label}: {"; ".join(refused)}')
    controller, limits, safety, rejoin, _ = supervisor_settings(values)
    camera = settings_from(CameraSettings(), camera_values)
    experiment = dataclasses.replace(
        load_scenario(config_file('paper_scenario.yaml')).experiment,
        controller_camera=GroundPlaneCamera(np.reshape(values['homography'], (3, 3))),
        controller=controller, rejoin=rejoin)
    return run_live(experiment, np.random.default_rng(seed), faults,
                    frame_rate=camera.camera_rate, latency=camera.camera_latency,
                    start_time=START_TIME, limits=limits, safety=safety,
                    trigger=values['control_trigger'])


def simulated_figures(run: LiveRun) -> Figures:
    """Read the figures of a :func:`run_case` run (its reference starts at ``START_TIME``)."""
    return transient_figures(np.array(run.time) - START_TIME, run.true_image, run.reference,
                             run.supervisor.reference.duration)


def wall_time_case(case: Case, output: Path) -> Figures | None:
    """Run ``case`` as the real nodes (``vt-demo``, real-time factor 1); None if it fails."""
    folder = output / case.name
    folder.mkdir(parents=True, exist_ok=True)
    rig = folder / 'rig.yaml'
    rig.write_text(yaml.safe_dump(case_rig(case), sort_keys=False), encoding='utf-8')
    with open(folder / 'vt-demo.log', 'w', encoding='utf-8') as log:
        finished = subprocess.run(
            [sys.executable, '-m', 'visual_tracking.demo', '--rig', str(rig), '--output',
             str(folder), '--real-time-factor', '1.0'], stdout=log, stderr=subprocess.STDOUT)
    if finished.returncode != 0:
        return None
    # Columns: t, reference_u, reference_v, true_u, true_v, v, omega (at the rig's Ts).
    table = np.loadtxt(folder / 'samples.csv', delimiter=',', skiprows=1)
    return transient_figures(table[:, 0], table[:, 3:5], table[:, 1:3], table[-1, 0])


def summary(figures: Sequence[Figures]) -> dict[str, dict[str, float]]:
    """Return the mean and the worst of each figure over the runs ``figures``."""
    columns = {name: [getattr(item, name) for item in figures] for name in FIGURE_NAMES}
    return {name: {'mean': float(np.mean(values)), 'worst': float(max(values))}
            for name, values in columns.items()}


def _row(label: str, figures: Sequence[Figures]) -> str:
    """Mean (and worst) of each figure over ``figures``."""
    cells = [f'{item["mean"]:8.2f} ({item["worst"]:7.2f})' for item in summary(figures).values()]
    return f'{label:<40}' + ''.join(f'{cell:>20}' for cell in cells)


def _header(title: str) -> str:
    return f'{title:<40}' + ''.join(f'{name:>20}' for name in FIGURE_NAMES.values())


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table of figures for each case; ``--wall-time`` adds the real nodes."""
    parser = argparse.ArgumentParser(prog='vt-bench-camera-rate',
                                     description=__doc__.strip().splitlines()[0])
    parser.add_argument('--seeds', type=int, default=5, help='simulated runs per case')
    parser.add_argument('--wall-time', action='store_true',
                        help='also run each case as the real nodes with vt-demo (~40 s each)')
    parser.add_argument('--repeats', type=int, default=1, help='vt-demo runs per case')
    parser.add_argument('--output', default='camera_rate_bench',
                        help='folder for the vt-demo runs (rig file, logs, samples)')
    add_json_option(parser)
    args = parser.parse_args(argv)
    print('px, true image point against the reference at t = 0.1 k s; mean (worst) over '
          'the runs')
    print(_header(f'simulated clock, {args.seeds} seeds'))
    results: dict[str, Any] = {'seeds': args.seeds, 'simulated': {}}
    for case in CASES:
        figures = [simulated_figures(run_case(case, seed)) for seed in range(args.seeds)]
        results['simulated'][case.name] = summary(figures)
        print(_row(case.label, figures), flush=True)
    failed = False
    if args.wall_time:
        print(_header(f'real nodes, wall time, {args.repeats} runs'))
        results['wall_time'] = {}
        for case in CASES:
            figures = [wall_time_case(case, Path(args.output) / f'run{repeat}')
                       for repeat in range(args.repeats)]
            done = [item for item in figures if item is not None]
            if len(done) < len(figures):
                failed = True
                print(f'{case.label:<40}  vt-demo failed: see {args.output}/run*/{case.name}/',
                      flush=True)
            if done:
                results['wall_time'][case.name] = summary(done)
                print(_row(case.label, done), flush=True)
    written = report('vt-bench-camera-rate', results, args.json)
    return 1 if failed else written
