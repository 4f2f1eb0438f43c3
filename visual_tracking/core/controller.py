"""
The visual servo controller of Fig. 2: estimator, error MPC and compensator in one step.

Per sample ``k`` (time ``t_k = k Ts``)::

    x_hat(k|k)   delayed Kalman filter, eqs 33-40
    eps(k|k)     = x_r(k) - x_hat(k|k),            x_r = [r, rdot] of the reference
    u(k)         = rddot_r(k) - K eps(k|k)        feedforward + error MPC, eqs 17-32
    v, omega     = compensator(x_hat, u)          eq 11, with v = zeta

The controller never sees the robot's pose: only delayed image measurements.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from visual_tracking.core.bezier import Reference
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.estimator import DelayedKalmanFilter
from visual_tracking.core.linearisation import DynamicCompensator
from visual_tracking.core.mpc import ErrorMPC


@dataclass(frozen=True)
class ControllerConfig:
    """Tuning of the controller (names and units as in eqs 62-63)."""

    sample_time: float = 0.1
    horizon: int = 5
    state_weight: tuple[float, float] = (1.0, 0.1)
    input_weight: float = 0.001
    reference_model: tuple[float, float] = (0.65, 0.65)
    measurement_variance: float = 3.0
    process_covariance: tuple[float, float] = (0.05, 0.5)
    initial_covariance: tuple[float, float] = (0.05, 0.5)
    max_delay_steps: int = 20


@dataclass(frozen=True)
class ControlStep:
    """What one step decided, for the robot and for diagnostics (px, px/s, px/s^2, rad)."""

    linear_velocity: float
    angular_velocity: float
    reference_position: tuple[float, float]
    estimated_position: tuple[float, float]
    estimated_velocity: tuple[float, float]
    image_acceleration: tuple[float, float]
    heading: float


class SampledReference:
    """
    The reference on the sample grid ``t_k = k Ts``, evaluated once for all samples.

    A spline evaluation costs tens of microseconds; the control step only needs the grid.
    Samples past the grid (after the end) are evaluated on demand, where the reference
    holds its end point at rest.
    """

    def __init__(self, reference: Reference, sample_time: float, first_sample: int) -> None:
        self.reference = reference
        self.sample_time = sample_time
        self.first_sample = first_sample
        last_sample = int(np.ceil(reference.duration / sample_time)) + 1
        samples = np.arange(first_sample, max(last_sample, first_sample) + 1)
        position, velocity, acceleration = reference.evaluate(samples * sample_time)
        self._grid = np.hstack([position, velocity, acceleration]).tolist()

    def at(self, sample: int) -> list[float]:
        """``[r_u, r_v, rdot_u, rdot_v, rddot_u, rddot_v]`` at sample ``k``."""
        index = sample - self.first_sample
        if 0 <= index < len(self._grid):
            return self._grid[index]
        position, velocity, acceleration = self.reference.evaluate(
            np.array(sample * self.sample_time))
        return [*position.tolist(), *velocity.tolist(), *acceleration.tolist()]


class VisualServoController:
    """
    Tracks ``reference`` (image frame) with a robot seen through ``camera``.

    ``camera`` is the homography the controller *believes*, which may differ from the true
    one. :meth:`start` initialises the states from the first measurement; :meth:`correct`
    feeds each measurement with the sample it was taken at; :meth:`step` is called once per
    sample and returns the command to hold until the next one.
    """

    def __init__(self, camera: GroundPlaneCamera, reference: Reference,
                 config: ControllerConfig = ControllerConfig()) -> None:
        self.camera = camera
        self.reference = reference
        self.config = config
        self.mpc = ErrorMPC(config.sample_time, config.horizon, config.state_weight,
                            config.input_weight, config.reference_model)
        self.estimator = DelayedKalmanFilter(
            config.sample_time, config.measurement_variance, config.process_covariance,
            config.initial_covariance, config.max_delay_steps)
        self.compensator: DynamicCompensator | None = None
        self._samples: SampledReference | None = None

    def start(self, measured_position: np.ndarray, sample: int = 0) -> None:
        """
        Begin tracking at ``sample`` with the robot seen at ``measured_position`` (px).

        The states start as the paper's simulation does: the compensator's ``zeta(0)`` is the
        reference's initial floor speed, the heading the reference's initial floor heading,
        and the image velocity estimate the reference's; the position is the measurement.
        """
        self._samples = SampledReference(self.reference, self.config.sample_time, sample)
        velocity = np.array(self._samples.at(sample)[2:4])
        floor_velocity = self.camera.floor_velocity(measured_position, velocity)
        self.estimator.reset(sample, measured_position, velocity)
        self.compensator = DynamicCompensator(
            self.camera, float(np.hypot(*floor_velocity)),
            float(np.arctan2(floor_velocity[1], floor_velocity[0])))

    def correct(self, sample: int, measured_position: np.ndarray) -> bool:
        """Feed the image position (px) measured at ``sample``; False if it was too old."""
        return self.estimator.correct(sample, measured_position)

    def step(self, sample: int) -> ControlStep:
        """Decide the command ``(v, omega)`` to hold over sample ``k = sample``."""
        if self.compensator is None or self._samples is None:
            raise RuntimeError('start() the controller before stepping it')
        pu, pv, vu, vv = self.estimator.present_state(sample)
        ru, rv, dru, drv, ddru, ddrv = self._samples.at(sample)
        # u = u_r - u_B with u_B from eq 32 on eps(k|k) = x_r - x_hat, per image axis.
        acceleration = (ddru - self.mpc.feedback(ru - pu, dru - vu),
                        ddrv - self.mpc.feedback(rv - pv, drv - vv))
        command = self.compensator.command((pu, pv), (vu, vv), acceleration)
        self.estimator.record_input(sample, acceleration)
        self.compensator.advance(command.zeta_rate, self.config.sample_time)
        return ControlStep(command.linear_velocity, command.angular_velocity, (ru, rv),
                           (pu, pv), (vu, vv), acceleration, command.heading)
