"""Tests of the paper's performance criteria (eqs 64-65) on hand-computed arrays."""

import numpy as np
import pytest

from visual_tracking.core.metrics import input_effort, paper_metrics, tracking_errors

REFERENCE = np.array([[0.0, 0.0], [3.0, 4.0], [1.0, 1.0], [-2.0, 0.0]])
POSITION = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 2.0], [0.0, 0.0]])
# Per-sample distances |r - p|: 0, 5, 1, 2.
SSE = np.sqrt(0.0 + 25.0 + 1.0 + 4.0)
SAE = 0.0 + 5.0 + 1.0 + 2.0

LINEAR = np.array([1.0, 3.0, 0.0, 0.5])  # increments 2, -3, 0.5
ANGULAR = np.array([-1.0, -1.0, 1.0])  # increments 0, 2


def test_tracking_errors_are_eq64():
    errors = tracking_errors(REFERENCE, POSITION)
    assert errors['SSE'] == pytest.approx(SSE, rel=1e-15)
    assert errors['SAE'] == pytest.approx(SAE, rel=1e-15)


def test_input_effort_is_eq65():
    assert input_effort(LINEAR) == pytest.approx((np.sqrt(4.0 + 9.0 + 0.25), 5.5), rel=1e-15)
    assert input_effort(ANGULAR) == pytest.approx((2.0, 2.0), rel=1e-15)


def test_constant_command_and_perfect_tracking_cost_nothing():
    assert tracking_errors(REFERENCE, REFERENCE) == {'SSE': 0.0, 'SAE': 0.0}
    assert input_effort([0.3, 0.3, 0.3]) == (0.0, 0.0)


def test_paper_metrics_gathers_the_six_criteria():
    metrics = paper_metrics(REFERENCE, POSITION, LINEAR, ANGULAR)
    assert metrics == pytest.approx({'SSE': SSE, 'SAE': SAE,
                                     'SSdU_v': np.sqrt(13.25), 'SAdU_v': 5.5,
                                     'SSdU_w': 2.0, 'SAdU_w': 2.0}, rel=1e-15)
