"""
How the camera's frames actually arrive: their interval and their age when a command is made.

A controller run at sample time ``Ts`` assumes a frame every ``Ts``; a camera at another rate
(or one that drops frames) breaks that silently. :class:`FrameTiming` keeps the recent
capture stamps and command times so that the node can say, on its diagnostics, what the
frame interval really is and how old the newest image was when each command was made.
"""

from __future__ import annotations

from collections import deque
import math
from statistics import median
from typing import Optional


class FrameTiming:
    """Median frame interval (s) and image age at command (s) over the last ``window``."""

    def __init__(self, window: int = 50) -> None:
        self._stamps: deque[float] = deque(maxlen=window + 1)
        self._ages: deque[float] = deque(maxlen=window)
        self.commands = 0

    def frame(self, stamp: float) -> None:
        """Record the capture stamp (s) of a measurement that was accepted."""
        if math.isfinite(stamp) and (not self._stamps or stamp > self._stamps[-1]):
            self._stamps.append(stamp)

    def command(self, now: float) -> None:
        """Record that a command was made at ``now`` (s), from the newest frame seen."""
        if self._stamps and math.isfinite(now):
            self._ages.append(now - self._stamps[-1])
            self.commands += 1

    @property
    def frame_interval(self) -> Optional[float]:
        """Median interval between consecutive capture stamps (s), None before two frames."""
        stamps = list(self._stamps)
        intervals = [later - earlier for earlier, later in zip(stamps, stamps[1:])]
        return median(intervals) if intervals else None

    @property
    def image_age(self) -> Optional[float]:
        """Median age (s) of the newest image when a command was made, None before one."""
        return median(self._ages) if self._ages else None

    @property
    def image_ages(self) -> tuple[float, ...]:
        """Return the recent ages (s) of the newest image at each command, oldest first."""
        return tuple(self._ages)

    @property
    def latest_age(self) -> Optional[float]:
        """Return the age (s) of the newest image at the latest command, None before one."""
        return self._ages[-1] if self._ages else None
