"""
Re-anchoring the estimate on a run of measurements that disagree with it but not each other.

A Kalman filter whose model was wrong for a while (a limit bound, the robot was bumped, the
heading it started from was a guess) predicts a marker that is not where the camera sees it.
Gating those measurements as outliers would then lock the estimate out for good. The rule
here tells the two cases apart: isolated outliers do not agree with each other, while a
robot the estimate has lost gives measurements that lie on one smooth path. ``length``
measurements in a row whose innovation exceeds the gate, and through which a straight
constant-velocity line (least squares in time, per image axis) misses none by more than
``residual`` px at an image speed below ``max_speed`` px/s, restart the estimate on that
line at the newest of them.
"""

from __future__ import annotations

from enum import Enum
import math
from typing import Optional, Protocol


class Estimate(Protocol):
    """What the rule needs of an estimate (a DelayedKalmanFilter, or a controller)."""

    def squared_innovation(self, time: float,
                           position: tuple[float, float]) -> Optional[float]:
        """Squared Mahalanobis distance of a measurement; None if too old."""

    def reanchor(self, time: float, position: tuple[float, float],
                 velocity: tuple[float, float],
                 covariance: Optional[tuple[float, float, float]] = None) -> bool:
        """Restart the estimate at ``time``; False if it cannot."""


class Screening(Enum):
    """What one measurement was found to be."""

    AGREES = 'agrees'
    DISAGREES = 'disagrees'
    RE_ANCHORED = 're_anchored'
    TOO_OLD = 'too_old'


class ReanchorRule:
    """The run of disagreeing measurements, and the test that re-anchors on it."""

    def __init__(self, gate: float, length: int, residual: float, max_speed: float) -> None:
        self.gate = gate
        self.length = length
        self.residual = residual
        self.max_speed = max_speed
        self._run: list[tuple[float, tuple[float, float]]] = []

    def screen(self, estimator: Estimate, time: float,
               position: tuple[float, float]) -> Screening:
        """
        Compare the measurement at ``time`` (s) with the estimate; re-anchor if due.

        A measurement that agrees (squared Mahalanobis distance of its innovation within
        ``gate``) ends the run. One that disagrees joins it; when the run is consistent the
        estimator is re-anchored (RE_ANCHORED: the measurement has then been used).
        """
        distance = estimator.squared_innovation(time, position)
        if distance is None:
            return Screening.TOO_OLD
        if distance <= self.gate:
            self._run.clear()
            return Screening.AGREES
        if self.length == 0:
            return Screening.DISAGREES
        self._run = (self._run + [(time, position)])[-max(self.length, 2):]
        line = self._line() if len(self._run) >= max(self.length, 2) else None
        if line is None or not estimator.reanchor(time, *line):
            return Screening.DISAGREES
        self._run.clear()
        return Screening.RE_ANCHORED

    def clear(self) -> None:
        """Forget the run (a restart)."""
        self._run.clear()

    def _line(self) -> Optional[tuple]:
        """
        Position, velocity and covariance of the fitted line at the newest time, if it fits.

        The covariance is the least-squares one for measurement noise ``N`` per axis:
        ``var(p) = N (1/n + (t - tbar)^2 / S)``, ``cov = N (t - tbar) / S``, ``var(v) = N / S``
        with ``S = sum (t_i - tbar)^2``, in units of ``N`` (the estimator scales it).
        """
        times = [time for time, _ in self._run]
        mean_time = sum(times) / len(times)
        spread = sum((time - mean_time) ** 2 for time in times)
        if spread <= 0.0:
            return None
        position, velocity = [], []
        for axis in (0, 1):
            values = [point[axis] for _, point in self._run]
            mean_value = sum(values) / len(values)
            slope = sum((time - mean_time) * (value - mean_value)
                        for time, value in zip(times, values)) / spread
            if max(abs(value - mean_value - slope * (time - mean_time))
                   for time, value in zip(times, values)) > self.residual:
                return None
            position.append(mean_value + slope * (times[-1] - mean_time))
            velocity.append(slope)
        if math.hypot(*velocity) > self.max_speed:
            return None
        offset = times[-1] - mean_time
        covariance = (1.0 / len(times) + offset * offset / spread, offset / spread,
                      1.0 / spread)
        return (position[0], position[1]), (velocity[0], velocity[1]), covariance
