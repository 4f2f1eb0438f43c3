"""
Keeping a team clear of itself: a new plan checked against the other robots' references.

Each other robot publishes its reference (image px, with the clock time of its ``t = 0``);
on the floor (through ``H^-1``) it says where that robot will be at every instant. A new
plan is checked over its whole span and, resting at its goal, until the last of them ends,
every ``step`` s, against all of them: the robot centres must stay ``min_separation`` m
apart. A reference that has finished, or is stopped
(no start), counts as its end point, where its robot rests.

The plan that came first has right of way: the others' references are fixed, and the new
plan gives way, in this order:

1. **delayed** -- started later, in steps of ``step_wait`` s up to ``max_wait`` s (only from
   rest: a moving robot cannot wait);
2. **slowed** -- planned with a smaller ``limit_fraction`` (each of :data:`SLOWER`);
3. **one detour waypoint** -- round the other robot at the closest approach, at
   ``DETOUR_FACTORS`` times ``min_separation`` from it, in ``DETOUR_ANGLES`` from straight
   away from it (the first that keeps clear; a moving robot only the first
   :data:`MOVING_DETOURS`);
4. **stopped** -- a moving robot brakes to rest straight ahead
   (:func:`~visual_tracking.core.goal_planner.braking_target`) and gives way from there as
   a robot at rest does: delayed, slowed, or round any of the detours (3 of the 5 goals
   sent while moving that ``vt-demo --goals`` seeds 0, 6 and 7 refused without it).

A moving robot stops so too where no plan from its moving start keeps the limits and the
view (a goal a centimetre ahead of it, in ``vt-demo --goals`` seed 3).

If none keeps clear, the goal is refused with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional, Sequence

import numpy as np

from visual_tracking.core.bezier import Reference
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.goal_planner import (braking_target, FloorState, GoalPlan,
                                               GoalPlanner, GoalRefused, PoseTarget,
                                               SplicedReference)

#: Fractions of the planner's limit_fraction tried when slowing down.
SLOWER = (0.7, 0.5, 0.35)
#: A detour waypoint is this many min_separation from the other robot (nearest tried first).
DETOUR_FACTORS = (1.5, 2.0, 2.5)
#: Directions (rad) of a detour waypoint from the other robot, from straight away from it.
DETOUR_ANGLES = np.array([0.0, 1.0, -1.0, 2.0, -2.0, 3.0, -3.0, 4.0]) * 0.25 * math.pi
#: A moving robot tries only the first few detours (1.5 min_separation, away and 45 degrees
#: either side): its plans cost several times as much (a moving start's search), and all 24
#: made a refusal 1.0 s late under a load of 3.5 (0.1-0.3 s with these), when its plan was
#: to take over replan_lead (0.2 s) after the request.
MOVING_DETOURS = 3


@dataclass(frozen=True)
class Track:
    """Another robot's reference (image px) and the clock time of its ``t = 0`` (None: stopped)."""

    reference: Reference
    start: Optional[float]

    def floor_positions(self, camera: GroundPlaneCamera, times: np.ndarray) -> np.ndarray:
        """Where its robot is at clock ``times`` (s) on the floor (m), ``(n, 2)``."""
        times = np.asarray(times, dtype=float)
        if self.start is None:
            local = np.full(times.shape, float(self.reference.duration))
        else:
            # Before its start it waits at its first point, after its end it rests at its last.
            local = np.clip(times - self.start, 0.0, float(self.reference.duration))
        return camera.back_project(self.reference.evaluate(local)[0])


@dataclass(frozen=True)
class Approach:
    """The closest approach of a plan to the others: distance (m), clock time, where."""

    distance: float
    time: float
    own: np.ndarray
    other: np.ndarray


@dataclass(frozen=True)
class ClearPlan:
    """A plan that keeps clear, the clock time it starts, and how it was made to."""

    plan: GoalPlan
    switch: float
    how: str
    approach: Optional[Approach]
    brake: Optional[GoalPlan] = None
    """A moving start's stop, driven from the requested switch; ``plan`` follows from rest."""

    def spliced(self, running: Reference, start: float, switch: float) -> SplicedReference:
        """
        Return ``running`` (image, ``t = 0`` at clock ``start``) handed over at clock ``switch``.

        To the plan; or to the stop and, from its end, at rest there until the plan starts
        (the plans' images stand still after their ends).
        """
        if self.brake is None:
            return SplicedReference(running, self.plan.reference, switch - start)
        return SplicedReference(SplicedReference(running, self.brake.reference, switch - start),
                                self.plan.reference, self.switch - start)


def closest_approach(camera: GroundPlaneCamera, plan: GoalPlan, switch: float,
                     tracks: Sequence[Track], since: Optional[float] = None,
                     step: float = 0.05, rests: bool = True) -> Optional[Approach]:
    """
    Return the closest the plan, started at clock ``switch``, comes to any track (or None).

    From clock ``since`` (default ``switch``): a robot waiting for a delayed start rests at
    its start meanwhile, and must be clear there too. Until the last track ends: the robot
    rests at the goal after its plan, where another robot may still pass (in ``vt-demo
    --goals`` a 2.3 s plan ended 0.08 m from where another drove 3 s later); not ``rests``
    (a stop that another plan leaves from): until the plan's end.
    """
    if not tracks:
        return None
    begin = 0.0 if since is None else min(since - switch, 0.0)
    until = max([plan.duration] + [track.start + float(track.reference.duration) - switch
                                   for track in tracks if track.start is not None and rests])
    local = np.append(np.arange(begin, until, step), until)
    own = plan.floor_spline.derivative(np.clip(local, 0.0, plan.duration))
    best: Optional[Approach] = None
    for track in tracks:
        try:
            other = track.floor_positions(camera, switch + local)
        except HomographyError:
            continue  # a reference out of the floor's view is no robot on it
        gaps = np.hypot(*(own - other).T)
        index = int(np.argmin(gaps))
        if best is None or gaps[index] < best.distance:
            best = Approach(float(gaps[index]), float(switch + local[index]), own[index],
                            other[index])
    return best


def plan_clear_of(planner: GoalPlanner, start: FloorState, targets: Sequence[PoseTarget],
                  switch: float, tracks: Sequence[Track], min_separation: float,
                  max_wait: float, can_wait: bool, step_wait: float = 0.25) -> ClearPlan:
    """
    Plan to ``targets`` from ``start`` at clock ``switch`` keeping ``min_separation`` (m).

    Raises :class:`GoalRefused` (the planner's reasons, or that nothing keeps clear).
    """
    camera = planner.camera
    try:
        plan = planner.plan(start, targets)
    except GoalRefused:
        # A goal too near ahead of a moving robot, or behind it with no room to loop.
        stopped = None if can_wait else _stopped(
            planner, start, targets, switch, tracks, min_separation, max_wait, step_wait,
            ' (no plan from the moving start)')
        if stopped is None:
            raise
        return stopped

    def clear(candidate: GoalPlan, at: float) -> tuple[bool, Optional[Approach]]:
        approach = closest_approach(camera, candidate, at, tracks, since=switch)
        return approach is None or approach.distance >= min_separation, approach

    ok, approach = clear(plan, switch)
    if ok:
        return ClearPlan(plan, switch, 'clear', approach)
    first = approach
    if can_wait:
        for wait in np.arange(step_wait, max_wait + 1e-9, step_wait):
            ok, found = clear(plan, switch + wait)
            if ok:
                return ClearPlan(plan, switch + float(wait), f'delayed {wait:.2f} s', found)
    config = planner.config
    for factor in SLOWER:
        fraction = factor * config.limit_fraction
        slower = GoalPlanner(camera, planner.image_size, planner.limits,
                             replace(config, limit_fraction=fraction))
        try:
            candidate = slower.plan(start, targets)
        except GoalRefused:
            continue
        ok, found = clear(candidate, switch)
        if ok:
            return ClearPlan(candidate, switch, f'slowed to limit_fraction {fraction:.2f}',
                             found)
    detours = _detours(first, min_separation)
    for detour in detours if can_wait else detours[:MOVING_DETOURS]:
        waypoints = _with_detour(plan, targets, first.time - switch, detour)
        try:
            candidate = planner.plan(start, waypoints)
        except GoalRefused:
            continue
        ok, found = clear(candidate, switch)
        if ok:
            return ClearPlan(candidate, switch,
                             f'detour via ({detour[0]:.3f}, {detour[1]:.3f}) m', found)
    if not can_wait:
        stopped = _stopped(planner, start, targets, switch, tracks, min_separation,
                           max_wait, step_wait, ' to keep clear')
        if stopped is not None:
            return stopped
    raise GoalRefused(
        f'cannot keep min_separation {min_separation:.2f} m from the other robots: '
        f'{first.distance:.3f} m at t = {first.time:.2f} s near ({first.own[0]:.2f}, '
        f'{first.own[1]:.2f}) m, neither delayed up to {max_wait:.1f} s, nor slowed, nor '
        'with a detour waypoint' + ('' if can_wait else ', nor stopped ahead to give way'))


def _stopped(planner: GoalPlanner, start: FloorState, targets: Sequence[PoseTarget],
             switch: float, tracks: Sequence[Track], min_separation: float, max_wait: float,
             step_wait: float, why: str) -> Optional[ClearPlan]:
    """
    Brake a moving ``start`` to rest ahead, then plan from there as from rest (delayed, ...).

    The stop must keep clear while it is driven; the plan from rest, and the robot waiting
    at its start, as any plan from rest. None if neither does (or ``start`` is at rest).
    ``why`` is said in ``how``.
    """
    if start.at_rest:
        return None
    try:
        brake = planner.plan(start, [braking_target(start, planner.limits,
                                                    planner.config.limit_fraction)])
    except GoalRefused:
        return None
    approach = closest_approach(planner.camera, brake, switch, tracks, rests=False)
    if approach is not None and approach.distance < min_separation:
        return None
    end = brake.floor_spline.derivative(np.array([brake.duration]))[0]
    rest = FloorState((float(end[0]), float(end[1])),
                      heading=math.atan2(start.velocity[1], start.velocity[0]))
    try:
        cleared = plan_clear_of(planner, rest, targets, switch + brake.duration, tracks,
                                min_separation, max_wait, True, step_wait)
    except GoalRefused:
        return None
    return replace(cleared, how=f'stopped ahead{why}, then {cleared.how}', brake=brake)


def _detours(approach: Approach, min_separation: float) -> list[np.ndarray]:
    """
    Detour waypoints round the other robot at the closest approach, the likeliest first.

    Nearest first (each of :data:`DETOUR_FACTORS` min_separation from it), and at each
    distance from straight away from it round to its far side. Away and 45 degrees either
    side of it at 1.5 min_separation only, a detour round a robot at rest passed within
    0.18 m of where a third was to stop (``vt-demo --goals``, seed 0: refused).
    """
    away = approach.own - approach.other
    norm = float(np.hypot(*away))
    if norm < 1e-6:
        away, norm = np.array([1.0, 0.0]), 1.0
    angles = math.atan2(away[1], away[0]) + DETOUR_ANGLES
    directions = np.column_stack([np.cos(angles), np.sin(angles)])
    return [approach.other + factor * min_separation * direction
            for factor in DETOUR_FACTORS for direction in directions]


def _with_detour(plan: GoalPlan, targets: Sequence[PoseTarget], time: float,
                 detour: np.ndarray) -> list[PoseTarget]:
    """
    Return ``targets`` with ``detour`` inserted before the first the plan reaches after ``time``.

    Into the targets as requested, not the plan's: a loop or approach waypoint the planner
    added is planned afresh round the detour. Inserted after a loop's waypoint, a moving
    start's detour crawled for 56 s where the detour alone takes 5.1 s (``vt-demo --goals``,
    seed 0).
    """
    leg = int(np.clip(np.searchsorted(plan.leg_times, time, side='right') - 1,
                      0, len(plan.targets) - 1))
    # plan.targets holds the requested ones in order, with the planner's among them.
    passed = 0
    for target in plan.targets[:leg]:
        if passed < len(targets) and target == targets[passed]:
            passed += 1
    waypoints = list(targets)
    waypoints.insert(passed, PoseTarget((float(detour[0]), float(detour[1]))))
    return waypoints
