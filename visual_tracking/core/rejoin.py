"""
Rejoining the reference after a large error: a feasible Bernstein-Bezier transition.

When the robot is far from where the reference is (a start elsewhere, a resume after a
blackout, a restarted controller), the error MPC alone would ask for image accelerations no
robot can give. Instead a transition curve is planned from the robot's present image state
to the reference's state at a later *join time* ``t_j``, and the controller tracks that curve
until ``t_j``, then the reference itself.

The curve is the paper's end-point design (eqs 48-54) at both ends of one BB curve of order
``b >= 5`` lasting ``Lambda = t_j - t_0``: with the wanted position, velocity and acceleration
at an end (eqs 42-44)::

    p_0 = p,   p_1 = p_0 + Lambda pdot / b,   p_2 = 2 p_1 - p_0 + Lambda^2 pddot / (b (b - 1)),

which is eqs 52-54 with ``pdot = v [cos phi, sin phi]`` and ``pddot = vdot [cos phi, sin phi]
+ v omega [-sin phi, cos phi]``; the end uses the same formulas with time reversed. Both ends
match position, velocity and acceleration, so the hand-over to the reference at ``t_j`` has no
jump in any of them. A robot at rest (``v = 0``) has ``p_1 = p_0``, and the direction it can
start in is its heading: ``p_2 - p_0`` points along it, scaled by the tangential acceleration
``vdot_0``, which is a free choice.

The join time and ``vdot_0`` are chosen by search: for join times from the shortest the
distance allows, the candidates are checked on the floor (through the homography) against the
command limits times ``limit_fraction``, which leaves the feedback room to correct; the
earliest feasible join wins. The floor speed, heading, turn rate and their rates are taken by
finite differences of the back-projected curve, so the check is the robot's own kinematics
(eq 2), not an image-space proxy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from visual_tracking.core.bezier import bernstein_basis, BezierCurve, Reference
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.settings import one_of, setting

#: Policies after a loss of tracking: join the running reference later, or pause its clock.
REJOIN_POLICIES = ('transition', 'pause')


@dataclass(frozen=True)
class RejoinConfig:
    """
    When and how to rejoin (px, s, fractions).

    ``distance`` (px): an estimate farther than this from the reference triggers a transition
    (at a start or resume, and while tracking). ``interval`` (s): the shortest time between
    two plans, so a plan is given time to work. ``policy``: ``transition`` joins the reference
    where it is by then; ``pause`` stops the reference clock while the robot is not tracking
    and resumes it where it was lost. ``limit_fraction`` of each command limit is what a
    transition may use. ``longest_join`` (s) bounds the search; ``order`` is the curve's.
    """

    distance: float = setting(30.0, 'an estimate this far from the reference plans a '
                              'transition back to it (at a start or resume, and while '
                              'tracking)', 'px', 1e-3, 1e6)
    interval: float = setting(1.0, 'shortest time between two transition plans', 's', 0.0,
                              1e3)
    policy: str = setting('transition', 'after a loss of tracking: transition (join the '
                          'running reference later) or pause (its clock stops while not '
                          'tracking, and resumes where it was lost)', choices=REJOIN_POLICIES)
    limit_fraction: float = setting(0.8, 'fraction of each command limit a transition may use '
                                    '(the rest is left to the feedback)', '', 0.01, 1.0)
    longest_join: float = setting(15.0, 'longest transition searched for', 's', 0.5, 1e3)
    order: int = setting(9, 'order of the transition curve (>= 5: both ends set)', '', 5, 30)

    def __post_init__(self) -> None:
        if not (self.distance > 0.0 and self.interval >= 0.0 and self.longest_join > 0.0):
            raise ValueError('rejoin distance and longest_join must be > 0, interval >= 0')
        if not 0.0 < self.limit_fraction <= 1.0:
            raise ValueError(f'limit_fraction must be in (0, 1], got {self.limit_fraction}')
        reason = one_of(self.policy, REJOIN_POLICIES)
        if reason is not None:
            raise ValueError(f'policy {reason}')
        if int(self.order) != self.order or self.order < 5:
            raise ValueError(f'a transition needs order >= 5 (both ends set), got {self.order}')


class RejoinTrigger:
    """
    When to rejoin: an error above ``distance`` px, at most once per ``interval`` s.

    One rule for the supervised loop and the simulator, so both rejoin alike.
    """

    def __init__(self, config: RejoinConfig) -> None:
        self.config = config
        self._last = -math.inf

    def far(self, error: float) -> bool:
        """Whether an error (px) is large enough for a transition."""
        return error > self.config.distance

    def far_from(self, reference: Reference, time: float, position: tuple[float, float]) -> bool:
        """Whether a robot seen at ``position`` (px) is far from ``reference`` at ``time``."""
        wanted = reference.evaluate(np.array(time))[0]
        return self.far(math.hypot(position[0] - wanted[0], position[1] - wanted[1]))

    def due(self, time: float, error: float) -> bool:
        """Whether to plan now (clock time, s) for ``error`` (px); a True is remembered."""
        if time - self._last < self.config.interval or not self.far(error):
            return False
        self.mark(time)
        return True

    def mark(self, time: float) -> None:
        """Remember a plan made at ``time`` (s)."""
        self._last = time


class RejoinStall:
    """
    Whether rejoins come without progress: the robot is not doing what it is told.

    A robot whose commands reach nothing (sent to the wrong topic, a base switched off) never
    moves, and the supervisor keeps planning transitions from where its marker is: the only
    sign is a rejoin count that climbs. It is stalled while its last ``count`` rejoins were
    all planned within the last ``window`` s, each from within ``distance`` px (the rejoin
    distance: an error that large is what the transitions are there to remove) of where the
    first of them started. A robot pushed off the reference now and then, or placed far from
    it, rejoins from places far apart, or once; one that follows its transitions stops
    rejoining, and the stall ends when the oldest of those ``count`` is ``window`` s old.
    """

    def __init__(self, count: int, window: float, distance: float) -> None:
        self.count, self.window, self.distance = count, window, distance
        self._rejoins: list[tuple[float, np.ndarray]] = []

    def rejoined(self, time: float, position: np.ndarray) -> None:
        """Note a rejoin planned at clock ``time`` (s) from image ``position`` (px)."""
        self._rejoins = [*self._rejoins[1 - self.count:], (time, np.asarray(position, float))]

    def stalled(self, time: float) -> bool:
        """Whether, at clock ``time`` (s), the last ``count`` rejoins made no progress."""
        if len(self._rejoins) < self.count or time - self._rejoins[0][0] > self.window:
            return False
        first = self._rejoins[0][1]
        return all(np.hypot(*(position - first)) <= self.distance
                   for _, position in self._rejoins[1:])

    def span(self) -> tuple[float, float]:
        """Seconds from the first rejoin kept to the last; how far (px) any is from the first."""
        first = self._rejoins[0][1]
        return (self._rejoins[-1][0] - self._rejoins[0][0],
                max(float(np.hypot(*(position - first))) for _, position in self._rejoins))


@dataclass(frozen=True)
class ImageState:
    """The robot's image state at a time: position (px), velocity (px/s), acceleration."""

    position: tuple[float, float]
    velocity: tuple[float, float]
    acceleration: tuple[float, float]
    heading: float
    """Floor heading (rad): the direction a robot at rest can start in."""


class TransitionReference:
    """
    ``curve`` over ``[start, start + curve.duration)``, then ``reference``.

    Satisfies :class:`~visual_tracking.core.bezier.Reference`; ``duration`` is the
    reference's, and the reference's own end rule applies after it.
    """

    def __init__(self, reference: Reference, curve: BezierCurve, start: float) -> None:
        self.reference = reference
        self.curve = curve
        self.start = float(start)
        self.join = self.start + curve.duration
        self.duration = reference.duration

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``time`` (s), each of shape ``(..., 2)``."""
        time = np.asarray(time, dtype=float)
        on_curve = ((time >= self.start) & (time < self.join))[..., None]
        relative = np.clip(time - self.start, 0.0, self.curve.duration)
        own = self.reference.evaluate(time)
        return tuple(np.where(on_curve, self.curve.derivative(relative, k), value)
                     for k, value in enumerate(own))


def end_points(position: np.ndarray, velocity: np.ndarray, acceleration: np.ndarray,
               duration: np.ndarray, order: int) -> np.ndarray:
    """
    First three control points for the given end derivatives (eqs 52-54), vectorised.

    ``position``, ``velocity``, ``acceleration`` have shape ``(..., 2)``, ``duration`` shape
    ``(...)``; returns ``(..., 3, 2)``. For the curve's end, pass the velocity negated and
    read the points as ``p_b, p_{b-1}, p_{b-2}``.
    """
    span = np.asarray(duration, dtype=float)[..., None]
    p1 = position + span * velocity / order
    p2 = 2.0 * p1 - position + span ** 2 * acceleration / (order * (order - 1))
    return np.stack(np.broadcast_arrays(position, p1, p2), axis=-2)


def curve_points(start: tuple[np.ndarray, np.ndarray, np.ndarray],
                 end: tuple[np.ndarray, np.ndarray, np.ndarray], duration: np.ndarray,
                 order: int) -> np.ndarray:
    """
    Control points of BB curves with the given end derivatives (eqs 52-54 at both ends).

    ``start`` and ``end`` are (position, velocity, acceleration), each ``(..., 2)``, for
    curves lasting ``duration`` (shape ``(...)``); returns ``(..., order + 1, 2)``. The free
    central points are spread evenly between ``p_2`` and ``p_{b-2}``, as
    :func:`~visual_tracking.core.bezier.curve_between` does.
    """
    head = end_points(*start, duration, order)
    position, velocity, acceleration = end
    tail = end_points(position, -velocity, acceleration, duration, order)[..., ::-1, :]
    head, tail = np.broadcast_arrays(head, tail)
    weights = np.linspace(0.0, 1.0, order + 1 - 4)[1:-1, None]
    middle = (1.0 - weights) * head[..., 2:3, :] + weights * tail[..., 0:1, :]
    return np.concatenate([head, middle, tail], axis=-2)


def plan_transition(camera: GroundPlaneCamera, reference: Reference, time: float,
                    state: ImageState, limits: CommandLimits,
                    config: RejoinConfig = RejoinConfig(),
                    samples: int = 40) -> Optional[BezierCurve]:
    """
    Plan the transition curve from ``state`` at reference time ``time`` (s), or None.

    When no candidate up to ``config.longest_join`` keeps within the limits, the least
    demanding one is returned (the command limits still bound what the robot is told).
    None if every candidate leaves the camera's view, or for a robot without limits.
    """
    if not all(math.isfinite(limit) for limit in vars(limits).values()):
        return None  # an unlimited robot realises any u: the error MPC needs no transition
    order = config.order
    joins = _join_times(camera, reference, time, state, limits, config)
    floor_velocity = camera.floor_velocity(np.asarray(state.position),
                                           np.asarray(state.velocity))
    start_rates = _start_accelerations(camera, state, floor_velocity, limits, config)
    # Candidates: every join time with every start acceleration, as (join, rate) pairs.
    spans = np.repeat(joins - time, len(start_rates))
    start_acceleration = np.tile(start_rates, (len(joins), 1))
    target, target_velocity, target_acceleration = reference.evaluate(time + spans)
    points = curve_points(
        (np.asarray(state.position), np.asarray(state.velocity), start_acceleration),
        (target, target_velocity, target_acceleration), spans, order)
    usage = _limit_usage(camera, points, spans, limits, samples)
    if not np.any(np.isfinite(usage)):
        return None
    # A robot already moving faster than the fraction of the speed limit may stay there.
    allowance = max(config.limit_fraction,
                    float(np.hypot(*floor_velocity)) / limits.max_linear_velocity)
    feasible = np.flatnonzero(usage <= allowance)
    if feasible.size == 0:
        # Best effort: the least demanding curve; the command limits still hold.
        return BezierCurve(points[np.argmin(usage)], float(spans[np.argmin(usage)]))
    # The earliest join; among its candidates the one that uses the least of the limits.
    earliest = feasible[spans[feasible] <= spans[feasible].min() + 1e-9]
    best = earliest[np.argmin(usage[earliest])]
    return BezierCurve(points[best], float(spans[best]))


def _join_times(camera: GroundPlaneCamera, reference: Reference, time: float,
                state: ImageState, limits: CommandLimits, config: RejoinConfig) -> np.ndarray:
    """Join times to try (s): from what the distance allows at the speed limit, 0.25 s apart."""
    floor_start = camera.back_project(np.asarray(state.position))
    floor_target = camera.back_project(reference.evaluate(np.array(time))[0])
    speed = config.limit_fraction * limits.max_linear_velocity
    shortest = max(0.5, float(np.linalg.norm(floor_target - floor_start)) / speed)
    # A join after the reference's end joins its end point, at rest.
    return time + np.arange(shortest, max(config.longest_join, shortest) + 1e-9, 0.25)


def _start_accelerations(camera: GroundPlaneCamera, state: ImageState,
                         floor_velocity: np.ndarray, limits: CommandLimits,
                         config: RejoinConfig) -> np.ndarray:
    """
    Candidate start accelerations (px/s^2), shape ``(n, 2)``.

    At rest only the tangential acceleration along the heading is free (the robot cannot
    move sideways). Moving, the candidates are the present acceleration and straight-line
    accelerations along the velocity (no turn at the start, which the turn-rate limits
    reach within a sample or two).
    """
    jacobian = camera.jacobian(np.asarray(state.position))
    floor_speed = float(np.linalg.norm(floor_velocity))
    if floor_speed > 1e-6:
        direction = floor_velocity / floor_speed
    else:
        direction = np.array([math.cos(state.heading), math.sin(state.heading)])
    along = jacobian @ direction  # px/s^2 per m/s^2 along the direction of motion
    rates = config.limit_fraction * limits.max_linear_acceleration * np.array(
        [0.03, 0.06, 0.12, 0.25, 0.5])
    if floor_speed <= 1e-6:
        return rates[:, None] * along
    straight = np.concatenate([[0.0], rates, -rates])[:, None] * along
    return np.vstack([np.asarray(state.acceleration)[None, :], straight])


def _limit_usage(camera: GroundPlaneCamera, points: np.ndarray, spans: np.ndarray,
                 limits: CommandLimits, samples: int) -> np.ndarray:
    """
    Largest fraction of any command limit each candidate curve needs (inf: out of view).

    Speed, turn rate and their rates come from finite differences of the back-projected
    curve on ``samples`` instants; the first interval is left out of the turn rate, where a
    start from rest has no tangent yet.
    """
    order = points.shape[1] - 1
    lam = np.linspace(0.0, 1.0, samples)
    image = np.einsum('nj,kja->kna', bernstein_basis(order, lam), points)
    inverse = camera.inverse
    homogeneous = image @ inverse[:, :2].T + inverse[:, 2]
    scale = homogeneous[..., 2:3]
    with np.errstate(all='ignore'):
        floor = homogeneous[..., :2] / scale
    visible = np.all(np.isfinite(floor), axis=(1, 2)) & np.all(
        camera.depth(np.nan_to_num(floor)) > 0.0, axis=1)
    step = (spans / (samples - 1))[:, None]
    floor_velocity = np.diff(floor, axis=1) / step[..., None]
    speed = np.hypot(floor_velocity[..., 0], floor_velocity[..., 1])
    heading = np.unwrap(np.arctan2(floor_velocity[..., 1], floor_velocity[..., 0]), axis=1)
    turn_rate = np.diff(heading[:, 1:], axis=1) / step
    usage = np.stack([
        speed.max(axis=1) / limits.max_linear_velocity,
        np.abs(np.diff(speed, axis=1) / step).max(axis=1) / limits.max_linear_acceleration,
        np.abs(turn_rate).max(axis=1) / limits.max_angular_velocity,
        np.abs(np.diff(turn_rate, axis=1) / step).max(axis=1)
        / limits.max_angular_acceleration,
    ]).max(axis=0)
    return np.where(visible & np.isfinite(usage), usage, np.inf)
