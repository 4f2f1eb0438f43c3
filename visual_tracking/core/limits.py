"""Speed and acceleration limits of a unicycle command ``(v, omega)``."""

from __future__ import annotations

from dataclasses import dataclass
import math

from visual_tracking.core.settings import setting


@dataclass(frozen=True)
class CommandLimits:
    """
    Limits on ``|v|`` (m/s), ``|omega|`` (rad/s) and their rates (m/s^2, rad/s^2).

    ``math.inf`` means unlimited. The defaults suit a small robot-soccer robot; at a 0.1 s
    sample their accelerations take 0.3 m/s and 4 rad/s off per sample, so a stop from the
    0.5 m/s speed limit takes two samples (0.5, 0.2, 0) and one from the 4 rad/s turn limit
    takes one: a watchdog stop is complete soon after the timeout.
    """

    max_linear_velocity: float = setting(0.5, 'limit on |v|', 'm/s', 1e-6, 100.0)
    max_angular_velocity: float = setting(4.0, 'limit on |omega|', 'rad/s', 1e-6, 1000.0)
    max_linear_acceleration: float = setting(3.0, 'limit on |dv/dt|', 'm/s^2', 1e-6, 1000.0)
    max_angular_acceleration: float = setting(40.0, 'limit on |domega/dt|', 'rad/s^2', 1e-6,
                                              1e5)

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if not value > 0.0:
                raise ValueError(f'{name} must be > 0 (inf: unlimited), got {value!r}')

    def apply(self, previous: tuple[float, float], wanted: tuple[float, float],
              sample_time: float) -> tuple[float, float]:
        """
        Return ``wanted`` limited in its change from ``previous`` over a sample, then in speed.

        Per component: ``clamp(clamp(wanted, previous +- rate Ts), +-speed)``. The speed clamp
        comes last, on both signs, as in ros2_controllers' ``SpeedLimiter``: the speed limit is
        the hard envelope, and where a limit was just lowered below the present speed,
        breaking the rate limit to honour it only ever slows the robot. Raises
        ``ValueError`` for a non-finite ``wanted`` or ``previous``: no NaN is ever passed on.
        """
        limited = []
        for last, target, speed, rate in zip(
                previous, wanted, (self.max_linear_velocity, self.max_angular_velocity),
                (self.max_linear_acceleration, self.max_angular_acceleration)):
            if not (math.isfinite(target) and math.isfinite(last)):
                raise ValueError(f'cannot limit a non-finite command {wanted!r} '
                                 f'(previous {previous!r})')
            step = rate * sample_time
            limited.append(min(max(min(max(target, last - step), last + step), -speed), speed))
        return limited[0], limited[1]


#: No limits at all (an ideal simulated robot).
UNLIMITED = CommandLimits(math.inf, math.inf, math.inf, math.inf)
