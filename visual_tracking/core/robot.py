"""Unicycle kinematics of a differential-drive robot (paper, eq 2)."""

from __future__ import annotations

import math

import numpy as np


def integrate_unicycle(pose: np.ndarray, linear_velocity: float, angular_velocity: float,
                       duration: float) -> np.ndarray:
    """
    Pose ``[x, y, phi]`` (m, m, rad) after holding ``(v, omega)`` for ``duration`` s.

    Exact solution of eq 2 for constant inputs (:func:`unicycle_arc`).
    """
    x, y, phi = (float(value) for value in pose)
    return np.array(unicycle_arc(x, y, phi, float(linear_velocity), float(angular_velocity),
                                 float(duration)))


def unicycle_arc(x: float, y: float, phi: float, linear_velocity: float,
                 angular_velocity: float, duration: float) -> tuple[float, float, float]:
    """
    :func:`integrate_unicycle` in scalars, for the control step.

    The robot moves along a circular arc, whose chord has length ``v T sinc(omega T / 2)``
    and points along the mid-arc heading ``phi + omega T / 2`` (a straight line when
    ``omega = 0``).
    """
    half_turn = 0.5 * angular_velocity * duration
    # The series avoids 0/0 for straight motion; its error is O(half_turn^4).
    sinc = 1.0 - half_turn * half_turn / 6.0 if abs(half_turn) < 1e-4 else (
        math.sin(half_turn) / half_turn)
    chord = linear_velocity * duration * sinc
    mid_heading = phi + half_turn
    return (x + chord * math.cos(mid_heading), y + chord * math.sin(mid_heading),
            phi + 2.0 * half_turn)
