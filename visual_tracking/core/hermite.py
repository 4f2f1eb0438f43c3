"""
A reference given by samples of position, velocity and acceleration (quintic Hermite).

This is how a reference travels between nodes: the trajectory node samples its spline at
knots, the controller rebuilds it here. On each knot interval the quintic with the given
``p, pdot, pddot`` at both ends is used; a 5th-order BB curve restricted to an interval is
such a quintic, so an image-frame spline of order 5 sampled with knots at its segment
breaks is reproduced exactly (higher orders and eq 61's rational curves approximately).
"""

from __future__ import annotations

import numpy as np

from visual_tracking.core.validation import require_finite

# Power-basis coefficients of the quintic on s in [0, 1] with end data
# [p0, h v0, h^2 a0, p1, h v1, h^2 a1]: row i gives the coefficient of s^i.
_QUINTIC = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
    [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
    [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
    [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
])


class HermiteReference:
    """
    Quintic Hermite interpolation through knots ``(t_i, p_i, pdot_i, pddot_i)``.

    Outside ``[t_0, t_N]`` the reference holds the nearest end point at rest, like
    :class:`~visual_tracking.core.bezier.BezierSpline`. ``duration`` is ``t_N``.
    """

    def __init__(self, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray,
                 accelerations: np.ndarray) -> None:
        self.times = require_finite(np.asarray(times, dtype=float), 'times')
        data = [require_finite(np.asarray(values, dtype=float), name) for values, name in (
            (positions, 'positions'), (velocities, 'velocities'),
            (accelerations, 'accelerations'))]
        if self.times.ndim != 1 or len(self.times) < 2:
            raise ValueError('a reference needs at least 2 knots')
        if any(values.shape != (len(self.times), 2) for values in data):
            raise ValueError('positions, velocities and accelerations must be N x 2')
        if np.any(np.diff(self.times) <= 0.0):
            raise ValueError('knot times must increase strictly')
        position, velocity, acceleration = data
        step = np.diff(self.times)[:, None]
        end_data = np.stack([position[:-1], step * velocity[:-1], step ** 2 * acceleration[:-1],
                             position[1:], step * velocity[1:], step ** 2 * acceleration[1:]],
                            axis=1)
        # coefficients[i, j, :]: coefficient of s^j on interval i, per axis.
        self.coefficients = np.einsum('jk,ika->ija', _QUINTIC, end_data)
        self.start = float(self.times[0])
        self.duration = float(self.times[-1])

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``time`` (s), each of shape ``(..., 2)``."""
        time = np.asarray(time, dtype=float)
        clamped = np.clip(time, self.start, self.duration)
        index = np.clip(np.searchsorted(self.times, clamped, side='right') - 1,
                        0, len(self.times) - 2)
        step = (self.times[index + 1] - self.times[index])[..., None]
        s = ((clamped - self.times[index])[..., None]) / step
        c = self.coefficients[index]
        powers = s[..., None] ** np.arange(6)
        position = np.einsum('...j,...ja->...a', powers[..., 0, :], c)
        d1 = np.arange(1, 6) * powers[..., 0, :5]
        velocity = np.einsum('...j,...ja->...a', d1, c[..., 1:, :]) / step
        d2 = np.array([2.0, 6.0, 12.0, 20.0]) * powers[..., 0, :4]
        acceleration = np.einsum('...j,...ja->...a', d2, c[..., 2:, :]) / step ** 2
        outside = ((time < self.start) | (time > self.duration))[..., None]
        return position, np.where(outside, 0.0, velocity), np.where(outside, 0.0, acceleration)


#: Knots closer than this (s) are one: a message stamps them to the nanosecond.
JOINED_KNOTS = 1e-6


def knot_times(duration: float, spacing: float, breaks: np.ndarray = ()) -> np.ndarray:
    """
    Knots every ``spacing`` s over ``[0, duration]``, plus the given segment ``breaks``.

    Of knots within ``JOINED_KNOTS`` of each other the first is kept (the end stays the
    end): two on one stamp are refused by the controller (a stop's end and the plan from
    rest after it, spliced 1e-15 s apart, were).
    """
    if not spacing > 0.0:
        raise ValueError(f'knot spacing must be > 0 s, got {spacing}')
    regular = np.linspace(0.0, duration, int(np.ceil(duration / spacing)) + 1)
    knots = np.unique(np.concatenate([regular, np.asarray(breaks, dtype=float)]))
    kept = [knots[0]]
    for knot in knots[1:-1]:
        if knot - kept[-1] > JOINED_KNOTS and knots[-1] - knot > JOINED_KNOTS:
            kept.append(knot)
    return np.array([*kept, knots[-1]])
