"""
HSV colour thresholds (red hues wrap around 0) and the frame whose HSV they read.

Hue is in OpenCV 8-bit units (degrees / 2, 0..179), saturation and value in 0..255, as
``cv2.cvtColor(..., cv2.COLOR_BGR2HSV)`` produces them. A range with ``hue_min > hue_max``
wraps through red: ``hue_min = 170, hue_max = 10`` accepts 170..179 and 0..10.

A :class:`Frame` converts a BGR frame to HSV lazily, where a search asks for it, and keeps
it for every later search of the same frame (the tracking window, the full-frame fallback,
the other robots of a team): nothing outside the searched windows is converted, and a pixel
twice only where windows overlap (see :meth:`Frame.hsv`). Converting all of a 1280 x 720
frame costs 3.5 ms here, one robot's tracking window about 0.07 ms.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from visual_tracking.vision.image_check import prepare_bgr

_HUE_LIMIT = 179
_CHANNEL_LIMIT = 255
#: Side (px) of the squares in which a Frame records which pixels it has converted.
_TILE_PX = 8
#: cv2's BGR -> HSV runs vectorised on rows of at least this many px and 6x slower on
#: narrower ones (OpenCV 4.x/5.x here), so a narrower strip is widened to it.
_MIN_CONVERSION_WIDTH_PX = 64


def _check_integer(value: int, low: int, high: int, name: str) -> int:
    if isinstance(value, bool) or not float(value).is_integer():
        raise ValueError(f'{name} must be an integer, got {value!r}')
    number = int(value)
    if not low <= number <= high:
        raise ValueError(f'{name} must be in {low}..{high}, got {number}')
    return number


@dataclass(frozen=True)
class HsvRange:
    """Inclusive HSV box; hue wraps through 0 when ``hue_min > hue_max``."""

    hue_min: int
    hue_max: int
    sat_min: int = 80
    sat_max: int = 255
    val_min: int = 50
    val_max: int = 255

    def __post_init__(self) -> None:
        for name in ('hue_min', 'hue_max'):
            object.__setattr__(self, name,
                               _check_integer(getattr(self, name), 0, _HUE_LIMIT, name))
        for name in ('sat_min', 'sat_max', 'val_min', 'val_max'):
            object.__setattr__(self, name,
                               _check_integer(getattr(self, name), 0, _CHANNEL_LIMIT, name))
        if self.sat_min > self.sat_max:
            raise ValueError(f'sat_min ({self.sat_min}) must not exceed sat_max ({self.sat_max})')
        if self.val_min > self.val_max:
            raise ValueError(f'val_min ({self.val_min}) must not exceed val_max ({self.val_max})')

    @property
    def wraps(self) -> bool:
        """Tell whether the hue interval passes through 0 (red)."""
        return self.hue_min > self.hue_max

    def hue_intervals(self) -> list:
        """Inclusive ``(low, high)`` hue intervals: one, or two when wrapping through 0."""
        if self.wraps:
            return [(self.hue_min, _HUE_LIMIT), (0, self.hue_max)]
        return [(self.hue_min, self.hue_max)]

    def bounds(self) -> list:
        """``(low, high)`` uint8 triples for ``cv2.inRange``: one pair, two when wrapping."""
        return [(np.array([h_low, self.sat_min, self.val_min], np.uint8),
                 np.array([h_high, self.sat_max, self.val_max], np.uint8))
                for h_low, h_high in self.hue_intervals()]

    def overlaps(self, other: HsvRange) -> bool:
        """Tell whether some HSV pixel lies in both ranges (hue, saturation and value)."""
        return (self.sat_min <= other.sat_max and other.sat_min <= self.sat_max
                and self.val_min <= other.val_max and other.val_min <= self.val_max
                and any(low <= other_high and other_low <= high
                        for low, high in self.hue_intervals()
                        for other_low, other_high in other.hue_intervals()))

    def hue_contains(self, hue: np.ndarray) -> np.ndarray:
        """Whether hue value(s) lie in the (possibly wrapping) hue interval."""
        hue = np.asarray(hue)
        if self.wraps:
            return (hue >= self.hue_min) | (hue <= self.hue_max)
        return (hue >= self.hue_min) & (hue <= self.hue_max)


class HsvThreshold:
    """Applies an :class:`HsvRange` to HSV images, reusing its scratch buffer between calls."""

    def __init__(self, hsv_range: HsvRange) -> None:
        self.range = hsv_range
        self._bounds = hsv_range.bounds()
        self._scratch = np.empty((0, 0), np.uint8)

    def __call__(self, hsv: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Write the 0/255 membership mask of the ``hsv`` image into ``mask`` and return it."""
        low, high = self._bounds[0]
        cv2.inRange(hsv, low, high, dst=mask)
        if len(self._bounds) == 2:
            if self._scratch.shape != mask.shape:
                self._scratch = np.empty_like(mask)
            low, high = self._bounds[1]
            cv2.inRange(hsv, low, high, dst=self._scratch)
            cv2.bitwise_or(mask, self._scratch, dst=mask)
        return mask


class Frame:
    """
    One BGR frame and what its searches derive from it, each made once.

    ``bgr`` is ``H x W x 3`` uint8 as :func:`prepare_bgr` passes it. Derived: the HSV image,
    converted lazily (module docstring, :meth:`hsv`), and any other per-frame result a
    detector keeps with :meth:`shared` (the coarse frame, an ArUco dictionary's tags).
    """

    def __init__(self, bgr: np.ndarray) -> None:
        self.bgr = bgr
        self.height, self.width = bgr.shape[:2]
        self._hsv = np.empty_like(bgr)
        self._converted = np.zeros((-(-self.height // _TILE_PX), -(-self.width // _TILE_PX)),
                                   bool)
        self._shared: dict = {}

    @classmethod
    def of(cls, image: object, expected_size: Sequence[int] | None = None
           ) -> tuple[Frame | None, str]:
        """
        Return ``(frame, '')`` for a usable image or Frame, else ``(None, why)``.

        Checks as :func:`prepare_bgr`; a Frame is returned as it is (its size checked), so
        the searches given it share its conversions.
        """
        if isinstance(image, Frame):
            bgr, problem = prepare_bgr(image.bgr, expected_size)
            return (None if bgr is None else image), problem
        bgr, problem = prepare_bgr(image, expected_size)
        return (None if bgr is None else cls(bgr)), problem

    def hsv(self, window: tuple[int, int, int, int]) -> np.ndarray:
        """
        Return the HSV of the clipped window ``(x0, y0, x1, y1)`` (px), converting what is not.

        What is converted is the window's part within the bounding box of its tiles not yet
        converted, in one call: pixels converted before inside that box (where windows
        overlap) are converted again, to the same values, since one call costs less here
        than several narrower ones. A tile counts as converted once all its pixels are.
        """
        x0, y0, x1, y1 = window
        top, left = y0 // _TILE_PX, x0 // _TILE_PX
        pending = ~self._converted[top:-(-y1 // _TILE_PX), left:-(-x1 // _TILE_PX)]
        if x1 > x0 and y1 > y0 and pending.any():
            rows = np.flatnonzero(pending.any(axis=1)) + top
            columns = np.flatnonzero(pending.any(axis=0)) + left
            self._convert(max(x0, columns[0] * _TILE_PX), max(y0, rows[0] * _TILE_PX),
                          min(x1, (columns[-1] + 1) * _TILE_PX),
                          min(y1, (rows[-1] + 1) * _TILE_PX))
        return self._hsv[y0:y1, x0:x1]

    def _convert(self, x0: int, y0: int, x1: int, y1: int) -> None:
        """Convert the pixels ``[y0, y1) x [x0, x1)``; mark the tiles wholly inside."""
        if x1 - x0 < _MIN_CONVERSION_WIDTH_PX:
            x1 = min(x0 + _MIN_CONVERSION_WIDTH_PX, self.width)
            x0 = max(x1 - _MIN_CONVERSION_WIDTH_PX, 0)
        cv2.cvtColor(self.bgr[y0:y1, x0:x1], cv2.COLOR_BGR2HSV, dst=self._hsv[y0:y1, x0:x1])
        rows, columns = self._converted.shape
        self._converted[-(-y0 // _TILE_PX):rows if y1 == self.height else y1 // _TILE_PX,
                        -(-x0 // _TILE_PX):columns if x1 == self.width else x1 // _TILE_PX] = True

    def shared(self, key: Hashable, compute: Callable[[], Any]) -> Any:
        """
        Return ``compute()``, made at the first call for ``key`` in this frame only.

        ``key`` must name everything the result depends on besides the frame; callers must
        not modify the result, which every later caller receives.
        """
        if key not in self._shared:
            self._shared[key] = compute()
        return self._shared[key]


def shared_frame(image: object) -> object:
    """
    Return a :class:`Frame` of a usable image (or the Frame itself), else ``image``.

    Searches of one frame that all receive the result share its conversions; an unusable
    image is passed on unchanged for each detector to report why.
    """
    frame, _ = Frame.of(image)
    return image if frame is None else frame
