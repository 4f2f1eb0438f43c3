"""
What the camera's frames did over the last seconds: their rate, detections, cost and age.

camera_node reports these on its status. :class:`FrameStatistics` keeps one record per
frame processed: when it arrived, its capture stamp, how long detection took and whether
each robot's marker was found. A summary at time ``now`` covers the frames that arrived in the
sliding window ``(now - window_s, now]``, so it does not depend on how often summaries
are asked for. With ``n`` arrivals in the window (s, ms):

- ``frame_rate_hz = m / span`` with ``span = min(window_s, now - t_first)``, ``t_first``
  the first arrival ever recorded and ``m`` the arrivals in ``(now - span, now]``: a full
  window counts its arrivals per second; a younger one counts the intervals since the
  first frame (which opens the span and so is not counted), so the rate is right from the
  second frame on and falls to 0 when frames stop;
- ``detection_rate = detections / (n robots)``: the fraction of robot sightings made, and
  per named robot ``detection_rate_<name>``;
- ``processing_ms_median``/``_max``: detection time ``1000 processing_s``;
- ``frame_age_ms_median``/``_max``: age on arrival ``1000 (arrival - stamp)``; the age of
  the pose published from a frame is that plus its processing time. A negative age means
  the stamp and the arrival are on different clocks.

All times in one clock, s. An empty window gives ``frames`` 0 and 0 for every other
value (never NaN): ``frames == 0`` is the flag that the rest measures nothing. A clock
that jumps back (a restarted simulation) starts the statistics afresh.
"""

from __future__ import annotations

from collections import deque
import math
from statistics import median
from typing import Mapping, NamedTuple, Union

import numpy as np


class _Frame(NamedTuple):
    arrival: float
    age: float
    processing: float
    found: tuple[tuple[str, bool], ...]


class FrameStatistics:
    """Frame rate, detection rate, processing time and frame age over the last ``window_s``."""

    def __init__(self, window_s: float = 2.0) -> None:
        if not (math.isfinite(window_s) and window_s > 0.0):
            raise ValueError(f'window_s must be positive and finite (s), got {window_s!r}')
        self.window_s = window_s
        self._frames: deque[_Frame] = deque()
        self._first_arrival = math.nan
        self._last_arrival = math.nan

    def record(self, arrival: float, stamp: float, processing_s: float,
               found: Union[bool, Mapping[str, bool]]) -> None:
        """
        Record a frame captured at ``stamp`` that arrived at ``arrival`` (s).

        ``found`` says, per robot name, whether its marker was found; a bool is one robot.
        """
        for name, value in (('arrival', arrival), ('stamp', stamp),
                            ('processing_s', processing_s)):
            if not math.isfinite(value):
                raise ValueError(f'{name} must be finite (s), got {value!r}')
        if not arrival >= self._last_arrival:  # the first frame (NaN), or the clock went back
            self._frames.clear()
            self._first_arrival = arrival
        self._last_arrival = arrival
        sightings = found.items() if isinstance(found, Mapping) else (('', found),)
        self._frames.append(_Frame(arrival, arrival - stamp, processing_s,
                                   tuple((name, bool(seen)) for name, seen in sightings)))
        # A second window kept: a summary for a ``now`` a little before this arrival (the
        # status timer's clock read before it) still sees its whole window.
        self._forget_before(arrival - self.window_s)

    def summary(self, now: float) -> dict[str, float]:
        """
        Return the window's values by name (the names camera_node's status uses).

        ``frames`` and ``detections`` are counts (int), ``window_s`` the window's length;
        frames that arrived after ``now`` are left out.
        """
        self._forget_before(now)
        frames = [frame for frame in self._frames if frame.arrival <= now]
        sightings = [sighting for frame in frames for sighting in frame.found]
        values = {'frames': len(frames), 'detections': sum(seen for _, seen in sightings),
                  'window_s': self.window_s, 'frame_rate_hz': self._frame_rate(frames, now)}
        if not frames:
            return {**values, 'detection_rate': 0.0, 'processing_ms_median': 0.0,
                    'processing_ms_max': 0.0, 'frame_age_ms_median': 0.0,
                    'frame_age_ms_max': 0.0}
        processing = [1000.0 * frame.processing for frame in frames]
        ages = [1000.0 * frame.age for frame in frames]
        robots = sorted({name for name, _ in sightings if name})
        values.update({f'detection_rate_{robot}': float(np.mean(
            [seen for name, seen in sightings if name == robot])) for robot in robots})
        return {**values, 'detection_rate': values['detections'] / len(sightings),
                'processing_ms_median': median(processing),
                'processing_ms_max': max(processing),
                'frame_age_ms_median': median(ages), 'frame_age_ms_max': max(ages)}

    def _frame_rate(self, frames: list[_Frame], now: float) -> float:
        span = min(self.window_s, now - self._first_arrival)
        if not span > 0.0:
            return 0.0
        return sum(frame.arrival > now - span for frame in frames) / span

    def _forget_before(self, now: float) -> None:
        """Drop the frames that arrived at or before ``now - window_s``."""
        while self._frames and self._frames[0].arrival <= now - self.window_s:
            self._frames.popleft()
