"""
Kalman filter for image measurements that arrive ``d`` samples late (paper, eqs 33-40).

Each image axis is the double integrator ``x(k+1) = A x(k) + B u(k)``, ``x = [p, pdot]``
(px, px/s), ``u`` the linearised input (px/s^2), held over a sample, and ``y = C x``
(eq 17-19). The controller tells it the motion a held command really gives, as a position
input and a velocity input per axis (``B u`` with ``u_p``, ``u_v`` in its two rows), so one
sample's prediction is exact for a robot that holds ``(v, omega)``. The filter keeps a
*delayed* estimate at the time of the newest measurement it has used and the inputs applied
since. A measurement taken at time ``t_m`` (not before the
delayed estimate) moves the delayed estimate to ``t_m`` by prediction alone (eqs 39-40: that
stretch had no measurement), corrects it (eqs 33-35), and the present estimate is predicted
from ``t_m`` to now through the stored inputs (eqs 36-38).

With measurements on the sample grid and a constant ``d`` this is the paper's filter. The
delay is given per measurement, by its capture time, so a delay that varies from frame to
frame, lost frames, and a camera whose frames fall between control samples are handled by
the same steps: predictions over a fraction ``delta`` of a sample use ``A(delta)``,
``B(delta)`` and ``V delta / Ts``.

The paper filters the error ``eps = x_r - x``; since ``x_r`` is known exactly that is the
same filter, written here on ``x`` so that the reference need not be a double integrator.

Both axes have the same model, noise and measurement times, so they would share one 2x2
covariance; a measured marker heading (:meth:`DelayedKalmanFilter.correct_heading_at`)
couples them, so the covariance is the 4x4 of ``[u, v, udot, vdot]``. It is written out in
Python scalars because it runs in every control step (numpy's per-call cost on 4x4 arrays
tripled the step); filterpy's ``KalmanFilter`` is the independent reference in the tests.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from visual_tracking.core.validation import require_finite, require_positive

#: Times closer than this (s) are the same instant: sample times are products k * Ts.
_TIME_TOLERANCE = 1e-9


class DelayedKalmanFilter:
    """
    Delayed-measurement Kalman filter on ``[u, udot]`` and ``[v, vdot]``.

    ``measurement_variance`` is ``N`` (px^2, per axis), ``process_covariance`` the diagonal
    of ``V`` (px^2, px^2/s^2, per sample, entering through ``F = I``), ``initial_covariance``
    the diagonal of ``P(0)``. Times are in s on the grid ``t_k = k Ts``. Measurements more
    than ``max_delay_steps`` samples older than the newest input are refused: the inputs
    before them are no longer kept.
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
        self._time = int(sample) * self.sample_time
        self._corrected = False
        self._state = [float(position[0]), float(position[1]),
                       float(velocity[0]), float(velocity[1])]
        self._covariance = self._per_axis(*self.initial_covariance)
        self._inputs: dict[int, tuple[float, float, float, float]] = {}
        self._newest_input = int(sample) - 1

    def squared_innovation(self, time: float,
                           position: tuple[float, float]) -> Optional[float]:
        """
        Squared Mahalanobis distance (chi-square, 2 dof) of a measurement at ``time`` (s).

        None if the measurement is older than the delayed estimate (it cannot be used).
        """
        if time < self._time - _TIME_TOLERANCE:
            return None
        (predicted_u, predicted_v, _, _), covariance = self._propagate(
            self._state, self._covariance, self._time, time)
        du, dv = position[0] - predicted_u, position[1] - predicted_v
        (i00, i01), (i10, i11) = self._innovation_information(covariance)
        return du * (i00 * du + i01 * dv) + dv * (i10 * du + i11 * dv)

    def reanchor(self, time: float, position: np.ndarray, velocity: np.ndarray,
                 covariance: Optional[tuple[float, float, float]] = None) -> bool:
        """
        Restart the delayed estimate at ``time`` (s) from ``position`` and ``velocity``.

        Unlike :meth:`reset`, the inputs recorded since ``time`` are kept, so the present
        estimate is predicted from the new anchor through what the robot was told since.
        ``covariance`` is ``(P00, P01, P11)`` in units of ``N`` (a fit's), default P0.
        False (and nothing changed) if ``time`` is before the delayed estimate, whose older
        inputs are gone.
        """
        state = [float(position[0]), float(position[1]), float(velocity[0]), float(velocity[1])]
        if not (math.isfinite(sum(state)) and math.isfinite(time)):
            raise ValueError(f're-anchor state and time must be finite, got {state} at {time}')
        if time < self._time - _TIME_TOLERANCE:
            return False
        self._advance_delayed(time)
        self._state = state
        if covariance is None:
            self._covariance = self._per_axis(*self.initial_covariance)
        else:
            position_variance, cross, velocity_variance = (
                self.measurement_variance * float(value) for value in covariance)
            self._covariance = self._per_axis(position_variance, velocity_variance, cross)
        self._corrected = True
        return True

    @property
    def delayed_time(self) -> float:
        """Time (s) of the delayed estimate: the newest measurement used, or the start."""
        return self._time

    @property
    def delayed_sample(self) -> int:
        """Sample ``j`` at or just before :attr:`delayed_time`."""
        return self._sample_of(self._time)

    def _sample_of(self, time: float) -> int:
        return math.floor(time / self.sample_time + _TIME_TOLERANCE)

    def record_input(self, sample: int, acceleration: np.ndarray,
                     position_input: Optional[np.ndarray] = None) -> None:
        """
        Remember the input ``u(sample)`` (px/s^2 per axis) held over that sample.

        ``position_input``, when given, is the input ``u_p`` that moves the position over the
        sample (``p += Ts pdot + Ts^2 / 2 u_p``) while ``acceleration`` moves the velocity
        (``pdot += Ts u``): together they make the prediction of a sample with a held command
        exact (:meth:`~visual_tracking.core.linearisation.DynamicCompensator.held_motion`).
        Without it both are ``u``, the paper's ``B u`` (eq 19). Samples skipped since the last
        recorded one held the previous input, as the robot keeps its last command.
        """
        velocity_u, velocity_v = float(acceleration[0]), float(acceleration[1])
        position_u, position_v = ((velocity_u, velocity_v) if position_input is None
                                  else (float(position_input[0]), float(position_input[1])))
        if not math.isfinite(velocity_u + velocity_v + position_u + position_v):
            raise ValueError(f'inputs must be finite, got {acceleration!r}, {position_input!r}')
        sample = int(sample)
        held = self._inputs.get(self._newest_input, (0.0, 0.0, 0.0, 0.0))
        for skipped in range(self._newest_input + 1, sample):
            self._inputs[skipped] = held
        self._inputs[sample] = (position_u, position_v, velocity_u, velocity_v)
        self._newest_input = max(self._newest_input, sample)

    def correct(self, sample: int, measurement: np.ndarray) -> bool:
        """:meth:`correct_at` for a measurement taken at sample time ``t = sample Ts``."""
        return self.correct_at(int(sample) * self.sample_time, measurement)

    def correct_at(self, time: float, measurement: np.ndarray) -> bool:
        """
        Use the image position (px) measured at ``time`` (s); False if it is too old.

        Too old means before the delayed estimate, a second measurement of the instant
        already corrected, or more than ``max_delay_steps`` samples before the newest input.
        Raises ``ValueError`` for a non-finite measurement or time.
        """
        measured_u, measured_v = float(measurement[0]), float(measurement[1])
        time = float(time)
        if not (math.isfinite(measured_u) and math.isfinite(measured_v)
                and math.isfinite(time)):
            raise ValueError(f'measurement and its time must be finite, got {measurement!r} '
                             f'at {time!r}')
        if time < self._time - _TIME_TOLERANCE or (
                self._corrected and abs(time - self._time) <= _TIME_TOLERANCE):
            return False
        if self._newest_input - self._sample_of(time) >= self.max_delay_steps:
            return False
        self._advance_delayed(time)
        self._update(measured_u, measured_v)
        return True

    def correct_heading_at(self, time: float, image_heading: float, variance: float) -> bool:
        """
        Use the marker's image heading (rad, ``atan2(dv, du)``) measured at ``time`` (s).

        A wheeled robot moves along its heading, so its image velocity is parallel to the
        heading seen (eq 7 maps the floor heading to it): the velocity across the measured
        heading, ``n^T pdot`` with ``n = [-sin, cos]``, is measured to be zero. A heading
        error ``delta`` makes that component ``-delta (d^T pdot)`` for the velocity along the
        heading ``d^T pdot``, so its noise variance is ``(d^T pdot)^2 variance`` (rad^2),
        from the prediction. Like a position, it corrects the delayed estimate at its capture
        time (eqs 33-35), and the present follows through the stored inputs. Refused (False)
        by the rules of :meth:`correct_at` (a heading at the instant already corrected is
        used), and when both it and the velocity across it are exact (nothing to correct).
        """
        image_heading, variance, time = float(image_heading), float(variance), float(time)
        if not (math.isfinite(image_heading + time + variance) and variance >= 0.0):
            raise ValueError(f'heading, its variance and its time must be finite, got '
                             f'{image_heading!r} ({variance!r}) at {time!r}')
        if (time < self._time - _TIME_TOLERANCE
                or self._newest_input - self._sample_of(time) >= self.max_delay_steps):
            return False
        self._advance_delayed(time)
        cos_heading, sin_heading = math.cos(image_heading), math.sin(image_heading)
        along = cos_heading * self._state[2] + sin_heading * self._state[3]
        across = -sin_heading * self._state[2] + cos_heading * self._state[3]
        # P H^T for H = [0, 0, -sin, cos]; the update is a rank-one correction along it.
        spread = [-sin_heading * row[2] + cos_heading * row[3] for row in self._covariance]
        innovation_variance = (-sin_heading * spread[2] + cos_heading * spread[3]
                               + along * along * variance)
        if not innovation_variance > 0.0:
            return False
        gain = [value / innovation_variance for value in spread]
        self._state = [value - k * across for value, k in zip(self._state, gain)]
        self._covariance = [[value - k * other for value, other in zip(row, spread)]
                            for row, k in zip(self._covariance, gain)]
        return True

    def present(self, sample: int) -> tuple[np.ndarray, np.ndarray]:
        """Position and velocity estimate at ``sample`` (eqs 36-38)."""
        pu, pv, vu, vv = self.present_state(sample)
        return np.array([pu, pv]), np.array([vu, vv])

    def present_state(self, sample: int) -> tuple[float, float, float, float]:
        """
        :meth:`present` as scalars ``(u, v, udot, vdot)``, for the control step.

        If no measurement came for more than ``max_delay_steps`` samples, the delayed estimate
        is first carried forward by prediction alone, so it never falls further behind.
        """
        sample = int(sample)
        if sample - self.delayed_sample > self.max_delay_steps:
            self._advance_delayed((sample - self.max_delay_steps) * self.sample_time)
        return self.state_at(sample * self.sample_time)

    def present_covariance(self, sample: int) -> np.ndarray:
        """Covariance (2x2, shared by both axes) of the estimate at ``sample``."""
        return self.covariance_at(int(sample) * self.sample_time)

    def state_at(self, time: float) -> tuple[float, float, float, float]:
        """
        Predicted ``(u, v, udot, vdot)`` at ``time`` (s), not before the delayed estimate.

        Raises ``ValueError`` for a time before the newest measurement used.
        """
        self._require_not_before_delayed(time)
        state, _ = self._propagate(self._state, None, self._time, time)
        return state[0], state[1], state[2], state[3]

    def covariance_at(self, time: float) -> np.ndarray:
        """
        Predicted covariance (2x2) of ``[u, udot]`` at ``time`` (s).

        Both axes share it until a measured heading (:meth:`correct_heading_at`) couples them.
        """
        self._require_not_before_delayed(time)
        _, covariance = self._propagate(self._state, self._covariance, self._time, time)
        return np.array([[covariance[0][0], covariance[0][2]],
                         [covariance[2][0], covariance[2][2]]])

    def position_covariance_at(self, time: float) -> np.ndarray:
        """Predicted covariance (2x2, px^2) of the image position ``[u, v]`` at ``time`` (s)."""
        self._require_not_before_delayed(time)
        _, covariance = self._propagate(self._state, self._covariance, self._time, time)
        return np.array([covariance[0][0:2], covariance[1][0:2]])

    def _require_not_before_delayed(self, time: float) -> None:
        if time < self._time - _TIME_TOLERANCE:
            raise ValueError(f't = {time:.6f} s is before the newest measurement used '
                             f'(t = {self._time:.6f} s)')

    def _propagate(self, state: list[float], covariance: list[list[float]] | None,
                   start: float, end: float) -> tuple[list[float], list[list[float]] | None]:
        """Predict from ``start`` to ``end`` through the held inputs (eqs 36-40)."""
        pu, pv, vu, vv = state
        ts = self.sample_time
        time = start
        while time < end - _TIME_TOLERANCE:
            sample = self._sample_of(time)
            step = min((sample + 1) * ts, end) - time
            position_u, position_v, velocity_u, velocity_v = self._inputs.get(
                sample, (0.0, 0.0, 0.0, 0.0))
            half_step_squared = 0.5 * step * step
            pu += step * vu + half_step_squared * position_u
            pv += step * vv + half_step_squared * position_v
            vu += step * velocity_u
            vv += step * velocity_v
            if covariance is not None:
                # A P A^T + F V F^T with F = I (eq 40); V scales with the time elapsed.
                # A P: the position rows take step times the velocity rows; (A P) A^T: the
                # same for the columns.
                rows = [[a + step * b for a, b in zip(covariance[0], covariance[2])],
                        [a + step * b for a, b in zip(covariance[1], covariance[3])],
                        covariance[2], covariance[3]]
                covariance = [[r[0] + step * r[2], r[1] + step * r[3], r[2], r[3]]
                              for r in rows]
                fraction = step / ts
                position_noise = self.process_covariance[0] * fraction
                velocity_noise = self.process_covariance[1] * fraction
                covariance[0][0] += position_noise
                covariance[1][1] += position_noise
                covariance[2][2] += velocity_noise
                covariance[3][3] += velocity_noise
            time += step
        return [pu, pv, vu, vv], covariance

    def _advance_delayed(self, time: float) -> None:
        """Carry the delayed estimate forward to ``time`` by prediction (eqs 39-40)."""
        if time <= self._time + _TIME_TOLERANCE:
            return
        self._state, self._covariance = self._propagate(self._state, self._covariance,
                                                        self._time, time)
        self._time = time
        self._corrected = False
        for old in [sample for sample in self._inputs if sample < self._sample_of(time)]:
            del self._inputs[old]

    def _update(self, measured_u: float, measured_v: float) -> None:
        """
        Correct the delayed estimate with ``y = C x + n`` (eqs 33-35).

        Eq 35 prints the innovation covariance as ``C P(k_d|k) C + N``; it is the prior's,
        ``C P(k_d|k-1) C^T + N``, as used here.
        """
        covariance = self._covariance
        (i00, i01), (i10, i11) = self._innovation_information(covariance)
        # K = P C^T (C P C^T + N)^-1, one row of two gains per state entry.
        gain = [(row[0] * i00 + row[1] * i10, row[0] * i01 + row[1] * i11)
                for row in covariance]
        du, dv = measured_u - self._state[0], measured_v - self._state[1]
        self._state = [value + ku * du + kv * dv
                       for value, (ku, kv) in zip(self._state, gain)]
        self._covariance = [[value - ku * first - kv * second
                             for value, first, second in zip(row, covariance[0], covariance[1])]
                            for row, (ku, kv) in zip(covariance, gain)]
        self._corrected = True

    def _innovation_information(
            self, covariance: list[list[float]]) -> tuple[tuple[float, float], ...]:
        """Inverse of a position's innovation covariance ``C P C^T + N`` (2x2), written out."""
        a = covariance[0][0] + self.measurement_variance
        b, c = covariance[0][1], covariance[1][0]
        d = covariance[1][1] + self.measurement_variance
        determinant = a * d - b * c
        return (d / determinant, -b / determinant), (-c / determinant, a / determinant)

    @staticmethod
    def _per_axis(position: float, velocity: float, cross: float = 0.0) -> list[list[float]]:
        """Covariance of ``[u, v, udot, vdot]`` with the same 2x2 on both axes, uncoupled."""
        return [[position, 0.0, cross, 0.0], [0.0, position, 0.0, cross],
                [cross, 0.0, velocity, 0.0], [0.0, cross, 0.0, velocity]]
