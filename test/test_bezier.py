"""Tests of Bernstein-Bezier curves and splines (paper, section 4: eqs 41-61)."""

from math import comb

from bezier_truth import eq43_44
import numpy as np
import pytest

from visual_tracking.core import bezier
from visual_tracking.core.bezier import (
    BezierCurve,
    BezierSpline,
    ProjectedReference,
    Waypoint,
)

curve_between = bezier.curve_between
end_control_points = bezier.end_control_points
end_point_derivative = bezier.end_point_derivative


def bernstein_sum(points, lam):
    """Return eq 41 written out: r(lambda) = sum_i C(b, i) lambda^i (1 - lambda)^(b - i) p_i."""
    order = len(points) - 1
    return sum(comb(order, i) * lam ** i * (1.0 - lam) ** (order - i) * np.asarray(points[i])
               for i in range(order + 1))


def motion_properties(velocity, acceleration):
    """Return heading, speed, angular and tangential acceleration from rdot, rddot (45-47)."""
    speed = np.hypot(*velocity)
    return (np.arctan2(velocity[1], velocity[0]), speed,
            (velocity[0] * acceleration[1] - acceleration[0] * velocity[1]) / speed ** 2,
            velocity @ acceleration / speed)


def wrapped(angle):
    """Return the angle wrapped to (-pi, pi]."""
    return np.angle(np.exp(1j * angle))


def random_curve(rng, order, duration):
    """Return a BB curve with random control points in a 500 px square."""
    return BezierCurve(rng.uniform(0.0, 500.0, size=(order + 1, 2)), duration)


@pytest.mark.parametrize('order', [1, 2, 3, 5, 7])
def test_curve_position_is_eq41(order, rng):
    curve = random_curve(rng, order, 2.5)
    times = np.linspace(0.0, 2.5, 11)
    expected = np.array([bernstein_sum(curve.control_points, t / 2.5) for t in times])
    # Sums of ~10 terms of size <= 500 px: round-off ~1e-13 px.
    np.testing.assert_allclose(curve.derivative(times), expected, atol=1e-9)


@pytest.mark.parametrize('order', [3, 5, 6])
@pytest.mark.parametrize('derivative', [1, 2, 3])
def test_curve_derivatives_match_central_differences(order, derivative, rng):
    duration = 1.7
    curve = random_curve(rng, order, duration)
    step = 1e-5 * duration
    times = np.linspace(0.1, duration - 0.1, 9)
    expected = (curve.derivative(times + step, derivative - 1)
                - curve.derivative(times - step, derivative - 1)) / (2.0 * step)
    scale = np.max(np.abs(expected))
    # Truncation step^2 / 6 |r^(k+2)| ~ 1e-10 relative, round-off eps |r^(k-1)| / step ~ 1e-9.
    np.testing.assert_allclose(curve.derivative(times, derivative), expected,
                               atol=1e-7 * scale)


@pytest.mark.parametrize('order', [3, 5, 7])
def test_end_point_derivatives_are_eq43_and_eq44(order, rng):
    duration = 2.0
    curve = random_curve(rng, order, duration)
    for derivative in range(order + 1):
        for at_end, time in ((False, 0.0), (True, duration)):
            expected = eq43_44(curve.control_points, derivative, at_end)
            scale = max(1.0, float(np.max(np.abs(expected))))
            np.testing.assert_allclose(
                end_point_derivative(curve.control_points, derivative, at_end), expected,
                atol=1e-12 * scale)
            # Eq 42: time derivatives are lambda derivatives over Lambda^d.
            np.testing.assert_allclose(curve.derivative(time, derivative),
                                       expected / duration ** derivative, atol=1e-9 * scale)


def random_waypoint(rng):
    """Return a waypoint with arbitrary heading, speed, angular speed and acceleration."""
    return Waypoint(rng.uniform(0.0, 500.0, size=2), rng.uniform(-np.pi, np.pi),
                    rng.uniform(10.0, 60.0), rng.uniform(-0.5, 0.5), rng.uniform(-5.0, 5.0))


@pytest.mark.parametrize('order', [5, 6, 8])
@pytest.mark.parametrize('duration', [1.0, 5.0])
def test_curve_between_waypoints_has_the_wanted_end_motion(order, duration, rng):
    for _ in range(5):
        start, end = random_waypoint(rng), random_waypoint(rng)
        curve = curve_between(start, end, order, duration)
        for waypoint, time in ((start, 0.0), (end, duration)):
            np.testing.assert_allclose(curve.derivative(time), waypoint.position, atol=1e-9)
            heading, speed, angular_speed, acceleration = motion_properties(
                curve.derivative(time, 1), curve.derivative(time, 2))
            # Round-off only (points ~500 px, derivatives exact polynomials): 1e-9.
            assert abs(wrapped(heading - waypoint.heading)) < 1e-9
            assert speed == pytest.approx(waypoint.speed, rel=1e-9)
            assert angular_speed == pytest.approx(waypoint.angular_speed, abs=1e-9)
            assert acceleration == pytest.approx(waypoint.acceleration, abs=1e-8)


def test_start_control_points_are_eqs_52_to_54(rng):
    order, duration = 5, 3.0
    waypoint = random_waypoint(rng)
    p0 = np.asarray(waypoint.position)
    c, s, v = np.cos(waypoint.heading), np.sin(waypoint.heading), waypoint.speed
    p1 = duration * v / order * np.array([c, s]) + p0  # eq 53
    p2 = (duration ** 2 / (order * (order - 1)) * np.array([[c, -v * s], [s, v * c]])
          @ [waypoint.acceleration, waypoint.angular_speed] + 2 * p1 - p0)  # eq 54
    np.testing.assert_allclose(end_control_points(waypoint, order, duration, at_end=False),
                               [p0, p1, p2], atol=1e-9)


def jump(spline, index, derivative):
    """Return right minus left limit of ``derivative`` at the junction after ``index``."""
    left, right = spline.segments[index], spline.segments[index + 1]
    return right.derivative(0.0, derivative) - left.derivative(left.duration, derivative)


@pytest.mark.parametrize('durations', [[5.0] * 5, [2.0, 5.0, 3.5, 1.0, 4.0]])
def test_spline_from_waypoints_is_c2_at_junctions(durations, reference_waypoints):
    spline = BezierSpline.from_waypoints(reference_waypoints, durations)
    delta = 1e-7  # s, just left and right of each break
    for junction in spline.breaks[1:-1]:
        for derivative in range(3):
            after = spline.derivative(junction + delta, derivative)
            before = spline.derivative(junction - delta, derivative)
            # A C^k function moves by at most ~delta |r^(k+1)| on each side (r^(k+1) itself may
            # jump); a broken join would leave a jump of order |r^(k)| (> 1 px/s^2 here).
            slope = max(np.max(np.abs(spline.derivative(junction + side, derivative + 1)))
                        for side in (delta, -delta))
            np.testing.assert_allclose(after, before, atol=2.5 * delta * slope + 1e-9)


@pytest.mark.parametrize('continuity', [0, 1, 2])
def test_spline_from_free_control_points_has_exactly_the_continuity(continuity, rng):
    order, durations = 5, [2.0, 3.0, 1.5]
    free = order - continuity  # points a later segment lists after the implied ones
    points = [rng.uniform(0.0, 500.0, size=(order + 1, 2))]
    points += [rng.uniform(0.0, 500.0, size=(free, 2)) for _ in durations[1:]]
    spline = BezierSpline.from_control_points(points, durations, continuity=continuity)
    for index in range(len(durations) - 1):
        for derivative in range(continuity + 1):
            scale = np.max(np.abs(spline.segments[index].derivative(
                durations[index], derivative)))
            # The implied points are a few products: relative round-off ~1e-13.
            np.testing.assert_allclose(jump(spline, index, derivative), 0.0, atol=1e-10 * scale)
        # The next derivative is not matched: random free points leave a clear jump.
        scale = np.max(np.abs(spline.segments[index].derivative(durations[index],
                                                                continuity + 1)))
        assert np.max(np.abs(jump(spline, index, continuity + 1))) > 1e-3 * scale
        np.testing.assert_allclose(spline.segments[index + 1].control_points[continuity + 1:],
                                   points[index + 1])


@pytest.mark.parametrize('continuity', [0, 1, 2])
def test_spline_accepts_full_lists_that_keep_continuity_and_rejects_others(continuity, rng):
    order, durations = 5, [2.0, 3.0, 1.5]
    points = [rng.uniform(0.0, 500.0, size=(order + 1, 2))]
    points += [rng.uniform(0.0, 500.0, size=(order - continuity, 2)) for _ in durations[1:]]
    spline = BezierSpline.from_control_points(points, durations, continuity=continuity)
    full = [segment.control_points.copy() for segment in spline.segments]
    again = BezierSpline.from_control_points(full, durations, continuity=continuity)
    for segment, expected in zip(again.segments, spline.segments):
        np.testing.assert_allclose(segment.control_points, expected.control_points)
    full[2][continuity] += [3.0, -2.0]  # breaks the last implied point of segment 2
    with pytest.raises(ValueError, match=f'segment 2 breaks C{continuity}'):
        BezierSpline.from_control_points(full, durations, continuity=continuity)


def test_spline_rejects_wrong_point_counts_with_continuity(rng):
    # Order 5 with a C1 join: give 6 points (all) or 4 (free), not 3.
    points = [rng.uniform(size=(6, 2)), rng.uniform(size=(3, 2))]
    with pytest.raises(ValueError, match='segment 1 has 3 points: give 6'):
        BezierSpline.from_control_points(points, [1.0, 1.0], continuity=1)


def test_spline_without_continuity_rejects_a_gap(rng):
    points = [rng.uniform(size=(4, 2)), rng.uniform(size=(4, 2))]
    with pytest.raises(ValueError, match='segment 1 does not start'):
        BezierSpline.from_control_points(points, [1.0, 1.0])


@pytest.mark.parametrize('durations', [[0.0, 1.0], [1.0, 0.0], [-1.0, 1.0], [1.0, -2.0],
                                       [1.0, np.nan]])
def test_spline_rejects_non_positive_durations(durations, rng):
    points = [rng.uniform(size=(6, 2)), rng.uniform(size=(3, 2))]
    with pytest.raises(ValueError, match='duration'):
        BezierSpline.from_control_points(points, durations, continuity=2)


def test_spline_from_waypoints_rejects_non_positive_duration():
    waypoints = [Waypoint([0, 0], 0.0, 1.0), Waypoint([1, 0], 0.0, 1.0)]
    with pytest.raises(ValueError, match='duration'):
        BezierSpline.from_waypoints(waypoints, [0.0])


def test_spline_rejects_mismatched_counts(rng):
    with pytest.raises(ValueError, match='2 segments but 3 durations'):
        BezierSpline.from_control_points([rng.uniform(size=(6, 2))] * 2, [1.0] * 3)
    waypoints = [Waypoint([0, 0], 0.0, 1.0), Waypoint([1, 0], 0.0, 1.0)]
    with pytest.raises(ValueError, match='2 waypoints need 1 durations'):
        BezierSpline.from_waypoints(waypoints, [1.0, 1.0])


@pytest.mark.parametrize('segment', [0, 1])
@pytest.mark.parametrize('bad', [np.nan, np.inf])
def test_spline_rejects_non_finite_points(segment, bad, rng):
    points = [rng.uniform(size=(6, 2)), rng.uniform(size=(3, 2))]
    points[segment][1, 0] = bad
    with pytest.raises(ValueError, match='finite'):
        BezierSpline.from_control_points(points, [1.0, 1.0], continuity=2)


@pytest.mark.parametrize('waypoint', [Waypoint([np.nan, 0.0], 0.0, 1.0),
                                      Waypoint([0.0, 0.0], np.inf, 1.0),
                                      Waypoint([0.0, 0.0], 0.0, 1.0, np.nan)])
def test_waypoint_design_rejects_non_finite_values(waypoint):
    with pytest.raises(ValueError, match='finite'):
        end_control_points(waypoint, 5, 1.0, at_end=False)


def test_waypoint_design_needs_order_five():
    with pytest.raises(ValueError, match='order >= 5'):
        end_control_points(Waypoint([0.0, 0.0], 0.0, 1.0), 4, 1.0, at_end=False)


@pytest.fixture
def floor_spline():
    """Return a C2 floor-frame spline (m) inside the tilted camera's view."""
    return BezierSpline.from_waypoints([
        Waypoint([-0.6, 0.4], 0.3, 0.15, 0.05, 0.0),
        Waypoint([0.2, 1.0], 1.2, 0.2, -0.1, 0.01),
        Waypoint([0.5, 2.0], 2.5, 0.15, 0.2, 0.0),
    ], [5.0, 6.0], order=6)


def test_projected_reference_is_eq61_point_by_point(floor_spline, camera):
    projected = ProjectedReference(floor_spline, camera.homography)
    times = np.linspace(0.0, floor_spline.duration, 37)
    position, _, _ = projected.evaluate(times)
    expected = [camera.project(floor_spline.derivative(t)) for t in times]
    np.testing.assert_allclose(position, expected, atol=1e-9)


def test_projected_reference_derivatives_match_finite_differences(floor_spline, camera):
    projected = ProjectedReference(floor_spline, camera.homography)
    step = 1e-3  # s: truncation step^2 / 12 |p''''| ~ 1e-7 px/s^2; round-off 1e-13 / step^2

    def image(t):
        return camera.project(floor_spline.derivative(t))

    for time in np.linspace(0.5, floor_spline.duration - 0.5, 15):
        _, velocity, acceleration = projected.evaluate(np.array(time))
        np.testing.assert_allclose(velocity, (image(time + step) - image(time - step))
                                   / (2 * step), atol=1e-5)
        np.testing.assert_allclose(
            acceleration, (image(time + step) - 2 * image(time) + image(time - step))
            / step ** 2, atol=1e-5)


def test_projected_reference_rejects_non_finite_homography(floor_spline, homography):
    broken = homography.copy()
    broken[0, 0] = np.nan
    with pytest.raises(ValueError, match='non-finite'):
        ProjectedReference(floor_spline, broken).evaluate(np.array(1.0))


@pytest.mark.parametrize('outside', [-3.0, -1e-9, 1e-9, 10.0])
def test_spline_holds_end_point_at_rest_outside_its_time(outside, reference, floor_spline,
                                                         camera):
    projected = ProjectedReference(floor_spline, camera.homography)
    for trajectory, duration, end_of in ((reference, reference.duration, reference),
                                         (projected, floor_spline.duration, projected)):
        time = outside if outside < 0 else duration + outside
        inside = 0.0 if outside < 0 else duration
        position, velocity, acceleration = trajectory.evaluate(np.array(time))
        np.testing.assert_allclose(position, end_of.evaluate(np.array(inside))[0], atol=1e-6)
        np.testing.assert_array_equal(velocity, [0.0, 0.0])
        np.testing.assert_array_equal(acceleration, [0.0, 0.0])


def test_spline_evaluates_arrays_of_mixed_times(reference):
    times = np.array([[-1.0, 0.0, 7.3], [12.5, 25.0, 30.0]])
    velocity = reference.derivative(times, 1)
    assert velocity.shape == (2, 3, 2)
    expected = [reference.derivative(t, 1) for t in times.ravel()]
    np.testing.assert_allclose(velocity.reshape(-1, 2), expected, atol=1e-12)
    np.testing.assert_array_equal(velocity[0, 0], [0.0, 0.0])
    np.testing.assert_array_equal(velocity[1, 2], [0.0, 0.0])


@pytest.mark.parametrize('radius, rate', [(2.0, 0.5), (50.0, -0.3)])
def test_speed_heading_and_turn_rate_of_a_circle_match_the_closed_form(radius, rate):
    # r(t) = R [cos(W t), sin(W t)]: speed |R W|, heading W t +- pi/2, turn rate W (eqs 45-47).
    time = np.linspace(0.0, 3.0, 7)
    velocity = radius * rate * np.column_stack([-np.sin(rate * time), np.cos(rate * time)])
    acceleration = -radius * rate ** 2 * np.column_stack([np.cos(rate * time),
                                                          np.sin(rate * time)])
    np.testing.assert_allclose(bezier.tangential_velocity(velocity), abs(radius * rate))
    heading = rate * time + np.sign(rate) * np.pi / 2
    np.testing.assert_allclose(np.exp(1j * bezier.curve_heading(velocity)), np.exp(1j * heading),
                               atol=1e-12)
    np.testing.assert_allclose(bezier.angular_velocity(velocity, acceleration), rate)


@pytest.mark.parametrize('order, law_order', [(7, 1), (7, 4), (7, 5), (3, 2)])
def test_a_curve_composed_with_a_polynomial_time_law_is_exactly_a_bb_curve(
        order, law_order, rng):
    # r(lambda(u)) with lambda a polynomial of order m is a polynomial of order b m: its
    # control points, evaluated by eq 41 written out, give r at lambda(u) to rounding.
    points = rng.uniform(0.0, 500.0, size=(order + 1, 2))
    power = rng.uniform(-0.5, 0.5, size=law_order + 1)
    law = bezier.power_to_bernstein(power)
    u = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(bernstein_sum(law, u),
                               sum(a * u ** j for j, a in enumerate(power)), atol=1e-12)
    composed = bezier.composed_control_points(points, law)
    assert composed.shape == (order * law_order + 1, 2)
    lam = sum(a * u ** j for j, a in enumerate(power))
    expected = np.stack([bernstein_sum(points, value) for value in lam])
    actual = np.stack([bernstein_sum(composed, value) for value in u])
    np.testing.assert_allclose(actual, expected, atol=1e-9)
