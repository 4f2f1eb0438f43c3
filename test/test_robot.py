"""Tests of the unicycle kinematics (paper, eq 2)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from visual_tracking.core.robot import integrate_unicycle

#: Where integrate_unicycle switches from sin(x)/x to its series, x = omega T / 2.
SERIES_THRESHOLD = 1e-4


def unicycle_reference(pose, linear_velocity, angular_velocity, duration):
    """Eq 2 integrated numerically: the independent truth."""
    def rates(_, state):
        return [linear_velocity * np.cos(state[2]), linear_velocity * np.sin(state[2]),
                angular_velocity]

    solution = solve_ivp(rates, (0.0, duration), pose, method='DOP853', rtol=1e-12, atol=1e-12)
    return solution.y[:, -1]


@pytest.mark.parametrize('linear_velocity, angular_velocity, duration', [
    (0.3, 0.0, 0.1),
    (0.3, 0.0, 5.0),
    (-0.4, 0.0, 2.0),
    (0.3, 1.5, 0.1),
    (0.3, -2.0, 3.0),  # more than a full half turn
    (-0.2, 4.0, 2.0),
    (0.5, 1e-6, 10.0),  # tiny omega: series branch
    (0.5, -3e-5, 2.0),
    (0.0, 1.0, 1.0),  # turning on the spot
])
def test_integrate_unicycle_matches_numerical_integration(linear_velocity, angular_velocity,
                                                          duration):
    pose = np.array([0.4, -0.7, 2.5])
    expected = unicycle_reference(pose, linear_velocity, angular_velocity, duration)
    # DOP853 at rtol = atol = 1e-12 is accurate to ~1e-11 over these short runs.
    np.testing.assert_allclose(
        integrate_unicycle(pose, linear_velocity, angular_velocity, duration), expected,
        atol=1e-9)


@pytest.mark.parametrize('duration', [0.1, 2.0])
def test_integrate_unicycle_is_continuous_across_the_series_branch(duration):
    pose = np.array([0.1, 0.2, -0.6])
    linear_velocity = 0.7
    below, above = (2.0 * SERIES_THRESHOLD * factor / duration
                    for factor in (1.0 - 1e-9, 1.0 + 1e-9))
    left = integrate_unicycle(pose, linear_velocity, below, duration)
    right = integrate_unicycle(pose, linear_velocity, above, duration)
    # The exact map changes by ~|d/domega| * 2e-13 ~ 1e-13 between the two omegas; the
    # series' truncation (x^4 / 120 ~ 1e-18) adds nothing, so any jump would show at 1e-12.
    np.testing.assert_allclose(left, right, rtol=0, atol=1e-12)
    np.testing.assert_allclose(left, unicycle_reference(pose, linear_velocity, below, duration),
                               atol=1e-9)


def test_straight_motion_is_along_the_heading():
    pose = integrate_unicycle([1.0, 2.0, np.pi / 3], 0.5, 0.0, 4.0)
    np.testing.assert_allclose(pose, [1.0 + 2.0 * 0.5, 2.0 + 2.0 * np.sqrt(3) / 2, np.pi / 3],
                               atol=1e-12)
