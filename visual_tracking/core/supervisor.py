"""
The controller as a robot should run it: timing, gating, limits and safe stops.

:class:`TrackingSupervisor` wraps :class:`~visual_tracking.core.controller.VisualServoController`
for a live system where measurements arrive with capture stamps on a clock, the reference
starts at a clock time, and the controller ticks on its own timer. It owns every rule that
keeps the robot safe (no ROS here, so the rules are tested without DDS):

* **Timing.** A measurement is used at its capture time (its delay comes from its stamp, so a
  delay that varies frame to frame is compensated). The controller's sample grid starts
  with the reference; ``aligned``, it is shifted at each (re)start to the tick that starts
  it, so that ticks that come with the camera's frames (not a timer) fall on the grid and
  each command is predicted to the instant it is applied. Stamps not newer than the newest one
  (out of order, duplicated) and stamps from the future are dropped and counted.
* **Outliers.** A measurement whose innovation has a squared Mahalanobis distance above
  ``gate_mahalanobis`` (chi-square, 2 dof), or that implies an image speed above
  ``max_image_speed``, is dropped and counted. The innovation gate opens only after
  ``gate_warmup`` measurements since a (re)start: until then the estimate is the prior, whose
  covariance (the paper's P0) says nothing about a robot that starts off the reference.
* **Re-anchoring** (:mod:`visual_tracking.core.reanchor`). The gate must never lock out a
  robot the estimate has lost (after a limit bound, a bump, a wrong start heading).
  ``max_consecutive_outliers`` measurements in a row outside the gate that agree with each
  other -- a straight constant-velocity line through them leaves no residual above
  ``reanchor_residual`` px, at an image speed below ``max_image_speed`` -- are one moving
  marker, not noise: the estimate is restarted on that line at the newest of them (counted
  as ``re_anchor``), and the gate warms up again. Isolated outliers never agree, so they
  stay dropped.
* **Rejoining** (:mod:`visual_tracking.core.rejoin`). At a start or resume whose measurement
  is more than ``rejoin.distance`` px from the reference, and while tracking whenever the
  estimate drifts that far from what is tracked (at most once per ``rejoin.interval`` s), a
  transition curve to the reference is planned and tracked (counted as ``rejoin``). With
  ``rejoin.policy = pause`` the reference clock also stops while the robot is not tracking
  and resumes where it was lost.
* **Measured heading.** A measurement may carry the marker's image heading and its variance;
  the controller starts from it, uses it at low speed (eq 12 is ill-conditioned there), and
  its filter takes it at every speed as the direction of the image velocity.
* **Lost marker.** Without measurements the estimator's prediction is used (coasting) for
  ``coast_samples`` samples; after that, or after ``measurement_timeout`` s without a fresh
  measurement, the robot decelerates to zero within the acceleration limits and holds zero.
  When measurements return, tracking restarts from the newest one, and the command ramps up
  within the limits again (no jump).
* **Limits.** ``|v|``, ``|omega|`` and their changes per sample are limited inside the
  controller (:meth:`VisualServoController.step`), whose estimator is told what the limited
  command realises, and whose integrator ``zeta`` never winds up against a limit.
* **Ends.** Before the reference starts nothing is commanded; at its end the robot stops.
  A reference that comes to rest ends with the final approach
  (:mod:`visual_tracking.core.final_approach`): from where it only crawls to its end, the
  position feedback stops, and the robot turns on the spot to the end heading, creeps to the
  end point along its heading and holds still, then the reference is finished.
  A non-finite command is never output: it stops the robot and is counted as a fault.

Counters: ``dropped`` counts inputs refused (by reason), ``faults`` what went wrong inside
(broken clock, non-finite command, estimate out of view), ``events`` the recoveries
(``rejoin``, ``re_anchor``).
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from enum import Enum
import math
from typing import Any, Mapping, Optional

import numpy as np

from visual_tracking.core.bezier import Reference, ShiftedReference
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.controller import (ControllerConfig, ControlStep, NonFiniteCommand,
                                             VisualServoController)
from visual_tracking.core.final_approach import (FinalApproach, FinalApproachConfig,
                                                 RecentHeadings, reference_end, ReferenceEnd)
from visual_tracking.core.floor_pose import floor_pose, FloorPose
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.reanchor import ReanchorRule, Screening
from visual_tracking.core.rejoin import RejoinConfig, RejoinTrigger, TransitionReference
from visual_tracking.core.settings import refused_settings, setting, settings_from


@dataclass(frozen=True)
class SafetyConfig:
    """Watchdog and gating settings (s, samples, chi-square units, px/s)."""

    measurement_timeout: float = setting(0.5, 'stop if no fresh measurement for this long',
                                         's', 1e-3, 60.0)
    coast_samples: int = setting(5, 'samples coasted on the prediction without any usable '
                                 'measurement before stopping', '', 0, 1000)
    gate_mahalanobis: float = setting(13.8, 'innovation gate: squared Mahalanobis distance '
                                      '(chi-square, 2 dof; 13.8 = 99.9 %)', '', 0.1, 1e9)
    max_image_speed: float = setting(2000.0, 'gate: largest image speed a measurement may '
                                     'imply', 'px/s', 1.0, 1e9)
    max_future: float = setting(0.05, 'stamps further than this in the future are dropped',
                                's', 0.0, 10.0)
    max_consecutive_outliers: int = setting(
        3, 'this many measurements in a row outside the gate that lie on one '
        'constant-velocity line re-anchor the estimate on it (the estimate, not the camera, '
        'is off); 0: never', '', 0, 1000)
    gate_warmup: int = setting(10, 'measurements used after a (re)start before the innovation '
                               'gate applies', '', 0, 10000)
    reanchor_residual: float = setting(8.0, 're-anchor only if that line misses none of them '
                                       'by more than this', 'px', 0.1, 1e6)


def reanchor_rule(safety: SafetyConfig) -> ReanchorRule:
    """Build the re-anchoring rule with the gate and run settings of ``safety``."""
    return ReanchorRule(safety.gate_mahalanobis, safety.max_consecutive_outliers,
                        safety.reanchor_residual, safety.max_image_speed)


class State(str, Enum):
    """What the supervisor is doing; a ``str`` so that it reads and logs as its name."""

    IDLE = 'idle'
    WAITING_FOR_START = 'waiting_for_start'
    TRACKING = 'tracking'
    COASTING = 'coasting'
    FINAL_APPROACH = 'final_approach'
    FINISHED = 'finished'
    MEASUREMENT_TIMEOUT = 'measurement_timeout'
    MARKER_LOST = 'marker_lost'
    START_OUTSIDE_VIEW = 'start_outside_view'
    ESTIMATE_OUTSIDE_VIEW = 'estimate_outside_view'
    NON_FINITE_COMMAND = 'non_finite_command'
    INVALID_CLOCK = 'invalid_clock'
    SHUTDOWN = 'shutdown'

    @property
    def nominal(self) -> bool:
        """
        Whether this is a state of normal operation (diagnostics OK, logged as info).

        Coasting bridges a sample without a fresh frame on the prediction, as any frame that
        comes a little late makes it (the first sample after the start, usually); coasting
        too long is marker_lost, which is a fault. Shutdown is a stop that was asked for.
        """
        return self in (State.IDLE, State.WAITING_FOR_START, State.TRACKING, State.COASTING,
                        State.FINAL_APPROACH, State.FINISHED, State.SHUTDOWN)

    def __str__(self) -> str:
        return self.value


@dataclass
class Output:
    """What the robot is told this tick, and why."""

    linear_velocity: float
    angular_velocity: float
    state: State
    sample: Optional[int] = None
    step: Optional[ControlStep] = None
    transition: Optional[TransitionReference] = None
    """Set on the tick that planned a transition (controller time, s; see ``grid_origin``)."""


@dataclass
class _Measurement:
    stamp: float
    position: tuple[float, float]
    heading: Optional[float] = None
    heading_variance: Optional[float] = None
    position_variance: Optional[float] = None


@dataclass(frozen=True)
class Estimate:
    """The controller's estimate of the robot at a clock time, and the command it applies."""

    image_position: tuple[float, float]
    """px"""
    image_velocity: tuple[float, float]
    """px/s"""
    floor: FloorPose
    """Position (m) with its covariance (m^2) and the floor heading (rad; no variance)."""
    linear_velocity: float
    angular_velocity: float


#: A new reference continues the tracked one if, now, it is this close in position (px) and
#: velocity (px/s): closer than the measurement noise, so swapping it in is no disturbance.
CONTINUITY_POSITION = 0.5
CONTINUITY_VELOCITY = 2.0
#: A plan for a switch that came before it arrived (replan_lead, 0.2 s, outrun by planning
#: and delivery on a loaded machine: up to 0.64 s seen on the wall clock) still continues the
#: tracked one if it did so at some instant of the last CONTINUITY_LOOKBACK s and, now, is
#: within LATE_POSITION px of it: the two parted since, by less than a restart would cost.
CONTINUITY_LOOKBACK = 1.0
LATE_POSITION = 3.0

#: The final approach's first turn starts from the mean of this many recent measured
#: headings (carried over their latency): 0.25 s of frames at 20 fps.
ENTRY_HEADINGS = 5

#: Reasons counted as faults (inside the controller), not as dropped inputs.
FAULTS = ('invalid_clock', 'non_finite_command', 'estimate_outside_view', 'start_outside_view')
#: Recoveries, counted as events.
EVENTS = ('rejoin', 're_anchor')


@dataclass
class Counters:
    """Counts for the diagnostic topic: dropped inputs, faults and recovery events."""

    dropped: Counter = field(default_factory=Counter)
    faults: Counter = field(default_factory=Counter)
    events: Counter = field(default_factory=Counter)

    def count(self, reason: str) -> None:
        """Count one more ``reason`` under dropped, faults or events."""
        if reason in FAULTS:
            self.faults[reason] += 1
        elif reason in EVENTS:
            self.events[reason] += 1
        else:
            self.dropped[reason] += 1


#: Image coordinates beyond this (px) are no camera's: refused before any arithmetic.
MAX_PIXEL_COORDINATE = 1e6
#: Clock readings beyond this (s, about 3 million years) are treated as a broken clock.
MAX_CLOCK_SECONDS = 1e14


class TrackingSupervisor:
    """Runs the visual servo loop on clock time with the safety rules of the module doc."""

    def __init__(self, camera: GroundPlaneCamera, config: ControllerConfig = ControllerConfig(),
                 limits: CommandLimits = CommandLimits(),
                 safety: SafetyConfig = SafetyConfig(),
                 rejoin: RejoinConfig = RejoinConfig(),
                 approach: FinalApproachConfig = FinalApproachConfig(),
                 aligned: bool = False) -> None:
        self.camera = camera
        self.aligned = aligned
        self.approach = approach
        self._approach: Optional[FinalApproach] = None
        self._end: Optional[ReferenceEnd] = None
        self._recent_headings = RecentHeadings(ENTRY_HEADINGS)
        self._offset = 0.0
        self.config = config
        self.limits = limits
        self.safety = safety
        self.rejoin = rejoin
        self._trigger = RejoinTrigger(rejoin)
        self._screen = reanchor_rule(safety)
        self.counters = Counters()
        self.reference: Optional[Reference] = None
        self.start_time: Optional[float] = None
        self.controller: Optional[VisualServoController] = None
        self._pending: list[_Measurement] = []
        self._newest: Optional[_Measurement] = None
        self._last_used: Optional[_Measurement] = None
        self._command = (0.0, 0.0)
        self._last_sample: Optional[int] = None
        self._resume_after: Optional[float] = None
        self._paused_at: Optional[float] = None
        self._heading: Optional[float] = None
        self._ticks_blind = 0
        self._blind_from = -math.inf
        self._used_since_start = 0
        self.state = State.IDLE

    def reconfigure(self, config: ControllerConfig, limits: CommandLimits,
                    safety: SafetyConfig, rejoin: RejoinConfig,
                    approach: Optional[FinalApproachConfig] = None) -> None:
        """Take new settings; tracking restarts with them from the next measurement."""
        self.config, self.limits, self.safety, self.rejoin = config, limits, safety, rejoin
        self.approach = self.approach if approach is None else approach
        self._end = self._reference_end(self.reference)
        self._trigger = RejoinTrigger(rejoin)
        self._screen = reanchor_rule(safety)
        self._forget_controller()

    # Inputs -----------------------------------------------------------------------------

    def set_reference(self, reference: Optional[Reference], start_time: Optional[float]) -> None:
        """Track ``reference`` from clock time ``start_time`` (s); None stops tracking."""
        self.reference = reference
        self._end = self._reference_end(reference)
        self.start_time = start_time
        self._paused_at = None
        self._forget_controller()

    def take_reference(self, reference: Optional[Reference], start_time: Optional[float],
                       now: float) -> bool:
        """
        Track ``reference`` from clock time ``start_time``; True if it continued the tracked one.

        A reference with the same ``t = 0`` that is, at ``now``, where the tracked one is and
        moving as it does (within ``CONTINUITY_POSITION`` px and ``CONTINUITY_VELOCITY``
        px/s) is swapped in keeping the estimate: a change of plan ahead of the robot causes
        no restart. So is one that did so at an instant of the last ``CONTINUITY_LOOKBACK`` s
        and is now within ``LATE_POSITION`` px: a plan whose switch passed before it came.
        Any other is taken by :meth:`set_reference` (a restart, and a rejoin if the robot is
        far from it). Not while a transition is being tracked, whose curve
        the new reference does not continue.
        """
        controller = self.controller
        if (reference is None or start_time is None or controller is None
                or self.start_time is None or abs(start_time - self.start_time) > 1e-9
                or self._paused_at is not None
                or (controller.transition is not None
                    and now - self.grid_origin < controller.transition.join)):
            self.set_reference(reference, start_time)
            return False
        if not self._continues(reference, now - self.start_time):
            self.set_reference(reference, start_time)
            return False
        self.reference = reference
        self._end = self._reference_end(reference)
        # A final approach under way was sized for the old end: it begins again if the
        # new reference crawls here too.
        self._approach = None
        tracked = ShiftedReference(reference, self._offset) if self.aligned else reference
        controller.continue_with(tracked, round((now - self.grid_origin)
                                                / self.config.sample_time))
        return True

    def _continues(self, reference: Reference, time: float) -> bool:
        """Whether ``reference`` continues the tracked one at reference time ``time`` (s)."""
        times = time - np.arange(0.0, CONTINUITY_LOOKBACK + 1e-9, 0.01)
        times = times[times >= min(time, 0.0)]  # before the start: now alone
        old_position, old_velocity, _ = self.reference.evaluate(times)
        new_position, new_velocity, _ = reference.evaluate(times)
        parted = np.hypot(*(new_position - old_position).T)
        agreed = (parted <= CONTINUITY_POSITION) & (
            np.hypot(*(new_velocity - old_velocity).T) <= CONTINUITY_VELOCITY)
        return bool(agreed[0] or (agreed.any() and parted[0] <= LATE_POSITION))

    def _reference_end(self, reference: Optional[Reference]) -> Optional[ReferenceEnd]:
        """How ``reference`` comes to rest, if the final approach is to settle it there."""
        if reference is None or not self.approach.enabled:
            return None
        try:
            return reference_end(self.camera, reference, self.config.heading_speed,
                                 self.config.sample_time)
        except (HomographyError, ValueError):
            return None

    def estimate(self, now: float) -> Optional[Estimate]:
        """
        Return the estimate predicted to clock time ``now`` (delay-compensated), or None.

        While tracking, the heading is that of the estimated image velocity (eq 12) while the
        robot moves (not in the final approach), else the one the controller carries (from
        the turn rate or a measured heading); in the final approach, once it has settled at
        rest, the means of the frames of the settle. While not tracking, the robot is taken
        at rest at its newest fresh measurement, with the marker's heading or the one the last
        controller ended with (None if neither is known). None without a fresh measurement.
        """
        controller = self.controller
        if controller is None:
            return self._resting_estimate(now)
        time = now - self.grid_origin
        try:
            pu, pv, vu, vv = controller.estimator.state_at(time)
            covariance = controller.estimator.position_covariance_at(time)
            pose = floor_pose(self.camera, np.array([pu, pv]), covariance)
            floor_velocity = self.camera.floor_velocity(np.array([pu, pv]), np.array([vu, vv]))
        except (HomographyError, ValueError):
            return None
        heading = controller.heading
        settled = None if self._approach is None else self._approach.settled_pose()
        if settled is not None:
            pose = pose._replace(position=np.array(settled[0]))
            heading = heading if settled[1] is None else settled[1]
        # In the final approach the robot turns on the spot and creeps: the velocity
        # estimate, lagging the stop, would point wherever it last moved.
        elif self._approach is None and (
                np.hypot(*floor_velocity) > controller.config.heading_speed):
            heading = math.atan2(floor_velocity[1], floor_velocity[0])
        return Estimate((pu, pv), (vu, vv), pose._replace(heading=heading), *self._command)

    def _resting_estimate(self, now: float) -> Optional[Estimate]:
        latest = self._newest
        if latest is None or now - latest.stamp > self.safety.measurement_timeout:
            return None
        try:
            heading = self._heading if latest.heading is None else self.camera.floor_heading(
                latest.position, latest.heading)
            pose = floor_pose(self.camera, np.array(latest.position),
                              self.config.measurement_variance * np.eye(2))
        except (HomographyError, ValueError):
            return None
        return Estimate(latest.position, (0.0, 0.0), pose._replace(heading=heading),
                        *self._command)

    def add_measurement(self, stamp: float, position: tuple[float, float], now: float,
                        heading: Optional[float] = None,
                        heading_variance: Optional[float] = None,
                        position_variance: Optional[float] = None) -> bool:
        """
        Queue an image position (px) captured at clock time ``stamp``; False if dropped.

        ``heading`` is the marker's image heading (rad, ``atan2(dv, du)``) where the marker
        measures it with a usable variance, else None; ``heading_variance`` (rad^2) is that
        variance, which lets the estimator weigh the heading at every speed (None: unknown,
        the heading is used at a start and at low speed only). ``position_variance`` (px^2)
        is the position's variance as the camera reports it, the scale of the camera's
        variances against the filter's ``N`` (None: the camera's noise is ``N``; see
        :meth:`VisualServoController.observe_heading`).
        """
        if not (math.isfinite(stamp) and all(math.isfinite(float(p)) for p in position)):
            self.counters.count('non_finite')
            return False
        if max(abs(float(p)) for p in position) > MAX_PIXEL_COORDINATE:
            self.counters.count('out_of_range')
            return False
        if stamp > now + self.safety.max_future:
            self.counters.count('from_future')
            return False
        if self._newest is not None and stamp <= self._newest.stamp:
            self.counters.count('duplicate' if stamp == self._newest.stamp else 'out_of_order')
            return False
        if heading is not None and not math.isfinite(heading):
            heading = None
        if heading is None or not (heading_variance is not None and heading_variance >= 0.0
                                   and math.isfinite(heading_variance)):
            heading_variance = None
        measurement = _Measurement(float(stamp), (float(position[0]), float(position[1])),
                                   heading, heading_variance, position_variance)
        if self._implies_excess_speed(measurement):
            self.counters.count('too_fast')
            return False
        self._newest = measurement
        self._pending.append(measurement)
        return True

    def _implies_excess_speed(self, measurement: _Measurement) -> bool:
        if self._last_used is None or measurement.stamp - self._last_used.stamp > 1.0:
            return False
        elapsed = max(measurement.stamp - self._last_used.stamp, 1e-3)
        distance = math.dist(measurement.position, self._last_used.position)
        return distance / elapsed > self.safety.max_image_speed

    # The control tick -------------------------------------------------------------------

    def tick(self, now: float) -> Optional[Output]:
        """Decide the command at clock time ``now``; None when nothing is commanded."""
        output = self._decide(now)
        if math.isfinite(now):
            self._recent_headings.commanded(now, self._command[1])
        return output

    def _decide(self, now: float) -> Optional[Output]:
        if not math.isfinite(now) or abs(now) > MAX_CLOCK_SECONDS:
            self.counters.count('invalid_clock')
            return self._stop(State.INVALID_CLOCK)
        if self.reference is None or self.start_time is None:
            return self._stop_or_idle(State.IDLE)
        if self._paused_at is not None:
            # Pause policy: the reference clock stands still until tracking resumes.
            self.start_time = now - self._paused_at
        reference_time = now - self.start_time
        reference_sample = round(reference_time / self.config.sample_time)
        if reference_sample < 0:
            return self._stop_or_idle(State.WAITING_FOR_START)
        if self._approach is not None and self._approach.done:
            self._end = None  # settled: nothing is left to approach
        if reference_sample * self.config.sample_time > self.reference.duration and (
                self._end is None or self.controller is None):
            self._forget_controller()
            return self._stop_or_idle(State.FINISHED)
        fresh = self._newest is not None and (
            now - self._newest.stamp <= self.safety.measurement_timeout)
        if not fresh:
            return self._lose(State.MEASUREMENT_TIMEOUT, now)
        transition = None
        if self.controller is None:
            if self._resume_after is not None and self._newest.stamp <= self._resume_after:
                return self._stop(State.MARKER_LOST)
            transition = self._begin(now)
            if self.controller is None:
                return self._stop(State.START_OUTSIDE_VIEW)
        sample = round((now - self.grid_origin) / self.config.sample_time)
        fed = self._feed(sample, now)
        if fed:
            self._ticks_blind = 0
        elif now > self._blind_from:
            self._ticks_blind += 1
        if self._ticks_blind > self.safety.coast_samples:
            return self._lose(State.MARKER_LOST, now)
        if self._approach is None and self._arriving(sample, reference_time, now):
            return self._approach_step(sample, now, begin=True)
        if self._approach is not None:
            return self._approach_step(sample, now)
        if transition is None:
            transition = self._rejoin_if_far(sample, now)
        output = self._control(sample, State.TRACKING if fed else State.COASTING)
        output.transition = transition
        return output

    def _arriving(self, sample: int, reference_time: float, now: float) -> bool:
        """
        Say whether the final approach begins here.

        It does where the reference crawls to its end, or brakes to it with the robot near
        its end point and slower than ``heading_speed`` (where eq 11 is singular: its
        feedback would spin the robot on the spot); not while a transition is tracked.
        """
        end, controller = self._end, self.controller
        if end is None or reference_time < end.braking_start or (
                controller.transition is not None
                and now - self.grid_origin < controller.transition.join):
            return False
        if reference_time >= end.crawl_start:
            return True
        if abs(controller.compensator.zeta) > self.config.heading_speed:
            return False
        try:
            position = self._estimated_floor_position(sample)
        except (HomographyError, ValueError):
            return False  # the control step that follows meets the same fault
        return math.dist(position, end.position) <= self.approach.entry_distance

    def _estimated_floor_position(self, sample: int) -> tuple[float, float]:
        """Return the estimate's floor position (m) at ``sample``; HomographyError if off it."""
        pu, pv, _, _ = self.controller.estimator.present_state(sample)
        position = self.camera.back_project(np.array([pu, pv]))
        return float(position[0]), float(position[1])

    def progress(self, now: float) -> Optional[tuple[float, float]]:
        """
        Return (fraction of the reference done, seconds to go) at clock time ``now``.

        Both are clamped to the reference (0 before its start, 1 and 0 s after its end);
        None without a reference. While paused (pause policy), as of the last tick.
        """
        if self.reference is None or self.start_time is None or not math.isfinite(now):
            return None
        duration = self.reference.duration
        done = min(max(now - self.start_time, 0.0), duration)
        return (done / duration if duration > 0.0 else 1.0), duration - done

    @property
    def grid_origin(self) -> float:
        """Clock time (s) of sample 0 of the controller's grid (its reference time 0)."""
        return self.start_time + self._offset

    def _forget_controller(self) -> None:
        if self.controller is not None:
            self._heading = self.controller.heading
        self.controller = None
        self._approach = None
        self._last_sample = None

    def _lose(self, state: State, now: float) -> Output:
        """Stop tracking; resume only with a measurement newer than any seen so far."""
        if self.controller is not None and self.rejoin.policy == 'pause':
            self._paused_at = now - self.start_time
        self._forget_controller()
        if self._newest is not None:
            self._resume_after = self._newest.stamp
        return self._stop(state)

    def _begin(self, now: float) -> Optional[TransitionReference]:
        """
        Start the controller from the newest measurement (at rest before, or resuming).

        Near the reference it starts as the paper's does; farther than ``rejoin.distance``
        it starts from rest (or from the speed still commanded) and plans a transition, and
        without a feasible one it starts as near the reference.
        The heading is the marker's, else the one the last controller ended with, else the
        reference's.
        """
        latest = self._newest
        sample_time = self.config.sample_time
        reference_time = now - self.start_time
        sample = round(reference_time / sample_time)
        self._offset = 0.0
        reference = self.reference
        if self.aligned:
            sample = math.floor(reference_time / sample_time)
            self._offset = reference_time - sample * sample_time
            reference = ShiftedReference(self.reference, self._offset)
        try:
            heading = self._heading if latest.heading is None else self.camera.floor_heading(
                latest.position, latest.heading)
            far = self._trigger.far_from(self.reference, reference_time, latest.position)
            controller = VisualServoController(self.camera, reference, self.config, self.limits)
            controller.start(latest.position, sample, heading, self._command, at_rest=far)
        except (HomographyError, ValueError):
            self.counters.count('start_outside_view')
            return None
        self.controller = controller
        self._pending.clear()
        self._screen.clear()
        self._last_sample = None
        self._last_used = latest
        self._resume_after = None
        self._ticks_blind = 0
        # The frames captured since the one it starts from are still on their way (older
        # than the start, they are dropped as too old): the first one captured after the
        # start arrives one latency later, and until then not seeing one is no loss.
        self._blind_from = now + (now - latest.stamp)
        self._used_since_start = 0
        self._paused_at = None
        if not far:
            return None
        self._trigger.mark(now)
        transition = self._plan(sample)
        if transition is None:
            # Without a transition nothing would bring it up to speed: start moving instead,
            # as near the reference (an unlimited robot needs no transition).
            controller.start(latest.position, sample, heading, self._command)
        return transition

    def _rejoin_if_far(self, sample: int, now: float) -> Optional[TransitionReference]:
        try:
            error = self.controller.tracking_error(sample)
        except ValueError:
            return None  # the step that follows meets the same fault, and handles it
        return self._plan(sample) if self._trigger.due(now, error) else None

    def _plan(self, sample: int) -> Optional[TransitionReference]:
        try:
            curve = self.controller.rejoin(sample, self.rejoin)
        except (HomographyError, ValueError):
            curve = None
        if curve is None:
            return None
        self.counters.count('rejoin')
        return self.controller.transition

    def _feed(self, sample: int, now: float) -> bool:
        """
        Correct the estimator with every measurement captured up to this sample's time.

        Returns whether any was used (a re-anchor counts as used). Each is screened against
        the estimate first (:mod:`visual_tracking.core.reanchor`): one that disagrees is an
        outlier, dropped once the gate is warm, and a consistent run of them re-anchors.
        ``aligned``, the tick comes with a frame whose arrival jitters about its grid instant:
        every measurement captured by ``now`` is used, one captured after the grid instant
        (by at most that jitter) as if at it.
        """
        origin = self.grid_origin
        grid_time = sample * self.config.sample_time
        horizon = (now if self.aligned else origin + grid_time) + 1e-9
        ready = [m for m in self._pending if m.stamp <= horizon]
        self._pending = [m for m in self._pending if m.stamp > horizon]
        controller = self.controller
        used = False
        for measurement in ready:
            time = min(measurement.stamp - origin, grid_time)
            screening = self._screen.screen(controller, time, measurement.position)
            if screening is Screening.RE_ANCHORED:
                self.counters.count('re_anchor')
                self._use(measurement, time)
                self._used_since_start = 0
                used = True
                continue
            if (screening is Screening.DISAGREES
                    and self._used_since_start >= self.safety.gate_warmup):
                self.counters.count('outlier')
                continue
            if controller.correct_at(time, measurement.position):
                self._use(measurement, time)
                used = True
            else:
                self.counters.count('too_old')
        return used

    def _use(self, measurement: _Measurement, time: float) -> None:
        self._last_used = measurement
        self._used_since_start += 1
        if measurement.heading is not None:
            self.controller.observe_heading(measurement.position, measurement.heading, time,
                                            measurement.heading_variance,
                                            measurement.position_variance)
            try:
                self._recent_headings.measured(measurement.stamp, self.camera.floor_heading(
                    measurement.position, measurement.heading))
            except HomographyError:
                pass  # not a heading on the floor: the turns carry the heading instead
        if self._approach is not None:
            try:
                position = self.camera.back_project(np.array(measurement.position))
                heading = None if measurement.heading is None else self.camera.floor_heading(
                    measurement.position, measurement.heading)
            except HomographyError:
                return  # not a point of the floor: it says nothing about the posture
            self._approach.observe(measurement.stamp, (float(position[0]), float(position[1])),
                                   heading)

    def _control(self, sample: int, state: State) -> Output:
        if self._last_sample is not None and sample <= self._last_sample:
            # The timer fired twice within one sample: repeat the decision, do not re-step.
            return Output(*self._command, state=state, sample=sample)
        try:
            decision = self.controller.step(sample)
        except NonFiniteCommand:
            self.counters.count('non_finite_command')
            self._forget_controller()
            return self._stop(State.NON_FINITE_COMMAND)
        except (HomographyError, ValueError):
            self.counters.count('estimate_outside_view')
            self._forget_controller()
            return self._stop(State.ESTIMATE_OUTSIDE_VIEW)
        self._command = self.controller.command
        self._last_sample = sample
        self.state = state
        return Output(*self._command, state, sample, decision)

    def _approach_step(self, sample: int, now: float, begin: bool = False) -> Output:
        """One sample of the final approach (``begin``: its first), held by the controller."""
        state = State.FINAL_APPROACH
        if self._last_sample is not None and sample <= self._last_sample:
            return Output(*self._command, state=state, sample=sample)
        controller = self.controller
        sample_time = self.config.sample_time
        try:
            if begin:
                self._approach = FinalApproach(self._end, self.approach, self.limits,
                                               self.config.heading_speed, now)
                heading = self._recent_headings.heading_at(now)
                self._approach.begin(self._estimated_floor_position(sample),
                                     controller.heading if heading is None else heading,
                                     sample_time)
            wanted = self._approach.decide(now, self._estimated_floor_position(sample),
                                           controller.heading, self._command, sample_time)
            decision = controller.hold(sample, wanted)
        except (HomographyError, ValueError):
            self.counters.count('estimate_outside_view')
            self._forget_controller()
            return self._stop(State.ESTIMATE_OUTSIDE_VIEW)
        self._approach.sent(now, controller.command)
        self._command = controller.command
        self._last_sample = sample
        self.state = state
        return Output(*self._command, state, sample, decision)

    def _stop(self, state: State) -> Output:
        """Decelerate towards zero within the acceleration limits (then hold zero)."""
        self._command = self.limits.apply(self._command, (0.0, 0.0), self.config.sample_time)
        self._last_sample = None
        self.state = state
        return Output(*self._command, state=state)

    def _stop_or_idle(self, state: State) -> Optional[Output]:
        """Stop a moving robot; once at rest, command nothing (leave the robot to others)."""
        if self._command != (0.0, 0.0):
            return self._stop(state)
        self.state = state
        self._last_sample = None
        return None


#: RejoinConfig's settings are named ``rejoin.distance``, ``rejoin.policy``, ... beside the
#: other configs' own names: controller_node's parameters, as the supervisor's settings.
REJOIN_PREFIX = 'rejoin.'
#: FinalApproachConfig's settings are ``final_approach.enabled``, ... likewise.
APPROACH_PREFIX = 'final_approach.'
#: The supervisor's configs in :class:`TrackingSupervisor`'s order, each with its prefix.
SUPERVISOR_SETTINGS = ((ControllerConfig, ''), (CommandLimits, ''), (SafetyConfig, ''),
                       (RejoinConfig, REJOIN_PREFIX), (FinalApproachConfig, APPROACH_PREFIX))


def supervisor_settings(values: Mapping[str, Any]) -> tuple:
    """
    Return the supervisor's configs, TrackingSupervisor's order, from ``values`` by name.

    The names are controller_node's parameters; the defaults fill what ``values`` lacks.
    Check the values first with :func:`refused_supervisor_settings`.
    """
    return tuple(settings_from(config(), values, prefix) for config, prefix in SUPERVISOR_SETTINGS)


def refused_supervisor_settings(values: Mapping[str, Any]) -> list[str]:
    """Why each of the supervisor's settings in ``values`` (by name) cannot be: a line each."""
    return [line for config, prefix in SUPERVISOR_SETTINGS
            for line in refused_settings(config(), values, prefix)]
