"""
The controller as a robot should run it: timing, gating, limits and safe stops.

:class:`TrackingSupervisor` wraps :class:`~visual_tracking.core.controller.VisualServoController`
for a live system where measurements arrive with capture stamps on a clock, the reference
starts at a clock time, and the controller ticks on its own timer. It owns every rule that
keeps the robot safe (no ROS here, so the rules are tested without DDS):

* **Timing.** A measurement is used at its capture time (its delay comes from its stamp, so a
  delay that varies frame to frame is compensated). Stamps not newer than the newest one
  (out of order, duplicated) and stamps from the future are dropped and counted.
* **Outliers.** A measurement whose innovation has a squared Mahalanobis distance above
  ``gate_mahalanobis`` (chi-square, 2 dof), or that implies an image speed above
  ``max_image_speed``, is dropped and counted. The innovation gate opens only after
  ``gate_warmup`` measurements since a (re)start: until then the estimate is the prior, whose
  covariance (the paper's P0) says nothing about a robot that starts off the reference.
* **Lost marker.** Without measurements the estimator's prediction is used (coasting) for
  ``coast_samples`` samples; after that, or after ``measurement_timeout`` s without a fresh
  measurement, the robot decelerates to zero within the acceleration limits and holds zero.
  When measurements return, tracking restarts from the newest one, and the command ramps up
  within the limits again (no jump).
* **Limits.** ``|v|``, ``|omega|`` and their changes per sample are limited; the compensator's
  integrator ``zeta`` is saturated at the speed limit and set back to the speed actually
  commanded (back-calculation anti-windup), so it never winds up against a limit.
* **Ends.** Before the reference starts nothing is commanded; at its end the robot stops.
  A non-finite command is never output: it stops the robot and is counted.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
import math
from typing import Optional

from visual_tracking.core.bezier import Reference
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.controller import ControllerConfig, ControlStep, VisualServoController
from visual_tracking.core.limits import CommandLimits


@dataclass(frozen=True)
class SafetyConfig:
    """Watchdog and gating settings (s, samples, chi-square units, px/s)."""

    measurement_timeout: float = 0.5
    coast_samples: int = 5
    gate_mahalanobis: float = 13.8
    max_image_speed: float = 2000.0
    max_future: float = 0.05
    max_consecutive_outliers: int = 3
    gate_warmup: int = 10


@dataclass
class Output:
    """What the robot is told this tick, and why."""

    linear_velocity: float
    angular_velocity: float
    state: str
    sample: Optional[int] = None
    step: Optional[ControlStep] = None


@dataclass
class _Measurement:
    stamp: float
    position: tuple[float, float]


@dataclass
class Counters:
    """Counts of everything dropped or refused, by reason, for the diagnostic topic."""

    dropped: Counter = field(default_factory=Counter)

    def count(self, reason: str) -> None:
        """Count one more ``reason``."""
        self.dropped[reason] += 1


#: Image coordinates beyond this (px) are no camera's: refused before any arithmetic.
MAX_PIXEL_COORDINATE = 1e6
#: Clock readings beyond this (s, about 3 million years) are treated as a broken clock.
MAX_CLOCK_SECONDS = 1e14


class TrackingSupervisor:
    """Runs the visual servo loop on clock time with the safety rules of the module doc."""

    def __init__(self, camera: GroundPlaneCamera, config: ControllerConfig = ControllerConfig(),
                 limits: CommandLimits = CommandLimits(),
                 safety: SafetyConfig = SafetyConfig()) -> None:
        self.camera = camera
        self.config = config
        self.limits = limits
        self.safety = safety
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
        self._ticks_blind = 0
        self._consecutive_outliers = 0
        self._used_since_start = 0
        self.state = 'idle'

    # Inputs -----------------------------------------------------------------------------

    def set_reference(self, reference: Optional[Reference], start_time: Optional[float]) -> None:
        """Track ``reference`` from clock time ``start_time`` (s); None stops tracking."""
        self.reference = reference
        self.start_time = start_time
        self.controller = None
        self._last_sample = None

    def add_measurement(self, stamp: float, position: tuple[float, float], now: float) -> bool:
        """Queue an image position (px) captured at clock time ``stamp``; False if dropped."""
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
        measurement = _Measurement(float(stamp), (float(position[0]), float(position[1])))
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
        if not math.isfinite(now) or abs(now) > MAX_CLOCK_SECONDS:
            self.counters.count('invalid_clock')
            return self._stop('invalid_clock')
        if self.reference is None or self.start_time is None:
            return self._stop_or_idle('idle')
        sample = round((now - self.start_time) / self.config.sample_time)
        if sample < 0:
            return self._stop_or_idle('waiting_for_start')
        if sample * self.config.sample_time > self.reference.duration:
            self.controller = None
            return self._stop_or_idle('finished')
        fresh = self._newest is not None and (
            now - self._newest.stamp <= self.safety.measurement_timeout)
        if not fresh:
            return self._lose('measurement_timeout')
        if self.controller is None:
            if self._resume_after is not None and self._newest.stamp <= self._resume_after:
                return self._stop('marker_lost')
            self._begin(sample)
            if self.controller is None:
                return self._stop('start_outside_view')
        if self._feed(sample):
            self._ticks_blind = 0
        else:
            self._ticks_blind += 1
        if self._ticks_blind > self.safety.coast_samples:
            return self._lose('marker_lost')
        return self._control(sample, 'coasting' if self._ticks_blind else 'tracking')

    def _lose(self, state: str) -> Output:
        """Stop tracking; resume only with a measurement newer than any seen so far."""
        self.controller = None
        if self._newest is not None:
            self._resume_after = self._newest.stamp
        return self._stop(state)

    def _begin(self, sample: int) -> None:
        """Start the controller from the newest measurement (at rest before, or resuming)."""
        self.controller = VisualServoController(self.camera, self.reference, self.config)
        latest = self._newest
        try:
            self.controller.start(latest.position, sample)
        except (HomographyError, ValueError):
            self.counters.count('start_outside_view')
            self.controller = None
            return
        self._pending.clear()
        self._last_sample = None
        self._last_used = latest
        self._resume_after = None
        self._ticks_blind = 0
        self._consecutive_outliers = 0
        self._used_since_start = 0
        if self._command[0] != 0.0:
            # Resuming while still moving: continue from the speed actually commanded.
            self.controller.compensator.zeta = self._command[0]

    def _feed(self, sample: int) -> bool:
        """
        Correct the estimator with every measurement captured up to this sample's time.

        Returns whether any was used. After ``max_consecutive_outliers`` gated measurements
        in a row the next one is used regardless: a run of "outliers" means the estimate, not
        the camera, is wrong, and refusing them all would lose the robot.
        """
        sample_time = self.config.sample_time
        horizon = self.start_time + sample * sample_time + 1e-9
        ready = [m for m in self._pending if m.stamp <= horizon]
        self._pending = [m for m in self._pending if m.stamp > horizon]
        estimator = self.controller.estimator
        used = False
        for measurement in ready:
            time = measurement.stamp - self.start_time
            trusted = (self._consecutive_outliers >= self.safety.max_consecutive_outliers
                       or self._used_since_start < self.safety.gate_warmup)
            if not trusted and not self._within_gate(time, measurement.position):
                self.counters.count('outlier')
                self._consecutive_outliers += 1
                continue
            if estimator.correct_at(time, measurement.position):
                self._last_used = measurement
                self._consecutive_outliers = 0
                self._used_since_start += 1
                used = True
            else:
                self.counters.count('too_old')
        return used

    def _within_gate(self, time: float, position: tuple[float, float]) -> bool:
        """Innovation gate: squared Mahalanobis distance of the measurement (chi-square 2)."""
        estimator = self.controller.estimator
        if time < estimator.delayed_time:
            return True  # the estimator refuses it as too old, and that is counted
        predicted_u, predicted_v, _, _ = estimator.state_at(time)
        variance = estimator.covariance_at(time)[0, 0] + estimator.measurement_variance
        distance = math.hypot(position[0] - predicted_u, position[1] - predicted_v)
        return distance * distance / variance <= self.safety.gate_mahalanobis

    def _control(self, sample: int, state: str) -> Output:
        if self._last_sample is not None and sample <= self._last_sample:
            # The timer fired twice within one sample: repeat the decision, do not re-step.
            return Output(*self._command, state=state, sample=sample)
        try:
            decision = self.controller.step(sample)
        except (HomographyError, ValueError):
            self.counters.count('estimate_outside_view')
            self.controller = None
            return self._stop('estimate_outside_view')
        wanted = (decision.linear_velocity, decision.angular_velocity)
        if not all(math.isfinite(value) for value in wanted):
            self.counters.count('non_finite_command')
            self.controller = None
            return self._stop('non_finite_command')
        applied = self._limit(wanted)
        compensator = self.controller.compensator
        # Back-calculation anti-windup: zeta(k+1) continues from the speed the robot is really
        # given (its step Ts*zetadot kept), then saturates at the speed limit.
        zeta = applied[0] + (compensator.zeta - wanted[0])
        compensator.zeta = min(max(zeta, -self.limits.max_linear_velocity),
                               self.limits.max_linear_velocity)
        self._command = applied
        self._last_sample = sample
        self.state = state
        return Output(applied[0], applied[1], state, sample, decision)

    def _limit(self, wanted: tuple[float, float]) -> tuple[float, float]:
        return self.limits.apply(self._command, wanted, self.config.sample_time)

    def _stop(self, state: str) -> Output:
        """Decelerate towards zero within the acceleration limits (then hold zero)."""
        self._command = self._limit((0.0, 0.0))
        self._last_sample = None
        self.state = state
        return Output(*self._command, state=state)

    def _stop_or_idle(self, state: str) -> Optional[Output]:
        """Stop a moving robot; once at rest, command nothing (leave the robot to others)."""
        if self._command != (0.0, 0.0):
            return self._stop(state)
        self.state = state
        self._last_sample = None
        return None
