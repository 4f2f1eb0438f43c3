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
from visual_tracking.core.robot import unicycle_arc


@dataclass(frozen=True)
class HeldSampleMotion:
    """
    What a sample with a held command does to the image point, as double-integrator inputs.

    ``position_input`` ``u_p`` and ``velocity_input`` ``u_v`` (px/s^2 per axis) make
    ``p += Ts pdot + Ts^2 / 2 u_p`` and ``pdot += Ts u_v`` exact over the sample (see
    :meth:`DynamicCompensator.held_motion`); the paper's model has ``u_p = u_v = u``.
    """

    position_input: tuple[float, float]
    velocity_input: tuple[float, float]


@dataclass(frozen=True)
class CompensatorOutput:
    """Robot command of one sample: ``v`` (m/s), ``omega`` (rad/s) and ``zetadot`` (m/s^2)."""

    linear_velocity: float
    angular_velocity: float
    zeta_rate: float
    heading: float


class DynamicCompensator:
    """
    Eq 11 with its integrator ``zeta`` (m/s), the speed at the sample instants.

    Over a sample ``zeta`` ramps by ``zetadot``; the robot is sent the ramp's mean and holds
    it (see :meth:`held_motion`). T is singular at ``zeta = 0``: below ``min_speed`` (m/s) in
    magnitude, ``T`` is evaluated with ``zeta = +-min_speed`` (the sign of the last non-zero
    ``zeta``), which keeps ``omega`` finite; that regime is only passed through (a stop or a
    reversal), never tracked.
    With ``turn_time`` (s) > 0, ``T`` is also evaluated with ``|zeta| >= turn_time |a|`` (``a``
    the floor acceleration asked for), so that near rest the robot turns towards ``a`` by at
    most the angle to it over ``turn_time`` instead of at the rate limit.
    The heading comes from the image velocity (eq 12) only while both the floor speed seen and
    the speed ``zeta`` exceed ``heading_speed`` (m/s): below it eq 12 is ill-conditioned (0/0
    at rest, and the velocity estimate is mostly noise: a robot stopping to turn on the spot
    leaves an estimate that can point backwards), so the heading is carried on by the unicycle
    model, ``phi(k+1) = phi(k) + Ts omega(k)``, or set from a measured marker heading.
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
        self.heading_from_image = False
        self._direction = 1.0 if initial_speed >= 0.0 else -1.0
        self._position = (0.0, 0.0)
        self._jacobian = (1.0, 0.0, 0.0, 1.0)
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
        self.heading_from_image = (self.floor_speed > self.heading_speed
                                   and abs(self.zeta) > self.heading_speed)
        if self.heading_from_image:
            # A robot driving backwards moves against its heading.
            self.heading = math.atan2(self._direction * floor_dy, self._direction * floor_dx)
        cos_phi, sin_phi = math.cos(self.heading), math.sin(self.heading)
        alpha_u = r00 * floor_dx + r01 * floor_dy
        alpha_v = r10 * floor_dx + r11 * floor_dy
        self._position = (float(image_position[0]), float(image_position[1]))
        self._jacobian = (f00, f01, f10, f11)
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

    def held_motion(self, speed: float, omega: float, next_zeta: float,
                    sample_time: float) -> HeldSampleMotion:
        """
        Return the image motion over one sample in which the robot holds ``(v, omega)``.

        A real drive (and the simulated one) holds the ``Twist`` it is sent for the whole
        sample, so from the floor pose ``x0 = H^{-1} p`` and heading ``phi`` of the last
        :meth:`command` the robot runs along the arc of eq 2 with constant inputs,
        ``x(Ts) = x0 + v Ts sinc(omega Ts / 2) [cos, sin](phi + omega Ts / 2)`` (a turn on the
        spot, ``v = 0``, stays at ``x0``), and is seen at ``p(Ts) = H x(Ts)`` (eq 6). The
        compensator's velocity model runs from ``F(p) zeta [cos phi, sin phi]`` to
        ``F(p(Ts)) zeta(k+1) [cos, sin](phi + omega Ts)``: ``zeta`` ramps by ``zetadot`` where
        ``v`` is held at the ramp's mean, so the sampled positions of the ramp and of the held
        speed agree. The estimator's double integrator (eq 19) reproduces both exactly with
        a position input and a velocity input per axis,

            p(k+1)    = p + Ts pdot_m + Ts^2 / 2 u_p,   u_p = 2 (p(Ts) - p - Ts pdot_m) / Ts^2,
            pdot(k+1) = pdot_m + Ts u_v,                u_v = (pdot_m(Ts) - pdot_m) / Ts,

        with ``pdot_m`` the model's velocity; for the paper's ramp plant and small ``Ts`` both
        tend to eq 9's ``alpha + T [zetadot, omega]^T``. Unlike eq 11 this direction is regular
        at ``zeta = 0``: a turn on the spot does not move the image point, but it turns the
        velocity the next sample starts with, which eq 9's instantaneous form misses.
        """
        f00, f01, f10, f11 = self._jacobian
        cos_phi, sin_phi = self._cos_sin
        start_u = self.zeta * (f00 * cos_phi + f01 * sin_phi)
        start_v = self.zeta * (f10 * cos_phi + f11 * sin_phi)
        x0, y0 = self.camera.back_project_point(*self._position)
        x1, y1, heading = unicycle_arc(x0, y0, self.heading, speed, omega, sample_time)
        end_position = self.camera.project_point(x1, y1)
        g00, g01, g10, g11 = self.camera.jacobian_point(*end_position)
        cos_end, sin_end = math.cos(heading), math.sin(heading)
        end_u = next_zeta * (g00 * cos_end + g01 * sin_end)
        end_v = next_zeta * (g10 * cos_end + g11 * sin_end)
        squared = sample_time * sample_time
        return HeldSampleMotion(
            (2.0 * (end_position[0] - self._position[0] - sample_time * start_u) / squared,
             2.0 * (end_position[1] - self._position[1] - sample_time * start_v) / squared),
            ((end_u - start_u) / sample_time, (end_v - start_v) / sample_time))

    def advance(self, next_zeta: float, omega: float, sample_time: float) -> None:
        """
        End the sample: ``zeta(k+1) = next_zeta`` and ``phi(k+1) = phi(k) + Ts omega``.

        ``next_zeta`` (m/s) is ``zeta + Ts zetadot`` where the limits left the command alone,
        else what the robot was really sent; ``omega`` (rad/s) is the turn rate held over the
        sample, which carries the heading where eq 12 cannot give it (see the class doc).
        """
        self.zeta = float(next_zeta)
        self.heading += sample_time * omega

    def set_heading(self, heading: float) -> None:
        """Take a measured floor heading (rad), used while eq 12 is ill-conditioned."""
        if math.isfinite(heading) and not self.heading_from_image:
            self.heading = float(heading)
