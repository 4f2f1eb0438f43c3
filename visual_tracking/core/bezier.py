"""
Bernstein-Bezier curves and splines as reference trajectories (paper, section 4).

A segment ``j`` is a BB curve of order ``b`` over normalised time ``lambda = t / Lambda_j``
(eq 41). Positions are in the units of the control points: px for curves designed in the
image, m for curves designed on the floor; time is in s.
The :class:`Reference` interface of every reference trajectory is here too, with
:class:`ShiftedReference` (any reference read ahead in time).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from math import comb, factorial
from typing import Protocol, Sequence

import numpy as np

from visual_tracking.core.camera import validate_homography
from visual_tracking.core.validation import require_finite, require_positive


def bernstein_basis(order: int, lam: np.ndarray) -> np.ndarray:
    """Bernstein polynomials ``B_{i,b}(lambda)`` of eq 41, shape ``(..., b + 1)``."""
    lam = np.asarray(lam, dtype=float)[..., None]
    index = np.arange(order + 1)
    binomial = np.array([comb(order, i) for i in index], dtype=float)
    return binomial * lam ** index * (1.0 - lam) ** (order - index)


def derivative_control_points(control_points: np.ndarray, derivative: int) -> np.ndarray:
    """
    Control points of ``d^k r / d lambda^k``, itself a BB curve of order ``b - k``.

    ``d/dlambda`` of eq 41 is ``b sum_i B_{i,b-1} (p_{i+1} - p_i)``; applying it ``k``
    times gives ``b! / (b - k)!`` times the ``k``-th forward differences. An order below
    ``k`` has a zero derivative, returned as a single zero point.
    """
    points = np.asarray(control_points, dtype=float)
    order = len(points) - 1
    if derivative > order:
        return np.zeros((1, points.shape[1]))
    differences = np.diff(points, n=derivative, axis=0)
    return factorial(order) / factorial(order - derivative) * differences


@lru_cache(maxsize=None)
def _power_to_bernstein_matrix(order: int) -> np.ndarray:
    return np.array([[comb(i, j) / comb(order, j) if j <= i else 0.0
                      for j in range(order + 1)] for i in range(order + 1)])


@lru_cache(maxsize=None)
def _bernstein_to_power_matrix(order: int) -> np.ndarray:
    return np.array([[(-1) ** (j - i) * comb(order, i) * comb(order - i, j - i) if i <= j
                      else 0.0 for i in range(order + 1)] for j in range(order + 1)])


def power_to_bernstein(coefficients: Sequence[float]) -> np.ndarray:
    """Bernstein coefficients of ``sum_j a_j u^j`` (``u^j = sum_{i>=j} C(i,j)/C(m,j) B_{i,m}``)."""
    a = np.asarray(coefficients, dtype=float)
    return a @ _power_to_bernstein_matrix(a.shape[-1] - 1).T


def composed_control_points(control_points: np.ndarray, law: np.ndarray) -> np.ndarray:
    """
    Control points of ``r(lambda(u))``: a BB curve of order ``b`` driven by a time law.

    ``law`` holds the Bernstein coefficients of ``lambda(u)`` (order ``m``, ``(..., m + 1)``)
    and ``control_points`` is ``(..., b + 1, D)``; the result, ``(..., b m + 1, D)``, is the
    BB curve of order ``b m`` in ``u``, exactly: ``r`` and ``lambda`` in powers, ``r``'s
    Horner scheme run on polynomials in ``u`` (each product exact), and the powers of ``u``
    back to Bernstein form (conversions made once per order).
    """
    law = np.asarray(law, dtype=float)
    points = np.asarray(control_points, dtype=float)
    order, law_order = points.shape[-2] - 1, law.shape[-1] - 1
    steps = law @ _bernstein_to_power_matrix(law_order).T
    coefficients = np.einsum('ji,...id->...jd', _bernstein_to_power_matrix(order), points)
    shape = np.broadcast_shapes(steps.shape[:-1], coefficients.shape[:-2])
    value = np.broadcast_to(coefficients[..., order:, :], shape + (1, points.shape[-1]))
    for power in range(order - 1, -1, -1):
        product = np.zeros(shape + (value.shape[-2] + law_order, points.shape[-1]))
        for j in range(law_order + 1):
            product[..., j:j + value.shape[-2], :] += steps[..., j, None, None] * value
        product[..., 0, :] += coefficients[..., power, :]
        value = product
    return np.einsum('ij,...jd->...id', _power_to_bernstein_matrix(order * law_order), value)


def end_point_derivative(control_points: np.ndarray, derivative: int, at_end: bool) -> np.ndarray:
    """``d^d r / d lambda^d`` at ``lambda = 0`` (eq 43) or ``lambda = 1`` (eq 44)."""
    points = np.asarray(control_points, dtype=float)
    order = len(points) - 1
    weights = np.array([(-1) ** i * comb(derivative, i) for i in range(derivative + 1)])
    first = order if at_end else derivative
    selected = points[first - np.arange(derivative + 1)]
    return comb(order, derivative) * factorial(derivative) * weights @ selected


class Reference(Protocol):
    """A twice-differentiable reference trajectory in the image frame (px, s)."""

    duration: float

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``time``, each of shape ``(..., 2)``."""


@dataclass(frozen=True)
class BezierCurve:
    """One BB curve of order ``b = len(control_points) - 1`` lasting ``duration`` s (eq 41-42)."""

    control_points: np.ndarray
    duration: float

    def __post_init__(self) -> None:
        points = require_finite(np.asarray(self.control_points, dtype=float), 'control_points')
        if points.ndim != 2 or len(points) < 2:
            raise ValueError('control_points must be a list of at least 2 points')
        object.__setattr__(self, 'control_points', points)
        object.__setattr__(self, 'duration', require_positive(self.duration, 'duration'))

    @property
    def order(self) -> int:
        """Order ``b`` of the curve."""
        return len(self.control_points) - 1

    def derivative(self, time: np.ndarray, derivative: int = 0) -> np.ndarray:
        """``d^k r / dt^k = Lambda^-k d^k r / dlambda^k`` at relative time(s) ``t`` (eq 42)."""
        lam = np.asarray(time, dtype=float) / self.duration
        points = derivative_control_points(self.control_points, derivative)
        basis = bernstein_basis(len(points) - 1, lam)
        return basis @ points / self.duration ** derivative


def tangential_velocity(velocity: np.ndarray) -> np.ndarray:
    """Speed along the curve ``v = |rdot|`` (eq 46)."""
    velocity = np.asarray(velocity, dtype=float)
    return np.hypot(velocity[..., 0], velocity[..., 1])


def curve_heading(velocity: np.ndarray) -> np.ndarray:
    """Tangent direction ``phi = atan2(rdot_y, rdot_x)`` (eq 45, quadrant resolved)."""
    velocity = np.asarray(velocity, dtype=float)
    return np.arctan2(velocity[..., 1], velocity[..., 0])


def angular_velocity(velocity: np.ndarray, acceleration: np.ndarray) -> np.ndarray:
    """``omega = (rdot_x rddot_y - rddot_x rdot_y) / |rdot|^2`` (eq 47); needs ``v != 0``."""
    velocity = np.asarray(velocity, dtype=float)
    acceleration = np.asarray(acceleration, dtype=float)
    cross = velocity[..., 0] * acceleration[..., 1] - acceleration[..., 0] * velocity[..., 1]
    return cross / np.sum(velocity ** 2, axis=-1)


@dataclass(frozen=True)
class Waypoint:
    """
    Wanted motion at a curve end (eqs 48-51).

    Position, heading (rad), speed, angular speed (rad/s) and tangential acceleration, in
    the units of the frame the curve is designed in.
    """

    position: Sequence[float]
    heading: float
    speed: float
    angular_speed: float = 0.0
    acceleration: float = 0.0


def end_control_points(waypoint: Waypoint, order: int, duration: float,
                       at_end: bool) -> np.ndarray:
    """
    Return the three control points that give ``waypoint`` at a curve's start or end (eq 52-54).

    At the start they are ``p0, p1, p2`` (eq 52-54). At the end, running time backwards
    turns eq 43 into eq 44, so the same formulas with the velocity reversed give
    ``p_b, p_{b-1}, p_{b-2}``, returned in that order.
    """
    if order < 5:
        raise ValueError(f'designing both ends of a curve needs order >= 5, got {order}')
    p0 = require_finite(np.asarray(waypoint.position, dtype=float), 'waypoint.position')
    values = (waypoint.heading, waypoint.speed, waypoint.angular_speed, waypoint.acceleration)
    require_finite(np.asarray(values, dtype=float), 'waypoint')
    heading, speed = float(waypoint.heading), float(waypoint.speed)
    direction = np.array([np.cos(heading), np.sin(heading)])
    normal = np.array([-np.sin(heading), np.cos(heading)])
    sign = -1.0 if at_end else 1.0
    p1 = p0 + sign * duration * speed / order * direction
    # r'' / Lambda^2 = a t + v omega n is even under time reversal, hence no sign here.
    acceleration = waypoint.acceleration * direction + speed * waypoint.angular_speed * normal
    p2 = duration ** 2 / (order * (order - 1)) * acceleration + 2.0 * p1 - p0
    return np.vstack([p0, p1, p2])


def curve_between(start: Waypoint, end: Waypoint, order: int, duration: float) -> BezierCurve:
    """
    Design a BB curve from ``start`` to ``end``, both ends by eqs 52-54.

    Orders above 5 have free central points; they are spread evenly between ``p2`` and
    ``p_{b-2}``, which keeps the Bezier polygon (and so the curve) free of loops.
    """
    head = end_control_points(start, order, duration, at_end=False)
    tail = end_control_points(end, order, duration, at_end=True)[::-1]
    free = order + 1 - 6
    weights = np.linspace(0.0, 1.0, free + 2)[1:-1, None]
    middle = (1.0 - weights) * head[2] + weights * tail[0]
    return BezierCurve(np.vstack([head, middle, tail]), duration)


def continuity_points(previous: BezierCurve, next_duration: float,
                      continuity: int) -> np.ndarray:
    """
    Return the first ``continuity + 1`` points of the next segment (eqs 56, 58, 60).

    ``continuity`` 0 joins positions (eq 56), 1 also velocities (eq 58), 2 also
    accelerations (eq 60), all with respect to time ``t``, so ``Lambda_{j+1} / Lambda_j``
    enters.
    """
    if continuity not in (0, 1, 2):
        raise ValueError(f'continuity must be 0, 1 or 2, got {continuity}')
    p = previous.control_points
    if previous.order < continuity:
        raise ValueError(f'a curve of order {previous.order} cannot give C{continuity} joins')
    ratio = next_duration / previous.duration
    points = [p[-1]]
    if continuity >= 1:
        points.append((ratio + 1.0) * p[-1] - ratio * p[-2])
    if continuity >= 2:
        points.append((ratio + 1.0) ** 2 * p[-1] - 2.0 * ratio * (ratio + 1.0) * p[-2]
                      + ratio ** 2 * p[-3])
    return np.vstack(points)


class BezierSpline:
    """
    BB curves joined end to end; time runs from 0 to the sum of the durations (eq 55-60).

    Outside ``[0, duration]`` the reference holds its end position at rest (zero velocity
    and acceleration), so a controller asked for a time past the end is told to stop there.
    """

    def __init__(self, segments: Sequence[BezierCurve]) -> None:
        if not segments:
            raise ValueError('a spline needs at least one segment')
        dimension = {segment.control_points.shape[1] for segment in segments}
        if len(dimension) != 1:
            raise ValueError('all segments must have points of the same dimension')
        for index, (left, right) in enumerate(zip(segments, segments[1:])):
            gap = np.max(np.abs(left.control_points[-1] - right.control_points[0]))
            scale = max(1.0, float(np.max(np.abs(left.control_points))))
            if gap > 1e-9 * scale:
                raise ValueError(f'segment {index + 1} does not start where segment {index} ends')
        self.segments = tuple(segments)
        self.breaks = np.concatenate([[0.0], np.cumsum([s.duration for s in segments])])
        self.duration = float(self.breaks[-1])

    @classmethod
    def from_control_points(cls, control_points: Sequence[Sequence[Sequence[float]]],
                            durations: Sequence[float],
                            continuity: int | None = None) -> 'BezierSpline':
        """
        Build a spline from the control points of each segment.

        With ``continuity`` (0, 1 or 2) a later segment may list only its free points: the
        first ``continuity + 1`` points are then implied by eqs 56, 58 and 60. A segment that
        lists all its points must already satisfy the continuity, else ``ValueError`` says
        which segment breaks it and what the points should be.
        """
        if len(control_points) != len(durations):
            raise ValueError(f'{len(control_points)} segments but {len(durations)} durations')
        segments = [BezierCurve(control_points[0], durations[0])]
        for index in range(1, len(control_points)):
            given = require_finite(np.asarray(control_points[index], dtype=float),
                                   f'control_points[{index}]')
            duration = require_positive(durations[index], f'segment_durations[{index}]')
            if continuity is None:
                segments.append(BezierCurve(given, duration))
                continue
            implied = continuity_points(segments[-1], duration, continuity)
            order = segments[-1].order
            if len(given) == order + 1:
                if not np.allclose(given[:len(implied)], implied, rtol=1e-6, atol=1e-6):
                    raise ValueError(
                        f'segment {index} breaks C{continuity} continuity: its first points '
                        f'should be {implied.tolist()}, got {given[:len(implied)].tolist()}')
                points = given
            elif len(given) == order + 1 - len(implied):
                points = np.vstack([implied, given])
            else:
                raise ValueError(
                    f'segment {index} has {len(given)} points: give {order + 1} (all) or '
                    f'{order + 1 - len(implied)} (the free ones after the C{continuity} join)')
            segments.append(BezierCurve(points, duration))
        return cls(segments)

    @classmethod
    def from_waypoints(cls, waypoints: Sequence[Waypoint], durations: Sequence[float],
                       order: int = 5) -> 'BezierSpline':
        """
        Design a spline through ``waypoints``, each segment at both ends (eq 52-54).

        Neighbouring segments share position, heading, speed, angular speed and
        acceleration at their common waypoint, so the spline is C2 in time (eq 55-60).
        """
        if len(waypoints) < 2:
            raise ValueError('a spline through waypoints needs at least 2 waypoints')
        if len(durations) != len(waypoints) - 1:
            raise ValueError(f'{len(waypoints)} waypoints need {len(waypoints) - 1} durations, '
                             f'got {len(durations)}')
        return cls([curve_between(start, end, order, require_positive(duration, 'duration'))
                    for start, end, duration in zip(waypoints, waypoints[1:], durations)])

    def derivative(self, time: np.ndarray, derivative: int = 0) -> np.ndarray:
        """``d^k r / dt^k`` at absolute time(s) ``time`` in s, shape ``(..., D)``."""
        time = np.asarray(time, dtype=float)
        clamped = np.clip(time, 0.0, self.duration)
        index = np.clip(np.searchsorted(self.breaks, clamped, side='right') - 1,
                        0, len(self.segments) - 1)
        flat_time, flat_index = np.ravel(clamped), np.ravel(index)
        result = np.empty((flat_time.size, self.segments[0].control_points.shape[1]))
        for segment_index in np.unique(flat_index):
            mask = flat_index == segment_index
            local = flat_time[mask] - self.breaks[segment_index]
            result[mask] = self.segments[segment_index].derivative(local, derivative)
        if derivative > 0:
            result[(np.ravel(time) < 0.0) | (np.ravel(time) > self.duration)] = 0.0
        return result.reshape(time.shape + (result.shape[-1],))

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``time`` (see :class:`Reference`)."""
        return tuple(self.derivative(time, k) for k in range(3))


def map_derivatives(homography: np.ndarray, position: np.ndarray, velocity: np.ndarray,
                    acceleration: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Position and its first two time derivatives seen through ``homography`` (eq 61).

    With ``h(t) = H [r(t); 1]`` the mapped point is ``p = h_12 / h_3``; its derivatives follow
    from the quotient rule, ``pdot = (hdot_12 - p hdot_3) / h_3`` and
    ``pddot = (hddot_12 - 2 pdot hdot_3 - p hddot_3) / h_3``. The same formulas with ``H^-1``
    take an image motion to the floor. Raises ``ValueError`` for a point behind the camera.
    """
    linear, offset = homography[:, :2], homography[:, 2]
    h = np.asarray(position, dtype=float) @ linear.T + offset
    h_rate = np.asarray(velocity, dtype=float) @ linear.T
    h_acceleration = np.asarray(acceleration, dtype=float) @ linear.T
    depth = h[..., 2:3]
    if np.any(depth <= 0.0):
        raise ValueError('the trajectory leaves the camera view (behind the camera)')
    mapped = h[..., :2] / depth
    mapped_rate = (h_rate[..., :2] - mapped * h_rate[..., 2:3]) / depth
    mapped_acceleration = (h_acceleration[..., :2] - 2.0 * mapped_rate * h_rate[..., 2:3]
                           - mapped * h_acceleration[..., 2:3]) / depth
    return mapped, mapped_rate, mapped_acceleration


class ProjectedReference:
    """A floor-frame spline seen through a homography: the rational BB curve of eq 61."""

    def __init__(self, floor_spline: BezierSpline, homography: np.ndarray) -> None:
        self.floor_spline = floor_spline
        self.homography = validate_homography(homography)
        self.duration = floor_spline.duration
        self.breaks = floor_spline.breaks

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image position (px), velocity (px/s) and acceleration (px/s^2) at ``time``."""
        return map_derivatives(self.homography, *self.floor_spline.evaluate(time))


class ShiftedReference:
    """``reference`` read ``offset`` s ahead: ``evaluate(t) = reference.evaluate(t + offset)``."""

    def __init__(self, reference: Reference, offset: float) -> None:
        self.reference = reference
        self.offset = offset
        self.duration = reference.duration - offset

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``time + offset`` of the reference."""
        return self.reference.evaluate(np.asarray(time, dtype=float) + self.offset)
