"""The quintic Hermite reference that carries a spline between nodes (core/hermite.py)."""

import numpy as np
import pytest

from visual_tracking.core.bezier import BezierSpline
from visual_tracking.core.hermite import HermiteReference, knot_times

#: A C2 order-5 image spline of two segments with unequal durations (px, s); the second
#: lists only its free points after the join.
POINTS = [[[100.0, 400.0], [140.0, 390.0], [185.0, 370.0], [230.0, 360.0], [280.0, 350.0],
           [320.0, 340.0]],
          [[470.0, 250.0], [500.0, 180.0], [470.0, 110.0]]]


def spline():
    return BezierSpline.from_control_points(POINTS, [5.0, 3.0], continuity=2)


def sampled(reference, spacing):
    times = knot_times(reference.duration, spacing, reference.breaks)
    position, velocity, acceleration = reference.evaluate(times)
    return HermiteReference(times, position, velocity, acceleration)


def test_an_order_5_spline_is_reproduced_exactly_with_knots_at_its_breaks():
    reference = spline()
    rebuilt = sampled(reference, spacing=1.7)
    times = np.linspace(-0.5, reference.duration + 0.5, 2001)
    for own, copy in zip(reference.evaluate(times), rebuilt.evaluate(times)):
        assert copy == pytest.approx(own, abs=1e-9)


def test_without_a_knot_at_a_break_it_is_only_an_approximation():
    # The docstring's condition matters: a knot interval across a segment break holds two
    # quintics, which one quintic cannot reproduce.
    reference = spline()
    times = np.array([0.0, 2.0, 6.0, 8.0])  # no knot at the break at 5 s
    position, velocity, acceleration = reference.evaluate(times)
    rebuilt = HermiteReference(times, position, velocity, acceleration)
    probe = np.linspace(2.0, 8.0, 601)
    assert np.max(np.abs(rebuilt.evaluate(probe)[0] - reference.evaluate(probe)[0])) > 1e-3


def test_knots_on_one_nanosecond_stamp_are_one_knot():
    # A stop ahead and the plan from rest after it, spliced at 2.0 s each (1e-15 s apart):
    # the controller refused the reference ("knot times must increase strictly").
    knots = knot_times(4.0, 0.5, [1.3, 2.0, 2.0 + 1e-15, 3.0 - 1e-12, 4.0 - 1e-10])
    np.testing.assert_allclose(knots, [0.0, 0.5, 1.0, 1.3, 1.5, 2.0, 2.5, 3.0 - 1e-12, 3.5,
                                       4.0], rtol=0, atol=1e-15)
    assert knots[-1] == 4.0
    stamps = np.round(knots * 1e9).astype(np.int64)
    assert np.all(np.diff(stamps) > 0)
