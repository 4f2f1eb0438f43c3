"""Performance criteria of the paper's experiments (eqs 64-65)."""

from __future__ import annotations

import numpy as np


def tracking_errors(reference: np.ndarray, position: np.ndarray) -> dict[str, float]:
    """
    ``SSE = sqrt(sum e_u^2 + e_v^2)`` and ``SAE = sum sqrt(e_u^2 + e_v^2)`` (eq 64), px.

    ``reference`` and ``position`` are K x 2 image points at the samples ``k = 1..K``.
    """
    error = np.asarray(reference, dtype=float) - np.asarray(position, dtype=float)
    distance = np.hypot(error[:, 0], error[:, 1])
    return {'SSE': float(np.sqrt(np.sum(distance ** 2))), 'SAE': float(np.sum(distance))}


def input_effort(command: np.ndarray) -> tuple[float, float]:
    """``SSdU = sqrt(sum (c(k) - c(k-1))^2)`` and ``SAdU = sum |c(k) - c(k-1)|`` (eq 65)."""
    increments = np.diff(np.asarray(command, dtype=float))
    return float(np.sqrt(np.sum(increments ** 2))), float(np.sum(np.abs(increments)))


def paper_metrics(reference: np.ndarray, position: np.ndarray, linear_velocity: np.ndarray,
                  angular_velocity: np.ndarray) -> dict[str, float]:
    """Compute the criteria of Tables 1-3: SSE, SAE (px), SSdU/SAdU of v (m/s), omega (1/s)."""
    metrics = tracking_errors(reference, position)
    metrics['SSdU_v'], metrics['SAdU_v'] = input_effort(linear_velocity)
    metrics['SSdU_w'], metrics['SAdU_w'] = input_effort(angular_velocity)
    return metrics
