"""Tests of the analytic error model-predictive controller (paper, section 3.2: eqs 17-32)."""

import numpy as np
import pytest
from scipy.optimize import least_squares

from visual_tracking.core import mpc

SAMPLE_TIME = 0.1
#: The paper's weights (eq 62): Q = diag(1, 0.1), R = 0.001, A_r = diag(0.65, 0.65).
PAPER_Q = (1.0, 0.1)
PAPER_R = 0.001
PAPER_A_R = (0.65, 0.65)


def residuals_eq20(error_state, inputs, sample_time, q_diagonal, r_weight, a_r_diagonal):
    """
    Return eq 20 as a sum of squares, by simulating eq 17 forward.

    Per step ``sqrt(Q) (eps_r - eps)`` and ``sqrt(R) u``, with the reference error decaying as
    ``eps_r(k + i) = A_r^i eps(k)`` (eq 31); eq 20 is the sum of their squares.
    """
    a = np.array([[1.0, sample_time], [0.0, 1.0]])  # eq 19
    b = np.array([0.5 * sample_time ** 2, sample_time])
    state, wanted = np.asarray(error_state, dtype=float), np.asarray(error_state, dtype=float)
    terms = []
    for u in inputs:
        state = a @ state + b * u
        wanted = np.asarray(a_r_diagonal) * wanted
        terms += list(np.sqrt(q_diagonal) * (wanted - state)) + [np.sqrt(r_weight) * u]
    return np.array(terms)


def cost_eq20(*arguments):
    """Return eq 20: the sum of the squared residuals."""
    return float(np.sum(residuals_eq20(*arguments) ** 2))


@pytest.mark.parametrize('horizon', range(1, 11))
@pytest.mark.parametrize('a_r', [PAPER_A_R, (0.0, 0.0), (0.9, 0.3)])
def test_input_sequence_minimises_eq20(horizon, a_r, rng):
    controller = mpc.ErrorMPC(SAMPLE_TIME, horizon, PAPER_Q, PAPER_R, a_r)
    for _ in range(3):
        error_state = rng.normal(size=2) * [5.0, 20.0]  # px, px/s
        result = least_squares(
            lambda inputs, state=error_state: residuals_eq20(state, inputs, SAMPLE_TIME,
                                                             PAPER_Q, PAPER_R, a_r),
            np.zeros(horizon), method='lm', xtol=1e-15, ftol=1e-15, gtol=1e-15)
        optimum = controller.input_sequence(error_state)
        # A linear least-squares problem solved numerically: the forward-difference Jacobian
        # (~1e-8 relative) times the conditioning of the normal equations (R = 1e-3 against
        # B'QB) leaves <= 8e-7 relative (measured); any modelling slip would be O(1).
        np.testing.assert_allclose(optimum, result.x, rtol=1e-5,
                                   atol=1e-5 * np.max(np.abs(result.x)))
        own = cost_eq20(error_state, optimum, SAMPLE_TIME, PAPER_Q, PAPER_R, a_r)
        assert own <= cost_eq20(error_state, result.x, SAMPLE_TIME, PAPER_Q, PAPER_R, a_r) * (
            1 + 1e-9)
        assert controller.cost(error_state, optimum) == pytest.approx(own, rel=1e-9)
        # Only the first input is applied (receding horizon).
        applied = controller.feedback(error_state[0], error_state[1])
        assert applied == pytest.approx(optimum[0], rel=1e-12)


def test_one_step_gain_with_zero_reference_model_is_closed_form():
    # h = 1, A_r = 0: minimise (A e + B u)' Q (A e + B u) + R u^2, so
    # u = -(B' Q B + R)^-1 B' Q A e: a deadbeat-like gain on position and velocity error.
    ts, q, r = SAMPLE_TIME, np.diag(PAPER_Q), PAPER_R
    a = np.array([[1.0, ts], [0.0, 1.0]])
    b = np.array([[ts * ts / 2], [ts]])
    expected = -np.linalg.solve(b.T @ q @ b + r, b.T @ q @ a)[0]
    controller = mpc.ErrorMPC(ts, 1, PAPER_Q, PAPER_R, (0.0, 0.0))
    np.testing.assert_allclose(controller.gain, expected, rtol=1e-12)


def test_error_model_is_exact_discretisation_of_double_integrator():
    # eq 19 is exact for a held input: p(T) = p + T pdot + T^2 u / 2, pdot(T) = pdot + T u.
    a, b = mpc.error_model(0.25)
    np.testing.assert_array_equal(a, [[1.0, 0.25], [0.0, 1.0]])
    np.testing.assert_array_equal(b, [[0.03125], [0.25]])


@pytest.mark.parametrize('horizon', range(1, 11))
def test_closed_loop_error_dynamics_are_stable_with_paper_weights(horizon):
    controller = mpc.ErrorMPC(SAMPLE_TIME, horizon, PAPER_Q, PAPER_R, PAPER_A_R)
    a, b = mpc.error_model(SAMPLE_TIME)
    closed_loop = a + b @ controller.gain[None, :]
    # eps(k+1) = (A + B K) eps(k): all eigenvalues strictly inside the unit circle.
    assert np.max(np.abs(np.linalg.eigvals(closed_loop))) < 1.0


def test_closed_loop_error_decays_in_simulation():
    controller = mpc.ErrorMPC(SAMPLE_TIME, 5, PAPER_Q, PAPER_R, PAPER_A_R)
    a, b = mpc.error_model(SAMPLE_TIME)
    state = np.array([10.0, -5.0])
    for _ in range(100):
        state = a @ state + b[:, 0] * controller.feedback(state[0], state[1])
    assert np.max(np.abs(state)) < 1e-6 * 10.0


@pytest.mark.parametrize('arguments', [
    {'horizon': 0}, {'horizon': -2}, {'horizon': 2.5},
    {'state_weight': (-1.0, 0.1)}, {'state_weight': (0.0, 0.0)}, {'state_weight': (1.0,)},
    {'state_weight': (np.nan, 0.1)},
    {'input_weight': 0.0}, {'input_weight': -0.001}, {'input_weight': np.inf},
    {'reference_model': (0.65,)}, {'reference_model': (0.65, np.nan)},
    {'sample_time': 0.0}, {'sample_time': -0.1},
])
def test_invalid_horizon_or_weights_are_rejected(arguments):
    settings = {'sample_time': SAMPLE_TIME, 'horizon': 5, 'state_weight': PAPER_Q,
                'input_weight': PAPER_R, 'reference_model': PAPER_A_R}
    settings.update(arguments)
    with pytest.raises(ValueError):
        mpc.ErrorMPC(**settings)
