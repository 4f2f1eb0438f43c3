"""
Two-colour marker: a front and a rear colour patch give position and image heading.

The heading is the image angle ``atan2(dv, du)`` of the rear -> front centroid vector
(rad; ``v`` points down, so positive angles turn clockwise on screen). The position is
``rear + position_fraction * (front - rear)``: 0.5 is the midpoint, the robot's reference
point if the patches sit symmetrically about it.

Uncertainty: with independent per-axis centroid deviations ``s_f``, ``s_r`` (px) the
position deviation is ``sqrt(((1 - t) s_r)^2 + (t s_f)^2)`` and the heading deviation is
``sqrt(s_f^2 + s_r^2) / d`` (rad) for separation ``d`` px (error across the vector).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.hsv import Frame
from visual_tracking.vision.result import Detection, FULL_FRAME, not_found, WINDOW


class TwoColourDetector:
    """Finds the front patch, then the rear patch within ``max_separation_px`` of it."""

    def __init__(self, front: ColourPatchParameters, rear: ColourPatchParameters,
                 max_separation_px: float, min_separation_px: float = 1.0,
                 position_fraction: float = 0.5) -> None:
        if not np.isfinite(max_separation_px) or max_separation_px <= 0.0:
            raise ValueError(f'max_separation_px must be a finite number > 0, got '
                             f'{max_separation_px!r}')
        if not 0.0 <= min_separation_px < max_separation_px:
            raise ValueError(f'min_separation_px must be in 0..max_separation_px, got '
                             f'{min_separation_px!r}')
        if not np.isfinite(position_fraction):
            raise ValueError(f'position_fraction must be finite, got {position_fraction!r}')
        self.front = ColourPatchDetector(front)
        self.rear = ColourPatchDetector(rear)
        self.max_separation_px = float(max_separation_px)
        self.min_separation_px = float(min_separation_px)
        self.position_fraction = float(position_fraction)

    def detect(self, image: np.ndarray | Frame, window: Sequence[float] | None = None
               ) -> Detection:
        """Detect in a BGR image, optionally with the front patch searched in a window (px)."""
        search = FULL_FRAME if window is None else WINDOW
        frame, problem = Frame.of(image, self.front.parameters.image_size)
        if frame is None:
            return not_found(problem, search)
        front = self.front.find_patch(frame, window)
        if isinstance(front, str):
            return not_found(f'front patch: {front}', search)
        reach = self.max_separation_px + front.radius_px
        u, v = front.centroid
        rear = self.rear.find_patch(frame, (u - reach, v - reach, u + reach + 1, v + reach + 1))
        if isinstance(rear, str):
            return not_found(f'rear patch: {rear}', search)
        vector = front.centroid - rear.centroid
        separation = float(np.hypot(*vector))
        if not self.min_separation_px <= separation <= self.max_separation_px:
            return not_found(f'patch separation {separation:.1f} px outside '
                             f'{self.min_separation_px:g}..{self.max_separation_px:g} px',
                             search)
        fraction = self.position_fraction
        position = rear.centroid + fraction * vector
        std_front, std_rear = front.position_std_px, rear.position_std_px
        return Detection(
            found=True, position=position, heading=float(np.arctan2(vector[1], vector[0])),
            area_px=front.area_px + rear.area_px,
            radius_px=max(fraction, 1.0 - fraction) * separation
            + max(front.radius_px, rear.radius_px),
            position_std_px=float(np.hypot((1.0 - fraction) * std_rear, fraction * std_front)),
            heading_std_rad=float(np.hypot(std_front, std_rear) / separation), search=search)
