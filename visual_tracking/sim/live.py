"""
The supervised loop on clock time, with a camera of its own rate and injected faults.

Where :mod:`visual_tracking.sim.simulator` reproduces the paper's discrete experiment, this
runs what the ROS nodes run: a camera capturing frames at ``frame_rate`` that reach the
:class:`~visual_tracking.core.supervisor.TrackingSupervisor` after a latency, the supervisor
ticking every ``Ts``, and the robot integrating the commands it receives. Faults are injected
into the frames on their way (drops, outliers, a marker loss, latency jitter, NaN poses,
out-of-order and duplicated stamps), with the true robot pose known throughout.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import heapq
import math

import numpy as np

from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.core.supervisor import (CommandLimits, Output, SafetyConfig,
                                             TrackingSupervisor)
from visual_tracking.sim.simulator import Experiment, true_image_heading, true_image_point


@dataclass(frozen=True)
class Faults:
    """What goes wrong with the camera frames (probabilities per frame, times in s)."""

    drop_probability: float = 0.0
    outlier_probability: float = 0.0
    outlier_size: float = 50.0
    loss_start: float = math.inf
    loss_duration: float = 0.0
    latency_jitter: float = 0.0
    nan_probability: float = 0.0
    reorder_probability: float = 0.0
    duplicate_probability: float = 0.0


@dataclass
class LiveRun:
    """Everything that happened: per tick the clock time, the command and the truth."""

    time: list[float] = field(default_factory=list)
    outputs: list[Output | None] = field(default_factory=list)
    true_image: list[tuple[float, float]] = field(default_factory=list)
    reference: list[tuple[float, float]] = field(default_factory=list)
    loss_time: float | None = None
    supervisor: TrackingSupervisor | None = None

    def commands(self) -> np.ndarray:
        """``(v, omega)`` per tick; zero where nothing was commanded."""
        return np.array([(0.0, 0.0) if out is None else (out.linear_velocity,
                                                         out.angular_velocity)
                         for out in self.outputs])

    def tracking_sae(self) -> float:
        """SAE (eq 64) over the ticks that were tracked, px."""
        errors = [math.dist(truth, ref) for truth, ref, out in zip(
            self.true_image, self.reference, self.outputs)
            if out is not None and out.step is not None]
        return float(np.sum(errors))


def run_live(experiment: Experiment, rng: np.random.Generator, faults: Faults = Faults(),
             frame_rate: float = 30.0, latency: float = 0.2, start_time: float = 1.0,
             limits: CommandLimits = CommandLimits(), safety: SafetyConfig = SafetyConfig(),
             extra_time: float = 1.0) -> LiveRun:
    """
    Run ``experiment`` through the supervisor on a clock starting at 0 s.

    The robot rests at its initial pose until the reference starts at ``start_time``;
    frames are captured every ``1 / frame_rate`` s and delivered ``latency`` s later
    (plus jitter). The run lasts the reference plus ``extra_time`` s.
    """
    ts = experiment.controller.sample_time
    camera = experiment.controller_camera or experiment.true_camera
    supervisor = TrackingSupervisor(camera, experiment.controller, limits, safety,
                                    experiment.rejoin)
    supervisor.set_reference(experiment.reference, start_time)
    deviation = math.sqrt(experiment.noise_variance)
    pose = np.array(experiment.initial_pose, dtype=float)
    command = (0.0, 0.0)
    deliveries: list[tuple[float, int, float, tuple[float, float]]] = []
    sequence = 0
    run = LiveRun()
    end = start_time + experiment.reference.duration + extra_time
    frame_period = 1.0 / frame_rate
    next_frame = 0.0
    # Physics advances in steps that hit every frame and tick instant.
    tick_times = np.arange(0.0, end + 1e-9, ts)
    clock = 0.0
    for tick in tick_times:
        while next_frame <= tick + 1e-12:
            pose = integrate_unicycle(pose, *command, next_frame - clock)
            clock = next_frame
            for delivery in _frames(experiment, pose, clock, latency, faults, deviation, rng):
                heapq.heappush(deliveries, (delivery[0], sequence, *delivery[1:]))
                sequence += 1
            if faults.loss_start <= clock and run.loss_time is None:
                run.loss_time = clock
            next_frame += frame_period
        pose = integrate_unicycle(pose, *command, tick - clock)
        clock = tick
        while deliveries and deliveries[0][0] <= tick + 1e-12:
            _, _, stamp, position, heading = heapq.heappop(deliveries)
            supervisor.add_measurement(stamp, position, tick, heading)
        output = supervisor.tick(tick)
        command = ((0.0, 0.0) if output is None
                   else (output.linear_velocity, output.angular_velocity))
        run.time.append(tick)
        run.outputs.append(output)
        run.true_image.append(true_image_point(experiment.true_camera, pose, tick))
        reference, _, _ = experiment.reference.evaluate(np.array(tick - start_time))
        run.reference.append(tuple(reference.tolist()))
    run.supervisor = supervisor
    return run


def _frames(experiment: Experiment, pose: np.ndarray, capture: float, latency: float,
            faults: Faults, deviation: float, rng: np.random.Generator):
    """List the deliveries ``(arrival, stamp, position, heading)`` of one captured frame."""
    in_loss = faults.loss_start <= capture < faults.loss_start + faults.loss_duration
    if in_loss or rng.random() < faults.drop_probability:
        return []
    position = np.array(true_image_point(experiment.true_camera, pose, capture))
    position += deviation * rng.standard_normal(2)
    if rng.random() < faults.outlier_probability:
        angle = rng.uniform(0.0, 2.0 * math.pi)
        position += faults.outlier_size * np.array([math.cos(angle), math.sin(angle)])
    if rng.random() < faults.nan_probability:
        position[rng.integers(2)] = math.nan
    heading = None
    if experiment.heading_noise_variance is not None:
        heading = (true_image_heading(experiment.true_camera, pose)
                   + math.sqrt(experiment.heading_noise_variance) * rng.standard_normal())
    arrival = capture + latency + faults.latency_jitter * rng.uniform(-1.0, 1.0)
    seen = (float(position[0]), float(position[1]))
    deliveries = [(arrival, capture, seen, heading)]
    if rng.random() < faults.reorder_probability:
        # An old frame shows up again, late: it must be dropped as out of order.
        deliveries.append((arrival + 0.25, capture - 0.2, seen, heading))
    if rng.random() < faults.duplicate_probability:
        deliveries.append((arrival + 0.01, capture, seen, heading))
    return deliveries
