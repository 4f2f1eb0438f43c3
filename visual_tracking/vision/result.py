"""The outcome of looking for the marker in one image."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: ``Detection.search`` when the whole image was searched.
FULL_FRAME = 'full_frame'
#: ``Detection.search`` when only a window around the predicted position was searched.
WINDOW = 'window'


@dataclass(frozen=True)
class Detection:
    """
    A marker measurement in image coordinates (px; ``u`` right, ``v`` down).

    ``position`` is the image point of the marker (shape ``(2,)``, px, pixel centres at
    integer coordinates) or ``None`` when ``found`` is false, in which case ``reason`` says
    why. ``heading`` is the image angle ``atan2(dv, du)`` of the marker's forward direction
    (rad, clockwise on screen since ``v`` points down) or ``None`` for markers that do not
    measure it. ``area_px`` is the pixel area of the detected patch(es), ``radius_px`` the
    radius of a circle around ``position`` that holds the whole marker (used to size a
    tracking window). ``position_std_px`` / ``heading_std_rad`` are per-axis standard
    deviation estimates where the detector can justify one (see its docstring), else None.
    """

    found: bool
    position: np.ndarray | None = None
    heading: float | None = None
    area_px: float = 0.0
    radius_px: float = 0.0
    reason: str = ''
    position_std_px: float | None = None
    heading_std_rad: float | None = None
    marker_id: int | None = None
    search: str = FULL_FRAME

    @property
    def lost(self) -> bool:
        """Tell whether the marker was not found."""
        return not self.found


def not_found(reason: str, search: str = FULL_FRAME) -> Detection:
    """Return a failed detection with the reason in words."""
    return Detection(found=False, reason=reason, search=search)
