"""Tests of the delayed-measurement Kalman filter (paper, section 3.3: eqs 33-40)."""

import copy

import filterpy.kalman
import numpy as np
import pytest
from scipy.stats import chi2

from visual_tracking.core.estimator import DelayedKalmanFilter

#: The paper's tuning (eq 63) at Ts = 0.1 s: N = 3 px^2, V = P0 = diag(0.05, 0.5).
SAMPLE_TIME = 0.1
NOISE = 3.0
PROCESS = (0.05, 0.5)
INITIAL = (0.05, 0.5)
A = np.array([[1.0, SAMPLE_TIME], [0.0, 1.0]])
B = np.array([[0.5 * SAMPLE_TIME ** 2], [SAMPLE_TIME]])


class ReferenceFilter:
    """Two filterpy filters (one per image axis), kept at the sample of their last update."""

    def __init__(self, position, velocity):
        self.axes = []
        for axis in range(2):
            kf = filterpy.kalman.KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
            kf.F, kf.B, kf.H = A.copy(), B.copy(), np.array([[1.0, 0.0]])
            kf.Q, kf.R, kf.P = np.diag(PROCESS), np.array([[NOISE]]), np.diag(INITIAL)
            kf.x = np.array([[position[axis]], [velocity[axis]]])
            self.axes.append(kf)
        self.sample = 0

    def predict(self, inputs):
        """Predict one sample forward with the input ``inputs[self.sample]`` (zero if none)."""
        u = inputs.get(self.sample, (0.0, 0.0))
        for axis, kf in enumerate(self.axes):
            kf.predict(u=np.array([[u[axis]]]))
        self.sample += 1

    def update(self, measurement):
        for axis, kf in enumerate(self.axes):
            kf.update(np.array([[measurement[axis]]]))

    def predicted_to(self, sample, inputs):
        """Return state (position, velocity) and covariance of a copy predicted to ``sample``."""
        other = copy.deepcopy(self)
        while other.sample < sample:
            other.predict(inputs)
        position = np.array([kf.x[0, 0] for kf in other.axes])
        velocity = np.array([kf.x[1, 0] for kf in other.axes])
        return position, velocity, other.axes[0].P.copy()


def assert_present_matches(estimator, truth, sample, inputs):
    """Check the present estimate and covariance against the reference filter predicted."""
    position, velocity = estimator.present(sample)
    expected_position, expected_velocity, expected_covariance = truth.predicted_to(sample,
                                                                                   inputs)
    np.testing.assert_allclose(position, expected_position, **TOLERANCE)
    np.testing.assert_allclose(velocity, expected_velocity, **TOLERANCE)
    np.testing.assert_allclose(estimator.present_covariance(sample), expected_covariance,
                               **TOLERANCE)


def make_filter(position=(100.0, 200.0), velocity=(10.0, -5.0), max_delay_steps=20):
    estimator = DelayedKalmanFilter(SAMPLE_TIME, NOISE, PROCESS, INITIAL, max_delay_steps)
    estimator.reset(0, position, velocity)
    return estimator


def random_run(rng, steps):
    """Return inputs (dict sample -> (u, v) px/s^2) and measurements (steps x 2 px)."""
    inputs = {k: tuple(rng.normal(0.0, 20.0, size=2)) for k in range(steps)}
    measurements = 100.0 + np.cumsum(rng.normal(0.0, 3.0, size=(steps, 2)), axis=0)
    return inputs, measurements


# Same algebra in a different order of floating-point operations: agreement to ~1e-12 of
# values ~1e2, so 1e-9 leaves room and still catches any modelling difference.
TOLERANCE = {'rtol': 1e-9, 'atol': 1e-9}


def test_undelayed_estimates_equal_filterpy_step_by_step(rng):
    steps = 60
    inputs, measurements = random_run(rng, steps)
    estimator = make_filter()
    truth = ReferenceFilter((100.0, 200.0), (10.0, -5.0))
    for k in range(steps):
        if k > 0:
            truth.predict(inputs)
        truth.update(measurements[k])
        assert estimator.correct(k, measurements[k])
        position, velocity = estimator.present(k)
        np.testing.assert_allclose(position, [kf.x[0, 0] for kf in truth.axes], **TOLERANCE)
        np.testing.assert_allclose(velocity, [kf.x[1, 0] for kf in truth.axes], **TOLERANCE)
        np.testing.assert_allclose(estimator.present_covariance(k), truth.axes[0].P,
                                   **TOLERANCE)
        estimator.record_input(k, inputs[k])


@pytest.mark.parametrize('delay', [1, 2, 5])
def test_delayed_present_estimate_is_undelayed_filter_predicted_forward(delay, rng):
    steps = 60
    inputs, measurements = random_run(rng, steps)
    estimator = make_filter()
    truth = ReferenceFilter((100.0, 200.0), (10.0, -5.0))
    for k in range(steps):
        if k >= delay:  # eq 33-35 at k_d = k - d, then eqs 36-38 to the present
            assert estimator.correct(k - delay, measurements[k - delay])
            while truth.sample < k - delay:
                truth.predict(inputs)
            truth.update(measurements[k - delay])
        assert estimator.delayed_sample == max(0, k - delay)
        assert_present_matches(estimator, truth, k, inputs)
        estimator.record_input(k, inputs[k])


def test_variable_delay_uses_newer_samples_like_the_undelayed_filter(rng):
    steps = 80
    inputs, measurements = random_run(rng, steps)
    delays = rng.integers(0, 5, size=steps)  # per measurement, so some overtake others
    arrivals = {}
    for sample, delay in enumerate(delays):
        arrivals.setdefault(sample + delay, []).append(sample)
    estimator = make_filter()
    truth = ReferenceFilter((100.0, 200.0), (10.0, -5.0))
    newest_used, used = -1, 0
    for k in range(steps):
        for sample in sorted(arrivals.get(k, [])):
            expected_use = sample > newest_used  # older than a used sample: refused
            assert estimator.correct(sample, measurements[sample]) == expected_use
            if expected_use:
                while truth.sample < sample:
                    truth.predict(inputs)
                truth.update(measurements[sample])
                newest_used, used = sample, used + 1
        assert_present_matches(estimator, truth, k, inputs)
        estimator.record_input(k, inputs[k])
    assert 0.5 * steps < used < steps  # the schedule did exercise both cases


def test_measurements_between_samples_use_the_fractional_step_model(rng):
    """Frames between control samples: A(delta), B(delta) and V delta / Ts (module doc)."""
    steps = 30
    inputs, measurements = random_run(rng, steps)
    offsets = rng.uniform(0.05, 0.95, size=steps)  # capture time (k + offset) Ts
    estimator = make_filter()
    axes = ReferenceFilter((100.0, 200.0), (10.0, -5.0)).axes
    time = 0.0

    def predict_to(end):
        nonlocal time
        while time < end - 1e-12:
            sample = int(np.floor(time / SAMPLE_TIME + 1e-9))
            step = min((sample + 1) * SAMPLE_TIME, end) - time
            for axis, kf in enumerate(axes):
                kf.predict(u=np.array([[inputs[sample][axis]]]),
                           B=np.array([[0.5 * step ** 2], [step]]),
                           F=np.array([[1.0, step], [0.0, 1.0]]),
                           Q=np.diag(PROCESS) * step / SAMPLE_TIME)
            time += step

    for k in range(steps):
        if k >= 2:  # the frame captured during sample k - 2 arrives now
            captured = (k - 2 + offsets[k - 2]) * SAMPLE_TIME
            assert estimator.correct_at(captured, measurements[k - 2])
            predict_to(captured)
            for axis, kf in enumerate(axes):
                kf.update(np.array([[measurements[k - 2][axis]]]))
        saved = time, copy.deepcopy(axes)
        predict_to(k * SAMPLE_TIME)
        position, velocity = estimator.present(k)
        np.testing.assert_allclose(position, [kf.x[0, 0] for kf in axes], **TOLERANCE)
        np.testing.assert_allclose(velocity, [kf.x[1, 0] for kf in axes], **TOLERANCE)
        np.testing.assert_allclose(estimator.present_covariance(k), axes[0].P, **TOLERANCE)
        time, axes = saved
        estimator.record_input(k, inputs[k])


def test_skipped_inputs_hold_the_previous_one(rng):
    inputs, measurements = random_run(rng, 12)
    held = dict(inputs)
    for sample in (4, 5, 9):  # the controller missed these steps: the robot kept u(k-1)
        held[sample] = held[sample - 1]
    estimator = make_filter()
    truth = ReferenceFilter((100.0, 200.0), (10.0, -5.0))
    for k in range(12):
        if k not in (4, 5, 9):
            estimator.record_input(k, inputs[k])
    assert estimator.correct(11, measurements[11])
    while truth.sample < 11:
        truth.predict(held)
    truth.update(measurements[11])
    position, velocity, _ = truth.predicted_to(12, held)
    np.testing.assert_allclose(estimator.present(12)[0], position, **TOLERANCE)
    np.testing.assert_allclose(estimator.present(12)[1], velocity, **TOLERANCE)


def test_present_estimate_errors_are_consistent_with_the_covariance_at_delay_two(rng):
    """Monte Carlo on the filter's own model: NEES of the present estimate ~ chi2(2)."""
    runs, steps, delay, checked = 300, 40, 2, (10, 39)
    process_sd, noise_sd = np.sqrt(PROCESS), np.sqrt(NOISE)
    nees = dict.fromkeys(checked, 0.0)
    for _ in range(runs):
        estimate0 = np.array([[100.0, 200.0], [10.0, -5.0]])  # rows: position, velocity
        state = estimate0 + np.sqrt(INITIAL)[:, None] * rng.standard_normal((2, 2))
        inputs = {k: tuple(rng.normal(0.0, 20.0, size=2)) for k in range(steps)}
        measurements = []
        estimator = make_filter(estimate0[0], estimate0[1])
        for k in range(steps):
            measurements.append(state[0] + noise_sd * rng.standard_normal(2))
            if k >= delay:
                estimator.correct(k - delay, measurements[k - delay])
            if k in nees:
                position, velocity = estimator.present(k)
                information = np.linalg.inv(estimator.present_covariance(k))
                for axis in range(2):
                    error = state[:, axis] - [position[axis], velocity[axis]]
                    nees[k] += error @ information @ error
            estimator.record_input(k, inputs[k])
            # Truth: the model of eqs 17-19 with process noise V (F = I) per sample.
            state = A @ state + B @ np.array([inputs[k]]) + (
                process_sd[:, None] * rng.standard_normal((2, 2)))
    for k in checked:
        # A consistent filter makes the summed NEES of 2 runs x axes x 2 states chi2 with
        # 4 * runs degrees of freedom; accept its central 99.9 % (NEES / dof in 0.87..1.14).
        # Measured 1.006 (k=10) and 1.047 (k=39); with the true noise at 2 N it is 1.27/1.39.
        low, high = chi2.ppf([0.0005, 0.9995], df=4 * runs)
        assert low < nees[k] < high, f'NEES / dof at k={k}: {nees[k] / (4 * runs):.3f}'


def test_out_of_order_and_duplicate_measurements_are_refused():
    estimator = make_filter()
    for k in range(8):
        estimator.record_input(k, (1.0, -1.0))
    assert estimator.correct(5, (110.0, 195.0))
    before = estimator.present(8), estimator.present_covariance(8)
    assert not estimator.correct(5, (111.0, 196.0))  # duplicate
    assert not estimator.correct(4, (109.0, 196.0))  # older than the one used
    after = estimator.present(8), estimator.present_covariance(8)
    np.testing.assert_array_equal(np.concatenate(before[0]), np.concatenate(after[0]))
    np.testing.assert_array_equal(before[1], after[1])
    assert estimator.correct(6, (111.0, 194.0))
    with pytest.raises(ValueError, match='before the newest measurement'):
        estimator.present(5)  # the past before the delayed estimate is no longer known


def test_measurement_older_than_the_kept_inputs_is_refused():
    estimator = make_filter(max_delay_steps=20)
    for k in range(31):
        estimator.record_input(k, (0.5, 0.5))
    # At step 31 inputs 0..30 are known: sample 10 is 21 samples old, sample 11 is 20.
    assert not estimator.correct(10, (100.0, 200.0))
    assert estimator.correct(11, (100.0, 200.0))


def test_long_gap_keeps_predicting_and_refuses_stale_measurements(rng):
    inputs, _ = random_run(rng, 40)
    estimator = make_filter(max_delay_steps=5)
    truth = ReferenceFilter((100.0, 200.0), (10.0, -5.0))
    for k in range(40):
        position, velocity = estimator.present(k)
        expected_position, expected_velocity, _ = truth.predicted_to(k, inputs)
        np.testing.assert_allclose(position, expected_position, **TOLERANCE)
        np.testing.assert_allclose(velocity, expected_velocity, **TOLERANCE)
        estimator.record_input(k, inputs[k])
    assert estimator.delayed_sample >= 40 - 1 - 5
    assert not estimator.correct(20, (100.0, 200.0))


@pytest.mark.parametrize('measurement', [(np.nan, 1.0), (1.0, np.inf), (-np.inf, np.nan)])
def test_non_finite_measurement_raises(measurement):
    with pytest.raises(ValueError, match='finite'):
        make_filter().correct(0, measurement)


@pytest.mark.parametrize('acceleration', [(np.nan, 0.0), (0.0, np.inf)])
def test_non_finite_input_is_rejected_before_it_poisons_the_estimate(acceleration):
    estimator = make_filter()
    with pytest.raises(ValueError, match='finite'):
        estimator.record_input(0, acceleration)


@pytest.mark.parametrize('arguments', [
    {'sample_time': 0.0}, {'measurement_variance': -1.0}, {'process_covariance': (0.1,)},
    {'process_covariance': (-0.1, 0.5)}, {'initial_covariance': (np.nan, 0.5)},
    {'max_delay_steps': -1}, {'max_delay_steps': 1.5},
])
def test_invalid_tuning_is_rejected(arguments):
    settings = {'sample_time': SAMPLE_TIME, 'measurement_variance': NOISE,
                'process_covariance': PROCESS, 'initial_covariance': INITIAL}
    settings.update(arguments)
    with pytest.raises(ValueError):
        DelayedKalmanFilter(**settings)
