"""
The supervisor's rules, one test each, against the reference as ground truth.

The measurements are the reference's own positions (a robot exactly on it) unless a test
displaces them, so every deviation in the estimate is the rule under test.
"""

import math

import numpy as np
import pytest

from visual_tracking.core.bezier import BezierCurve, BezierSpline
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.goal_planner import SplicedReference
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.rejoin import RejoinConfig
from visual_tracking.core.supervisor import SafetyConfig, State, TrackingSupervisor
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.sim.simulator import true_image_heading

TS = 0.1
START = 1.0


@pytest.fixture(scope='module')
def paper():
    return load_scenario(config_file('paper_scenario.yaml')).experiment


def supervisor_for(paper, **safety):
    supervisor = TrackingSupervisor(paper.true_camera, ControllerConfig(), CommandLimits(),
                                    SafetyConfig(**safety))
    supervisor.set_reference(paper.reference, START)
    return supervisor


def on_reference(paper, time):
    return tuple(paper.reference.evaluate(np.array(time - START))[0].tolist())


def run(supervisor, paper, ticks, displacement=lambda tick: (0.0, 0.0), first=0):
    """Tick ``ticks`` samples, a measurement per tick (at the tick, displaced), outputs."""
    outputs = []
    for tick in range(first, first + ticks):
        now = START + tick * TS
        u, v = on_reference(paper, now)
        du, dv = displacement(tick)
        supervisor.add_measurement(now, (u + du, v + dv), now)
        outputs.append(supervisor.tick(now))
    return outputs


def estimate_offset(supervisor, paper, tick):
    position = supervisor.controller.estimator.present(tick)[0]
    return math.dist(position, on_reference(paper, START + tick * TS))


def test_the_gate_admits_everything_during_warm_up(paper):
    supervisor = supervisor_for(paper, gate_warmup=10)
    run(supervisor, paper, 5, displacement=lambda tick: (25.0, 0.0) if tick == 3 else (0, 0))
    assert supervisor.counters.dropped['outlier'] == 0


def test_after_warm_up_an_isolated_outlier_is_dropped(paper):
    supervisor = supervisor_for(paper, gate_warmup=10)
    run(supervisor, paper, 30, displacement=lambda tick: (40.0, 0.0) if tick == 20 else (0, 0))
    assert supervisor.counters.dropped['outlier'] == 1
    assert supervisor.counters.events['re_anchor'] == 0
    assert estimate_offset(supervisor, paper, 29) < 1.0


def test_a_consistent_run_of_outliers_re_anchors_the_estimate(paper):
    # The marker jumps 40 px (the robot was bumped) and stays there: after
    # max_consecutive_outliers gated measurements the estimate follows it.
    supervisor = supervisor_for(paper, gate_warmup=10, max_consecutive_outliers=3)

    def jump(tick):
        return (40.0, 0.0) if tick >= 20 else (0, 0)
    run(supervisor, paper, 25, displacement=jump)
    assert supervisor.counters.events['re_anchor'] == 1
    assert supervisor.counters.dropped['outlier'] == 2
    # These measurements ignore the commands (the robot is told to turn towards the reference
    # and does not): the estimate, which predicts what it was told, may re-anchor again.
    run(supervisor, paper, 15, displacement=jump, first=25)
    position = supervisor.controller.estimator.present(39)[0]
    shifted = np.array(on_reference(paper, START + 3.9)) + (40.0, 0.0)
    assert np.linalg.norm(position - shifted) < 3.0


def test_without_a_run_length_nothing_re_anchors(paper):
    supervisor = supervisor_for(paper, gate_warmup=10, max_consecutive_outliers=0)
    run(supervisor, paper, 40, displacement=lambda tick: (40.0, 0.0) if tick >= 20 else (0, 0))
    assert supervisor.counters.events['re_anchor'] == 0
    assert supervisor.counters.dropped['outlier'] > 0


def test_commands_and_zeta_stay_within_the_speed_limit(paper):
    # A robot measured 150 px off asks for far more than the limits give.
    limits = CommandLimits(0.2, 1.0, 1.0, 10.0)
    supervisor = TrackingSupervisor(paper.true_camera, ControllerConfig(), limits,
                                    SafetyConfig(), RejoinConfig(distance=1e6))
    supervisor.set_reference(paper.reference, START)
    outputs = run(supervisor, paper, 30, displacement=lambda tick: (150.0, 0.0))
    speeds = [out.linear_velocity for out in outputs if out is not None]
    assert max(map(abs, speeds)) <= 0.2 + 1e-12
    zeta = supervisor.controller.compensator.zeta
    assert 0.0 <= zeta <= 0.2 + 1e-12
    # Back-calculation: zeta(k+1) is reachable from the speed applied at k.
    assert abs(zeta - speeds[-1]) <= limits.max_linear_acceleration * TS + 1e-12


def test_a_resume_while_moving_continues_from_the_commanded_speed(paper):
    supervisor = supervisor_for(paper)
    outputs = run(supervisor, paper, 20)
    moving = outputs[-1].linear_velocity
    assert moving > 0.1
    # Tracking restarts (a parameter change does this) with the robot still moving.
    supervisor.reconfigure(supervisor.config, supervisor.limits, supervisor.safety,
                           supervisor.rejoin)
    resumed = run(supervisor, paper, 1, first=20)[0]
    assert abs(resumed.linear_velocity - moving) <= (
        supervisor.limits.max_linear_acceleration * TS + 1e-9)


def test_a_far_start_plans_a_transition_and_a_near_one_does_not(paper):
    far = supervisor_for(paper)
    first = run(far, paper, 1, displacement=lambda tick: (120.0, 40.0))[0]
    assert first.transition is not None and far.counters.events['rejoin'] == 1
    near = supervisor_for(paper)
    assert run(near, paper, 1, displacement=lambda tick: (5.0, 0.0))[0].transition is None


def test_the_pause_policy_holds_the_reference_while_not_tracking(paper):
    supervisor = TrackingSupervisor(paper.true_camera, ControllerConfig(), CommandLimits(),
                                    SafetyConfig(), RejoinConfig(policy='pause'))
    supervisor.set_reference(paper.reference, START)
    run(supervisor, paper, 30)
    lost_at = START + 3.0
    for tick in range(30, 60):  # 3 s without measurements
        supervisor.tick(START + tick * TS)
    assert supervisor.state is State.MEASUREMENT_TIMEOUT
    # The reference clock stood still: it resumes where tracking was lost (+ the timeout).
    now = START + 6.0
    resumed_at = now - supervisor.start_time
    assert lost_at - START <= resumed_at <= lost_at - START + 0.6


def test_a_measured_heading_sets_the_start_heading(paper):
    supervisor = supervisor_for(paper)
    position = on_reference(paper, START)
    pose = np.array([*paper.true_camera.back_project(np.array(position)), 2.0])
    heading = true_image_heading(paper.true_camera, pose)
    supervisor.add_measurement(START, position, START, heading)
    supervisor.tick(START)
    # The start's image velocity estimate runs along the measured heading, not the reference's.
    camera = paper.true_camera
    velocity = supervisor.controller.estimator.present(0)[1]
    floor = camera.floor_velocity(np.array(position), velocity)
    assert math.atan2(floor[1], floor[0]) == pytest.approx(2.0, abs=1e-9)


def test_faults_drops_and_events_are_counted_apart(paper):
    supervisor = supervisor_for(paper)
    supervisor.tick(math.nan)
    supervisor.add_measurement(math.nan, (1.0, 2.0), START)
    assert supervisor.counters.faults['invalid_clock'] == 1
    assert supervisor.counters.dropped['non_finite'] == 1
    assert 'invalid_clock' not in supervisor.counters.dropped
    assert not supervisor.counters.events


def test_progress_is_the_fraction_done_and_the_time_to_go_clamped_to_the_reference(paper):
    supervisor = supervisor_for(paper)
    duration = paper.reference.duration
    assert supervisor.progress(START + 0.25 * duration) == pytest.approx((0.25,
                                                                          0.75 * duration))
    assert supervisor.progress(START - 5.0) == pytest.approx((0.0, duration))
    assert supervisor.progress(START + duration + 5.0) == pytest.approx((1.0, 0.0))
    assert supervisor.progress(math.nan) is None
    supervisor.set_reference(None, None)
    assert supervisor.progress(START) is None


@pytest.mark.parametrize('state', ['idle', 'waiting_for_start', 'tracking', 'coasting',
                                   'finished', 'shutdown'])
def test_normal_operation_and_a_stop_that_was_asked_for_are_nominal(state):
    assert State(state).nominal


@pytest.mark.parametrize('state', ['measurement_timeout', 'marker_lost', 'start_outside_view',
                                   'estimate_outside_view', 'non_finite_command',
                                   'invalid_clock'])
def test_faults_are_not_nominal(state):
    assert not State(state).nominal


def test_a_reference_that_continues_the_tracked_one_keeps_the_estimate(paper):
    supervisor = supervisor_for(paper)
    run(supervisor, paper, 30)
    tracker = supervisor.controller
    now = START + 3.0
    # The same course until 5 s, then elsewhere: at now it is where the tracked one is.
    changed = SplicedReference(paper.reference, BezierSpline([BezierCurve(
        [paper.reference.evaluate(np.array(5.0))[0], (100.0, 100.0)], 3.0)]), 5.0)
    assert supervisor.take_reference(changed, START, now)
    assert supervisor.controller is tracker
    assert supervisor.reference is changed
    run(supervisor, paper, 5, first=30)
    assert estimate_offset(supervisor, paper, 34) < 1.0


@pytest.mark.parametrize('late, continues', [(0.4, True), (1.5, False)])
def test_a_plan_whose_switch_passed_before_it_came_continues_the_tracked_one(
        paper, late, continues):
    """On a loaded machine a plan can arrive after the switch it was made for."""
    supervisor = supervisor_for(paper)
    run(supervisor, paper, 30)
    tracker = supervisor.controller
    now = START + 3.0
    switch = 3.0 - late
    position, velocity, _ = paper.reference.evaluate(np.array(switch))
    # From the switch on, the same position and velocity, then it turns away: C1 there.
    away = BezierSpline([BezierCurve([position, position + velocity, position + velocity
                                      + (0.0, 10.0), position + 1.5 * velocity + (0.0, 20.0)],
                                     3.0)])
    changed = SplicedReference(paper.reference, away, switch)
    assert supervisor.take_reference(changed, START, now) is continues
    assert (supervisor.controller is tracker) is continues


class Displaced:
    """A reference moved by ``offset`` px."""

    def __init__(self, reference, offset):
        self.reference, self.offset, self.duration = reference, offset, reference.duration

    def evaluate(self, time):
        position, velocity, acceleration = self.reference.evaluate(time)
        return position + self.offset, velocity, acceleration


@pytest.mark.parametrize('offset, start', [((5.0, 0.0), START), ((0.0, 0.0), START + 0.5)])
def test_a_reference_that_does_not_continue_restarts_tracking(paper, offset, start):
    supervisor = supervisor_for(paper)
    run(supervisor, paper, 30)
    displaced = Displaced(paper.reference, np.array(offset))
    assert not supervisor.take_reference(displaced, start, START + 3.0)
    assert supervisor.controller is None


def test_the_estimate_is_the_tracked_robot_on_the_floor_and_at_rest_its_measurement(paper):
    supervisor = supervisor_for(paper)
    assert supervisor.estimate(START) is None  # nothing measured yet
    run(supervisor, paper, 30)
    now = START + 2.95
    estimate = supervisor.estimate(now)
    camera = paper.true_camera
    truth = camera.back_project(np.array(on_reference(paper, now)))
    assert math.dist(estimate.floor.position, truth) < 0.005
    velocity = camera.floor_velocity(np.array(on_reference(paper, now)),
                                     paper.reference.evaluate(np.array(now - START))[1])
    heading = math.atan2(velocity[1], velocity[0])
    assert abs(math.remainder(estimate.floor.heading - heading, 2 * math.pi)) < 0.05
    assert (estimate.linear_velocity, estimate.angular_velocity) == supervisor._command
    supervisor.set_reference(None, None)
    resting = supervisor.estimate(START + 3.0)
    measured = camera.back_project(np.array(on_reference(paper, START + 2.9)))
    np.testing.assert_allclose(resting.floor.position, measured, atol=1e-12)
    assert resting.image_velocity == (0.0, 0.0)


def test_the_estimate_s_floor_covariance_is_that_of_its_image_position(paper):
    """
    At the start the filter's position covariance is P0's, 0.05 px^2 on u and v, uncoupled.

    Mapped to the floor through the image Jacobian (floor_pose's first-order map), not the
    covariance of u and its velocity (0.05 px^2 and 0.5 px^2/s^2) taken for u and v.
    """
    supervisor = supervisor_for(paper)
    position = on_reference(paper, START)
    supervisor.add_measurement(START, position, START)
    supervisor.tick(START)
    inverse = np.linalg.inv(paper.true_camera.jacobian(np.array(position)))
    position_variance = ControllerConfig().initial_covariance[0]
    np.testing.assert_allclose(supervisor.estimate(START).floor.covariance,
                               position_variance * inverse @ inverse.T, rtol=1e-12)
