"""
Tracking mode: after a lock, search only a window around the predicted marker position.

A window search costs a small fraction of a full-frame search. When the marker is not in
the window (fast motion, occlusion, a bad prediction), the same frame is searched in full;
when that fails too the tracker is unlocked and later frames are searched in full until
the marker is found again. Both searches read one :class:`~visual_tracking.vision.hsv.Frame`,
so the fallback reuses what the window search converted.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np

from visual_tracking.vision.hsv import Frame, shared_frame
from visual_tracking.vision.result import Detection, not_found


class WindowDetector(Protocol):
    """A detector that can search the full frame or a window ``(x0, y0, x1, y1)`` in px."""

    def detect(self, image: np.ndarray | Frame, window: Sequence[float] | None = None
               ) -> Detection:
        """Detect the marker in ``image`` (BGR or a Frame of it)."""


class MarkerTracker:
    """
    Window search around a prediction, full-frame fallback, explicit lock state.

    The window is a square of half side ``window_scale * radius_px + motion_margin_px``
    about the prediction, where ``radius_px`` is the marker's image radius at the last
    detection and ``motion_margin_px`` bounds the marker's image motion between frames plus
    the prediction error (px).
    """

    def __init__(self, detector: WindowDetector, motion_margin_px: float = 24.0,
                 window_scale: float = 1.5) -> None:
        for name, value in (('motion_margin_px', motion_margin_px),
                            ('window_scale', window_scale)):
            if not np.isfinite(value) or value < 0.0:
                raise ValueError(f'{name} must be a finite number >= 0, got {value!r}')
        self.detector = detector
        self.motion_margin_px = float(motion_margin_px)
        self.window_scale = float(window_scale)
        self._last: Detection | None = None

    @property
    def locked(self) -> bool:
        """Tell whether locked: after a detection, until a frame without the marker."""
        return self._last is not None

    def reset(self) -> None:
        """Drop the lock: the next frame is searched in full."""
        self._last = None

    def update(self, image: np.ndarray | Frame,
               predicted_position: Sequence[float] | None = None) -> Detection:
        """
        Detect in ``image``; ``predicted_position`` (px) centres the window when locked.

        Without a (finite) prediction the window is centred on the last detection.
        ``Detection.search`` tells which search produced the result.
        """
        image = shared_frame(image)
        window_reason = ''
        if self._last is not None:
            centre = self._last.position
            if predicted_position is not None:
                prediction = np.asarray(predicted_position, dtype=float)
                if prediction.shape == (2,) and np.all(np.isfinite(prediction)):
                    centre = prediction
            half = self.window_scale * self._last.radius_px + self.motion_margin_px
            detection = self.detector.detect(image, (centre[0] - half, centre[1] - half,
                                                     centre[0] + half + 1, centre[1] + half + 1))
            if detection.found:
                self._last = detection
                return detection
            window_reason = f'window search: {detection.reason}; '
        detection = self.detector.detect(image)
        if detection.found:
            self._last = detection
            return detection
        self._last = None
        return not_found(window_reason + detection.reason)
