"""
The final approach (core/final_approach.py) on the ROS-free rig, against the true robot.

A goal plan of the goal planner (as trajectory_node makes it), sent as the controller
receives it (sampled at knots, rebuilt as a quintic Hermite reference), tracked by the
supervisor on :class:`~visual_tracking.sim.simulated_rig.SimulatedRig` (the soccer rig's
camera, 20 fps, 0.2 s latency, the marker noise of sim_robot_node) on simulated time. The
judge is the rig's true pose: when the robot first stands still with its estimate within
trajectory_node's default goal tolerances and the final approach is over (the instant
trajectory_node says a goal is reached), and at the end.
"""

import math

import numpy as np
import pytest

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.final_approach import (FinalApproach, FinalApproachConfig, Phase,
                                                 reference_end, ReferenceEnd)
from visual_tracking.core.goal_planner import FloorState, GoalPlanner, PoseTarget
from visual_tracking.core.hermite import HermiteReference, knot_times
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.supervisor import State, TrackingSupervisor
from visual_tracking.sim.simulated_rig import (CameraSettings, RobotSetup, SimulatedRig,
                                               UNLIMITED_DRIVE)

#: The soccer rig's camera (config/soccer_rig_3.yaml).
CAMERA = GroundPlaneCamera(np.reshape([249.5670992, 94.11764706, 320.0, 0.0, -105.8823529,
                                       416.4705882, 0.0, 0.2941176471, 1.0], (3, 3)))
TS = 0.1
#: trajectory_node's default goal tolerances (m, rad) and the issue's targets.
XY_TOLERANCE, YAW_TOLERANCE = 0.02, 0.15
END_POSITION, END_HEADING = 0.01, 0.1
#: A two-colour marker's heading noise (rad^2), as demo/goals.py and test_goals.py use.
HEADING_VARIANCE = 0.05 ** 2
#: How long (s) an approach may take: a turn and a creep, a settle (the camera latency and
#: settle_measurements frames), and one round of corrections (at worst facing the end point
#: sideways, creeping there and turning back).
APPROACH_BUDGET = 3.5
#: Plans from rest: (start x, y, heading), (goal x, y, heading); floor m and rad.
GOALS = [((0.0, 0.5, 0.0), (0.5, 0.7, 0.6)),
         ((0.0, 0.5, 0.0), (-0.4, 1.0, 2.0)),
         ((0.2, 0.4, 3.0), (0.5, 1.2, 1.5))]


def plan(start, goal):
    """Return the goal plan as the controller receives it (knots every 0.05 s)."""
    planned = GoalPlanner(CAMERA, (640, 480), CommandLimits()).plan(
        FloorState(start[:2], heading=start[2]), [PoseTarget(goal[:2], goal[2])])
    knots = knot_times(planned.duration, 0.05)
    return HermiteReference(knots, *planned.reference.evaluate(knots))


def drive(start, goal, start_time, heading_variance=HEADING_VARIANCE, seed=0,
          approach=FinalApproachConfig(), extra=6.0, states=None):
    """
    Track the plan from ``start_time`` (clock s, ticks every 0.1 s from 0) to its end + extra.

    Returns the true pose (x, y, phi) when the goal would first be reached, that at the
    end, and the supervisor; ``states`` (a list) gets the supervisor's state at each tick.
    """
    reference = plan(start, goal)
    supervisor = TrackingSupervisor(CAMERA, ControllerConfig(), CommandLimits(), aligned=True,
                                    approach=approach)
    rig = SimulatedRig(CAMERA, [RobotSetup('robot', start)], measure=True,
                       camera_settings=CameraSettings(20.0, 0.2, 2.0, heading_variance),
                       limits=UNLIMITED_DRIVE, rng=np.random.default_rng(seed))
    supervisor.set_reference(reference, start_time)
    end = start_time + reference.duration
    reached = None
    for tick in np.arange(0.0, end + extra, TS):
        for frame in rig.advance(max(tick - rig.time, 0.0)).frames:
            measurement = frame.measurements[0]
            supervisor.add_measurement(frame.stamp, measurement.position, tick,
                                       measurement.heading)
        output = supervisor.tick(tick)
        command = (0.0, 0.0) if output is None else (output.linear_velocity,
                                                     output.angular_velocity)
        rig.command(0, *command)
        if states is not None:
            states.append((tick, supervisor.state))
        estimate = supervisor.estimate(tick)
        # As trajectory_node judges: not while the final approach pauses between its moves.
        if reached is None and tick >= end and command == (0.0, 0.0) and (
                supervisor.state is not State.FINAL_APPROACH and estimate is not None
                and estimate.floor.heading is not None
                and math.dist(estimate.floor.position, goal[:2]) <= XY_TOLERANCE
                and abs(math.remainder(estimate.floor.heading - goal[2], 2.0 * math.pi))
                <= YAW_TOLERANCE):
            reached = tuple(rig.robots[0].pose)
    return reached, tuple(rig.robots[0].pose), supervisor


def errors(pose, goal):
    """Distance (m) and heading error (rad) of a true pose from the goal."""
    return (math.dist(pose[:2], goal[:2]),
            abs(math.remainder(pose[2] - goal[2], 2.0 * math.pi)))


def test_the_end_of_a_goal_plan_is_the_goal_pose():
    start, goal = GOALS[0]
    end = reference_end(CAMERA, plan(start, goal), ControllerConfig().heading_speed, TS)
    np.testing.assert_allclose(end.position, goal[:2], atol=1e-9)
    assert end.heading == pytest.approx(goal[2], abs=1e-6)
    assert end.braking_start < end.crawl_start < plan(start, goal).duration


@pytest.mark.parametrize('start, goal', GOALS)
@pytest.mark.parametrize('start_time', [1.0, 1.05])
def test_a_goal_is_reached_within_1_cm_and_0_1_rad_of_the_true_robot(start, goal, start_time):
    # 1.05: the plan starts half a sample off the ticks, as a goal planned at any instant.
    reached, final, supervisor = drive(start, goal, start_time)
    assert reached is not None, 'the estimate never stood within the goal tolerances'
    at_reached, at_end = errors(reached, goal), errors(final, goal)
    print(f'goal {goal}: reached {1e3 * at_reached[0]:.1f} mm, {at_reached[1]:.3f} rad; at '
          f'the end {1e3 * at_end[0]:.1f} mm, {at_end[1]:.3f} rad')
    assert at_reached[0] <= END_POSITION and at_reached[1] <= END_HEADING
    assert at_end[0] <= END_POSITION and at_end[1] <= END_HEADING
    assert supervisor.state is State.FINISHED


@pytest.mark.parametrize('seed', range(4))
@pytest.mark.parametrize('start, goal', [*GOALS, ((0.0, 0.5, 0.0), (-0.2, 1.0, 2.97))])
def test_the_approach_finishes_by_itself_within_its_budget_and_on_target(start, goal, seed):
    # Far from the camera a frame is 7-11 mm noisy on the floor: corrections chasing the
    # noise of a settle's means repeated, and some approaches ran out their timeout
    # mid-turn (one ended 0.9 rad off). One round of corrections always finishes.
    states = []
    _, final, supervisor = drive(start, goal, 1.05, seed=seed, states=states)
    approaching = [tick for tick, state in states if state is State.FINAL_APPROACH]
    assert supervisor.state is State.FINISHED
    duration = approaching[-1] - approaching[0] + TS
    print(f'goal {goal}, seed {seed}: the approach took {duration:.2f} s')
    assert duration <= APPROACH_BUDGET < FinalApproachConfig().timeout
    distance, heading = errors(final, goal)
    assert distance <= END_POSITION and heading <= END_HEADING


def test_with_a_point_marker_the_turns_carry_the_heading():
    start, goal = GOALS[0]
    reached, final, _ = drive(start, goal, 1.05, heading_variance=None)
    assert reached is not None
    for pose in (reached, final):
        distance, heading = errors(pose, goal)
        assert distance <= END_POSITION and heading <= END_HEADING


def test_disabled_the_robot_stops_at_the_end_of_the_plan_as_before():
    start, goal = GOALS[0]
    _, final, supervisor = drive(start, goal, 1.0,
                                 approach=FinalApproachConfig(enabled=False), extra=1.0)
    assert supervisor.state is State.FINISHED
    # The plan's end is approached along the goal heading, but the servo loop's last turns
    # on the spot leave the robot facing elsewhere (0.5 rad off here).
    assert errors(final, goal)[1] > END_HEADING


def test_a_reference_that_ends_moving_has_no_final_approach():
    moving = HermiteReference(np.array([0.0, 1.0]), np.array([[300.0, 300.0], [340.0, 300.0]]),
                              np.array([[40.0, 0.0], [40.0, 0.0]]), np.zeros((2, 2)))
    assert reference_end(CAMERA, moving, ControllerConfig().heading_speed, TS) is None


def test_a_correction_ends_the_approach_and_forgets_the_means_measured_before_it():
    # Noise-free frames of a robot 10 mm short of the end point: one settle, one creep.
    approach = FinalApproach(ReferenceEnd((0.0, 0.0), 0.0, 0.0, 0.0), FinalApproachConfig(),
                             CommandLimits(), ControllerConfig().heading_speed, 0.0)
    x, command = -0.010, (0.0, 0.0)
    approach.begin((0.0, 0.0), 0.0, TS)  # the estimate has it there: nothing to move
    settled, after = None, []
    for tick in np.arange(0.0, 3.0, TS):
        for stamp in tick + np.arange(2) * 0.05:
            approach.observe(stamp, (x, 0.0), 0.0)
        command = approach.decide(tick, (x, 0.0), 0.0, command, TS)
        approach.sent(tick, command)
        x += command[0] * TS
        if approach.phase is Phase.CREEP and settled is None:
            settled = tick
        if approach.done:
            after.append(approach.settled_pose())
            break
    assert approach.done and approach.creeps == 1
    assert x == pytest.approx(0.0, abs=0.1 * FinalApproachConfig().position_tolerance)
    assert after == [None]  # not the mean of the frames before the creep
    assert tick - settled <= 0.5, 'a settle after the correction'


def test_out_of_time_the_approach_still_turns_to_the_end_heading():
    # vt-demo --goals seed 7: a sideways correction (face the end point, creep, turn back)
    # ran out the timeout in its creep, and the robot was left 1.27 rad off its goal.
    # Noise-free frames of a robot 20 mm beside the end point; the time runs out in the creep.
    config = FinalApproachConfig(timeout=1.2)
    approach = FinalApproach(ReferenceEnd((0.0, 0.0), 0.0, 0.0, 0.0), config, CommandLimits(),
                             ControllerConfig().heading_speed, 0.0)
    x, y, heading, command = 0.0, 0.02, 0.0, (0.0, 0.0)
    approach.begin((0.0, 0.0), 0.0, TS)  # the estimate has it there: nothing to move
    crept = False
    for tick in np.arange(0.0, 4.0, TS):
        for stamp in tick + np.arange(2) * 0.05:
            approach.observe(stamp, (x, y), heading)
        command = approach.decide(tick, (x, y), heading, command, TS)
        approach.sent(tick, command)
        crept |= approach.phase is Phase.CREEP
        x += command[0] * TS * math.cos(heading)
        y += command[0] * TS * math.sin(heading)
        heading += command[1] * TS
        if approach.done:
            break
    assert approach.done and crept
    assert tick > config.timeout
    assert abs(heading) <= config.heading_tolerance
    assert math.hypot(x, y) < 0.02  # the creep's way so far is kept


def _settle_then_creep(noise, seed=0):
    """
    Settle a robot 10 mm short of the end point, seen at 20 fps with ``noise`` m a frame.

    Returns the frames measured before the correction's creep began, and the true x at the
    end of the approach.
    """
    rng = np.random.default_rng(seed)
    approach = FinalApproach(ReferenceEnd((0.0, 0.0), 0.0, 0.0, 0.0), FinalApproachConfig(),
                             CommandLimits(), ControllerConfig().heading_speed, 0.0)
    x, command, frames, seen = -0.010, (0.0, 0.0), None, 0
    approach.begin((0.0, 0.0), 0.0, TS)  # the estimate has it there: nothing to move
    for tick in np.arange(0.0, 4.0, TS):
        for stamp in tick + np.arange(2) * 0.05:
            approach.observe(stamp, (x + noise * rng.standard_normal(),
                                     noise * rng.standard_normal()), 0.0)
            seen += tick > 0.0  # at rest from the first zero sent (tick 0) on
        command = approach.decide(tick, (x, 0.0), 0.0, command, TS)
        approach.sent(tick, command)
        x += command[0] * TS
        if approach.phase is Phase.CREEP and frames is None:
            frames = seen
        if approach.done:
            break
    return frames, x


def test_a_quiet_camera_settles_on_fewer_frames_and_as_accurately():
    config = FinalApproachConfig()
    frames, x = _settle_then_creep(noise=0.0005)
    assert frames < config.settle_measurements
    assert frames <= config.settle_min_measurements + 1  # the frames of one more tick
    assert abs(x) <= config.position_tolerance


def test_a_noisy_camera_still_waits_for_every_settle_frame():
    # 8 mm a frame, as far from the soccer rig's camera: the mean of 6 would be 3.3 mm off
    # (one standard error), too coarse for the 1 cm target.
    config = FinalApproachConfig()
    for seed in range(4):
        frames, x = _settle_then_creep(noise=0.008, seed=seed)
        assert frames >= config.settle_measurements
        assert abs(x) <= 0.01


def test_the_approaches_are_quicker_and_stay_on_target():
    # Over the 16 approaches of the budget test (4 goals, 4 seeds): 1.70 s median with
    # every move spread over 3 samples at least (0.3 s however small), now 2.
    durations = []
    for start, goal in [*GOALS, ((0.0, 0.5, 0.0), (-0.2, 1.0, 2.97))]:
        for seed in range(4):
            states = []
            _, final, _ = drive(start, goal, 1.05, seed=seed, states=states)
            approaching = [tick for tick, state in states if state is State.FINAL_APPROACH]
            durations.append(approaching[-1] - approaching[0] + TS)
            distance, heading = errors(final, goal)
            assert distance <= END_POSITION and heading <= END_HEADING
    print(f'approach median {np.median(durations):.2f} s, worst {max(durations):.2f} s')
    assert np.median(durations) <= 1.55
