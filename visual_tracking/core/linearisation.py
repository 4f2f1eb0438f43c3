"""
Flatness-based dynamic compensator that makes the robot a double integrator in the image.

Paper, section 3.1. With the integrator state ``zeta = v`` the image acceleration is
(eq 9-10)::

    pddot = alpha + T [zetadot, omega]^T,
    alpha = Fdot w,                     w = F^{-1} pdot = zeta [cos phi, sin phi]^T,
    T     = F [[cos phi, -zeta sin phi],
               [sin phi,  zeta cos phi]],

so choosing ``[zetadot, omega] = T^{-1} (u - alpha)`` (eq 11) gives ``pddot = u`` on both image
axes (eq 13-14). Eq 9 prints the last term as ``[cos phi, sin phi]^T zetadot``; it is
``F [cos phi, sin phi]^T zetadot`` (the floor acceleration seen through ``F``), which is what
is implemented. All terms come from the image position and velocity (``alpha(p, pdot)``,
``T(p, pdot, zeta)``), the heading through eq 12.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from visual_tracking.core.camera import GroundPlaneCamera


@dataclass(frozen=True)
class CompensatorOutput:
    """Robot command of one sample: ``v`` (m/s), ``omega`` (rad/s) and ``zetadot`` (m/s^2)."""

    linear_velocity: float
    angular_velocity: float
    zeta_rate: float
    heading: float


class DynamicCompensator:
    """
    Eq 11 with its integrator ``zeta`` (m/s), advanced by forward Euler over a sample.

    ``zeta`` is the commanded speed, so it is held constant over a sample, like the command
    itself. T is singular at ``zeta = 0``: below ``min_speed`` (m/s) in magnitude, ``T`` is
    evaluated with ``zeta = +-min_speed`` (the sign of the last non-zero ``zeta``), which keeps
    ``omega`` finite; that regime is only passed through (a stop or a reversal), never tracked.
    With ``turn_time`` (s) > 0, ``T`` is also evaluated with ``|zeta| >= turn_time |a|`` (``a``
    the floor acceleration asked for), so that near rest the robot turns towards ``a`` by at
    most the angle to it over ``turn_time`` instead of at the rate limit.
    The heading comes from the image velocity (eq 12) only while the floor speed seen exceeds
    ``heading_speed`` (m/s): below it eq 12 is ill-conditioned (0/0 at rest, and the velocity
    estimate is mostly noise), so the heading is carried on by the unicycle model,
    ``phi(k+1) = phi(k) + Ts omega(k)``, or set from a measured marker heading.
    """

    def __init__(self, camera: GroundPlaneCamera, initial_speed: float, initial_heading: float,
                 min_speed: float = 1e-3, heading_speed: float = 0.03,
                 turn_time: float = 0.0) -> None:
        if not (math.isfinite(initial_speed) and math.isfinite(initial_heading)):
            raise ValueError('initial_speed and initial_heading must be finite')
        if not min_speed > 0.0:
            raise ValueError(f'min_speed must be > 0, got {min_speed}')
        if not heading_speed >= min_speed:
            raise ValueError(f'heading_speed must be >= min_speed, got {heading_speed}')
        self.camera = camera
        self.min_speed = float(min_speed)
        self.heading_speed = float(heading_speed)
        self.turn_time = float(turn_time)
        self.zeta = float(initial_speed)
        self.heading = float(initial_heading)
        self.floor_speed = 0.0
        self._direction = 1.0 if initial_speed >= 0.0 else -1.0
        self._jacobian = (1.0, 0.0, 0.0, 1.0)
        self._alpha = (0.0, 0.0)
        self._cos_sin = (1.0, 0.0)

    def command(self, image_position: np.ndarray, image_velocity: np.ndarray,
                image_acceleration: np.ndarray) -> CompensatorOutput:
        """
        ``(v, omega)`` that realise the image acceleration ``u`` (px/s^2) now (eq 11).

        ``image_position`` (px) and ``image_velocity`` (px/s) are the estimated states.
        Does not change ``zeta``; call :meth:`advance` once the command is applied.
        Raises ``ValueError`` for non-finite inputs: a NaN must never become a command.
        """
        if not math.isfinite(sum(image_position) + sum(image_velocity)
                             + sum(image_acceleration)):
            # One sum is non-finite exactly when an input is (or the inputs overflow).
            raise ValueError('compensator inputs must be finite, got '
                             f'{image_position!r}, {image_velocity!r}, {image_acceleration!r}')
        f00, f01, f10, f11, r00, r01, r10, r11, floor_dx, floor_dy = (
            self.camera.jacobian_entries(image_position, image_velocity))
        determinant = f00 * f11 - f01 * f10
        if self.zeta != 0.0:
            self._direction = 1.0 if self.zeta > 0.0 else -1.0
        self.floor_speed = math.hypot(floor_dx, floor_dy)
        if self.floor_speed > self.heading_speed:
            # A robot driving backwards moves against its heading.
            self.heading = math.atan2(self._direction * floor_dy, self._direction * floor_dx)
        cos_phi, sin_phi = math.cos(self.heading), math.sin(self.heading)
        alpha_u = r00 * floor_dx + r01 * floor_dy
        alpha_v = r10 * floor_dx + r11 * floor_dy
        self._jacobian = (f00, f01, f10, f11)
        self._alpha = (alpha_u, alpha_v)
        self._cos_sin = (cos_phi, sin_phi)
        # T = F [[c, -zeta s], [s, zeta c]]; its inverse is [[c, s], [-s/zeta, c/zeta]] F^{-1}.
        residual_u = float(image_acceleration[0]) - alpha_u
        residual_v = float(image_acceleration[1]) - alpha_v
        floor_ax = (f11 * residual_u - f01 * residual_v) / determinant
        floor_ay = (f00 * residual_v - f10 * residual_u) / determinant
        # omega = |a| sin(angle to a) / zeta: near rest that is a bang-bang turn. Dividing by at
        # least |a| turn_time bounds the turn to the angle over turn_time (a stable turn on
        # the spot); at tracking speeds the bound is inactive and this is eq 11.
        zeta = self._direction * max(abs(self.zeta), self.min_speed,
                                     self.turn_time * math.hypot(floor_ax, floor_ay))
        zeta_rate = cos_phi * floor_ax + sin_phi * floor_ay
        omega = (cos_phi * floor_ay - sin_phi * floor_ax) / zeta
        return CompensatorOutput(self.zeta, omega, zeta_rate, self.heading)

    def realised_acceleration(self, speed: float, speed_rate: float,
                              omega: float) -> tuple[float, float]:
        """
        Image acceleration (px/s^2) that ``(zeta, zetadot, omega)`` give (eqs 9-10).

        ``pddot = alpha + T(zeta) [zetadot, omega]^T`` at the state of the last
        :meth:`command`: when a limit changed the command, this, not the ``u`` that was asked
        for, is what the robot's image motion follows, so the estimator must predict with it.
        Unlike eq 11, this direction is regular at ``zeta = 0`` (turning on the spot does not
        move the image point).
        """
        f00, f01, f10, f11 = self._jacobian
        cos_phi, sin_phi = self._cos_sin
        floor_ax = cos_phi * speed_rate - sin_phi * speed * omega
        floor_ay = sin_phi * speed_rate + cos_phi * speed * omega
        return (self._alpha[0] + f00 * floor_ax + f01 * floor_ay,
                self._alpha[1] + f10 * floor_ax + f11 * floor_ay)

    def advance(self, zeta_rate: float, sample_time: float, omega: float = 0.0) -> None:
        """
        Integrate over one sample: ``zeta(k+1) = zeta(k) + Ts zetadot(k)``, and the heading.

        ``omega`` (rad/s) is the turn rate applied over the sample; it carries the heading
        where eq 12 cannot give it (see the class doc).
        """
        self.zeta += sample_time * zeta_rate
        self.heading += sample_time * omega

    def set_heading(self, heading: float) -> None:
        """Take a measured floor heading (rad), used while eq 12 is ill-conditioned."""
        if math.isfinite(heading) and self.floor_speed <= self.heading_speed:
            self.heading = float(heading)
