"""
The supervised loop on clock time, with a camera of its own rate and injected faults.

Where :mod:`visual_tracking.sim.simulator` reproduces the paper's discrete experiment, this
runs what the ROS nodes run: the supervisor of controller_node on the rig of sim_robot_node.
One robot on :class:`~visual_tracking.sim.simulated_rig.SimulatedRig` (an ideal drive, direct
marker measurements) is captured at ``frame_rate``; its frames reach the
:class:`~visual_tracking.core.supervisor.TrackingSupervisor` after a latency, with the rig's
faults injected on the way (drops, outliers, a marker loss, latency jitter, NaN poses,
out-of-order and duplicated stamps); the supervisor steps as controller_node's
``control_trigger`` says, and the robot integrates the commands it receives, its true pose
known throughout.

The two triggers are controller_node's:

* ``timer``: a tick every ``Ts`` from clock 0, using every frame delivered by then;
* ``measurement``: a tick on each frame as it is delivered
  (once the supervisor accepted it); a watchdog, checked every ``Ts / 2``, ticks when no
  tick came for ``WATCHDOG_SAMPLES`` sample times (coasting, then the safety stops).

In both the supervisor is ``aligned``, as controller_node's is: the sample grid starts on the
tick that starts the reference.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable

import numpy as np

from visual_tracking.core.control_trigger import CONTROL_TRIGGERS, WATCHDOG_SAMPLES
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.settings import one_of
from visual_tracking.core.supervisor import Output, SafetyConfig, TrackingSupervisor
from visual_tracking.sim.simulated_rig import (CameraSettings, FrameFaults, RobotSetup,
                                               SAME_INSTANT, SimulatedRig, UNLIMITED_DRIVE)
from visual_tracking.sim.simulator import Experiment, true_image_point

#: run_live's default: every frame arrives, on time and exact but for the noise.
NO_FAULTS = FrameFaults()


@dataclass
class LiveRun:
    """
    Everything that happened: per tick the clock time, the command and the truth.

    ``arrivals`` are the clock times (s) at which frames were handed to the supervisor: on
    delivery in measurement mode, at the first tick after it in timer mode.
    """

    time: list[float] = field(default_factory=list)
    outputs: list[Output | None] = field(default_factory=list)
    true_image: list[tuple[float, float]] = field(default_factory=list)
    reference: list[tuple[float, float]] = field(default_factory=list)
    arrivals: list[float] = field(default_factory=list)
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


class _Loop:
    """
    The supervisor on the rig: runs the rig to a clock time and hands over what arrived.

    A frame whose robot was out of view carries no measurement and is not handed over; the
    next tick's truth (:func:`true_image_point`) then raises the SimulationError.
    """

    def __init__(self, experiment: Experiment, supervisor: TrackingSupervisor,
                 rig: SimulatedRig, start_time: float,
                 before_tick: Callable[[float, TrackingSupervisor], None] | None) -> None:
        self.experiment = experiment
        self.before_tick = before_tick
        self.supervisor = supervisor
        self.rig = rig
        self.start_time = start_time
        self.run = LiveRun(supervisor=supervisor)

    def advance(self, now: float, on_accepted: Callable[[float], None] | None = None) -> bool:
        """
        Run the rig to clock ``now`` (s) and hand the supervisor every frame that arrived.

        ``on_accepted(now)`` is called after each frame the supervisor accepted; return
        whether it accepted any.
        """
        # A watchdog check a hair behind a capture (SAME_INSTANT) is at the rig's time:
        # the rig does not run back.
        out = self.rig.advance(max(now - self.rig.time, 0.0))
        if self.run.loss_time is None:
            self.run.loss_time = next((capture.stamp for capture in out.captures
                                       if capture.stamp >= self.rig.faults.loss_start), None)
        accepted = False
        for frame in out.frames:
            measurement = frame.measurements[0]
            if measurement is None:
                continue
            self.run.arrivals.append(now)
            if self.supervisor.add_measurement(frame.stamp, measurement.position, now,
                                               measurement.heading,
                                               measurement.heading_variance,
                                               measurement.position_variance):
                accepted = True
                if on_accepted is not None:
                    on_accepted(now)
        return accepted

    def step(self, now: float) -> None:
        """Tick the supervisor at ``now`` (s), command the robot and record the truth."""
        if self.before_tick is not None:
            self.before_tick(now, self.supervisor)
        output = self.supervisor.tick(now)
        self.rig.command(0, *((0.0, 0.0) if output is None
                              else (output.linear_velocity, output.angular_velocity)))
        run = self.run
        run.time.append(now)
        run.outputs.append(output)
        run.true_image.append(true_image_point(self.experiment.true_camera,
                                               self.rig.robots[0].pose, now))
        reference, _, _ = self.experiment.reference.evaluate(np.array(now - self.start_time))
        run.reference.append(tuple(reference.tolist()))


def run_live(experiment: Experiment, rng: np.random.Generator, faults: FrameFaults = NO_FAULTS,
             frame_rate: float = 30.0, latency: float = 0.2, start_time: float = 1.0,
             limits: CommandLimits = CommandLimits(), safety: SafetyConfig = SafetyConfig(),
             extra_time: float = 1.0, trigger: str = 'timer',
             before_tick: Callable[[float, TrackingSupervisor], None] | None = None) -> LiveRun:
    """
    Run ``experiment`` through the supervisor on a clock starting at 0 s.

    The robot rests at its initial pose until the reference starts at ``start_time``;
    frames are captured every ``1 / frame_rate`` s and delivered ``latency`` s later
    (plus jitter), measured with the experiment's noise variances. The run lasts the
    reference plus ``extra_time`` s. ``trigger`` is controller_node's ``control_trigger``
    (module doc): ``timer`` or ``measurement``. ``before_tick(now, supervisor)``, if given,
    runs before every tick: a runtime parameter change of controller_node, for instance.
    """
    reason = one_of(trigger, CONTROL_TRIGGERS)
    if reason is not None:
        raise ValueError(f'trigger {reason}')
    camera = experiment.controller_camera or experiment.true_camera
    supervisor = TrackingSupervisor(camera, experiment.controller, limits, safety,
                                    experiment.rejoin, aligned=True)
    supervisor.set_reference(experiment.reference, start_time)
    rig = SimulatedRig(
        experiment.true_camera, [RobotSetup('robot', experiment.initial_pose)], measure=True,
        camera_settings=CameraSettings(frame_rate, latency, experiment.noise_variance,
                                       experiment.heading_noise_variance),
        faults=faults, limits=UNLIMITED_DRIVE, rng=rng)
    loop = _Loop(experiment, supervisor, rig, start_time, before_tick)
    end = start_time + experiment.reference.duration + extra_time
    if trigger == 'timer':
        _timer_loop(loop, end)
    else:
        _measurement_loop(loop, end)
    return loop.run


def _timer_loop(loop: _Loop, end: float) -> None:
    """Tick every ``Ts`` from 0 s, after handing over every frame delivered by then."""
    for tick in np.arange(0.0, end + 1e-9, loop.supervisor.config.sample_time):
        loop.advance(tick)
        loop.step(tick)


def _measurement_loop(loop: _Loop, end: float) -> None:
    """
    Tick on each accepted frame as it arrives, and on the watchdog (controller_node's rules).

    The rig runs from event to event: its next capture or delivery, or the watchdog's check
    (every ``Ts / 2`` from 0 s). At one instant (within the tolerance) the node meets the
    captures, then the deliveries, then the check: a capture and a delivery together are one
    step of the rig, to the later of the two, so that no frame is stamped, nor handed over,
    before its time.
    """
    rig = loop.rig
    sample_time = loop.supervisor.config.sample_time
    watchdog = WATCHDOG_SAMPLES * sample_time
    checks = 0
    last_step = -math.inf
    while True:
        check = 0.5 * sample_time * checks
        rig_events = (rig.next_capture, rig.next_arrival)
        if min(check, *rig_events) > end + 1e-9:
            return
        on_check = min(rig_events) > check + SAME_INSTANT
        now = check if on_check else max(
            event for event in rig_events if event <= min(rig_events) + SAME_INSTANT)
        if loop.advance(now, loop.step):
            last_step = now
        if on_check:
            checks += 1
            if check - last_step >= watchdog - SAME_INSTANT:
                last_step = check
                loop.step(check)
