"""
Recovery from large errors, against the simulated robot's ground truth (issue: recovery).

Far starts, blackouts, a saturating robot, re-anchoring and the measured heading, on the
supervised clock-time loop (:mod:`visual_tracking.sim.live`, what the nodes run) and the
paper's discrete experiment, with the shipped command limits. Every check is on the *true*
image position against the reference, and on the commands actually sent.
"""

import dataclasses
import math

import numpy as np
import pytest

from visual_tracking.core.bezier import curve_between, Waypoint
from visual_tracking.core.controller import VisualServoController
from visual_tracking.core.estimator import DelayedKalmanFilter
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.reanchor import ReanchorRule, Screening
from visual_tracking.core.rejoin import (end_points, ImageState, plan_transition, RejoinConfig,
                                         RejoinStall, TransitionReference)
from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.paths import config_file
from visual_tracking.sim.live import run_live
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulated_rig import FrameFaults
from visual_tracking.sim.simulator import simulate, true_image_point

SHIPPED = CommandLimits()
#: Where the paper scenario's reference starts on the floor (m, m, rad).
REFERENCE_START = (-0.90, 0.07, 0.24)


@pytest.fixture(scope='module')
def paper():
    return load_scenario(config_file('paper_scenario.yaml')).experiment


def _errors(run):
    """Per tick: time since the reference started (s) and true |e| to the reference (px)."""
    time = np.array(run.time) - 1.0
    error = np.hypot(*(np.array(run.true_image) - np.array(run.reference)).T)
    return time, error


def _assert_within_limits(commands, sample_time, limits=SHIPPED):
    assert np.all(np.isfinite(commands))
    assert np.all(np.abs(commands[:, 0]) <= limits.max_linear_velocity + 1e-9)
    assert np.all(np.abs(commands[:, 1]) <= limits.max_angular_velocity + 1e-9)
    steps = np.abs(np.diff(commands, axis=0))
    assert np.all(steps[:, 0] <= limits.max_linear_acceleration * sample_time + 1e-9)
    assert np.all(steps[:, 1] <= limits.max_angular_acceleration * sample_time + 1e-9)


def _start(distance, direction, heading_offset):
    return (REFERENCE_START[0] + distance * math.cos(direction),
            REFERENCE_START[1] + distance * math.sin(direction),
            REFERENCE_START[2] + heading_offset)


# Starts at rest up to 0.5 m away in four directions (0 rad is ahead of the reference, along
# its start heading), facing along, across and away from the reference's heading.
FAR_STARTS = [(0.5, direction, heading) for direction in (0.24, 1.81, 3.38, 4.95)
              for heading in (0.0, math.pi / 2, math.pi)] + [(0.15, 0.24, math.pi)]


@pytest.mark.parametrize('distance, direction, heading', FAR_STARTS)
def test_a_start_at_rest_far_away_rejoins_the_reference(paper, distance, direction, heading):
    experiment = dataclasses.replace(paper, initial_pose=_start(distance, direction, heading))
    run = run_live(experiment, np.random.default_rng(0))
    time, error = _errors(run)
    last_8s = error[(time >= paper.reference.duration - 8.0) & (time <= paper.reference.duration)]
    print(f'start {distance} m at {direction:.2f} rad facing +{heading:.2f} rad: '
          f'worst {error.max():.0f} px, last 8 s mean {last_8s.mean():.2f} px, '
          f'{dict(run.supervisor.counters.events)}')
    assert last_8s.mean() <= 3.0
    assert run.supervisor.counters.events['rejoin'] >= 1 or distance < 0.2
    _assert_within_limits(run.commands(), paper.controller.sample_time)


def test_the_discrete_simulator_rejoins_from_a_far_turned_start(paper):
    # The case vt-simulate failed on: 0.4 m off the reference start, turned 69 degrees, the
    # shipped limits as the robot's (the controller knows them as a node knows max_*).
    experiment = dataclasses.replace(paper, initial_pose=_start(0.4, 2.0, math.radians(69)),
                                     limits=SHIPPED)
    result = simulate(experiment, np.random.default_rng(0))
    error = np.hypot(*(result.true_image - result.reference).T)
    print(f'discrete far start: SAE {result.metrics["SAE"]:.0f}, '
          f'last 8 s mean {error[result.time >= 17.0].mean():.2f} px')
    assert error[result.time >= 17.0].mean() <= 3.0
    _assert_within_limits(np.column_stack([result.linear_velocity, result.angular_velocity]),
                          paper.controller.sample_time)


@pytest.mark.parametrize('blackout', [1.5, 3.0, 5.0])
def test_after_a_blackout_the_robot_stops_then_rejoins(paper, blackout):
    loss = 8.0  # clock s; the reference starts at 1 s
    faults = FrameFaults(loss_start=loss, loss_duration=blackout)
    results = {}
    for policy in ('pause', 'transition'):
        experiment = dataclasses.replace(paper, rejoin=RejoinConfig(policy=policy))
        run = run_live(experiment, np.random.default_rng(1), faults, extra_time=blackout + 2.0)
        clock = np.array(run.time)
        commands = run.commands()
        # Stopped within the watchdog's timeout plus a sample (0.5 s + Ts) after the loss.
        stopped = (clock >= loss + 0.6) & (clock < loss + blackout)
        assert np.all(commands[stopped] == 0.0)
        _assert_within_limits(commands, paper.controller.sample_time)
        tracked = np.array([out.step.reference_position if out is not None and out.step
                            else (np.nan, np.nan) for out in run.outputs])
        reference = np.array(run.reference) if policy == 'transition' else tracked
        error = np.hypot(*(np.array(run.true_image) - reference).T)
        back = loss + blackout
        results[policy] = error, clock, back
    # Pause: the reference waits, so 6 s after the marker returns the robot is on it.
    error, clock, back = results['pause']
    after = error[(clock >= back + 6.0) & (clock <= back + 8.0)]
    # Transition: the robot must catch up a reference that ran on; it can gain at most
    # v_max - v_ref ~ 0.25 m/s, so the catch-up time grows with the blackout.
    t_error, t_clock, _ = results['transition']
    caught = t_clock[(t_clock > back) & (t_error <= 3.0)]
    print(f'blackout {blackout} s: pause max |e| {np.nanmax(after):.2f} px 6-8 s after the '
          f'return; transition within 3 px {caught[0] - back:.1f} s after the return')
    assert np.nanmax(after) <= 3.0
    assert caught.size and caught[0] - back <= 2.0 + 3.0 * blackout
    assert np.nanmean(t_error[t_clock >= caught[0]]) <= 3.0


def test_the_estimate_follows_the_robot_while_limits_bind(paper):
    # Tight limits and a far reference: every command saturates. Without any measurement
    # after the start, the estimator's prediction must still follow the true robot, because
    # it is told what the limited command realises, not what the MPC asked for.
    limits = CommandLimits(0.15, 0.6, 0.5, 3.0)
    camera = paper.true_camera
    controller = VisualServoController(camera, paper.reference, paper.controller, limits)
    pose = np.array(_start(0.3, 1.0, 1.0))
    controller.start(np.array(true_image_point(camera, pose, 0.0)), 0, heading=pose[2],
                     at_rest=True)
    saturated, worst = 0, 0.0
    for k in range(15):
        step = controller.step(k)
        speed, omega = step.linear_velocity, step.angular_velocity
        saturated += (abs(speed) >= limits.max_linear_velocity - 1e-9
                      or abs(omega) >= limits.max_angular_velocity - 1e-9)
        pose = integrate_unicycle(pose, speed, omega, paper.controller.sample_time)
        predicted = controller.estimator.present(k + 1)[0]
        worst = max(worst, math.dist(predicted, true_image_point(camera, pose, 0.0)))
    print(f'prediction under saturation: worst {worst:.2f} px over 15 samples, '
          f'{saturated} saturated')
    assert saturated >= 10
    assert worst < 2.0


def _line_measurements(estimator_offset):
    estimator = DelayedKalmanFilter(0.1, 3.0, (0.05, 0.5), (0.05, 0.5))
    estimator.reset(0, (100.0 + estimator_offset, 200.0), (0.0, 0.0))
    rule = ReanchorRule(gate=13.8, length=3, residual=8.0, max_speed=2000.0)
    return estimator, rule


def test_a_consistent_run_of_rejected_measurements_reanchors_the_estimate():
    estimator, rule = _line_measurements(60.0)
    screenings = [rule.screen(estimator, 0.1 * k, (100.0 + 30.0 * 0.1 * k, 200.0))
                  for k in range(1, 4)]
    assert screenings == [Screening.DISAGREES, Screening.DISAGREES, Screening.RE_ANCHORED]
    position, velocity = estimator.present(3)
    assert position == pytest.approx([109.0, 200.0], abs=1e-9)
    assert velocity == pytest.approx([30.0, 0.0], abs=1e-9)


def test_isolated_outliers_never_reanchor():
    # Outliers as a camera makes them: a false detection anywhere in the 640x480 frame.
    estimator, rule = _line_measurements(0.0)
    rng = np.random.default_rng(3)
    for k in range(1, 500):
        outlier = rng.random() < 0.3
        position = ((rng.uniform(0.0, 640.0), rng.uniform(0.0, 480.0)) if outlier
                    else (100.0, 200.0))
        assert rule.screen(estimator, 0.1 * k, position) is not Screening.RE_ANCHORED
        if not outlier:
            estimator.correct_at(0.1 * k, position)


def test_the_end_point_design_is_the_papers(paper):
    # The derivative form of the planner equals eqs 52-54 (bezier.end_control_points).
    start = Waypoint((120.0, 300.0), 0.4, 35.0, angular_speed=0.3, acceleration=-5.0)
    end = Waypoint((400.0, 150.0), -2.0, 20.0, angular_speed=-0.1, acceleration=4.0)
    paper_curve = curve_between(start, end, 7, 3.0)
    for waypoint, at_end in ((start, False), (end, True)):
        heading = np.array([math.cos(waypoint.heading), math.sin(waypoint.heading)])
        normal = np.array([-heading[1], heading[0]])
        velocity = waypoint.speed * heading * (-1.0 if at_end else 1.0)
        acceleration = (waypoint.acceleration * heading
                        + waypoint.speed * waypoint.angular_speed * normal)
        points = end_points(np.array(waypoint.position), velocity, acceleration,
                            np.array(3.0), 7)
        expected = paper_curve.control_points[::-1][:3] if at_end else (
            paper_curve.control_points[:3])
        assert points == pytest.approx(expected, abs=1e-9)


def test_a_transition_hands_over_without_a_jump_and_keeps_within_limits(paper):
    camera, reference = paper.true_camera, paper.reference
    state = ImageState((80.0, 420.0), (0.0, 0.0), (0.0, 0.0), heading=math.pi)
    curve = plan_transition(camera, reference, 2.0, state, SHIPPED, RejoinConfig())
    transition = TransitionReference(reference, curve, 2.0)
    # Starts on the robot, at rest, heading the way the robot faces.
    position, velocity, acceleration = transition.evaluate(np.array(2.0))
    assert position == pytest.approx(state.position, abs=1e-9)
    assert velocity == pytest.approx((0.0, 0.0), abs=1e-9)
    floor_start = np.linalg.solve(camera.jacobian(position), acceleration)
    direction = floor_start / np.linalg.norm(floor_start)
    assert direction == pytest.approx((math.cos(state.heading), math.sin(state.heading)),
                                      abs=1e-6)
    # C2 at the join: position, velocity and acceleration equal the reference's there.
    for value, own in zip(curve.derivative(np.array(curve.duration), 0),
                          reference.evaluate(np.array(transition.join))[0]):
        assert value == pytest.approx(own, abs=1e-6)
    for k in (1, 2):
        assert curve.derivative(np.array(curve.duration), k) == pytest.approx(
            reference.evaluate(np.array(transition.join))[k], abs=1e-6)
    # Within the limits, checked independently: the robot's floor path at 2000 instants.
    times = np.linspace(2.0, transition.join, 2000)
    floor = camera.back_project(transition.evaluate(times)[0])
    velocity = np.diff(floor, axis=0) / np.diff(times)[:, None]
    speed = np.hypot(*velocity.T)
    turn = np.diff(np.unwrap(np.arctan2(velocity[:, 1], velocity[:, 0]))) / np.diff(times)[1:]
    assert speed.max() <= SHIPPED.max_linear_velocity
    assert np.abs(turn[5:]).max() <= SHIPPED.max_angular_velocity


def test_a_measured_heading_shortens_the_start_transient(paper):
    # Heading unknown: the controller starts from the reference's heading (the paper's
    # convention). With a two-colour/ArUco marker the camera measures it (0.01 rad^2).
    totals = {}
    for variance in (None, 0.01):
        sae = 0.0
        for start in [_start(0.3, 1.81, math.pi), _start(0.3, 3.38, math.pi / 2),
                      _start(0.1, 0.24, -math.pi / 2)]:
            experiment = dataclasses.replace(paper, initial_pose=start,
                                             heading_noise_variance=variance)
            time, error = _errors(run_live(experiment, np.random.default_rng(0)))
            sae += error[(time >= 0.0) & (time <= 8.0)].sum()
        totals[variance] = sae
    print(f'start transient SAE over the first 8 s: without heading {totals[None]:.0f}, '
          f'with measured heading {totals[0.01]:.0f}')
    assert totals[0.01] < 0.8 * totals[None]


def test_rejoins_from_one_place_stall_and_rejoins_that_get_somewhere_do_not():
    # 3 rejoins within 10 s, each within 30 px of where the first started, is a stall.
    stuck = RejoinStall(3, 10.0, 30.0)
    for time, position in ((0.0, (100.0, 200.0)), (2.0, (110.0, 205.0))):
        stuck.rejoined(time, np.array(position))
        assert not stuck.stalled(time)  # fewer than 3
    stuck.rejoined(4.0, np.array([95.0, 190.0]))
    assert stuck.stalled(4.0)
    assert stuck.span() == pytest.approx((4.0, math.hypot(10.0, 5.0)))
    # It lasts while the newest 3 are within the window, then it is over.
    assert stuck.stalled(10.0) and not stuck.stalled(10.5)
    # The same rejoins with the robot 40 px further on at the last: progress, no stall.
    moving = RejoinStall(3, 10.0, 30.0)
    for time, position in ((0.0, (100.0, 200.0)), (2.0, (110.0, 205.0)), (4.0, (140.0, 200.0))):
        moving.rejoined(time, np.array(position))
    assert not moving.stalled(4.0)
    # Only the newest 3 count: one more from where the last started is no stall either.
    moving.rejoined(6.0, np.array([140.0, 200.0]))
    assert not moving.stalled(6.0)
    moving.rejoined(8.0, np.array([141.0, 201.0]))
    assert moving.stalled(8.0)
