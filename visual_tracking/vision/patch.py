"""
Full-resolution measurement of colour patches inside a search window.

The centroid of a patch is the mean of its pixel coordinates (the first moments of the
binary mask, pixel centres at integer coordinates). Shape gating rejects false patches:

* ``min_area_px`` / ``max_area_px``: pixel count after morphological opening;
* ``min_fill_ratio``: area / bounding-box area (a disc, also a projected one, has pi/4 when
  axis-aligned and 0.63 for a 2:1 ellipse at 45 deg; stripes at an angle, rings and sparse
  speckle fall far below);
* ``max_elongation``: sqrt of the eigenvalue ratio of the second moments, 1 for a disc and
  ``a / b`` for an ellipse with semi-axes ``a >= b``.

Position standard deviation. Binarisation is the dominant error of a sharp, well-exposed
patch: each of the ~``8 r`` pixels a disc edge of radius ``r`` crosses is in or out by an
error uniform in ``(-1/2, 1/2)`` of a pixel's area (variance 1/12). The centroid shift along
``u`` is ``sum(e_i (u_i - u_c)) / A`` with ``A = pi r^2`` and ``sum (u_i - u_c)^2 ~ 8 r * r^2/2``
over the edge, so ``var = 4 r^3 / (12 pi^2 r^4)`` and ``std = 1 / (pi sqrt(3 r))`` per axis,
evaluated at the equivalent radius ``r = sqrt(A / pi)``. Noise and blur move edge pixels in
the same way; ``vt-bench-detect`` prints the measured error next to this estimate.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from visual_tracking.vision.hsv import Frame, HsvThreshold

#: How many rejection reasons a failed search reports.
_MAX_REASONS = 3


@dataclass(frozen=True)
class PatchGate:
    """Acceptance limits for a colour patch (areas in px at full image resolution)."""

    min_area_px: float = 20.0
    max_area_px: float = 20000.0
    min_fill_ratio: float = 0.5
    max_elongation: float = 3.0

    def __post_init__(self) -> None:
        for name in ('min_area_px', 'max_area_px', 'max_elongation'):
            value = float(getattr(self, name))
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
        if self.min_area_px > self.max_area_px:
            raise ValueError(f'min_area_px ({self.min_area_px}) must not exceed '
                             f'max_area_px ({self.max_area_px})')
        if not 0.0 <= float(self.min_fill_ratio) <= 1.0:
            raise ValueError(f'min_fill_ratio must be in 0..1, got {self.min_fill_ratio!r}')
        if self.max_elongation < 1.0:
            raise ValueError(f'max_elongation must be >= 1, got {self.max_elongation!r}')


@dataclass(frozen=True)
class Patch:
    """An accepted patch: centroid (px, full image), area (px), bounding box ``x, y, w, h``."""

    centroid: np.ndarray
    area_px: float
    bbox: tuple[int, int, int, int]
    fill_ratio: float
    elongation: float

    @property
    def radius_px(self) -> float:
        """Half the bounding-box diagonal: a circle about the centroid holding the patch."""
        return 0.5 * float(np.hypot(self.bbox[2], self.bbox[3]))

    @property
    def position_std_px(self) -> float:
        """Per-axis centroid standard deviation from edge binarisation (module docstring)."""
        radius = np.sqrt(self.area_px / np.pi)
        return float(1.0 / (np.pi * np.sqrt(3.0 * radius)))


@dataclass(frozen=True)
class PatchSearch:
    """The best patch in a window (or None with ``reason``); ``clipped`` if it touches a cut."""

    patch: Patch | None
    reason: str = ''
    clipped: bool = False


def _elongation(component: np.ndarray) -> float:
    moments = cv2.moments(component, binaryImage=True)
    # Eigenvalues of the 2 x 2 second-moment matrix in closed form.
    mean = 0.5 * (moments['mu20'] + moments['mu02'])
    spread = np.hypot(0.5 * (moments['mu20'] - moments['mu02']), moments['mu11'])
    low = mean - spread
    return float(np.sqrt((mean + spread) / low)) if low > 0.0 else float('inf')


def label_components(mask: np.ndarray) -> tuple:
    """
    8-connected components with stats (``cv2.connectedComponentsWithStats`` output).

    Grana's block-based algorithm is the fastest of OpenCV's on sparse masks here.
    """
    return cv2.connectedComponentsWithStatsWithAlgorithm(mask, 8, cv2.CV_32S, cv2.CCL_GRANA)


class PatchFinder:
    """Thresholds a window at full resolution and returns its largest gated patch."""

    def __init__(self, threshold: HsvThreshold, gate: PatchGate, open_px: int = 3,
                 close_px: int = 0) -> None:
        for name, value in (('open_px', open_px), ('close_px', close_px)):
            if int(value) != value or value < 0:
                raise ValueError(f'{name} must be an integer >= 0, got {value!r}')
        self.threshold = threshold
        self.gate = gate
        self._open = (cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (open_px, open_px))
                      if open_px > 1 else None)
        self._close = (cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_px, close_px))
                       if close_px > 1 else None)
        # How far (px) from the pixels in range the morphology reads or writes: the opening's
        # erosion reads open_px // 2 (its dilation stays inside the mask), the closing's
        # dilation writes close_px // 2 further and its erosion reads as far again.
        self._reach = open_px // 2 + 2 * (close_px // 2)

    def find(self, frame: Frame, window: tuple[int, int, int, int]) -> PatchSearch:
        """
        Search the frame's window ``(x0, y0, x1, y1)`` (clipped, px).

        Morphology and labelling run on the bounding box of the pixels in range grown by the
        kernels' reach, not on the whole window: the same result (nothing outside can become
        set; labels keep their raster order) at a fraction of the cost for one marker.
        """
        x0, y0, x1, y1 = window
        mask = self.threshold(frame.hsv(window), np.empty((y1 - y0, x1 - x0), np.uint8))
        left, top, box_w, box_h = cv2.boundingRect(mask)
        if box_w == 0:
            return PatchSearch(None, 'no pixels in the HSV range')
        # Crop origin (window px), so that crop + (u0, v0) is the window's coordinate.
        u0, v0 = max(left - self._reach, 0), max(top - self._reach, 0)
        mask = mask[v0:min(top + box_h + self._reach, y1 - y0),
                    u0:min(left + box_w + self._reach, x1 - x0)]
        if self._open is not None:
            cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._open, dst=mask)
        if self._close is not None:
            cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self._close, dst=mask)
        count, labels, stats, centroids = label_components(mask)
        if count < 2:
            return PatchSearch(None, 'no pixels in the HSV range')
        order = 1 + np.argsort(-stats[1:, cv2.CC_STAT_AREA], kind='stable')
        reasons: list[str] = []
        height, width = frame.height, frame.width
        for label in order:
            left, top, box_w, box_h, area = (int(value) for value in stats[label])
            rejection = self._rejection(area, box_w * box_h)
            if rejection is None:
                component = (labels[top:top + box_h, left:left + box_w] == label)
                elongation = _elongation(component.view(np.uint8))
                if elongation > self.gate.max_elongation:
                    rejection = (f'elongation {elongation:.2f} > max_elongation '
                                 f'{self.gate.max_elongation:g}')
            if rejection is not None:
                reasons.append(rejection)
                continue
            left, top = left + u0, top + v0
            clipped = ((left == 0 and x0 > 0) or (top == 0 and y0 > 0)
                       or (left + box_w == x1 - x0 and x1 < width)
                       or (top + box_h == y1 - y0 and y1 < height))
            patch = Patch(centroid=centroids[label] + (x0 + u0, y0 + v0), area_px=float(area),
                          bbox=(left + x0, top + y0, box_w, box_h),
                          fill_ratio=area / (box_w * box_h), elongation=elongation)
            return PatchSearch(patch, clipped=clipped)
        shown = '; '.join(reasons[:_MAX_REASONS])
        return PatchSearch(None, f'{len(reasons)} patch(es) rejected: {shown}')

    def _rejection(self, area: int, box_area: int) -> str | None:
        gate = self.gate
        if area < gate.min_area_px:
            return f'area {area} px < min_area_px {gate.min_area_px:g}'
        if area > gate.max_area_px:
            return f'area {area} px > max_area_px {gate.max_area_px:g}'
        if area < gate.min_fill_ratio * box_area:
            return f'fill ratio {area / box_area:.2f} < min_fill_ratio {gate.min_fill_ratio:g}'
        return None
