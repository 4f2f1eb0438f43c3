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
    Likewise the heading is taken from the image velocity only while the floor speed seen
    exceeds ``min_speed``; below it the last heading is kept, because eq 12 is 0/0 at rest.
    """

    def __init__(self, camera: GroundPlaneCamera, initial_speed: float, initial_heading: float,
                 min_speed: float = 1e-3) -> None:
        if not (math.isfinite(initial_speed) and math.isfinite(initial_heading)):
            raise ValueError('initial_speed and initial_heading must be finite')
        if not min_speed > 0.0:
            raise ValueError(f'min_speed must be > 0, got {min_speed}')
        self.camera = camera
        self.min_speed = float(min_speed)
        self.zeta = float(initial_speed)
        self.heading = float(initial_heading)
        self._direction = 1.0 if initial_speed >= 0.0 else -1.0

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
        if math.hypot(floor_dx, floor_dy) > self.min_speed:
            # A robot driving backwards moves against its heading.
            self.heading = math.atan2(self._direction * floor_dy, self._direction * floor_dx)
        cos_phi, sin_phi = math.cos(self.heading), math.sin(self.heading)
        zeta = self.zeta if abs(self.zeta) >= self.min_speed else (
            self._direction * self.min_speed)
        alpha_u = r00 * floor_dx + r01 * floor_dy
        alpha_v = r10 * floor_dx + r11 * floor_dy
        # T = F [[c, -zeta s], [s, zeta c]]; its inverse is [[c, s], [-s/zeta, c/zeta]] F^{-1}.
        residual_u = float(image_acceleration[0]) - alpha_u
        residual_v = float(image_acceleration[1]) - alpha_v
        floor_ax = (f11 * residual_u - f01 * residual_v) / determinant
        floor_ay = (f00 * residual_v - f10 * residual_u) / determinant
        zeta_rate = cos_phi * floor_ax + sin_phi * floor_ay
        omega = (cos_phi * floor_ay - sin_phi * floor_ax) / zeta
        return CompensatorOutput(self.zeta, omega, zeta_rate, self.heading)

    def advance(self, zeta_rate: float, sample_time: float) -> None:
        """Integrate ``zeta`` over one sample: ``zeta(k+1) = zeta(k) + Ts zetadot(k)``."""
        self.zeta += sample_time * zeta_rate
