"""
Colour-patch marker detection: the centre of the largest patch (paper, section 5).

The full-frame search never converts the whole frame to HSV. It

1. subsamples the frame by ``coarse_factor`` (``cv2.resize``, nearest neighbour: it reads
   one row in ``coarse_factor``, and a camera frame is not in the CPU cache, so memory
   traffic dominates; bilinear or area averaging cost 3x and 18x as much here), thresholds
   the small image and labels its connected components;
2. refines the ``max_candidates`` largest coarse components at full resolution, each in a
   window around its (scaled) bounding box (:class:`~visual_tracking.vision.patch.PatchFinder`:
   HSV threshold, opening, components, area/fill/elongation gates, mask-moment centroid);
3. returns the largest patch that passes the gates.

A search restricted to a window (tracking mode, :mod:`visual_tracking.vision.tracking`)
skips step 1. Step 1 sees a marker of diameter ``d`` px in about ``(d / coarse_factor)^2``
samples: keep ``coarse_factor`` at most a third of the marker's diameter.

Detectors take a BGR image or a :class:`~visual_tracking.vision.hsv.Frame`; the frame keeps
the small HSV image of step 1 (per ``coarse_factor``) and the HSV pixels step 2 converted,
so every search of one frame (tracking window, fallback, a team's other robots) shares
them and gets the same numbers as alone.

Configured with :class:`ColourPatchParameters` (hue in OpenCV units 0..179,
``hue_min > hue_max`` wraps through red; areas in px at full resolution); the camera node
builds it from its flat parameters through :mod:`visual_tracking.vision.pipeline`::

    ColourPatchParameters(HsvRange(170, 8, 120, 255, 60, 255),
                          PatchGate(min_area_px=40.0, max_area_px=5000.0),
                          open_px=3,            # opening kernel (px), 0 disables
                          close_px=0,           # closing kernel (px), fills specular holes
                          coarse_factor=4,      # shrink factor of the full-frame search
                          max_candidates=4,     # coarse components refined at full size
                          image_size=(640, 480))  # optional: reject frames of another size
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from visual_tracking.vision.hsv import Frame, HsvRange, HsvThreshold
from visual_tracking.vision.image_check import clip_window
from visual_tracking.vision.patch import (label_components, Patch, PatchFinder, PatchGate,
                                          PatchSearch)
from visual_tracking.vision.result import Detection, FULL_FRAME, not_found, WINDOW

#: Extra full-resolution margin (px) around a scaled coarse bounding box.
_REFINE_MARGIN_PX = 4
#: Width (coarse px) of the mixed edge band of a coarse component.
_EDGE_PX = 1.5


@dataclass(frozen=True)
class ColourPatchParameters:
    """Configuration of :class:`ColourPatchDetector` (see the module docstring)."""

    hsv: HsvRange
    gate: PatchGate = field(default_factory=PatchGate)
    open_px: int = 3
    close_px: int = 0
    coarse_factor: int = 4
    max_candidates: int = 4
    image_size: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        if int(self.coarse_factor) != self.coarse_factor or not 1 <= self.coarse_factor <= 16:
            raise ValueError(f'coarse_factor must be an integer in 1..16, got '
                             f'{self.coarse_factor!r}')
        if int(self.max_candidates) != self.max_candidates or self.max_candidates < 1:
            raise ValueError(f'max_candidates must be an integer >= 1, got '
                             f'{self.max_candidates!r}')
        if self.image_size is not None:
            size = tuple(int(side) for side in self.image_size)
            if len(size) != 2 or min(size) <= 0:
                raise ValueError(f'image_size must be [width, height] > 0, got '
                                 f'{self.image_size!r}')
            object.__setattr__(self, 'image_size', size)


def coarse_hsv(bgr: np.ndarray, factor: int) -> np.ndarray:
    """Return the HSV of the frame subsampled by ``factor`` (nearest neighbour: see above)."""
    height, width = bgr.shape[:2]
    small = cv2.resize(bgr, (max(width // factor, 1), max(height // factor, 1)),
                       interpolation=cv2.INTER_NEAREST)
    return cv2.cvtColor(small, cv2.COLOR_BGR2HSV)


class ColourPatchDetector:
    """
    Finds the centre of the largest gated colour patch (no heading).

    ``detect`` never raises for bad images: wrong dtype, channel count, size, or no marker
    give a :class:`~visual_tracking.vision.result.Detection` with ``found=False`` and a
    reason. ``position_std_px`` is the edge-binarisation estimate of
    :mod:`visual_tracking.vision.patch`.
    """

    def __init__(self, parameters: ColourPatchParameters) -> None:
        self.parameters = parameters
        self._coarse_threshold = HsvThreshold(parameters.hsv)
        self._finder = PatchFinder(HsvThreshold(parameters.hsv), parameters.gate,
                                   parameters.open_px, parameters.close_px)

    def detect(self, image: np.ndarray | Frame, window: Sequence[float] | None = None
               ) -> Detection:
        """Detect the marker in a BGR image, optionally only in ``(x0, y0, x1, y1)`` (px)."""
        search = FULL_FRAME if window is None else WINDOW
        result = self.find_patch(image, window)
        if isinstance(result, str):
            return not_found(result, search)
        return Detection(found=True, position=result.centroid, area_px=result.area_px,
                         radius_px=result.radius_px, position_std_px=result.position_std_px,
                         search=search)

    def find_patch(self, image: np.ndarray | Frame, window: Sequence[float] | None = None
                   ) -> Patch | str:
        """Return the accepted :class:`Patch`, or a reason string when there is none."""
        frame, problem = Frame.of(image, self.parameters.image_size)
        if frame is None:
            return problem
        if window is None:
            return self._search_full_frame(frame)
        bounds = clip_window(window, frame.width, frame.height)
        if bounds is None:
            return (f'search window {tuple(window)} misses the {frame.width} x {frame.height} '
                    'image')
        search = self._refine(frame, bounds)
        return search.patch if search.patch is not None else search.reason

    def _refine(self, frame: Frame, bounds: tuple[int, int, int, int]) -> PatchSearch:
        """Full-resolution search; a patch cut by the window is searched again in a larger one."""
        search = self._finder.find(frame, bounds)
        if search.clipped:
            left, top, box_w, box_h = search.patch.bbox
            margin = max(box_w, box_h)
            wider = clip_window((left - margin, top - margin, left + box_w + margin,
                                 top + box_h + margin), frame.width, frame.height)
            search = self._finder.find(frame, wider)
        return search

    def _coarse_candidates(self, stats: np.ndarray, pixel_area: float
                           ) -> tuple[np.ndarray, np.ndarray]:
        """
        Coarse components that could pass the gates, largest first, and area bounds (px).

        A coarse component of ``a`` px stands for between ``(sqrt(a) -/+ _EDGE_PX)^2`` coarse
        px of the full-resolution patch (its edge may fall anywhere between samples); times
        ``pixel_area`` that bounds the full-resolution area. Shape (fill ratio, aspect of
        the box, both at half the gate's strictness) is only judged on >= 9 coarse px.
        """
        gate = self.parameters.gate
        areas = stats[:, cv2.CC_STAT_AREA]
        widths = stats[:, cv2.CC_STAT_WIDTH]
        heights = stats[:, cv2.CC_STAT_HEIGHT]
        side = np.sqrt(areas)
        largest = (side + _EDGE_PX) ** 2 * pixel_area
        smallest = np.maximum(side - _EDGE_PX, 0.0) ** 2 * pixel_area
        sized = (smallest <= gate.max_area_px) & (largest >= gate.min_area_px)
        shaped = ((areas >= 0.5 * gate.min_fill_ratio * widths * heights)
                  & (np.maximum(widths, heights)
                     <= 2.0 * gate.max_elongation * np.minimum(widths, heights) + 1))
        candidates = np.flatnonzero(sized & (shaped | (areas < 9)))
        order = candidates[np.argsort(-areas[candidates], kind='stable')]
        return order, largest[order]

    def _search_full_frame(self, frame: Frame) -> Patch | str:
        height, width = frame.height, frame.width
        parameters = self.parameters
        small_hsv = frame.shared(('coarse_hsv', parameters.coarse_factor),
                                 lambda: coarse_hsv(frame.bgr, parameters.coarse_factor))
        small_h, small_w = small_hsv.shape[:2]
        mask = self._coarse_threshold(small_hsv, np.empty((small_h, small_w), np.uint8))
        count, _, stats, _ = label_components(mask)
        if count < 2:
            return 'no pixels in the HSV range'
        scale_u, scale_v = width / small_w, height / small_h
        order, largest = self._coarse_candidates(stats[1:], scale_u * scale_v)
        if order.size == 0:
            return (f'{count - 1} coarse patch(es) rejected: area or shape far outside the '
                    'gates')
        best: Patch | None = None
        reasons = []
        margin = 2 * parameters.coarse_factor + _REFINE_MARGIN_PX + parameters.open_px
        for index, upper_area in zip(order[:parameters.max_candidates],
                                     largest[:parameters.max_candidates]):
            if best is not None and upper_area < best.area_px:
                break  # Candidates are sorted by size: none of the rest can be larger.
            left, top, box_w, box_h = stats[index + 1, :4]
            bounds = clip_window((left * scale_u - margin, top * scale_v - margin,
                                  (left + box_w) * scale_u + margin,
                                  (top + box_h) * scale_v + margin), width, height)
            search = self._refine(frame, bounds)
            if search.patch is None:
                reasons.append(search.reason)
            elif best is None or search.patch.area_px > best.area_px:
                best = search.patch
        if best is not None:
            return best
        return 'no patch passed the gates (' + ' | '.join(reasons) + ')'
