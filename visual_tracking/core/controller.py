"""
The visual servo controller of Fig. 2: estimator, error MPC and compensator in one step.

Per sample ``k`` (time ``t_k = k Ts``)::

    x_hat(k|k)   delayed Kalman filter, eqs 33-40
    eps(k|k)     = x_r(k) - x_hat(k|k),            x_r = [r, rdot] of the reference
    u(k)         = u_F(k) - K eps(k|k)            feedforward + error MPC, eqs 17-32
    v, omega     = compensator(x_hat, u)          eq 11, with v = zeta
    (v, omega)   limited; the estimator is told the u that the limited command realises

The feedforward is the zero-order-hold one, ``u_F(k) = (rdot(t_{k+1}) - rdot(t_k)) / Ts``:
with the input held over a sample (eq 19) it makes the sampled reference velocity exact,
where ``rddot(t_k)`` is only its first-order approximation.

The controller never sees the robot's pose: only delayed image measurements.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from visual_tracking.core.bezier import BezierCurve, map_derivatives, Reference
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.estimator import DelayedKalmanFilter
from visual_tracking.core.limits import CommandLimits, UNLIMITED
from visual_tracking.core.linearisation import DynamicCompensator
from visual_tracking.core.mpc import ErrorMPC
from visual_tracking.core.rejoin import (ImageState, plan_transition, RejoinConfig,
                                         TransitionReference)
from visual_tracking.core.settings import setting


#: A floor speed (m/s) or acceleration (m/s^2) of the reference below this has no direction.
AT_REST = 1e-6
#: Instants (a quarter sample apart) the departure heading is looked for at a time.
DEPARTURE_WINDOW = 64


@dataclass(frozen=True)
class ControllerConfig:
    """
    Tuning of the controller (names and units as in eqs 62-63).

    ``heading_speed`` (m/s): below this floor speed the heading is not taken from the
    image velocity (eq 12 is ill-conditioned there) but carried by the unicycle model or set
    from a measured marker heading. ``forward_only``: ``zeta`` is kept >= 0, so a robot far
    from its reference turns towards it instead of backing up along it (the references and
    transitions here all run forwards). ``heading_variance_scale``: the filter's covariance
    is in the units of its tuning ``N``, ``V``, not of the camera's noise (see
    :meth:`VisualServoController.observe_heading`, which converts a heading's variance into
    them); with the paper's ``V`` it still believes its velocity several times less certain
    than it is (paper scenario, position only: the velocity across the heading varies by
    0.5 px^2/s^2 about the truth, the filter says 4.9, with ``N`` 1.5 times the camera's
    2 px^2), so a heading weighed without this margin would outweigh it. The default 10/3
    keeps the best of the scales 1, 2, 3, 5, 10, 30 tried before that conversion (5, on
    three of the four scenarios of the README's measured-heading table), whose ``N`` /
    noise is 1.5.
    """

    sample_time: float = setting(0.1, 'control sample time Ts', 's', 1e-3, 10.0,
                                 read_only=True)
    horizon: int = setting(5, 'MPC prediction horizon h, eq 20', 'samples', 1, 200)
    state_weight: tuple[float, float] = setting(
        (1.0, 0.1), 'MPC state weights Q on position and velocity error, eq 62',
        '1/px^2, s^2/px^2', 0.0, 1e9)
    input_weight: float = setting(0.001, 'MPC input weight R, eq 62', 's^4/px^2', 1e-12, 1e9)
    reference_model: tuple[float, float] = setting(
        (0.65, 0.65), 'diagonal of the reference error model A_r, eq 31', '', -1.0, 1.0)
    measurement_variance: float = setting(3.0, 'measurement noise variance N, eq 63', 'px^2',
                                          1e-9, 1e9)
    process_covariance: tuple[float, float] = setting(
        (0.05, 0.5), 'process noise per sample V, eq 63', 'px^2, px^2/s^2', 0.0, 1e9)
    initial_covariance: tuple[float, float] = setting(
        (0.05, 0.5), 'initial covariance P0, eq 63', 'px^2, px^2/s^2', 0.0, 1e9)
    max_delay_steps: int = setting(20, 'oldest measurement used', 'samples', 0, 1000)
    heading_speed: float = setting(
        0.03, 'below this floor speed the heading comes from the turn rate or a measured '
        'marker heading, not eq 12', 'm/s', 1e-3, 10.0)
    forward_only: bool = setting(True, 'keep zeta >= 0: the robot drives forwards only')
    heading_variance_scale: float = setting(
        10.0 / 3.0, 'the filter takes a measured heading with its variance, in the units of N '
        '(times N over the position variance the same measurement reports), times this: V '
        '(eq 63) overstates how far the velocity strays from the model, so the heading needs '
        'the same margin', '', 0.0, 1e6)


@dataclass(frozen=True)
class ControlStep:
    """What one step decided, for the robot and for diagnostics (m/s, rad/s, px, px/s, rad)."""

    linear_velocity: float
    angular_velocity: float
    reference_position: tuple[float, float]
    estimated_position: tuple[float, float]
    estimated_velocity: tuple[float, float]
    image_acceleration: tuple[float, float]
    heading: float


class NonFiniteCommand(ValueError):
    """The control law produced a non-finite command (it is never applied)."""


class SampledReference:
    """
    The reference on the sample grid ``t_k = k Ts``, evaluated once for all samples.

    Each sample holds ``r(t_k)``, ``rdot(t_k)`` and the zero-order-hold feedforward
    ``u_F(k) = (rdot(t_{k+1}) - rdot(t_k)) / Ts``, with ``t_{k+1}`` clamped to the end so the
    reference's stop at its end is not a one-sample impulse. A spline evaluation costs tens
    of microseconds; the control step only needs the grid. Samples past the grid are
    evaluated on demand.
    """

    def __init__(self, reference: Reference, sample_time: float, first_sample: int) -> None:
        self.reference = reference
        self.sample_time = sample_time
        self.first_sample = first_sample
        last_sample = int(np.ceil(reference.duration / sample_time)) + 1
        samples = np.arange(first_sample, max(last_sample, first_sample) + 1)
        self._grid = self._rows(samples * sample_time).tolist()

    def _rows(self, times: np.ndarray) -> np.ndarray:
        position, velocity, _ = self.reference.evaluate(times)
        later = np.minimum(times + self.sample_time, max(self.reference.duration, times.max()))
        _, next_velocity, _ = self.reference.evaluate(later)
        feedforward = (next_velocity - velocity) / self.sample_time
        return np.hstack([position, velocity, feedforward])

    def at(self, sample: int) -> list[float]:
        """``[r_u, r_v, rdot_u, rdot_v, uF_u, uF_v]`` at sample ``k``."""
        index = sample - self.first_sample
        if 0 <= index < len(self._grid):
            return self._grid[index]
        return self._rows(np.array([sample * self.sample_time]))[0].tolist()


class VisualServoController:
    """
    Tracks ``reference`` (image frame) with a robot seen through ``camera``.

    ``camera`` is the homography the controller *believes*, which may differ from the true
    one; ``limits`` are the robot's command limits, applied to every command, so that the
    estimator can be told what the robot really does. :meth:`start` initialises the states
    from the first measurement; :meth:`correct` feeds each measurement with the sample it was
    taken at; :meth:`step` is called once per sample and returns the command to hold until
    the next one; :meth:`rejoin` puts a transition curve in front of the reference.
    """

    def __init__(self, camera: GroundPlaneCamera, reference: Reference,
                 config: ControllerConfig = ControllerConfig(),
                 limits: CommandLimits = UNLIMITED) -> None:
        self.camera = camera
        self.reference = reference
        self.config = config
        self.limits = limits
        self.mpc = ErrorMPC(config.sample_time, config.horizon, config.state_weight,
                            config.input_weight, config.reference_model)
        self.estimator = DelayedKalmanFilter(
            config.sample_time, config.measurement_variance, config.process_covariance,
            config.initial_covariance, config.max_delay_steps)
        self.compensator: DynamicCompensator | None = None
        self.transition: TransitionReference | None = None
        self.command = (0.0, 0.0)
        self._samples: SampledReference | None = None
        self._last_input = (0.0, 0.0)

    def start(self, measured_position: np.ndarray, sample: int = 0,
              heading: Optional[float] = None, command: tuple[float, float] = (0.0, 0.0),
              at_rest: bool = False) -> None:
        """
        Begin tracking at ``sample`` with the robot seen at ``measured_position`` (px).

        The states start as the paper's simulation does: the compensator's ``zeta(0)`` is the
        reference's floor speed at ``sample`` and the heading its floor heading, both taken
        where the reference is; the image velocity estimate is that floor velocity seen at the
        *measured* position, ``F(p) zeta [cos phi, sin phi]``. ``heading`` (rad, floor), when
        the marker measures it, replaces the reference's. ``command`` is what the robot was
        last told, the base of the rate limits; a robot ``at_rest``, or one resuming while
        moving, starts from that speed instead of the reference's.
        """
        self.transition = None
        self._samples = SampledReference(self.reference, self.config.sample_time, sample)
        self.command = (float(command[0]), float(command[1]))
        reference_position = np.array(self._samples.at(sample)[0:2])
        floor_velocity = self.camera.floor_velocity(reference_position,
                                                    np.array(self._samples.at(sample)[2:4]))
        speed = float(np.hypot(*floor_velocity))
        if heading is None:
            heading = (float(np.arctan2(floor_velocity[1], floor_velocity[0]))
                       if speed > AT_REST else self._departure_heading(sample))
        if at_rest or self.command[0] != 0.0:
            speed = self.command[0]
        velocity = self.camera.jacobian(np.asarray(measured_position, dtype=float)) @ (
            speed * np.array([math.cos(heading), math.sin(heading)]))
        self.estimator.reset(sample, measured_position, velocity)
        # A turn on the spot aims to close its angle over two samples (see the compensator).
        self.compensator = DynamicCompensator(self.camera, speed, heading,
                                              heading_speed=self.config.heading_speed,
                                              turn_time=2.0 * self.config.sample_time)
        self._last_input = (0.0, 0.0)

    def _departure_heading(self, sample: int) -> float:
        """
        Return the floor heading (rad) in which the reference, at rest at ``sample``, leaves.

        A reference at rest has no velocity to give a heading (``atan2(0, 0)`` says 0 rad):
        one planned from rest, or one read before its start, as the aligned grid reads it
        when tracking begins on a tick up to half a sample before the reference starts. A
        robot believed to face 0 rad turns on the spot the wrong way, its estimate is told
        the motion of the believed heading, and once the gate is warm it rejects the camera.
        From rest a curve accelerates along the way it leaves (a goal plan along the heading
        it was planned from), and once moving it moves along it: the first of the two seen,
        every quarter sample from ``sample`` on, as ``reference_end`` (final approach) finds
        the end heading; 0 rad if it never moves.
        """
        step = 0.25 * self.config.sample_time
        start = sample * self.config.sample_time
        count = max(math.ceil((self.reference.duration - start) / step), 0) + 1
        # A start runs inside a control tick: look a window at a time, not at the whole
        # (possibly long) reference, since a curve that leaves does so near its start.
        for first_index in range(0, count, DEPARTURE_WINDOW):
            times = start + step * np.arange(first_index, min(first_index + DEPARTURE_WINDOW,
                                                              count))
            _, velocity, acceleration = map_derivatives(self.camera.inverse,
                                                        *self.reference.evaluate(times))
            moving = np.hypot(velocity[:, 0], velocity[:, 1]) > AT_REST
            accelerating = np.hypot(acceleration[:, 0], acceleration[:, 1]) > AT_REST
            leaving = np.flatnonzero(moving | accelerating)
            if leaving.size:
                first = leaving[0]
                direction = velocity[first] if moving[first] else acceleration[first]
                return math.atan2(direction[1], direction[0])
        return 0.0

    def correct(self, sample: int, measured_position: np.ndarray) -> bool:
        """Feed the image position (px) measured at ``sample``; False if it was too old."""
        return self.estimator.correct(sample, measured_position)

    def correct_at(self, time: float, measured_position: tuple[float, float]) -> bool:
        """Feed the image position (px) measured at ``time`` (s); False if it was too old."""
        return self.estimator.correct_at(time, measured_position)

    def squared_innovation(self, time: float,
                           measured_position: tuple[float, float]) -> Optional[float]:
        """Squared Mahalanobis distance of a measurement (see the estimator); None: too old."""
        return self.estimator.squared_innovation(time, measured_position)

    def reanchor(self, time: float, position: tuple[float, float],
                 velocity: tuple[float, float],
                 covariance: Optional[tuple[float, float, float]] = None) -> bool:
        """Restart the estimate at ``time`` on a fitted line (see the estimator)."""
        return self.estimator.reanchor(time, position, velocity, covariance)

    @property
    def heading(self) -> float:
        """Return the floor heading the compensator works with, in rad."""
        return self._require_started().heading

    def observe_heading(self, measured_position: np.ndarray, image_heading: float,
                        time: float, variance: Optional[float],
                        position_variance: Optional[float] = None) -> None:
        """
        Use a marker heading (rad, image angle ``atan2(dv, du)``) measured at ``time`` (s).

        ``measured_position`` (px) is where the marker was seen. With its noise ``variance``
        (rad^2) the estimator takes it at every speed as the direction of the image velocity
        at ``time`` (:meth:`DelayedKalmanFilter.correct_heading_at`); a heading of unknown
        variance (None) is not weighed there. The compensator also takes it at low speed,
        where eq 12 cannot give it.

        The filter's covariance is not the camera's: it grows from ``N`` and ``V``, the
        tuning (eq 63), and multiplying all of ``N``, ``V``, ``P0`` by one factor leaves
        every gain unchanged and only scales it. So a heading's variance, in the camera's
        units, is first put in the filter's: times ``N`` over ``position_variance`` (px^2),
        the variance the same camera reports for this measurement's position (the filter
        weighs that position at ``N``). Without it (None, or not a positive number) ``N``
        is taken as the camera's own. Then ``heading_variance_scale`` adds the margin for
        ``V``. An ArUco tag on the simulated rig is good to 0.06 px^2 against ``N`` = 3
        px^2, and the filter's velocity, which the positions of 20 frames a second on an
        exact drive make good to 0.1 px/s across the heading, believed itself uncertain by
        1.8 px/s: weighed in the camera's units, the tag's heading (0.02 rad, about 0.8
        px/s across the motion) pulled it off by 0.4 px/s.
        """
        compensator = self._require_started()
        if variance is not None:
            known = (position_variance is not None and math.isfinite(position_variance)
                     and position_variance > 0.0)
            units = self.config.measurement_variance / position_variance if known else 1.0
            weighed = variance * units * self.config.heading_variance_scale
            # A position reported as all but exact makes any heading worthless beside it.
            if math.isfinite(weighed):
                self.estimator.correct_heading_at(time, image_heading, weighed)
        compensator.set_heading(self.camera.floor_heading(measured_position, image_heading))

    def tracking_error(self, sample: int) -> float:
        """Distance (px) from the estimate to the tracked reference at ``sample``."""
        self._require_started()
        pu, pv, _, _ = self.estimator.present_state(sample)
        ru, rv = self._samples.at(sample)[0:2]
        return math.hypot(ru - pu, rv - pv)

    def rejoin(self, sample: int, config: RejoinConfig) -> Optional[BezierCurve]:
        """
        Plan a transition from the present estimate to the reference, and track it.

        Returns the curve (px, starting at ``t_k``), or None if none is feasible within
        the limits (the reference is then tracked directly, as before).
        """
        compensator = self._require_started()
        pu, pv, vu, vv = self.estimator.present_state(sample)
        at_rest = compensator.floor_speed <= compensator.heading_speed and (
            abs(compensator.zeta) <= compensator.heading_speed)
        state = ImageState((pu, pv), (0.0, 0.0) if at_rest else (vu, vv),
                           (0.0, 0.0) if at_rest else self._last_input, compensator.heading)
        time = sample * self.config.sample_time
        curve = plan_transition(self.camera, self.reference, time, state, self.limits, config)
        if curve is not None:
            self.transition = TransitionReference(self.reference, curve, time)
            self._samples = SampledReference(self.transition, self.config.sample_time, sample)
        return curve

    def continue_with(self, reference: Reference, sample: int) -> None:
        """
        Track ``reference`` from ``sample`` on, keeping the estimate and the compensator.

        For a reference that continues the one tracked (the same position and velocity
        there): restarting would throw away a good estimate and cause a transient.
        """
        self._require_started()
        self.reference = reference
        self.transition = None
        self._samples = SampledReference(reference, self.config.sample_time, sample)

    def hold(self, sample: int, wanted: tuple[float, float]) -> ControlStep:
        """
        Send ``wanted`` ``(v, omega)`` over sample ``k``, decided outside the control law.

        For the final approach (:mod:`visual_tracking.core.final_approach`), which turns and
        creeps where eq 11 is singular. The limits apply as in :meth:`step`, and the estimator
        and the compensator are told the held motion, so the estimate stays predicted to the
        present and the heading is carried by the turn rate.
        """
        compensator = self._require_started()
        ts = self.config.sample_time
        pu, pv, vu, vv = self.estimator.present_state(sample)
        # Only to set the compensator's linearisation point to the estimate (held_motion's).
        compensator.command((pu, pv), (vu, vv), (0.0, 0.0))
        speed, omega = self.limits.apply(self.command, wanted, ts)
        motion = self._send(sample, speed, omega, speed)
        ru, rv = self._samples.at(sample)[0:2]
        return ControlStep(speed, omega, (ru, rv), (pu, pv), (vu, vv), motion.velocity_input,
                           compensator.heading)

    def _send(self, sample: int, speed: float, omega: float, next_zeta: float):
        """Hold ``(speed, omega)`` over sample ``k``: tell the estimator the held motion."""
        compensator = self._require_started()
        ts = self.config.sample_time
        motion = compensator.held_motion(speed, omega, next_zeta, ts)
        self.estimator.record_input(sample, motion.velocity_input, motion.position_input)
        self._last_input = motion.velocity_input
        compensator.advance(next_zeta, omega, ts)
        self.command = (speed, omega)
        return motion

    def _require_started(self) -> DynamicCompensator:
        if self.compensator is None or self._samples is None:
            raise RuntimeError('start() the controller before stepping it')
        return self.compensator

    def step(self, sample: int) -> ControlStep:
        """
        Decide the command ``(v, omega)`` to hold over sample ``k = sample``, within limits.

        Eq 11 gives ``zetadot`` and ``omega``; ``zeta`` ramps by ``zetadot`` over the sample
        in the compensator's model, while the robot holds one speed for the whole sample, so
        the speed sent is the ramp's mean ``zeta + Ts zetadot / 2``: it covers the ramp's
        distance. The limits apply to what is sent (:meth:`CommandLimits.apply`). ``zeta(k+1)``
        is the end of a ramp whose mean is the speed sent and whose slope is within the
        acceleration limit (back-calculation anti-windup): where the limits cut the command,
        ``zeta`` stays what the robot really does, and it never leaves the speed range. The
        estimator is told the motion the sent command really gives
        (:meth:`DynamicCompensator.held_motion`), not the one asked for. Raises
        :class:`NonFiniteCommand` rather than return a NaN.
        """
        compensator = self._require_started()
        ts = self.config.sample_time
        pu, pv, vu, vv = self.estimator.present_state(sample)
        ru, rv, dru, drv, feed_u, feed_v = self._samples.at(sample)
        # u = u_F - u_B with u_B from eq 32 on eps(k|k) = x_r - x_hat, per image axis.
        acceleration = (feed_u - self.mpc.feedback(ru - pu, dru - vu),
                        feed_v - self.mpc.feedback(rv - pv, drv - vv))
        wanted = compensator.command((pu, pv), (vu, vv), acceleration)
        if not math.isfinite(wanted.linear_velocity + wanted.angular_velocity
                             + wanted.zeta_rate):
            raise NonFiniteCommand(f'non-finite command {wanted}')
        limits = self.limits
        slowest = 0.0 if self.config.forward_only else -limits.max_linear_velocity
        zeta = compensator.zeta
        ramp_mean = max(zeta + 0.5 * ts * wanted.zeta_rate, slowest)
        speed, omega = limits.apply(self.command, (ramp_mean, wanted.angular_velocity), ts)
        # The ramp ends at most half an acceleration step from its mean, the speed sent: where
        # a limit cut the command, zeta goes on from the steepest feasible ramp about it.
        half_reach = 0.5 * limits.max_linear_acceleration * ts
        next_zeta = min(max(zeta + ts * wanted.zeta_rate, speed - half_reach, slowest),
                        speed + half_reach, limits.max_linear_velocity)
        motion = self._send(sample, speed, omega, next_zeta)
        return ControlStep(speed, omega, (ru, rv), (pu, pv), (vu, vv), motion.velocity_input,
                           wanted.heading)
