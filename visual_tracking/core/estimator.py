"""Kalman filter for image measurements that arrive ``d`` samples late (paper, eqs 33-40).

Each image axis is the double integrator ``x(k+1) = A x(k) + B u(k)``, ``x = [p, pdot]``
(px, px/s), ``u`` the linearised input (px/s^2) and ``y = C x`` (eq 17-19). The filter keeps a
*delayed* estimate at the sample ``j`` of the newest measurement it has used and the inputs
applied since. A measurement of sample ``m >= j`` moves the delayed estimate from ``j`` to
``m`` (eqs 39-40, prediction only: those samples had no measurement), corrects it (eqs 33-35)
and the present estimate is predicted from ``m`` to now through the stored inputs
(eqs 36-38). A constant ``d`` reproduces the paper's filter; a ``d`` that varies from frame to
frame, or lost frames, are handled by the same steps, the delay being given per measurement.

The paper filters the error ``eps = x_r - x``; since ``x_r`` is known exactly that is the
same filter, written here on ``x`` so that the reference need not be a double integrator.

Both axes have the same model, noise and measurement times, so they share one 2x2
covariance; the update is written out in scalars because it runs in every control step
(filterpy's ``KalmanFilter`` is the independent reference in the tests).
"""

from __future__ import annotations

import math

import numpy as np

from visual_tracking.core.validation import require_finite, require_positive


class DelayedKalmanFilter:
    """Delayed-measurement Kalman filter on ``[u, udot]`` and ``[v, vdot]``.

    ``measurement_variance`` is ``N`` (px^2, per axis), ``process_covariance`` the diagonal
    of ``V`` (px^2, px^2/s^2, per sample, entering through ``F = I``), ``initial_covariance``
    the diagonal of ``P(0)``. Measurements more than ``max_delay_steps`` samples old are
    refused: the inputs before them are no longer kept.
    """

    def __init__(self, sample_time: float, measurement_variance: float,
                 process_covariance: np.ndarray, initial_covariance: np.ndarray,
                 max_delay_steps: int = 20) -> None:
        self.sample_time = require_positive(sample_time, 'sample_time')
        self.measurement_variance = require_positive(measurement_variance, 'N')
        process = require_finite(np.asarray(process_covariance, dtype=float), 'V')
        initial = require_finite(np.asarray(initial_covariance, dtype=float), 'P0')
        if process.shape != (2,) or np.any(process < 0.0):
            raise ValueError(f'V must be 2 non-negative variances, got {process_covariance}')
        if initial.shape != (2,) or np.any(initial < 0.0):
            raise ValueError(f'P0 must be 2 non-negative variances, got {initial_covariance}')
        if int(max_delay_steps) != max_delay_steps or max_delay_steps < 0:
            raise ValueError(f'max_delay_steps must be an integer >= 0, got {max_delay_steps}')
        self.process_covariance = (float(process[0]), float(process[1]))
        self.initial_covariance = (float(initial[0]), float(initial[1]))
        self.max_delay_steps = int(max_delay_steps)
        self.reset(0, (0.0, 0.0), (0.0, 0.0))

    def reset(self, sample: int, position: np.ndarray, velocity: np.ndarray) -> None:
        """Start at ``sample`` from ``position`` (px) and ``velocity`` (px/s), covariance P0."""
        require_finite(np.asarray([position, velocity], dtype=float), 'initial state')
        self._sample = int(sample)
        self._corrected = False
        self._position = [float(position[0]), float(position[1])]
        self._velocity = [float(velocity[0]), float(velocity[1])]
        p0, p1 = self.initial_covariance
        self._covariance = [p0, 0.0, p1]
        self._inputs: dict[int, tuple[float, float]] = {}

    @property
    def delayed_sample(self) -> int:
        """Sample ``j`` of the delayed estimate."""
        return self._sample

    def record_input(self, sample: int, acceleration: np.ndarray) -> None:
        """Remember the input ``u(sample)`` (px/s^2 per axis) applied over that sample."""
        self._inputs[int(sample)] = (float(acceleration[0]), float(acceleration[1]))

    def correct(self, sample: int, measurement: np.ndarray) -> bool:
        """Use the measured image position (px) of ``sample``; False if it is too old.

        Too old means before the delayed estimate, a second measurement of an already
        corrected sample, or more than ``max_delay_steps`` before the newest input.
        """
        measured_u, measured_v = float(measurement[0]), float(measurement[1])
        if not (math.isfinite(measured_u) and math.isfinite(measured_v)):
            raise ValueError(f'measurement must be finite, got {measurement!r}')
        sample = int(sample)
        newest = max(self._inputs, default=self._sample - 1)
        if sample < self._sample or (sample == self._sample and self._corrected):
            return False
        if newest - sample >= self.max_delay_steps:
            return False
        while self._sample < sample:
            self._predict_delayed()
        self._update(measured_u, measured_v)
        return True

    def present(self, sample: int) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity estimate at ``sample`` (eqs 36-38).

        If no measurement came for more than ``max_delay_steps`` samples, the delayed estimate
        is first carried forward by prediction alone, so it never falls further behind.
        """
        pu, pv, vu, vv = self.present_state(sample)
        return np.array([pu, pv]), np.array([vu, vv])

    def present_state(self, sample: int) -> tuple[float, float, float, float]:
        """:meth:`present` as scalars ``(u, v, udot, vdot)``, for the control step."""
        sample = int(sample)
        while sample - self._sample > self.max_delay_steps:
            self._predict_delayed()
        ts = self.sample_time
        pu, pv = self._position
        vu, vv = self._velocity
        for past in range(self._sample, sample):
            au, av = self._inputs.get(past, (0.0, 0.0))
            pu += ts * vu + 0.5 * ts * ts * au
            pv += ts * vv + 0.5 * ts * ts * av
            vu += ts * au
            vv += ts * av
        return pu, pv, vu, vv

    def present_covariance(self, sample: int) -> np.ndarray:
        """Covariance (2x2, shared by both axes) of the estimate at ``sample``."""
        p00, p01, p11 = self._covariance
        for _ in range(self._sample, int(sample)):
            p00, p01, p11 = self._predicted_covariance(p00, p01, p11)
        return np.array([[p00, p01], [p01, p11]])

    def _predicted_covariance(self, p00: float, p01: float,
                              p11: float) -> tuple[float, float, float]:
        """``A P A^T + F V F^T`` with ``F = I`` (eq 40)."""
        ts = self.sample_time
        return (p00 + 2.0 * ts * p01 + ts * ts * p11 + self.process_covariance[0],
                p01 + ts * p11,
                p11 + self.process_covariance[1])

    def _predict_delayed(self) -> None:
        """Carry the delayed estimate one sample forward (eqs 39-40)."""
        ts = self.sample_time
        au, av = self._inputs.pop(self._sample, (0.0, 0.0))
        pu, pv = self._position
        vu, vv = self._velocity
        self._position = [pu + ts * vu + 0.5 * ts * ts * au, pv + ts * vv + 0.5 * ts * ts * av]
        self._velocity = [vu + ts * au, vv + ts * av]
        self._covariance = list(self._predicted_covariance(*self._covariance))
        self._sample += 1
        self._corrected = False

    def _update(self, measured_u: float, measured_v: float) -> None:
        """Correct the delayed estimate with ``y = C x + n`` (eqs 33-35).

        Eq 35 prints the innovation covariance as ``C P(k_d|k) C + N``; it is the prior's,
        ``C P(k_d|k-1) C^T + N``, as used here.
        """
        p00, p01, p11 = self._covariance
        innovation_variance = p00 + self.measurement_variance
        gain_position = p00 / innovation_variance
        gain_velocity = p01 / innovation_variance
        innovation_u = measured_u - self._position[0]
        innovation_v = measured_v - self._position[1]
        self._position[0] += gain_position * innovation_u
        self._position[1] += gain_position * innovation_v
        self._velocity[0] += gain_velocity * innovation_u
        self._velocity[1] += gain_velocity * innovation_v
        self._covariance = [p00 - gain_position * p00, p01 - gain_position * p01,
                            p11 - gain_velocity * p01]
        self._corrected = True
