"""
A measured heading in the filter: the image velocity points along the heading seen.

The estimator takes a marker heading as a measurement of the velocity across it (zero), at the
heading's capture time. Checked against filterpy's KalmanFilter on the four-state model with
that measurement written out, against the geometry of a perfect heading, through the
supervisor, which passes on the marker's variances, and against the scale invariance of a
Kalman filter, which a heading weighed in the filter's units keeps.
"""

import dataclasses
import math

import filterpy.kalman
import numpy as np
import pytest

from visual_tracking.core.controller import ControllerConfig, VisualServoController
from visual_tracking.core.estimator import DelayedKalmanFilter
from visual_tracking.core.supervisor import TrackingSupervisor
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario

SAMPLE_TIME = 0.1
NOISE = 3.0
PROCESS = (0.05, 0.5)
INITIAL = (0.05, 0.5)
TOLERANCE = {'rtol': 1e-9, 'atol': 1e-9}


def reference_filter(position, velocity):
    """Build filterpy's filter on ``[u, v, udot, vdot]``: eq 19 on both image axes."""
    kf = filterpy.kalman.KalmanFilter(dim_x=4, dim_z=2, dim_u=2)
    step = np.eye(2) * SAMPLE_TIME
    kf.F = np.block([[np.eye(2), step], [np.zeros((2, 2)), np.eye(2)]])
    kf.B = np.vstack([0.5 * SAMPLE_TIME * step, step])
    kf.H = np.hstack([np.eye(2), np.zeros((2, 2))])
    kf.Q = np.diag(np.repeat(PROCESS, 2))
    kf.R = NOISE * np.eye(2)
    kf.P = np.diag(np.repeat(INITIAL, 2))
    kf.x = np.array([*position, *velocity], dtype=float).reshape(4, 1)
    return kf


def heading_update(kf, image_heading, variance):
    """Measure the velocity across the heading zero, with the variance of the along speed."""
    cos_heading, sin_heading = math.cos(image_heading), math.sin(image_heading)
    along = cos_heading * kf.x[2, 0] + sin_heading * kf.x[3, 0]
    kf.update(np.zeros((1, 1)), R=np.array([[along * along * variance]]),
              H=np.array([[0.0, 0.0, -sin_heading, cos_heading]]))


@pytest.mark.parametrize('delay', [0, 2])
def test_a_measured_heading_is_the_kalman_update_of_the_velocity_across_it(delay, rng):
    steps, variance = 40, 0.01
    inputs = rng.normal(0.0, 20.0, size=(steps, 2))
    measurements = 100.0 + np.cumsum(rng.normal(0.0, 3.0, size=(steps, 2)), axis=0)
    headings = rng.uniform(-math.pi, math.pi, size=steps)
    estimator = DelayedKalmanFilter(SAMPLE_TIME, NOISE, PROCESS, INITIAL)
    estimator.reset(0, (100.0, 200.0), (30.0, -10.0))
    truth = reference_filter((100.0, 200.0), (30.0, -10.0))
    for k in range(steps):
        if k >= delay:
            captured = k - delay
            if captured > 0:
                truth.predict(u=inputs[captured - 1].reshape(2, 1))
            truth.update(measurements[captured].reshape(2, 1))
            heading_update(truth, headings[captured], variance)
            assert estimator.correct(captured, measurements[captured])
            assert estimator.correct_heading_at(captured * SAMPLE_TIME, headings[captured],
                                                variance)
            # The present: the truth's copy predicted over the inputs since the capture.
            present, covariance = truth.x.copy(), truth.P.copy()
            for held in inputs[captured:k]:
                present = truth.F @ present + truth.B @ held.reshape(2, 1)
                covariance = truth.F @ covariance @ truth.F.T + truth.Q
            np.testing.assert_allclose(estimator.present_state(k), present.ravel(),
                                       **TOLERANCE)
            np.testing.assert_allclose(estimator.present_covariance(k),
                                       covariance[np.ix_((0, 2), (0, 2))], **TOLERANCE)
        estimator.record_input(k, inputs[k])


def test_a_perfect_heading_leaves_no_velocity_across_it():
    """A robot seen driving at 45 deg, believed to drive along u: its velocity turns to 45 deg."""
    estimator = DelayedKalmanFilter(SAMPLE_TIME, NOISE, PROCESS, INITIAL)
    estimator.reset(0, (100.0, 100.0), (40.0, 0.0))
    assert estimator.correct_heading_at(0.0, math.pi / 4.0, 0.0)
    _, _, du, dv = estimator.present_state(0)
    assert abs(dv - du) < 1e-9 and du > 0.0


def test_a_heading_older_than_the_estimate_is_refused_and_a_broken_one_raises():
    estimator = DelayedKalmanFilter(SAMPLE_TIME, NOISE, PROCESS, INITIAL)
    estimator.reset(0, (100.0, 100.0), (40.0, 0.0))
    for k in range(3):
        estimator.record_input(k, (0.0, 0.0))
    assert estimator.correct(2, (108.0, 100.0))
    assert not estimator.correct_heading_at(0.1, 0.0, 0.01)
    assert estimator.correct_heading_at(0.2, 0.0, 0.01)
    for heading, variance in [(math.nan, 0.01), (0.0, -1.0), (0.0, math.inf)]:
        with pytest.raises(ValueError):
            estimator.correct_heading_at(0.2, heading, variance)


@pytest.mark.parametrize('position_variance, weighed', [
    (None, 0.08), (0.75, 0.32), (6.0, 0.04), (0.0, 0.08), (-1.0, 0.08), (math.nan, 0.08)])
def test_the_supervisor_weighs_the_marker_heading_in_the_filter_s_units_times_the_scale(
        position_variance, weighed):
    """
    Every marker heading reaches the filter at its capture time, its variance scaled.

    Times N (3 px^2) over the position variance the measurement reports, and times the scale;
    a position variance that is not a positive number leaves N as the camera's own.
    """
    paper = load_scenario(config_file('paper_scenario.yaml')).experiment
    supervisor = TrackingSupervisor(paper.true_camera,
                                    ControllerConfig(heading_variance_scale=4.0))
    supervisor.set_reference(paper.reference, 0.0)
    taken = []
    for k in range(6):
        now = k * SAMPLE_TIME
        position, velocity, _ = paper.reference.evaluate(np.array([now]))
        heading = math.atan2(velocity[0][1], velocity[0][0])
        assert supervisor.add_measurement(now, tuple(position[0]), now, heading, 0.02,
                                          position_variance)
        supervisor.tick(now)
        if k == 0:
            original = supervisor.controller.estimator.correct_heading_at

            def spy(time, image_heading, variance, original=original):
                taken.append((round(time, 9), round(variance, 12)))
                return original(time, image_heading, variance)
            supervisor.controller.estimator.correct_heading_at = spy
    assert taken == [(round(k * SAMPLE_TIME, 9), weighed) for k in range(1, 6)]


@pytest.mark.parametrize('factor', [0.1, 40.0])
def test_the_heading_s_weight_does_not_depend_on_the_units_of_the_filter_s_tuning(factor, rng):
    """
    A heading weighed in the filter's units keeps the gains of N, V, P0 scaled together.

    N, V and P0 all scaled by one factor leave a Kalman filter's gains, so its estimate, as
    they were. Weighed in the camera's units, a heading counted ``factor`` times more beside
    positions taken at N ``factor`` times larger: the tuning, not the camera, set its weight
    (issue 17: N = 3 px^2 against an ArUco tag's 0.06 px^2 made the tag's heading outweigh a
    velocity that the positions already knew better).
    """
    paper = load_scenario(config_file('paper_scenario.yaml')).experiment
    config = paper.controller
    scaled = dataclasses.replace(
        config, measurement_variance=factor * config.measurement_variance,
        process_covariance=tuple(factor * value for value in config.process_covariance),
        initial_covariance=tuple(factor * value for value in config.initial_covariance))
    controllers = [VisualServoController(paper.true_camera, paper.reference, tuning)
                   for tuning in (config, scaled)]
    start, _, _ = paper.reference.evaluate(np.array([0.0]))
    for controller in controllers:
        controller.start(start[0], 0, 0.3)
    for k in range(40):
        position, velocity, _ = paper.reference.evaluate(np.array([k * SAMPLE_TIME]))
        measured = position[0] + rng.normal(0.0, 0.3, 2)
        heading = math.atan2(velocity[0][1], velocity[0][0]) + rng.normal(0.0, 0.02)
        states = []
        for controller in controllers:
            controller.correct(k, measured)
            controller.observe_heading(measured, heading, k * SAMPLE_TIME, 0.02 ** 2, 0.06)
            step = controller.step(k)
            states.append((*controller.estimator.present_state(k + 1),
                           step.linear_velocity, step.angular_velocity))
        np.testing.assert_allclose(states[1], states[0], rtol=1e-7, atol=1e-7)
