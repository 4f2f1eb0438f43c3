"""
The motion of one sample with a held command, as the estimator predicts it.

A real drive holds one ``Twist`` for the whole sample. The closed-form unicycle with constant
``v`` and ``omega`` (written out here, independently of ``core/robot.py``) is the truth that
the estimator's one-sample prediction must reproduce, seen through a perspective camera.
"""

import math

import numpy as np
import pytest

from visual_tracking.core.controller import ControllerConfig, VisualServoController
from visual_tracking.core.estimator import DelayedKalmanFilter
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.linearisation import DynamicCompensator
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario

TS = 0.1


def unicycle_after(x, y, phi, v, omega, duration):
    """Eq 2 in closed form for constant inputs: an arc of radius v / omega, or a line."""
    if omega == 0.0:
        return x + v * duration * math.cos(phi), y + v * duration * math.sin(phi), phi
    end = phi + omega * duration
    radius = v / omega
    return (x + radius * (math.sin(end) - math.sin(phi)),
            y - radius * (math.cos(end) - math.cos(phi)), end)


def image_velocity(camera, x, y, phi, v):
    """Return the image velocity ``F(p) v [cos phi, sin phi]`` (eq 7) at floor point (x, y)."""
    point = camera.project(np.array([x, y]))
    return camera.jacobian(point) @ (v * np.array([math.cos(phi), math.sin(phi)]))


@pytest.mark.parametrize('v, omega', [(0.25, 0.0), (0.25, 1.5), (0.3, -4.0), (0.0, 3.0),
                                      (0.0, 0.0), (-0.2, 0.8)])
@pytest.mark.parametrize('x, y, phi', [(0.0, 1.0, 0.3), (-0.6, 0.5, 2.2), (0.7, 2.0, -2.5)])
def test_one_held_sample_is_predicted_exactly(camera, x, y, phi, v, omega):
    """Position and velocity one sample on, against the closed form, to 1e-9 px (px/s)."""
    start = camera.project(np.array([x, y]))
    velocity = image_velocity(camera, x, y, phi, v)
    compensator = DynamicCompensator(camera, v, phi)
    compensator.command(start, velocity, (0.0, 0.0))
    motion = compensator.held_motion(v, omega, v, TS)
    estimator = DelayedKalmanFilter(TS, 3.0, (0.05, 0.5), (0.05, 0.5))
    estimator.reset(0, start, velocity)
    estimator.record_input(0, motion.velocity_input, motion.position_input)
    predicted_u, predicted_v, predicted_du, predicted_dv = estimator.present_state(1)
    x1, y1, phi1 = unicycle_after(x, y, phi, v, omega, TS)
    np.testing.assert_allclose((predicted_u, predicted_v), camera.project(np.array([x1, y1])),
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose((predicted_du, predicted_dv),
                               image_velocity(camera, x1, y1, phi1, v), rtol=0, atol=1e-9)
    assert compensator.heading == pytest.approx(phi, abs=1e-12)  # eq 12: the true heading
    compensator.advance(v, omega, TS)
    assert compensator.heading == pytest.approx(phi1, abs=1e-12)


def test_a_turn_on_the_spot_turns_the_velocity_the_next_sample_starts_with(camera):
    """
    At rest the compensator turns; the prediction must carry that turn (the issue's k = 0).

    Eq 9's instantaneous form has no turn term at zeta = 0, so the predicted velocity kept
    the start heading and eq 12 then overwrote the turned heading with the old one.
    """
    x, y, phi, omega, speed_after = 0.0, 1.0, 0.3, 2.0, 0.2
    start = camera.project(np.array([x, y]))
    compensator = DynamicCompensator(camera, 0.0, phi)
    compensator.command(start, (0.0, 0.0), (0.0, 0.0))
    motion = compensator.held_motion(0.0, omega, speed_after, TS)
    estimator = DelayedKalmanFilter(TS, 3.0, (0.05, 0.5), (0.05, 0.5))
    estimator.reset(0, start, (0.0, 0.0))
    estimator.record_input(0, motion.velocity_input, motion.position_input)
    predicted = estimator.present_state(1)
    np.testing.assert_allclose(predicted[:2], start, rtol=0, atol=1e-9)
    np.testing.assert_allclose(predicted[2:], image_velocity(camera, x, y, phi + omega * TS,
                                                             speed_after), rtol=0, atol=1e-9)


def test_the_controller_sends_the_ramps_mean_and_predicts_the_held_motion(camera, reference):
    """
    Through the controller: the position one sample on is the held command's, to 1e-9 px.

    The robot starts exactly on the reference and as the controller believes (speed and
    heading); it is sent ``zeta + Ts zetadot / 2`` and holds it, and the estimator's
    prediction of the next image position is the closed-form arc of what was sent.
    """
    controller = VisualServoController(camera, reference, ControllerConfig())
    position, _, _ = reference.evaluate(np.array([0.0]))
    controller.start(position[0], sample=0)
    zeta, heading = controller.compensator.zeta, controller.compensator.heading
    decision = controller.step(0)
    ramp_end = controller.compensator.zeta
    # zeta ramps from zeta(0) to zeta(1); the speed held over the sample is their mean.
    assert decision.linear_velocity == pytest.approx(0.5 * (zeta + ramp_end), abs=1e-12)
    x, y = camera.back_project(position[0])
    x1, y1, _ = unicycle_after(x, y, heading, decision.linear_velocity,
                               decision.angular_velocity, TS)
    predicted = controller.estimator.present_state(1)
    np.testing.assert_allclose(predicted[:2], camera.project(np.array([x1, y1])), rtol=0,
                               atol=1e-9)


@pytest.fixture(scope='module')
def paper():
    return load_scenario(config_file('paper_scenario.yaml')).experiment


def test_a_limited_ramp_keeps_zeta_within_half_a_step_of_what_was_sent(paper):
    """Where the limits cut the command, zeta(k+1) is within a_max Ts / 2 of the speed sent."""
    limits = CommandLimits(0.5, 4.0, 1.0, 40.0)
    controller = VisualServoController(paper.true_camera, paper.reference, ControllerConfig(),
                                       limits)
    position, _, _ = paper.reference.evaluate(np.array([0.0]))
    controller.start(position[0] + (25.0, 0.0), sample=0)  # from rest, rate-limited
    half_step = 0.5 * limits.max_linear_acceleration * TS
    previous = 0.0
    for sample in range(30):
        decision = controller.step(sample)
        assert abs(decision.linear_velocity - previous) <= 2.0 * half_step + 1e-12
        assert abs(controller.compensator.zeta - decision.linear_velocity) <= half_step + 1e-12
        assert 0.0 <= controller.compensator.zeta <= limits.max_linear_velocity
        previous = decision.linear_velocity
