"""
Planning a drive to a goal at runtime: a C2 Bernstein-Bezier spline on the floor, and its pace.

A goal (and the waypoints before it) arrives while the robot is at rest or already following
a reference. The plan starts from the state at the switch time ``t_s``: the running
reference's position, velocity and acceleration there (so the hand-over is C2), or the
controller's estimate at rest, whose heading is the only direction a forward-only robot can
start in. It ends at the goal at rest.

**Shape** (paper, eqs 48-60). One BB curve of order ``b`` per leg, both ends set by the
end-point design (eqs 52-54): a leg ends at a waypoint with the velocity and acceleration
the next leg starts with, so the spline is C2 in time at every waypoint (eqs 55-60). At an
interior waypoint the direction is the pose's heading if it has one, else the bisector of
the directions from the previous point and to the next (through a hairpin it is across
the hairpin, so the curve swings round instead of stopping and reversing), the speed is
the plan's mean speed, and the acceleration the change of velocity across the two legs
around it. At rest ends the
curve leaves along the start heading and arrives along the goal heading (the goal's heading
is the direction of approach): ``p_2 - p_0`` (or ``p_{b-2} - p_b``) lies along it, at a
fraction of the leg's chord, searched over for each end. The spline is designed on the
floor (m) and seen in the image through eq 61
(:class:`~visual_tracking.core.bezier.ProjectedReference`).

**Turning round.** A target behind the robot (more than 90 degrees off the direction it
starts in) is reached by a forward loop: one extra waypoint ahead and to one side. A goal
whose heading points back against the way it is approached gets an approach waypoint behind
it. Both sides, and no extra waypoint at all, are tried; the fastest feasible wins.

**Timing: the geometry and its time law.** The spline above, ``p(tau)``, is the geometry:
its legs last ``Lambda_j = G d_j / sum d`` of geometric time ``tau``. A time law ``tau(t)``
drives along it: ``r(t) = p(tau(t))``, so ``r' = p' tau'`` and
``r'' = p'' tau'^2 + p' tau''``. Driven at a uniform pace (``tau = t``) a leg's speed is
bell-shaped, and its fastest point decides the whole duration. Instead each leg is cut at
knots (close together at the ends, :data:`_KNOTS`), and from rest the pace ``tau'`` at a
knot is the least that the points around it allow alone (speed ``|p'| tau'``, turn rate
``|p' x p''| / |p'|^2 tau'`` and, roughly, acceleration ``|p''| tau'^2`` within the
limits), scaled so the fastest knot has pace 1: the plan cruises at the speed limit and
slows only through its bends. Between two knots the pace blends along ``3 u^2 - 2 u^3``
with ``tau'' = 0`` at both, so ``tau`` is C2 and quartic in ``t`` on each piece; next to a
rest end the pace is steady (the geometry itself starts and ends at rest, ``p' = 0``, and
speeds up there at ``|p''| tau'^2``). A BB curve of order ``b`` composed with a polynomial
of order 4 is exactly a BB curve of order ``4 b``
(:func:`~visual_tracking.core.bezier.composed_control_points`): the plan is a C2 BB spline
of such pieces (eqs 55-60: C2 where the geometry and the law both are), mapped by eq 61 as
before. A moving start has a variable pace too, pinned at its first knot to ``tau' = 1``
(``tau'' = 0`` there as at every knot), so ``r' = p'`` and ``r'' = p''`` at ``t_s``: the
running reference's velocity and acceleration, and the hand-over stays C2. Its other knots
take what their points allow alone, times a level (below). Blending from the pinned pace
to a lower one adds ``p' tau''``, a deceleration (the checks sample the composed law, so
they see it); ``tau'^2`` changes across a piece by at most what keeps that within half the
acceleration limit's fraction (:data:`_PACE_CHANGE`), and leaving the start by 0.4 of that
(:data:`_HAND_OVER`: a hard brake into a tight turn just after a switch raised the
tracking error, and so did a hard speed-up from a slow start, the robot still turning
behind its reference): knots before a slower one are slowed (backwards), those after the start
kept faster where it cannot slow down so soon (forwards).

A moving start's geometry can crawl while it turns: with its start velocity fixed it may end
in a hook or nearly stop inside a leg and swing round there, at the turn-rate limit and 1 cm/s,
where the compensator is near its singularity (``zeta = 0``) and the robot cannot follow.
Its candidates that turn by more than :data:`_CRAWL_TURN` between instants slower than
:data:`_CRAWL` are searched on (the level changes where they crawl) but not taken, unless
every plan that does not is more than :data:`_SWING_COST` times slower. Plans from rest swing
like that too (a goal end along a heading far from the way to it, or a start turning at
once): the rest shapes' candidates that do, measured on each stretched to the limits, are
set aside the same way.

The total ``G`` is the shortest for which every point keeps within ``limit_fraction`` of
the command limits (0.5 by default: on a camera 0.2 s late the feedback needs the rest):
speed ``|r'|``, turn rate ``omega = r' x r'' / |r'|^2`` (eq 47), tangential acceleration
``r' . r'' / |r'|`` and angular acceleration ``domega/dt``, evaluated analytically on the
floor at ``check_samples`` instants per leg, and the turn between neighbouring instants
(a cusp, where the curve stops and reverses, hides between samples from omega itself),
and at a rest end, where ``r' = 0``, the acceleration ``|p''| tau'^2`` and the limit of the
turn rate, ``tau'`` times ``p'' x p_3 / (2 |p''|^2)`` (``p_3`` the third derivative).
:mod:`visual_tracking.core.rejoin` checks its transitions on the floor the same way, by
differences. From rest the control points of the geometry do not depend on ``G`` (every
end velocity is a multiple of ``1 / G``, every end acceleration of ``1 / G^2``) and neither
do the paces, so a plan stretched in time by ``s`` has its speed and turn rates divided by
``s`` and its accelerations by ``s^2``: one evaluation gives each shape's shortest duration
in closed form. A moving start's velocity and acceleration are fixed in m/s while its
other end-point velocities scale as ``1 / G``: its geometry changes with ``G``, and the
pace, not ``G``, sets how long it takes. Geometries of ``G`` from the straight-line bound
up to 4.8 times it, 1.25 apart, are tried four at a time with every goal-end shape (the
next four only while shorter than the fastest plan found; longer geometries carry the
start velocity far out, and crawl), each at the level of pace that brings it to the
limits, found by stretching the level (repeated: the demands next to the pinned start do
not scale with it, so the steps after the first are a secant in logarithms; a candidate
leaves the rounds once settled at the limits, hardly nearer them after slowing down, or
slower than the fastest feasible one); the fastest is taken. The plan chosen is checked
again on a grid 16 times as dense and stretched by what that finds (from rest exactly, by
the same scaling, so it is not sampled again; a moving start's level is slowed and
checked again).

**Cost.** None of the following changes a plan. The variants (loops, approaches) are taken
from the shortest polygon through their points up: no plan beats the straight drive along
its polygon, so a variant whose bound is no shorter than a checked plan is not searched.
From rest the shapes change only the first and the last leg, and a leg's pace before its
scaling depends on that leg and its neighbours alone: each distinct leg is sampled once
for all the candidates it appears in, and its figures scaled (rates by the pace's scale,
accelerations by its square). A moving start's legs all differ (its geometry changes with
``G``): each geometry is made once for all the levels tried on it. Not quite without
changing a plan: a moving start's candidates already slower than another variant's plan
leave the rounds, and the search ends at a chunk of ``G`` that had any (its levels only
fall, so they only get slower; but a secant step may overshoot: one of vt-bench-goals'
50 replans, 5.67 s before, is 5.89 s).

**View.** Every sampled point must be inside the image by ``view_margin`` px; a goal or a
waypoint outside it is refused before any search.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import math
from typing import Optional, Sequence

import numpy as np

from visual_tracking.core.bezier import (bernstein_basis, BezierCurve, BezierSpline,
                                         composed_control_points,
                                         derivative_control_points, map_derivatives,
                                         power_to_bernstein, ProjectedReference, Reference)
from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.rejoin import curve_points
from visual_tracking.core.settings import setting

#: Rest-end shapes searched: |p_2 - p_0| as a fraction of the leg's chord.
_REST_FRACTIONS = (0.08, 0.16, 0.26, 0.4, 0.6)
#: From rest the goal end also this long: arriving straight along the goal heading for longer,
#: the plan has turned before it slows to the goal (without it, setting aside the plans that
#: swing round at a crawl raised the test's median time over the bound from 1.45 to 1.50).
_LONG_ARRIVAL = 0.9
#: From rest, each pair of them for the start and the goal end (a closed form each).
_REST_SHAPES = tuple((first, last) for first in _REST_FRACTIONS
                     for last in (*_REST_FRACTIONS, _LONG_ARRIVAL))
#: From a moving start, geometries of durations this ratio apart, this many at a time.
_COARSE_RATIO = 1.25
_COARSE_CHUNK = 4
#: Chunks of them at most (up to 4.8 times the straight-line bound): a longer geometry
#: carries its fixed start velocity far out (``v_s Lambda_0 / b``) and gives crawling plans
#: (one of vt-demo's detours, 42 s, 10 times its bound, taken where refusing it would have
#: let the next detour, 8 s, be tried). Of 197 replans of vt-bench-goals (seeds 0-2), the
#: fastest plan of 196 was on a geometry of at most 3.8 times the bound.
_MOVING_CHUNKS = 2
#: The chosen plan is checked on a grid this many times denser than the search's.
_VERIFY = 16
#: The pace a geometry allows is found on a grid this many times denser than the check's
#: (the end knots are 0.03 apart).
_PACE_GRID = 2
#: Levels of the pace tried at most per geometry from a moving start (from rest one
#: stretch is exact).
_STRETCHES = 6
#: The least power of the level the demands are taken to scale with (the pinned start's
#: demands do not scale at all).
_LEAST_POWER = 0.25
#: Leaving the pinned start, the pace slows or speeds up at most at this fraction of what
#: the budget of the acceleration for its change allows: a running reference handed over
#: gently keeps the transient after a replan small (test_goals' replan, 2.16 px of true
#: tracking error before the switch: after it 1.73 px, 1.84 px at the uniform pace, 2.88 px
#: with the whole budget, braking hard into a tight turn at 5 cm/s; vt-demo --goals seed 6,
#: a replan from 6 cm/s sped up at 0.87 m/s^2 with the whole budget, 0.44 m/s^2 with this:
#: the true error in the second after 10.5 px, 7.9 px).
_HAND_OVER = 0.4
#: The budget of the acceleration for the pace's change: this fraction of the plan's
#: (the rest is left to the geometry's own ``p'' tau'^2``).
_PACE_CHANGE = 0.5
#: Below this floor speed (m/s, the controller's ``heading_speed``) the robot crawls: the
#: compensator is near its singularity at ``zeta = 0`` and cannot follow a turn.
_CRAWL = 0.03
#: A plan turns by at most this much (rad) while it crawls. A moving start's geometry, of
#: a ``G`` up to 4.8 times the bound with its start velocity fixed, can end in a hook or
#: nearly stop inside a leg and swing round there at the turn-rate limit at 1 cm/s (vt-demo
#: --goals seed 1: r1's replan turned 1.66 rad over its last 0.95 s, and ended 1.7 rad
#: off; r2's 2.24 rad over 1.5 s, 11.3 mm off); the pace's search then takes another.
_CRAWL_TURN = 0.3
#: ... unless the fastest plan that does not is this many times slower (seed 1's r2: a
#: goal at the view's edge facing back, every plan of it with no loop swings 1.2 rad or
#: more; the loop took 12.4 s, 2.6 times the 4.75 s swinging one, and was refused for
#: keeping clear where the swinging one had reached the goal 11.3 mm off).
_SWING_COST = 2.0
#: Waypoints closer than this (m) to the point before them are dropped (a leg needs length).
_SAME_POINT = 1e-3
#: A target this far (rad) off the starting direction needs a loop.
_BEHIND = 0.5 * math.pi


class GoalRefused(ValueError):
    """A goal that cannot be planned; the message says why."""


@dataclass(frozen=True)
class PlannerConfig:
    """How goals are planned (fractions, px, s)."""

    limit_fraction: float = setting(0.5, 'fraction of each command limit a plan may use (the '
                                    'rest is left to the feedback)', '', 0.01, 1.0)
    view_margin: float = setting(20.0, 'every point of a plan stays this far inside the image',
                                 'px', 0.0, 1000.0)
    leg_order: int = setting(7, 'order of the BB curve of each leg of a plan (>= 5: both '
                             'ends set)', '', 5, 15)
    check_samples: int = setting(40, 'instants per leg at which a plan is checked against '
                                 'the limits', '', 8, 1000)
    longest_plan: float = setting(60.0, 'longest plan searched for', 's', 1.0, 1e4)

    def __post_init__(self) -> None:
        if not 0.0 < self.limit_fraction <= 1.0:
            raise ValueError(f'limit_fraction must be in (0, 1], got {self.limit_fraction}')
        if int(self.leg_order) != self.leg_order or self.leg_order < 5:
            raise ValueError(f'a leg needs order >= 5 (both ends set), got {self.leg_order}')


@dataclass(frozen=True)
class FloorState:
    """The robot's motion at the switch time on the floor: m, m/s, m/s^2, rad."""

    position: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)
    acceleration: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    """The direction a robot at rest starts in (ignored when it moves)."""

    @property
    def at_rest(self) -> bool:
        """Whether the robot is (nearly) standing still: it can only leave along its heading."""
        return math.hypot(*self.velocity) < 1e-6


@dataclass(frozen=True)
class PoseTarget:
    """A waypoint or the goal on the floor (m); ``heading`` (rad) None means free."""

    position: tuple[float, float]
    heading: Optional[float] = None


@dataclass(frozen=True)
class GoalPlan:
    """A planned drive: the floor spline, what the image sees of it, and its extra waypoints."""

    floor_spline: BezierSpline
    reference: ProjectedReference
    targets: tuple[PoseTarget, ...]
    """The poses passed, with any loop or approach waypoint the planner added."""
    limit_usage: float
    """Largest fraction of any command limit the plan needs (at most ``limit_fraction``)."""
    leg_times: tuple[float, ...]
    """Times (s) at which the plan leaves the start and each target: one leg between two."""

    @property
    def duration(self) -> float:
        """Time (s) from the switch to rest at the goal."""
        return self.floor_spline.duration


class SplicedReference:
    """
    ``before`` until ``switch`` (s, its time), then ``after`` from its own ``t = 0``.

    A plan made while a reference runs takes over at the switch on the same clock: the
    reference's ``t = 0`` stays, so a controller sees one reference that changes course.
    Satisfies :class:`~visual_tracking.core.bezier.Reference`.
    """

    def __init__(self, before: Reference, after: Reference, switch: float) -> None:
        self.before = before
        self.after = after
        self.switch = float(switch)
        self.duration = self.switch + after.duration
        earlier = np.asarray(getattr(before, 'breaks', ()), dtype=float)
        later = np.asarray(getattr(after, 'breaks', ()), dtype=float)
        self.breaks = np.concatenate([earlier[earlier < self.switch], [self.switch],
                                      self.switch + later])

    def evaluate(self, time: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at ``time`` (s), each of shape ``(..., 2)``."""
        time = np.asarray(time, dtype=float)
        later = (time >= self.switch)[..., None]
        old = self.before.evaluate(np.minimum(time, self.switch))
        # At its end exactly, ``duration - switch`` may round past the end of ``after``, where
        # it is at rest without the end's deceleration (whose direction the final approach
        # turns to: vt-demo --goals seed 1's r1 was turned 1.7 rad off its goal's heading).
        new = self.after.evaluate(np.maximum(np.where(
            time == self.duration, self.after.duration, time - self.switch), 0.0))
        return tuple(np.where(later, b, a) for a, b in zip(old, new))


def straight_line_time(distance: float, speed: float, acceleration: float) -> float:
    """
    Return the time (s) of the optimal rest-to-rest straight drive: speed up, cruise, brake.

    No path between two points can be shorter than their distance, and along any path the
    speed is bounded by ``speed`` and changes at most at ``acceleration``, so this bounds the
    time of every plan between them from below.
    """
    if distance >= speed ** 2 / acceleration:
        return distance / speed + speed / acceleration
    return 2.0 * math.sqrt(distance / acceleration)


#: A stop ahead of a moving start is at least this far (m): the planner needs a leg.
SHORTEST_BRAKE = 0.02


def braking_target(start: FloorState, limits: CommandLimits, limit_fraction: float) -> PoseTarget:
    """
    Return where a moving ``start`` is planned to stop, straight ahead (m).

    ``v^2 / (f a)`` ahead, ``f a`` the plan's acceleration limit: twice a constant
    deceleration's way, since the plan's pace is not constant; at least ``SHORTEST_BRAKE``.
    Raises ``ValueError`` for a start at rest (no way ahead).
    """
    if start.at_rest:
        raise ValueError('a start at rest has no way ahead to stop on')
    speed = math.hypot(*start.velocity)
    distance = max(SHORTEST_BRAKE, speed ** 2 / (limit_fraction
                                                 * limits.max_linear_acceleration))
    return PoseTarget((start.position[0] + distance * start.velocity[0] / speed,
                       start.position[1] + distance * start.velocity[1] / speed))


def floor_state(camera: GroundPlaneCamera, reference: Reference, time: float,
                heading: float) -> FloorState:
    """
    Return the floor state of an image reference at ``time`` (s): eq 61 through H^-1.

    ``heading`` (rad) is used where the reference is at rest (before its start, after its
    end), as it gives no direction there.
    """
    image = reference.evaluate(np.array([float(time)]))
    position, velocity, acceleration = (value[0] for value in map_derivatives(
        camera.inverse, *image))
    if math.hypot(*velocity) >= 1e-6:
        heading = math.atan2(velocity[1], velocity[0])
    return FloorState(tuple(position), tuple(velocity), tuple(acceleration), float(heading))


class GoalPlanner:
    """Plans time-scaled C2 splines to goals within the limits and the camera view."""

    def __init__(self, camera: GroundPlaneCamera, image_size: tuple[int, int],
                 limits: CommandLimits, config: PlannerConfig = PlannerConfig()) -> None:
        if not all(math.isfinite(limit) for limit in vars(limits).values()):
            raise ValueError('planning to a goal needs finite command limits')
        self.camera = camera
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.limits = limits
        self.config = config
        self._grids: dict[int, tuple[np.ndarray, list[np.ndarray]]] = {}
        order = config.leg_order
        # Bernstein to power coefficients, and j! / (j - k)! of d^k/dlambda^k of lambda^j.
        self._to_power = np.array([[(-1) ** (j - i) * math.comb(order, i)
                                    * math.comb(order - i, j - i) if i <= j else 0.0
                                    for i in range(order + 1)] for j in range(order + 1)])
        self._falling = [np.array([math.perm(j, k) for j in range(k, order + 1)], dtype=float)
                         for k in range(4)]
        # d^2 p / dlambda^2 and d^3 p / dlambda^3 at lambda = 0 and 1: at a rest end.
        self._end_operators = [derivative_control_points(np.eye(order + 1), k)[[0, -1]]
                               for k in (2, 3)]

    def _grid(self, samples: int) -> tuple[np.ndarray, list[np.ndarray]]:
        """
        Return a grid in each leg's ``lambda`` and ``d^k p / dlambda^k`` there (k < 4).

        The midpoints of ``samples`` intervals per leg. Each derivative is one matrix acting
        on the control points, made once per grid.
        """
        if samples not in self._grids:
            order = self.config.leg_order
            lam = (np.arange(samples) + 0.5) / samples
            self._grids[samples] = (
                lam, [bernstein_basis(order - k, lam) @ derivative_control_points(
                    np.eye(order + 1), k) for k in range(4)])
        return self._grids[samples]

    def in_view(self, floor_points: np.ndarray) -> np.ndarray:
        """Whether floor points (m, ``(..., 2)``) are seen ``view_margin`` px inside the image."""
        points = np.asarray(floor_points, dtype=float)
        homogeneous = points @ self.camera.homography[:, :2].T + self.camera.homography[:, 2]
        depth = homogeneous[..., 2]
        with np.errstate(all='ignore'):
            image = homogeneous[..., :2] / depth[..., None]
        margin = self.config.view_margin
        width, height = self.image_size
        return ((depth > 0.0) & (image[..., 0] >= margin) & (image[..., 0] <= width - 1 - margin)
                & (image[..., 1] >= margin) & (image[..., 1] <= height - 1 - margin))

    def plan(self, start: FloorState, targets: Sequence[PoseTarget]) -> GoalPlan:
        """
        Plan from ``start`` through ``targets`` (the last is the goal, reached at rest).

        Raises :class:`GoalRefused` with the reason: no target, a non-finite number, a
        target out of view, a goal where the robot already is, or no feasible plan.
        """
        targets = self._checked(start, targets)
        fraction = self.config.limit_fraction
        variants = [(variant, *self._chords(start, variant))
                    for variant in self._variants(start, targets)]
        # No plan through a variant's points beats the straight drive along its polygon:
        # taken from the shortest polygon up, a variant whose bound is no shorter than a
        # checked plan cannot win, and is not searched. The dense check only lengthens a
        # plan, so neither can a variant whose estimate is no shorter.
        limits = self.limits
        bounds = [straight_line_time(float(chords.sum()), fraction * limits.max_linear_velocity,
                                     fraction * limits.max_linear_acceleration)
                  for _, _, chords in variants]
        best, swing = None, None
        for bound, variant in sorted(zip(bounds, variants), key=lambda item: item[0]):
            if best is not None and bound >= best[0]:
                break
            if start.at_rest:
                found, swinging = self._stretched(start, *variant)
            else:
                found, swinging = self._paced(start, *variant,
                                              math.inf if best is None else best[0])
            if swinging is not None and (swing is None or swinging[0] < swing[0][0]):
                swing = (swinging, variant)
            if found is None or (best is not None and found[0] >= best[0]):
                continue
            checked = self._verified(start, *variant, *found[1:],
                                     math.inf if best is None else best[0], _CRAWL_TURN)
            if checked is not None and (best is None or checked[0] < best[0]):
                best = (*checked, variant[0])
        # A plan that swings round while crawling is taken only if it is more than
        # _SWING_COST times faster than the fastest that does not (a goal facing back with
        # no room for an approach may have none, or only a long loop).
        within = math.inf if best is None else best[0] / _SWING_COST
        if swing is not None and swing[0][0] < within:
            (_, *found), variant = swing
            checked = self._verified(start, *variant, *found, within)
            if checked is not None:
                best = (*checked, variant[0])
        if best is None:
            raise GoalRefused('no plan keeps within the limits and the camera view '
                              f'(limit_fraction {self.config.limit_fraction}, view_margin '
                              f'{self.config.view_margin} px, up to {self.config.longest_plan} s)')
        _, usage, points, durations, law, variant = best
        spline = law.spline(points, durations)
        return GoalPlan(spline, ProjectedReference(spline, self.camera.homography), variant,
                        float(usage), tuple(float(t) for t in law.leg_times()))

    # Checks and extra waypoints ---------------------------------------------------------

    def _checked(self, start: FloorState, targets: Sequence[PoseTarget]) -> list[PoseTarget]:
        if not targets:
            raise GoalRefused('no goal: the path has no poses')
        numbers = [*start.position, *start.velocity, *start.acceleration, start.heading]
        for target in targets:
            numbers += [*target.position, 0.0 if target.heading is None else target.heading]
        if not all(math.isfinite(float(number)) for number in numbers):
            raise GoalRefused('a pose or the start state has a non-finite number')
        kept: list[PoseTarget] = []
        previous = np.asarray(start.position, dtype=float)
        for index, target in enumerate(targets):
            position = np.asarray(target.position, dtype=float)
            if not self.in_view(position):
                name = 'the goal' if index == len(targets) - 1 else f'waypoint {index}'
                raise GoalRefused(f'{name} at ({position[0]:.3f}, {position[1]:.3f}) m is out '
                                  f'of view (or within view_margin {self.config.view_margin} '
                                  'px of the image edge)')
            if np.linalg.norm(position - previous) < _SAME_POINT:
                if index == len(targets) - 1 and kept:
                    kept[-1] = target  # the goal replaces a waypoint on the same spot
                continue
            kept.append(target)
            previous = position
        if not kept:
            raise GoalRefused('the goal is where the robot already is')
        return kept

    def _turn_radius(self) -> float:
        """Radius (m) of a loop: twice the tightest circle at the same fraction of v and omega."""
        return 2.0 * self.limits.max_linear_velocity / self.limits.max_angular_velocity

    def _variants(self, start: FloorState,
                  targets: list[PoseTarget]) -> list[tuple[PoseTarget, ...]]:
        """List the target lists to try: as given, with a loop at the start, with an approach."""
        radius = self._turn_radius()
        origin = np.asarray(start.position, dtype=float)
        heading = start.heading if start.at_rest else math.atan2(start.velocity[1],
                                                                 start.velocity[0])
        ahead = np.array([math.cos(heading), math.sin(heading)])
        side = np.array([-ahead[1], ahead[0]])
        first = np.asarray(targets[0].position, dtype=float) - origin
        loops: list[list[PoseTarget]] = [[]]
        if _angle_between(ahead, first) > _BEHIND:
            # The quarter-circle point of a U-turn, passed sideways.
            loops += [[PoseTarget(tuple(origin + radius * (ahead + sign * side)),
                                  heading + sign * 0.5 * math.pi)] for sign in (1.0, -1.0)]
        goal = targets[-1]
        approaches: list[list[PoseTarget]] = [[]]
        if goal.heading is not None:
            before = np.asarray(targets[-2].position if len(targets) > 1 else origin)
            direction = np.array([math.cos(goal.heading), math.sin(goal.heading)])
            arrival = np.asarray(goal.position) - before
            if _angle_between(direction, arrival) > _BEHIND:
                approaches.append([PoseTarget(tuple(np.asarray(goal.position)
                                                    - 2.0 * radius * direction),
                                              goal.heading)])
        variants = []
        for loop in loops:
            for approach in approaches:
                extra = [*loop, *targets[:-1], *approach, goal]
                if all(self.in_view(np.asarray(t.position)) for t in extra):
                    variants.append(tuple(extra))
        return variants

    # The search -------------------------------------------------------------------------

    @staticmethod
    def _chords(start: FloorState,
                targets: tuple[PoseTarget, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Return the start and target positions ``(legs + 1, 2)`` and the legs' chords."""
        positions = np.vstack([start.position] + [t.position for t in targets])
        return positions, np.linalg.norm(np.diff(positions, axis=0), axis=1)

    @staticmethod
    def _shapes(start: FloorState) -> np.ndarray:
        """Candidate rest-end shapes: both ends from rest, the goal's only when moving."""
        return np.asarray(_REST_SHAPES if start.at_rest else _REST_FRACTIONS)

    def _stretched(self, start: FloorState, targets: tuple[PoseTarget, ...],
                   positions: np.ndarray, chords: np.ndarray):
        """
        Return ``(time to drive, G, shape, None)`` of the fastest shape from rest, or None.

        And the same of the fastest that swings round while crawling, or None (as
        :meth:`_paced`). Each shape's plan is stretched so that it just keeps the limits.
        From rest every end velocity of the geometry scales as ``1 / T`` and its time
        law's pieces as ``T``, so the plan in ``t / T`` does not depend on ``T``:
        stretching it by ``s`` divides speed and turn rates by ``s`` and accelerations by
        ``s^2``. One evaluation (at any ``T``) gives the shortest feasible ``T`` in closed
        form, and where the plan so stretched crawls.
        """
        fraction = self.config.limit_fraction
        shapes = self._shapes(start)
        shares = chords / chords.sum()
        totals = np.full(len(shapes), straight_line_time(
            float(chords.sum()), fraction * self.limits.max_linear_velocity,
            fraction * self.limits.max_linear_acceleration))
        stretch, law, crawled = self._stretch(start, targets, positions, chords,
                                              totals[:, None] * shares, shapes)
        # Time driven per second of geometry, fixed per shape; a hair longer than the
        # limit, so that the fraction holds after rounding (the dense check confirms it).
        pace = law.driven() / totals
        feasible = np.where(np.isfinite(stretch), totals * stretch * (1.0 + 1e-9), np.inf)
        gentle = crawled <= _CRAWL_TURN
        plans = []
        for taken in (gentle, ~gentle):
            driven = np.where(taken, feasible * pace, np.inf)
            best = int(np.argmin(driven))
            plans.append((float(driven[best]), float(feasible[best]), shapes[best:best + 1], None)
                         if driven[best] <= self.config.longest_plan else None)
        return tuple(plans)

    def _paced(self, start: FloorState, targets: tuple[PoseTarget, ...],
               positions: np.ndarray, chords: np.ndarray, within: float):
        """
        Return ``(time to drive, G, shape, level)`` of the fastest moving-start plan, or None.

        And the same of the fastest that swings round while crawling, or None.

        A moving start's velocity and acceleration are fixed in m/s, so its geometry
        changes with ``G`` (the longer, the further its start velocity carries it before
        the other end-point velocities, ``1 / G``, take over) and no stretch is exact.
        Geometries of ``G`` from the straight-line bound up (:data:`_COARSE_RATIO` apart,
        :data:`_COARSE_CHUNK` at a time, each with every goal-end shape, at most
        :data:`_MOVING_CHUNKS` chunks, and none longer than the fastest plan found) are
        each driven at the pace their points allow times a ``level``, which the stretch,
        repeated, brings to the limits (:func:`_next_level`); the fastest is taken. None
        too if it would take ``within`` s or more (another variant's plan), or
        ``longest_plan``. A plan turning by more than :data:`_CRAWL_TURN` while it crawls
        (:data:`_CRAWL`) is not taken, but kept apart (:meth:`plan`).
        """
        fraction, longest = self.config.limit_fraction, min(within, self.config.longest_plan)
        shapes = self._shapes(start)
        shares = chords / chords.sum()
        bound = straight_line_time(float(chords.sum()), fraction * self.limits.max_linear_velocity,
                                   fraction * self.limits.max_linear_acceleration)
        found = swinging = None
        for first in range(0, _MOVING_CHUNKS * _COARSE_CHUNK, _COARSE_CHUNK):
            geometries = bound * _COARSE_RATIO ** np.arange(first, first + _COARSE_CHUNK)
            # No geometry longer than the fastest plan found is tried: a plan far slower
            # than its geometry crawls, and a longer geometry may drive faster.
            if geometries[0] > longest:
                break
            totals = np.repeat(geometries, len(shapes))
            candidate_shapes = np.tile(shapes, len(geometries))
            # Each point at the fraction of its speed and turn rate (of its acceleration,
            # at its square): a level the stretch then corrects.
            level = np.full(len(totals), fraction)
            feasible, levels = np.full(len(totals), np.inf), np.full(len(totals), np.nan)
            swung, swung_levels = np.full(len(totals), np.inf), np.full(len(totals), np.nan)
            previous, before = np.full(len(totals), np.inf), np.full(len(totals), np.nan)
            searched, outrun = np.arange(len(totals)), False
            # The geometries do not change with the level: made once.
            points, lam, allowed, speed = self._geometry(start, targets, positions, chords,
                                                         totals[:, None] * shares,
                                                         candidate_shapes)
            for _ in range(_STRETCHES):
                stretch, law, crawled = self._stretch(
                    start, targets, positions, chords, totals[searched, None] * shares,
                    candidate_shapes[searched], level=level[searched],
                    geometry=(points[searched], lam, allowed[searched], speed[searched]))
                driven = law.driven()
                # One that swings round while crawling is searched on (the level changes
                # where it crawls), but not taken.
                within_limits = stretch <= 1.0
                gentle = crawled <= _CRAWL_TURN
                for times, kept_levels, taken in (
                        (feasible, levels, within_limits & gentle),
                        (swung, swung_levels, within_limits & ~gentle)):
                    better = taken & (driven < times[searched])
                    times[searched] = np.where(better, driven, times[searched])
                    kept_levels[searched] = np.where(better, level[searched],
                                                     kept_levels[searched])
                # Left: settled at the limits; slowed down and hardly nearer them (what
                # exceeds them is next to the pinned start, which no level slows: slowing
                # the rest down to a crawl is no plan); too slow to win (a lower level
                # drives no faster).
                settled = (stretch <= 1.0) & (stretch > 1.0 - 1e-6)
                hopeless = ~np.isfinite(stretch) | ((previous[searched] > 1.0) & (_response(
                    level[searched], stretch, before[searched], previous[searched])
                    < _LEAST_POWER))
                # (A gentle plan more than _SWING_COST times slower than a swinging one is
                # not taken either: plan.)
                slower = (stretch > 1.0) & ~(driven < min(
                    feasible.min(), _SWING_COST * swung.min(), longest))
                kept = ~(settled | hopeless | slower)
                outrun |= bool(np.any(slower))
                level[searched], before[searched] = np.where(kept, _next_level(
                    level[searched], stretch, before[searched], previous[searched]),
                    level[searched]), level[searched]
                previous[searched] = stretch
                searched = searched[kept]
                if not len(searched):
                    break
            fastest = int(np.argmin(swung))
            if swung[fastest] < (math.inf if swinging is None else swinging[0]):
                swinging = (float(swung[fastest]), float(totals[fastest]),
                            candidate_shapes[fastest:fastest + 1],
                            swung_levels[fastest:fastest + 1])
                longest = min(longest, _SWING_COST * swinging[0])
            best = int(np.argmin(feasible))
            if feasible[best] <= longest:
                found = (float(feasible[best]), float(totals[best]),
                         candidate_shapes[best:best + 1], levels[best:best + 1])
                longest = found[0]
            elif outrun and found is None and not swung[fastest] < longest:
                break  # this chunk's plans, feasible or not, are slower than ``within``
        return found, swinging

    def _verified(self, start: FloorState, targets: tuple[PoseTarget, ...],
                  positions: np.ndarray, chords: np.ndarray, total: float, shape: np.ndarray,
                  level: Optional[np.ndarray], within: float,
                  crawl_turn: float = math.inf):
        """
        Return (T, usage, points, durations, law) of a plan checked on a dense grid, or None.

        The grid is :data:`_VERIFY` times as dense as the search's; a plan it finds over
        the limits is stretched by what it finds (from a moving start, its pace ``level``
        is slowed instead). None if longer than ``within`` s (another variant's plan) or
        ``longest_plan``, or if it turns by more than ``crawl_turn`` (rad) while it crawls.
        """
        fraction, longest = self.config.limit_fraction, min(within, self.config.longest_plan)
        shares = chords / chords.sum()
        samples = _VERIFY * self.config.check_samples
        before = previous = np.full(1, np.nan)
        for _ in range(_STRETCHES):
            rates, accelerations, points, durations, law, motion = self._demands(
                start, targets, positions, chords, total * shares[None, :], shape, samples,
                level)
            used = float(max(rates[0], accelerations[0]))
            stretch = max(rates[0] / fraction, math.sqrt(accelerations[0] / fraction)) * (
                1.0 + 1e-9)
            # From rest a plan over the limits is taken stretched (below), that much slower.
            slowing = stretch if start.at_rest and used > fraction else 1.0
            if not (law.driven()[0] <= longest
                    and _turned_crawling(*motion, np.full(1, slowing))[0] <= crawl_turn):
                return None
            if used <= fraction:
                return float(law.driven()[0]), used, points[0], durations[0], law
            if not math.isfinite(stretch):  # out of view on the dense grid
                return None
            if not start.at_rest:
                # Its start's pace is pinned, so a slower level is not exact: checked again.
                level, before, previous = (_next_level(level, np.full(1, stretch), before,
                                                       previous), level, np.full(1, stretch))
                continue
            # From rest the plan stretched is the same in t / T (see _stretched): its rates
            # divided by the stretch, its accelerations by its square, exactly.
            total *= stretch
            points, _, _, law = self._designed(start, targets, positions, chords,
                                               total * shares[None, :], shape)
            if not law.driven()[0] <= longest:
                return None
            used = float(max(rates[0] / stretch, accelerations[0] / stretch ** 2))
            return float(law.driven()[0]), used, points[0], total * shares, law
        return None

    def _stretch(self, start: FloorState, targets: tuple[PoseTarget, ...],
                 positions: np.ndarray, chords: np.ndarray, durations: np.ndarray,
                 shapes: np.ndarray, samples: Optional[int] = None,
                 level: Optional[np.ndarray] = None, geometry: Optional[tuple] = None):
        """
        By how much each candidate must be stretched to keep the limits, its time law.

        And how far it turns while crawling (:func:`_turned_crawling`): from rest once
        stretched (:meth:`_stretched`), from a moving start as it is (its level changes).
        """
        fraction = self.config.limit_fraction
        rates, accelerations, _, _, law, motion = self._demands(
            start, targets, positions, chords, durations, shapes, samples, level, geometry)
        with np.errstate(invalid='ignore'):
            stretch = np.maximum(rates / fraction, np.sqrt(accelerations / fraction))
        return stretch, law, _turned_crawling(
            *motion, stretch if start.at_rest else np.ones(len(stretch)))

    def _demands(self, start: FloorState, targets: tuple[PoseTarget, ...],
                 positions: np.ndarray, chords: np.ndarray, durations: np.ndarray,
                 shapes: np.ndarray, samples: Optional[int] = None,
                 level: Optional[np.ndarray] = None, geometry: Optional[tuple] = None):
        """
        Largest fractions of the rate limits and of the acceleration limits per candidate.

        The geometry ``p`` (legs of ``durations``, s of geometric time ``tau``) is driven by
        its :class:`_TimeLaw` ``tau(t)``; the chain rule gives ``r' = p' tau'``,
        ``r'' = p'' tau'^2 + p' tau''``, ``r''' = p''' tau'^3 + 3 p'' tau' tau'' + p' tau'''``
        at ``samples`` instants per leg (midpoints in ``t``, never exactly at a rest end).
        The rates (speed, turn rate, turn between samples) scale as ``1 / T`` under a time
        scaling, the accelerations (tangential, angular) as ``1 / T^2``. Both are inf for a
        candidate out of view or with a non-finite figure. Returns them with the control
        points ``(n, legs, b + 1, 2)``, leg durations ``(n, legs)`` and the time laws
        (from a moving start at each candidate's ``level``, :meth:`_TimeLaw.design`).
        ``geometry`` is :meth:`_geometry`'s, if already made. Last, the speed (m/s) at the
        instants of each leg, ``(n, legs, instants)``, and the turn (rad) between them, for
        :func:`_turned_crawling`.
        """
        limits = self.limits
        durations = np.asarray(durations, dtype=float)
        if geometry is None:
            geometry = self._geometry(start, targets, positions, chords, durations, shapes)
        points = geometry[0]
        unscaled, scale, law = self._timed(start, durations, *geometry[1:], level)
        candidates, legs = durations.shape
        flat_points, flat_durations = points.reshape(candidates * legs, -1), durations.ravel()
        # From rest each distinct leg is sampled once, at its unscaled pace: scaling a pace
        # by c multiplies the rates by c and the accelerations by c^2 at the same points. A
        # moving start's legs all differ (its geometry changes with G).
        rows = inverse = np.arange(candidates * legs)
        if start.at_rest:
            rows, inverse = _distinct(np.column_stack([
                flat_points, flat_durations, unscaled.pace.reshape(candidates * legs, -1)]))
        leg_rates, leg_accelerations, visible, ends, leg_speed, leg_turn = (
            value[inverse].reshape((candidates, legs) + value.shape[1:])
            for value in self._leg_demands(flat_points[rows].reshape(
                (len(rows), 1) + points.shape[2:]), flat_durations[rows][:, None],
                unscaled.rows(rows), samples))
        # Across a waypoint, the turn between the last instant of one leg and the first of
        # the next, as within a leg.
        (first_direction, first_time), (last_direction, last_time) = (
            (ends[..., side, :2], ends[..., side, 2]) for side in (0, 1))
        earlier, later = last_direction[:, :-1], first_direction[:, 1:]
        junction_turn = np.abs(np.arctan2(
            earlier[..., 0] * later[..., 1] - earlier[..., 1] * later[..., 0],
            np.sum(earlier * later, axis=-1))) / (
            unscaled.spans.sum(axis=-1)[:, :-1] - last_time[:, :-1] + first_time[:, 1:])
        with np.errstate(all='ignore'):
            # At a rest end (p' = 0, no sample there; tau'' = 0 at a knot) r'' = p'' tau'^2
            # is all tangential; the turn rate tends to tau' (p'' x p3) / (2 |p''|^2), p3 the
            # third derivative.
            rest_ends = [(0, 0), (-1, 1)] if start.at_rest else [(-1, 1)]
            end_legs, sides = (list(index) for index in zip(*rest_ends))
            end_pace = law.pace[:, end_legs, [-side for side in sides]]
            end_acceleration, end_jerk = (
                (self._end_operators[index] @ points
                 / durations[..., None, None] ** k)[:, end_legs, sides]
                for index, k in ((0, 2), (1, 3)))
            rest_turn_rate = end_pace * np.abs(
                end_acceleration[..., 0] * end_jerk[..., 1]
                - end_acceleration[..., 1] * end_jerk[..., 0]) / (
                2.0 * np.sum(end_acceleration ** 2, axis=-1))
            rest_acceleration = np.linalg.norm(end_acceleration, axis=-1) * end_pace ** 2
        rates = np.maximum(
            scale * np.maximum(leg_rates.max(axis=1), junction_turn.max(axis=1, initial=0.0)
                               / limits.max_angular_velocity),
            rest_turn_rate.max(axis=1) / limits.max_angular_velocity)
        accelerations = np.maximum(scale ** 2 * leg_accelerations.max(axis=1),
                                   rest_acceleration.max(axis=1)
                                   / limits.max_linear_acceleration)
        valid = visible.all(axis=1) & np.isfinite(rates) & np.isfinite(accelerations)
        return (np.where(valid, rates, np.inf), np.where(valid, accelerations, np.inf),
                points, durations, law, (scale[:, None, None] * leg_speed, leg_turn))

    def _designed(self, start: FloorState, targets: tuple[PoseTarget, ...],
                  positions: np.ndarray, chords: np.ndarray, durations: np.ndarray,
                  shapes: np.ndarray, level: Optional[np.ndarray] = None):
        """
        Return the candidates' control points ``(n, legs, b + 1, 2)`` and time laws.

        The laws unscaled, their scales (:meth:`_TimeLaw.design`) and scaled; from a moving
        start at ``level`` (scales 1).
        """
        points, lam, allowed, speed = self._geometry(start, targets, positions, chords,
                                                     durations, shapes)
        return (points, *self._timed(start, durations, lam, allowed, speed, level))

    def _geometry(self, start: FloorState, targets: tuple[PoseTarget, ...],
                  positions: np.ndarray, chords: np.ndarray, durations: np.ndarray,
                  shapes: np.ndarray):
        """
        Return the candidates' control points, and the pace their points allow alone.

        The points ``(n, legs, b + 1, 2)``, and :meth:`_allowed_pace`'s grid, pace and
        ``|p'|``, each ``(n, legs, grid)``.
        """
        order = self.config.leg_order
        velocities, accelerations = self._motion_at_points(start, targets, positions, chords,
                                                           durations, shapes)
        points = curve_points(
            (positions[:-1], velocities[:, :-1], accelerations[:, :-1]),
            (positions[1:], velocities[:, 1:], accelerations[:, 1:]), durations, order)
        candidates, legs = durations.shape
        # Legs designed alike in several candidates (from rest, every leg but the first and
        # the last, whatever the end shapes) are worked on once: each distinct leg is a row.
        flat_points, flat_durations = points.reshape(candidates * legs, -1), durations.ravel()
        rows = inverse = np.arange(candidates * legs)
        if start.at_rest:
            rows, inverse = _distinct(np.column_stack([flat_points, flat_durations]))
        lam, allowed, speed = (value[inverse].reshape(candidates, legs, -1) if value.ndim > 1
                               else value for value in self._allowed_pace(
                                   flat_points[rows].reshape((len(rows), 1) + points.shape[2:]),
                                   flat_durations[rows][:, None]))
        return points, lam, allowed, speed

    def _timed(self, start: FloorState, durations: np.ndarray, lam: np.ndarray,
               allowed: np.ndarray, speed: np.ndarray, level: Optional[np.ndarray]):
        """Return the time laws of :meth:`_designed` for the pace the points allow."""
        if start.at_rest:
            unscaled, scale = _TimeLaw.design(durations, lam, allowed)
        else:
            unscaled, scale = _TimeLaw.design(
                durations, lam, allowed, level=level, speed=speed,
                braking=_PACE_CHANGE * self.config.limit_fraction
                * self.limits.max_linear_acceleration)
        return unscaled, scale, unscaled.scaled(scale)

    def _leg_demands(self, points: np.ndarray, durations: np.ndarray,
                     law: '_TimeLaw', samples: Optional[int]):
        """
        Return what :meth:`_demands` finds along each of ``n`` legs alone.

        ``points`` is ``(n, 1, b + 1, 2)``, ``durations`` ``(n, 1)``: the largest fraction of
        the rate limits and of the acceleration limits, whether the leg is in view, its
        direction and time at its first and last instant, ``(n, 2, 3)``, its speed at its
        instants and the turn between them.
        """
        order = self.config.leg_order
        limits = self.limits
        per_piece = max((samples or self.config.check_samples) // _PACE_PIECES, 2)
        times, tau_rates, leg = law.samples(per_piece)
        lam = np.clip(leg, 0.0, 1.0)
        # At instants the law sets, not on a fixed grid: the power basis (products, as a
        # float power costs several times more).
        powers = np.cumprod(np.concatenate([np.ones(lam.shape + (1,)), np.broadcast_to(
            lam[..., None], lam.shape + (order,))], axis=-1), axis=-1)
        coefficients = self._to_power @ points
        geometric = []
        for k in range(4):
            derivative = coefficients[..., k:, :] * self._falling[k][:, None]
            geometric.append(powers[..., :order + 1 - k] @ derivative
                             / durations[..., None, None] ** k)
        rate, change, jerk = (value[..., None] for value in tau_rates)
        position, first = geometric[0], geometric[1] * rate
        second = geometric[2] * rate ** 2 + geometric[1] * change
        third = (geometric[3] * rate ** 3 + 3.0 * geometric[2] * rate * change
                 + geometric[1] * jerk)
        speed_squared = np.sum(first ** 2, axis=-1)
        speed = np.sqrt(speed_squared)
        cross = first[..., 0] * second[..., 1] - first[..., 1] * second[..., 0]
        dot = np.sum(first * second, axis=-1)
        with np.errstate(all='ignore'):
            turn_rate = cross / speed_squared
            turn_acceleration = ((first[..., 0] * third[..., 1] - first[..., 1] * third[..., 0])
                                 / speed_squared - 2.0 * cross * dot / speed_squared ** 2)
            tangential = dot / speed
        # Between two samples the heading turns by at most what the turn rate allows: a cusp
        # (the curve stopping and reversing) passes between samples unseen by omega itself.
        direction, times = first[:, 0], times[:, 0]
        later, earlier = direction[:, 1:], direction[:, :-1]
        turn = np.abs(np.arctan2(earlier[..., 0] * later[..., 1] - earlier[..., 1] * later[..., 0],
                                 np.sum(earlier * later, axis=-1)))
        turned = turn / np.diff(times, axis=1)
        rates = np.maximum(np.maximum(
            speed / limits.max_linear_velocity,
            np.abs(turn_rate) / limits.max_angular_velocity).max(axis=(1, 2)),
            turned.max(axis=1) / limits.max_angular_velocity)
        accelerations = np.maximum(
            np.abs(tangential) / limits.max_linear_acceleration,
            np.abs(turn_acceleration) / limits.max_angular_acceleration).max(axis=(1, 2))
        ends = np.concatenate([direction[:, [0, -1]], times[:, [0, -1], None]], axis=-1)
        return (rates, accelerations, self.in_view(position).all(axis=(1, 2)), ends,
                speed[:, 0], turn)

    def _allowed_pace(self, points: np.ndarray,
                      durations: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the grid, the pace ``tau'`` each point allows alone, and ``|p'|`` there.

        Its speed and turn rate, and (roughly, the pace's own change left out) its
        acceleration bound it, in geometric time; both ``(n, legs, grid)``.
        """
        limits = self.limits
        lam, operators = self._grid(_PACE_GRID * self.config.check_samples)
        # One product for all candidates and legs: (grid, b + 1) @ (b + 1, n legs 2).
        flat = np.moveaxis(points, -2, 0).reshape(points.shape[-2], -1)
        first, second = (np.moveaxis((operators[k] @ flat).reshape(
            (len(lam),) + points.shape[:-2] + (2,)), 0, -2) / durations[..., None, None] ** k
            for k in (1, 2))
        speed = np.linalg.norm(first, axis=-1)
        with np.errstate(all='ignore'):
            return lam, 1.0 / np.maximum(np.maximum(
                speed / limits.max_linear_velocity,
                np.abs(first[..., 0] * second[..., 1] - first[..., 1] * second[..., 0])
                / speed ** 2 / limits.max_angular_velocity),
                np.sqrt(np.linalg.norm(second, axis=-1) / limits.max_linear_acceleration)), speed

    def _motion_at_points(self, start: FloorState, targets: tuple[PoseTarget, ...],
                          positions: np.ndarray, chords: np.ndarray, durations: np.ndarray,
                          shapes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """
        Velocity and acceleration (``(n, points, 2)``) at the start, waypoints and goal.

        The start's come from ``start`` (at rest: an acceleration along its heading of the
        rest shape), the goal is at rest (arriving along its heading), and each waypoint has
        the plan's mean speed along its direction and the velocity change across it.
        """
        order = self.config.leg_order
        count = len(positions)
        candidates = len(durations)
        mean_speed = chords.sum() / durations.sum(axis=1)
        velocities = np.zeros((candidates, count, 2))
        accelerations = np.zeros((candidates, count, 2))
        velocities[:, 0] = start.velocity
        start_gain, end_gain = np.reshape(shapes, (len(shapes), -1))[:, [0, -1]].T * (
            order * (order - 1))
        if start.at_rest:
            ahead = np.array([math.cos(start.heading), math.sin(start.heading)])
            accelerations[:, 0] = (start_gain * chords[0] / durations[:, 0] ** 2)[:, None] * ahead
        else:
            accelerations[:, 0] = start.acceleration
        # Each waypoint's direction: its heading, else the bisector across it.
        bisectors = _unit(_unit(positions[2:] - positions[1:-1])
                          + _unit(positions[1:-1] - positions[:-2]))
        directions = np.array([bisector if target.heading is None else
                               (math.cos(target.heading), math.sin(target.heading))
                               for target, bisector in zip(targets[:-1], bisectors)])
        velocities[:, 1:-1] = mean_speed[:, None, None] * directions.reshape(-1, 2)
        goal = targets[-1]
        arrival = (np.array([math.cos(goal.heading), math.sin(goal.heading)])
                   if goal.heading is not None else _unit(positions[-1] - positions[-2]))
        accelerations[:, -1] = -(end_gain * chords[-1] / durations[:, -1] ** 2)[:, None] * arrival
        accelerations[:, 1:-1] = (velocities[:, 2:] - velocities[:, :-2]) / (
            durations[:, :-1] + durations[:, 1:])[..., None]
        return velocities, accelerations


#: Knots of the time law in each leg's lambda: close at the ends, where a rest end
#: accelerates (the pace there is set by the acceleration, further in by the speed).
_KNOTS = np.array([0.0, 0.03, 0.08, 0.15, 0.25, 0.4, 0.6, 0.75, 0.85, 0.92, 0.97, 1.0])
_PACE_PIECES = len(_KNOTS) - 1


@dataclass(frozen=True)
class _TimeLaw:
    """
    The time laws ``tau(t)`` of ``n`` candidates: the pace along each leg's geometry.

    Each leg is cut into :data:`_PACE_PIECES` equal pieces of its ``lambda`` at ``knots``.
    At every knot the pace is ``tau' = pace`` and ``tau'' = 0``; between two knots it
    changes along ``3 u^2 - 2 u^3`` (``tau`` is quartic in ``t``), so ``tau`` is C2, and so
    is the plan wherever its geometry is. A rest end needs no ramp: the geometry itself
    starts (and ends) at rest, ``p' = 0``.
    """

    knots: np.ndarray
    pace: np.ndarray
    spans: np.ndarray
    durations: np.ndarray

    @classmethod
    def design(cls, durations: np.ndarray, lam: np.ndarray, allowed: np.ndarray,
               level: Optional[np.ndarray] = None, speed: Optional[np.ndarray] = None,
               braking: float = 0.0) -> tuple['_TimeLaw', np.ndarray]:
        """
        Return time laws for geometries of leg ``durations`` (s, ``(n, legs)``), and scales.

        ``allowed`` (``(n, legs, samples)`` at ``lam``) is the pace each point allows alone
        (:meth:`GoalPlanner._allowed_pace`); each knot takes the least around it. From rest
        (no ``level``) :meth:`scaled` by the scale returned the fastest is 1 (the stretch
        sets the scale). Unscaled, a leg's law depends on that leg and its neighbours alone,
        so legs alike in several candidates are alike here too.

        From a moving start the knots' paces are those times ``level`` (``(n,)``), the
        scales 1, and the pace at the start is pinned to 1 (``tau'' = 0`` at every knot):
        the plan leaves with the geometry's velocity and acceleration, the running
        reference's. Blending from there to another pace adds ``p' tau''`` to the
        acceleration, at most ``0.75 |p'| |Delta tau'^2| / (Delta lambda Lambda)`` on a
        piece, so ``tau'^2`` changes by at most what keeps that within ``braking`` (m/s^2)
        at the piece's largest ``|p'|`` (``speed``): knots before a slower one are slowed
        (backwards), and those after the start, where it is faster than that allows, kept
        faster (forwards), as a time-optimal pace along a path is.
        """
        candidates, legs = durations.shape
        knots = np.broadcast_to(_KNOTS, (candidates, legs, len(_KNOTS)))
        # Each knot takes the least from half-way to the one before to half-way to the
        # next (between them the pace is a blend of the two): these spans cut the leg.
        starts = np.searchsorted(lam, np.concatenate([[0.0], 0.5 * (_KNOTS[1:] + _KNOTS[:-1])]))
        pace = np.minimum.reduceat(np.where(np.isfinite(allowed), allowed, np.inf),
                                   np.minimum(starts, len(lam) - 1), axis=-1)
        joint = np.minimum(pace[:, :-1, -1], pace[:, 1:, 0])
        pace[:, :-1, -1], pace[:, 1:, 0] = joint, joint
        # A steady pace next to rest: there the acceleration |p''| tau'^2 sets it, and
        # the piece stays the leg's own curve (order b, as well evaluated as the leg).
        rest_ends = ((0, [0, 1]), (-1, [-1, -2])) if level is None else ((-1, [-1, -2]),)
        for leg, near in rest_ends:
            pace[:, leg, near] = pace[:, leg, near].min(axis=-1, keepdims=True)
        fastest = np.max(np.where(np.isfinite(pace), pace, 0.0), axis=(1, 2))
        usable = fastest > 0.0
        # A knot nothing bounds is driven at the fastest pace.
        pace = np.where(np.isfinite(pace) & usable[:, None, None], pace,
                        np.where(usable, fastest, 1.0)[:, None, None])
        spans = np.diff(knots, axis=-1) * durations[..., None]
        if level is None:
            scale = 1.0 / np.where(usable, fastest, 1.0)
        else:
            pieces = np.maximum.reduceat(speed, np.searchsorted(lam, _KNOTS[:-1]), axis=-1)
            with np.errstate(all='ignore'):
                pace = _pinned(pace * level[:, None, None], braking * spans / (0.75 * pieces),
                               _HAND_OVER)
            scale = np.ones(candidates)
        return cls(knots, pace, 2.0 * spans / (pace[..., :-1] + pace[..., 1:]),
                   durations), scale

    def scaled(self, scale: np.ndarray) -> '_TimeLaw':
        """Return the laws with each candidate's pace times ``scale``: its drive, that faster."""
        return _TimeLaw(self.knots, self.pace * scale[:, None, None],
                        self.spans / scale[:, None, None], self.durations)

    def rows(self, indices: np.ndarray) -> '_TimeLaw':
        """Return the laws of single legs: ``indices`` into the ``(n legs)`` flattened legs."""
        return _TimeLaw(*(value.reshape((-1, 1) + value.shape[2:])[indices]
                          for value in (self.knots, self.pace, self.spans, self.durations)))

    def driven(self) -> np.ndarray:
        """Return the time (s) each candidate takes to drive its plan."""
        return self.spans.sum(axis=(1, 2))

    def leg_times(self) -> np.ndarray:
        """Return the times (s) at which the (first) candidate starts each leg, and its end."""
        return np.concatenate([[0.0], np.cumsum(self.spans[0].sum(axis=-1))])

    def samples(self, count: int) -> tuple[np.ndarray, tuple[np.ndarray, ...], np.ndarray]:
        """
        Return ``count`` midpoints per piece: ``t``, ``(tau', tau'', tau''')``, ``lambda``.

        Each of shape ``(n, legs, pieces * count)``.
        """
        u = (np.arange(count) + 0.5) / count
        span = self.spans[..., None]
        starts = (np.cumsum(self.spans.reshape(len(self.spans), -1), axis=1).reshape(
            self.spans.shape) - self.spans)[..., None]
        before, after = self.pace[..., :-1, None], self.pace[..., 1:, None]
        change = after - before
        local = span * (before * u + change * (u ** 3 - 0.5 * u ** 4))
        values = (starts + u * span, before + change * (3.0 * u ** 2 - 2.0 * u ** 3),
                  change * (6.0 * u - 6.0 * u ** 2) / span, change * (6.0 - 12.0 * u) / span ** 2,
                  self.knots[..., :-1, None] + local / self.durations[..., None, None])
        flat = [np.reshape(value, self.spans.shape[:2] + (-1,)) for value in values]
        return flat[0], tuple(flat[1:4]), flat[4]

    def spline(self, points: np.ndarray, durations: np.ndarray) -> BezierSpline:
        """
        Return the (first) candidate driven: each piece a leg's curve composed with its law.

        A piece's ``lambda(u)`` is a polynomial of order 4 (1 at a steady pace), so leg
        order ``b`` composed with it is a BB curve of order ``4 b`` (``b``), exactly
        (:func:`~visual_tracking.core.bezier.composed_control_points`); a leg at one steady
        pace throughout (every leg from a moving start) stays one curve.
        """
        times = self.spans[0]
        before, after = self.pace[0, :, :-1], self.pace[0, :, 1:]
        step = times * (after - before) / durations[:, None]
        power = np.stack([self.knots[0, :, :-1], times * before / durations[:, None],
                          np.zeros_like(step), step, -0.5 * step], axis=-1)
        steady = step == 0.0
        # Only the pieces that need it are composed: quartic laws where the pace changes.
        composed = {}
        curves = np.broadcast_to(points[:, None], times.shape + points.shape[1:])
        for pieces, order in ((~steady, 5), (steady, 2)):
            if np.any(pieces):
                composed.update(zip(map(tuple, np.argwhere(pieces)), composed_control_points(
                    curves[pieces], power_to_bernstein(power[pieces][:, :order]))))
        pieces = []
        for leg, curve in enumerate(points):
            if np.all(steady[leg]):  # one steady pace: the leg's own curve, retimed
                pieces.append(BezierCurve(curve, float(times[leg].sum())))
                continue
            pieces += [BezierCurve(composed[(leg, index)], float(time))
                       for index, time in enumerate(times[leg])]
        return BezierSpline(pieces)


def _next_level(level: np.ndarray, stretch: np.ndarray, before: np.ndarray,
                previous: np.ndarray) -> np.ndarray:
    """
    Return the levels of pace that bring the demands to the limits, from the stretches.

    The demands scale as the level (its square for accelerations, the stretch taking their
    root) except next to the pinned start, where they fall less: after a first step the
    power is taken from the last two levels (``before`` and its stretch ``previous``), a
    secant in logarithms. A hair slower than the limit, so that the fraction holds after
    rounding.
    """
    power = _response(level, stretch, before, previous)
    power = np.clip(np.where(np.isfinite(power), power, 1.0), _LEAST_POWER, 1.0)
    return level / (stretch ** (1.0 / power) * (1.0 + 1e-9))


def _response(level: np.ndarray, stretch: np.ndarray, before: np.ndarray,
              previous: np.ndarray) -> np.ndarray:
    """Return the power of the level the stretch changed with since ``before`` (nan: none)."""
    with np.errstate(all='ignore'):
        return np.log(stretch / previous) / np.log(level / before)


def _pinned(pace: np.ndarray, budget: np.ndarray, gentle: float) -> np.ndarray:
    """
    Return knot paces ``(n, legs, knots)`` from ``pace``, the first 1, ``tau'^2`` kept within.

    ``budget`` (``(n, legs, pieces)``) is how much ``tau'^2`` may change across each piece.
    Along one leg after the other (a leg's last knot is the next one's first), by
    cumulative extremes rather than knot by knot.
    """
    candidates, legs, count = pace.shape
    along = np.concatenate([pace[:, 0, :1], pace[:, :, 1:].reshape(candidates, -1)], axis=1)
    squared = along ** 2
    squared[:, 0] = 1.0
    reach = np.concatenate([np.zeros((candidates, 1)),
                            np.cumsum(budget.reshape(candidates, -1), axis=1)], axis=1)
    # Backwards: no knot faster than it can slow down from to the slowest after it. (None
    # slower than the slowest after it either: what rounding in the sums may say when
    # the paces are far below the budgets.)
    squared = np.minimum(squared, np.maximum(np.minimum.accumulate(
        (squared + reach)[:, ::-1], axis=1)[:, ::-1] - reach,
        np.minimum.accumulate(squared[:, ::-1], axis=1)[:, ::-1]))
    squared[:, 0] = 1.0
    # Forwards: the pinned start slows down or speeds up no faster than ``gentle`` times
    # that allows, and nothing speeds up faster than allowed (nor, as above, slows below
    # the slowest before it).
    squared = np.clip(squared, 1.0 - gentle * reach, 1.0 + gentle * reach)
    squared = np.minimum(squared, np.maximum(
        reach + np.minimum.accumulate(squared - reach, axis=1),
        np.minimum.accumulate(squared, axis=1)))
    indices = np.arange(legs)[:, None] * (count - 1) + np.arange(count)
    return np.sqrt(squared)[:, indices]


def _turned_crawling(speed: np.ndarray, turn: np.ndarray, slowing: np.ndarray) -> np.ndarray:
    """
    Return how far (rad) each candidate turns between instants slower than :data:`_CRAWL`.

    ``speed`` (m/s) at the instants of each leg ``(n, legs, instants)`` and ``turn``
    between them as :meth:`GoalPlanner._demands` gives them, of a drive ``slowing``
    (``(n,)``) times slower.
    """
    with np.errstate(invalid='ignore'):
        crawling = speed / slowing[:, None, None] < _CRAWL
    return np.sum(np.where(crawling[..., 1:] | crawling[..., :-1], turn, 0.0), axis=(1, 2))


def _distinct(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the index of each distinct row of ``rows`` (2-D), and each row's among them."""
    # Rows told apart by one number each (sorting rows whole costs several times more), and
    # then compared whole, in case two rows met on the same number.
    _, first, inverse = np.unique(rows @ _weights(rows.shape[1]), return_index=True,
                                  return_inverse=True)
    if not np.array_equal(rows[first][inverse], rows, equal_nan=True):
        _, first, inverse = np.unique(rows, axis=0, return_index=True, return_inverse=True)
    return first, inverse.ravel()


@lru_cache(maxsize=None)
def _weights(count: int) -> np.ndarray:
    return np.random.default_rng(0).uniform(1.0, 2.0, count)


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector, axis=-1, keepdims=True)


def _angle_between(first: np.ndarray, second: np.ndarray) -> float:
    return abs(math.atan2(first[0] * second[1] - first[1] * second[0], first @ second))
