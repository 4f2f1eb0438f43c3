"""
Analytic error model-predictive control of the double integrator (paper, eqs 17-32).

Each image axis has the error model ``eps(k+1) = A eps(k) + B u_B(k)`` (eq 17-19) with
``eps = x_r - x``, ``x = [p, pdot]``. The plant input is ``u = u_r - u_B``: the reference's
acceleration as feedforward minus the feedback ``u_B``. The model is time invariant, so the
minimiser of eq 28 (eq 32) is a constant linear gain on ``eps(k|k)``; it is computed once.
"""

from __future__ import annotations

import numpy as np

from visual_tracking.core.validation import require_finite, require_positive


def error_model(sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``A``, ``B`` of the discrete error model (eq 19), exact for a held input."""
    ts = require_positive(sample_time, 'sample_time')
    return np.array([[1.0, ts], [0.0, 1.0]]), np.array([[0.5 * ts * ts], [ts]])


def prediction_matrices(a_matrix: np.ndarray, b_matrix: np.ndarray,
                        horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked prediction ``eps_bar = A_bar eps(k|k) + B_bar u_bar`` (eqs 22-26)."""
    n, m = b_matrix.shape
    a_bar = np.vstack([np.linalg.matrix_power(a_matrix, i + 1) for i in range(horizon)])
    b_bar = np.zeros((n * horizon, m * horizon))
    for row in range(horizon):
        for column in range(row + 1):
            block = np.linalg.matrix_power(a_matrix, row - column) @ b_matrix
            b_bar[n * row:n * (row + 1), m * column:m * (column + 1)] = block
    return a_bar, b_bar


class ErrorMPC:
    """
    Receding-horizon law of eq 32 for horizon ``h`` and the weights of eq 20.

    ``state_weight`` is the diagonal of ``Q`` (on position and velocity error, per step
    ``1..h``), ``input_weight`` is ``R``, ``reference_model`` the diagonal of ``A_r`` (eq 31);
    ``A_r = 0`` asks for the error to vanish in one step.
    """

    def __init__(self, sample_time: float, horizon: int, state_weight: np.ndarray,
                 input_weight: float, reference_model: np.ndarray) -> None:
        if int(horizon) != horizon or horizon < 1:
            raise ValueError(f'horizon must be an integer >= 1, got {horizon}')
        q_diagonal = require_finite(np.asarray(state_weight, dtype=float), 'Q')
        a_r_diagonal = require_finite(np.asarray(reference_model, dtype=float), 'A_r')
        if q_diagonal.shape != (2,) or np.any(q_diagonal < 0.0) or not np.any(q_diagonal > 0):
            raise ValueError(f'Q must be 2 non-negative weights, not all zero, got {state_weight}')
        if a_r_diagonal.shape != (2,):
            raise ValueError(f'A_r must be the 2 diagonal entries, got {reference_model}')
        r_weight = require_positive(input_weight, 'R')
        self.horizon = int(horizon)
        self.a_matrix, self.b_matrix = error_model(sample_time)
        self.a_bar, self.b_bar = prediction_matrices(self.a_matrix, self.b_matrix, self.horizon)
        self.q_bar = np.kron(np.eye(self.horizon), np.diag(q_diagonal))  # eq 30
        self.r_bar = r_weight * np.eye(self.horizon)
        a_r = np.diag(a_r_diagonal)
        # eq 31: the wanted error decays as A_r^i eps(k|k) over the horizon.
        self.a_r_bar = np.vstack([np.linalg.matrix_power(a_r, i + 1) for i in range(self.horizon)])
        hessian = self.b_bar.T @ self.q_bar @ self.b_bar + self.r_bar
        # eq 32: u_bar = (B'QB + R)^-1 B'Q (A_r_bar - A_bar) eps(k|k).
        wanted = self.a_r_bar - self.a_bar
        with np.errstate(all='ignore'):
            self.sequence_gain = np.linalg.solve(hessian, self.b_bar.T @ self.q_bar @ wanted)
        if not np.all(np.isfinite(self.sequence_gain)):
            raise ValueError(f'Q, R and horizon {horizon} give a non-finite MPC gain '
                             '(weights too far apart for floating point)')
        # Receding horizon: only u_B(k|k) is applied.
        self.gain = self.sequence_gain[0].copy()
        self._gain_position, self._gain_velocity = self.gain.tolist()

    def input_sequence(self, error_state: np.ndarray) -> np.ndarray:
        """Optimal ``u_bar_B(k)`` (eq 32) for one axis' error state ``[e, edot]``, shape (h,)."""
        return self.sequence_gain @ np.asarray(error_state, dtype=float)

    def cost(self, error_state: np.ndarray, inputs: np.ndarray) -> float:
        """Cost of eq 28 for an input sequence (eq 29: tracking the decaying reference error)."""
        state = np.asarray(error_state, dtype=float)
        predicted = self.a_bar @ state + self.b_bar @ np.asarray(inputs, dtype=float)
        deviation = self.a_r_bar @ state - predicted
        return float(deviation @ self.q_bar @ deviation + inputs @ self.r_bar @ inputs)

    def feedback(self, position_error: float, velocity_error: float) -> float:
        """``u_B(k) = [I 0 ... 0] u_bar_B(k)`` (px/s^2) for one axis' error ``[e, edot]``."""
        return self._gain_position * position_error + self._gain_velocity * velocity_error
