"""
Keeping clear of the other robots' references (core/keep_clear.py), judged independently.

The other robot's reference is a plan of the same planner seen in the image (as its
trajectory_node publishes it); the separation is measured here on a fine grid of clock
times between both floor paths (the other's back-projected from the image).
"""

import numpy as np
import pytest

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.goal_planner import (floor_state, FloorState, GoalPlanner,
                                               GoalRefused, PlannerConfig, PoseTarget)
from visual_tracking.core.keep_clear import _with_detour, plan_clear_of, Track
from visual_tracking.core.limits import CommandLimits

HOMOGRAPHY = np.array([[249.5670992, 94.11764706, 320.0], [0.0, -105.8823529, 416.4705882],
                       [0.0, 0.2941176471, 1.0]])
MIN_SEPARATION = 0.2
A, B = (-0.4, 0.8), (0.4, 0.8)


@pytest.fixture
def camera():
    """Return the simulated rig's camera."""
    return GroundPlaneCamera(HOMOGRAPHY)


@pytest.fixture
def planner(camera):
    """Return a planner with the default settings."""
    return GoalPlanner(camera, (640, 480), CommandLimits())


def separation(camera, own_plan, own_switch, track, until):
    """Smallest distance (m) between the new plan's robot and the track's, every 10 ms."""
    times = np.arange(own_switch, until, 0.01)
    own = own_plan.floor_spline.derivative(np.clip(times - own_switch, 0.0, own_plan.duration))
    # A stopped reference (no start) is its robot resting at its end.
    local = np.full(times.shape, track.reference.duration) if track.start is None else (
        np.clip(times - track.start, 0.0, track.reference.duration))
    other = camera.back_project(track.reference.evaluate(local)[0])
    return float(np.hypot(*(own - other).T).min())


def test_a_crossing_swap_gives_way_to_the_plan_that_came_first(planner, camera):
    first = planner.plan(FloorState(A, heading=0.0), [PoseTarget(B, 0.0)])
    track = Track(first.reference, 10.0)
    start = FloorState(B, heading=np.pi)
    naive = planner.plan(start, [PoseTarget(A, np.pi)])
    assert separation(camera, naive, 10.0, track, 10.0 + naive.duration) < MIN_SEPARATION
    cleared = plan_clear_of(planner, start, [PoseTarget(A, np.pi)], 10.0, [track],
                            MIN_SEPARATION, max_wait=3.0, can_wait=True)
    end = cleared.switch + cleared.plan.duration
    assert separation(camera, cleared.plan, cleared.switch, track, end) >= MIN_SEPARATION
    assert cleared.how != 'clear'
    print(f'swap: {cleared.how}, closest {cleared.approach.distance:.3f} m')


def test_a_moving_robot_cannot_wait_so_it_slows_or_detours(planner, camera):
    first = planner.plan(FloorState(A, heading=0.0), [PoseTarget(B, 0.0)])
    track = Track(first.reference, 10.0)
    start = FloorState(B, heading=np.pi)
    cleared = plan_clear_of(planner, start, [PoseTarget(A, np.pi)], 10.0, [track],
                            MIN_SEPARATION, max_wait=3.0, can_wait=False)
    assert cleared.switch == 10.0
    assert cleared.how.startswith(('slowed', 'detour'))
    end = cleared.switch + cleared.plan.duration
    assert separation(camera, cleared.plan, cleared.switch, track, end) >= MIN_SEPARATION


@pytest.mark.parametrize('can_wait', [True, False])
def test_a_goal_taken_by_a_resting_robot_is_refused_with_the_reason(planner, camera, can_wait):
    # The other's reference has ended at B: its robot rests there. (A start at rest that
    # may not wait has no stop ahead to give way from either: refused, not a crash.)
    resting = planner.plan(FloorState(A, heading=0.0), [PoseTarget(B, 0.0)])
    with pytest.raises(GoalRefused, match='cannot keep min_separation 0.20 m'):
        plan_clear_of(planner, FloorState((0.0, 0.4), heading=0.0), [PoseTarget(B)], 100.0,
                      [Track(resting.reference, None)], MIN_SEPARATION, 3.0, can_wait)


def test_far_apart_plans_are_left_as_they_are(planner):
    other = planner.plan(FloorState((-0.5, 1.3), heading=0.0), [PoseTarget((-0.2, 1.3))])
    cleared = plan_clear_of(planner, FloorState(A, heading=0.0), [PoseTarget(B)], 0.0,
                            [Track(other.reference, 0.0)], MIN_SEPARATION, 3.0, True)
    assert cleared.how == 'clear' and cleared.switch == 0.0


def test_a_robot_crossing_later_waits_for_the_first_to_pass(planner, camera):
    # r1 drives along y = 0.8 from A to B; r2 crosses its path from below to above.
    first = planner.plan(FloorState(A, heading=0.0), [PoseTarget(B, 0.0)])
    track = Track(first.reference, 10.0)
    start = FloorState((0.0, 0.45), heading=np.pi / 2)
    goal = [PoseTarget((0.0, 1.2), np.pi / 2)]
    cleared = plan_clear_of(planner, start, goal, 10.0, [track], MIN_SEPARATION, 3.0, True)
    assert cleared.how.startswith('delayed')
    assert cleared.switch > 10.0
    end = cleared.switch + cleared.plan.duration
    # Waiting at its start counts too: the separation is measured from the request on.
    times = np.arange(10.0, end, 0.01)
    own = cleared.plan.floor_spline.derivative(np.clip(times - cleared.switch, 0.0,
                                                       cleared.plan.duration))
    other = camera.back_project(track.reference.evaluate(
        np.clip(times - 10.0, 0.0, track.reference.duration))[0])
    assert np.hypot(*(own - other).T).min() >= MIN_SEPARATION


def test_a_plan_keeps_clear_while_it_rests_at_its_goal(planner, camera):
    # The other robot drives from A to B from 10 s on; the new plan, from 7 s, ends 5 cm
    # beside the middle of that path long before the other gets there. Checked over its
    # own span only, it was clear: the other robot would then drive into the resting one.
    first = planner.plan(FloorState(A, heading=0.0), [PoseTarget(B, 0.0)])
    track = Track(first.reference, 10.0)
    start, goal = FloorState((0.0, 0.5), heading=np.pi / 2), PoseTarget((0.0, 0.75))
    naive = planner.plan(start, [goal])
    assert 7.0 + naive.duration < 10.0
    assert separation(camera, naive, 7.0, track, 10.0 + first.duration) < MIN_SEPARATION
    cleared = plan_clear_of(planner, start, [goal], 7.0, [track], MIN_SEPARATION,
                            max_wait=3.0, can_wait=True)
    print(f'{cleared.how}, closest {cleared.approach.distance:.3f} m')
    assert separation(camera, cleared.plan, cleared.switch, track,
                      10.0 + first.duration) >= MIN_SEPARATION


def test_a_detour_round_a_resting_robot_keeps_clear_of_where_a_third_stops(planner, camera):
    # vt-demo --goals (seed 0), r2's second goal: r3 rests across its way out, r1 drives to
    # a stop beside its way on. A detour round r3 away from it or 45 degrees either side
    # passed within 0.18 m of r1's stop, and the goal was refused.
    resting = Track(planner.plan(FloorState((-0.585, 0.5), heading=np.pi / 2),
                                 [PoseTarget((-0.585, 0.781))]).reference, None)
    driving = Track(planner.plan(FloorState((0.164, 0.547), heading=3.138),
                                 [PoseTarget((-0.164, 1.053), -1.511)]).reference, 11.733)
    start, goal = FloorState((-0.561, 0.268), heading=1.677), PoseTarget((0.551, 1.332), -2.185)
    cleared = plan_clear_of(planner, start, [goal], 11.833, [resting, driving],
                            MIN_SEPARATION, max_wait=3.0, can_wait=True)
    print(f'{cleared.how}, closest {cleared.approach.distance:.3f} m')
    assert cleared.how.startswith('detour')
    until = max(11.733 + driving.reference.duration, cleared.switch + cleared.plan.duration)
    for track in (resting, driving):
        assert separation(camera, cleared.plan, cleared.switch, track, until) >= MIN_SEPARATION


def test_a_detour_is_planned_afresh_round_a_loop_the_planner_added(camera):
    # vt-demo --goals seed 0: r2, moving away from its goal at 0.2 m/s, is planned a forward
    # loop (the planner adds its waypoint) and must give way on the loop's second leg.
    # With the detour put after the loop's waypoint, the plan crawled for 56 s; planned
    # afresh round the detour it takes as long as the plan without one.
    planner = GoalPlanner(camera, (640, 480), CommandLimits(0.5, 4.0, 3.0, 40.0),
                          PlannerConfig(limit_fraction=0.5))
    start = FloorState((0.3649, 1.1945), (-0.1572, -0.1214), (-0.0070, -0.0011), -2.484)
    goal = PoseTarget((0.4772, 1.3067), 2.3149)
    plan = planner.plan(start, [goal])
    assert len(plan.targets) == 2  # the loop's waypoint, then the goal
    detour = np.array([0.194, 1.021])
    waypoints = _with_detour(plan, [goal], plan.leg_times[1] + 1.0, detour)
    assert waypoints == [PoseTarget((0.194, 1.021)), goal]
    assert planner.plan(start, waypoints).duration <= 1.1 * plan.duration


def test_a_moving_robot_with_no_way_round_stops_ahead_and_gives_way(planner, camera):
    # r1 crosses along y = 0.8 from 10 s on; r2 drives north towards its path at 0.25 m/s
    # (its running reference, t = 0 at 8.75 s). Neither slowed nor round the detours a
    # moving start tries does it keep clear (vt-demo --goals: such goals sent while moving
    # were refused): it brakes to rest straight ahead, and waits there, as a robot at rest
    # would, for r1 to pass.
    first = planner.plan(FloorState(A, heading=0.0), [PoseTarget(B, 0.0)])
    track = Track(first.reference, 10.0)
    running = planner.plan(FloorState((0.0, 0.25), heading=np.pi / 2),
                           [PoseTarget((0.0, 1.0), np.pi / 2)])
    start = floor_state(camera, running.reference, 1.25, np.pi / 2)
    cleared = plan_clear_of(planner, start, [PoseTarget((0.0, 1.2), np.pi / 2)], 10.0,
                            [track], MIN_SEPARATION, max_wait=3.0, can_wait=False)
    print(f'{cleared.how}; the stop {cleared.brake.duration:.2f} s, the plan from '
          f'{cleared.switch:.2f} s')
    assert cleared.how.startswith('stopped ahead to keep clear, then delayed')
    brake, plan = cleared.brake, cleared.plan
    stop = brake.floor_spline.derivative(np.array([brake.duration]))[0]
    np.testing.assert_allclose(stop[0], 0.0, atol=1e-6)  # straight ahead
    assert stop[1] > start.position[1]
    assert cleared.switch > 10.0 + brake.duration  # it waits at the stop
    # The robot: braking from 10 s, at rest at the stop, then the plan from rest there.
    times = np.arange(10.0, cleared.switch + plan.duration + first.duration, 0.01)
    own = np.where((times < cleared.switch)[:, None],
                   brake.floor_spline.derivative(np.clip(times - 10.0, 0.0, brake.duration)),
                   plan.floor_spline.derivative(np.clip(times - cleared.switch, 0.0,
                                                        plan.duration)))
    other = camera.back_project(track.reference.evaluate(
        np.clip(times - 10.0, 0.0, track.reference.duration))[0])
    assert np.hypot(*(own - other).T).min() >= MIN_SEPARATION
    # As trajectory_node publishes it: the running reference handed over at 10 s (C2
    # there), at rest at the stop, and from rest into the plan.
    spliced = cleared.spliced(running.reference, 8.75, 10.0)
    np.testing.assert_allclose(plan.floor_spline.derivative(np.array([0.0]))[0], stop,
                               atol=1e-9)
    # (A plan from rest starts with its acceleration, as every plan from rest does: C1 there.)
    for joint, orders in ((1.25, 3), (cleared.switch - 8.75, 2)):
        for value in spliced.evaluate(np.array([joint - 1e-7, joint]))[:orders]:
            np.testing.assert_allclose(value[0], value[1], atol=1e-4)
    resting = spliced.evaluate(np.linspace(1.25 + brake.duration, cleared.switch - 8.75, 5))
    np.testing.assert_allclose(resting[1], 0.0, atol=1e-9)
    np.testing.assert_allclose(camera.back_project(resting[0]), np.tile(stop, (5, 1)),
                               atol=1e-9)


def test_a_goal_just_ahead_of_a_moving_robot_is_reached_by_stopping_first(planner, camera):
    # vt-demo --goals seed 3: r1, driving east at 0.18 m/s, sent to 1 cm ahead of where it
    # was, facing south-east: no plan from the moving start keeps the limits (refused).
    start = FloorState((-0.3878, 0.8517), (0.1823, -0.0465), (0.1053, 0.0215))
    goal = PoseTarget((-0.3783, 0.8519), -0.7278)
    with pytest.raises(GoalRefused, match='no plan keeps within the limits'):
        planner.plan(start, [goal])
    cleared = plan_clear_of(planner, start, [goal], 10.0, [], MIN_SEPARATION, max_wait=3.0,
                            can_wait=False)
    assert cleared.how == 'stopped ahead (no plan from the moving start), then clear'
    stop = cleared.brake.floor_spline.derivative(np.array([cleared.brake.duration]))[0]
    np.testing.assert_allclose(cleared.plan.floor_spline.derivative(np.array([0.0]))[0],
                               stop, atol=1e-9)
    end = cleared.plan.floor_spline.derivative(np.array([cleared.plan.duration]))[0]
    np.testing.assert_allclose(end, goal.position, atol=1e-9)
