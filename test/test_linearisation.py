"""Tests of the flatness-based dynamic compensator (paper, section 3.1: eqs 7-11)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from visual_tracking.core.camera import (
    GroundPlaneCamera,
    homography_from_camera,
    intrinsic_matrix,
)
from visual_tracking.core.linearisation import DynamicCompensator

#: (x, y, phi, v, vdot, omega) at the evaluation instant: m, m, rad, m/s, m/s^2, rad/s.
MOTIONS = [
    (0.0, 1.0, 0.3, 0.25, 0.05, 0.4),
    (-0.6, 0.5, 2.2, 0.3, -0.1, -0.8),
    (0.7, 2.0, -2.5, 0.15, 0.2, 1.5),
    (0.3, 1.5, -1.2, 0.4, 0.0, 0.0),
    (-0.2, 0.8, 1.0, -0.3, 0.05, 0.6),  # driving backwards
    (0.5, 1.2, -2.9, -0.2, -0.1, -0.3),  # backwards, decelerating further
]


def robot_motion(pose_speed, vdot, omega, times):
    """
    Floor positions at ``times`` of eq 2 with ``v`` integrated from ``vdot`` (solve_ivp).

    The state at ``times[len(times) // 2]`` is ``pose_speed``; the ODE is integrated from there
    forward and backward in time.
    """
    def rates(_, state):
        return [state[3] * np.cos(state[2]), state[3] * np.sin(state[2]), omega, vdot]

    centre = times[len(times) // 2]
    positions = {}
    for part in (times[times >= centre], times[times <= centre][::-1]):
        solution = solve_ivp(rates, (centre, part[-1]), pose_speed, t_eval=part,
                             method='DOP853', rtol=1e-13, atol=1e-13)
        positions.update(zip(part, solution.y[:2].T))
    return np.array([positions[t] for t in times])


def image_derivatives(camera, floor_positions, step):
    """Image position, velocity and acceleration from five samples 'step' apart (4th order)."""
    image = camera.project(floor_positions)
    velocity = (image[0] - 8 * image[1] + 8 * image[3] - image[4]) / (12 * step)
    acceleration = (-image[0] + 16 * image[1] - 30 * image[2] + 16 * image[3] - image[4]) / (
        12 * step ** 2)
    return image[2], velocity, acceleration


@pytest.fixture
def mirrored_camera():
    """Return the tilted camera with a mirrored image (fx < 0): det F changes sign."""
    return GroundPlaneCamera(homography_from_camera(
        intrinsic_matrix(-600.0, 600.0, 320.0, 240.0), [0.0, -1.2, 2.2], [0.0, 1.0, 0.0]))


@pytest.mark.parametrize('fixture', ['camera', 'mirrored_camera'])
@pytest.mark.parametrize('x, y, phi, v, vdot, omega', MOTIONS)
def test_compensator_recovers_the_robot_inputs_from_image_motion(fixture, x, y, phi, v, vdot,
                                                                 omega, request):
    camera = request.getfixturevalue(fixture)
    step = 1e-2  # s: 4th-order stencils, truncation step^4 |p^(6)| / 30 ~ 1e-8 px/s^2
    times = 3.0 + step * np.arange(-2, 3)
    image, velocity, acceleration = image_derivatives(
        camera, robot_motion([x, y, phi, v], vdot, omega, times), step)
    compensator = DynamicCompensator(camera, initial_speed=v, initial_heading=phi + 0.4)
    output = compensator.command(image, velocity, acceleration)
    # Eq 10 inverted exactly: what remains is the FD error of the image derivatives (ODE
    # error 1e-13 m over step^2, truncation above), measured at <= 1e-8; 1e-6 is the margin.
    assert output.zeta_rate == pytest.approx(vdot, abs=1e-6)
    assert output.angular_velocity == pytest.approx(omega, abs=1e-6)
    assert output.linear_velocity == v
    # The heading comes from the image velocity (eq 12), not the initial guess; a robot
    # driving backwards moves against its heading.
    assert abs(np.angle(np.exp(1j * (output.heading - phi)))) < 1e-6


def test_command_does_not_change_zeta_until_advanced(camera):
    compensator = DynamicCompensator(camera, initial_speed=0.2, initial_heading=0.0)
    compensator.command(camera.project([0.0, 1.0]), [40.0, 0.0], [1.0, 2.0])
    assert compensator.zeta == 0.2
    compensator.advance(0.25, 2.0, 0.1)
    assert compensator.zeta == 0.25
    assert compensator.heading == pytest.approx(0.2, abs=1e-15)


@pytest.mark.parametrize('speed', [0.0, 1e-9, -1e-9])
def test_compensator_stays_finite_at_standstill(speed, camera):
    # Documented: below min_speed, T is evaluated with zeta = +-min_speed (sign of the last
    # non-zero zeta) and the heading is kept; with pdot = 0 also alpha = Fdot w = 0.
    min_speed, heading = 1e-3, 0.7
    compensator = DynamicCompensator(camera, speed, heading, min_speed=min_speed)
    image = camera.project([0.1, 1.2])
    wanted = np.array([5.0, -3.0])  # px/s^2
    output = compensator.command(image, [0.0, 0.0], wanted)
    floor_acceleration = np.linalg.solve(camera.jacobian(image), wanted)
    direction = np.array([np.cos(heading), np.sin(heading)])
    normal = np.array([-np.sin(heading), np.cos(heading)])
    signed_speed = min_speed if speed >= 0 else -min_speed
    assert output.heading == heading
    assert output.zeta_rate == pytest.approx(direction @ floor_acceleration, rel=1e-12)
    assert output.angular_velocity == pytest.approx(normal @ floor_acceleration / signed_speed,
                                                    rel=1e-12)
    assert np.isfinite(output.angular_velocity)


@pytest.mark.parametrize('arguments', [
    {'initial_speed': np.nan, 'initial_heading': 0.0},
    {'initial_speed': 0.1, 'initial_heading': np.inf},
    {'initial_speed': 0.1, 'initial_heading': 0.0, 'min_speed': 0.0},
])
def test_compensator_rejects_invalid_arguments(arguments, camera):
    with pytest.raises(ValueError):
        DynamicCompensator(camera, **arguments)


@pytest.mark.parametrize('argument', ['velocity', 'acceleration'])
def test_compensator_rejects_non_finite_inputs(argument, camera):
    compensator = DynamicCompensator(camera, 0.2, 0.0)
    values = {'velocity': [40.0, 0.0], 'acceleration': [1.0, 2.0]}
    values[argument] = [np.nan, 0.0]
    with pytest.raises(ValueError, match='finite'):
        compensator.command(camera.project([0.0, 1.0]), values['velocity'],
                            values['acceleration'])
