"""
HSV colour thresholds, including red hues that wrap around 0.

Hue is in OpenCV 8-bit units (degrees / 2, 0..179), saturation and value in 0..255, as
``cv2.cvtColor(..., cv2.COLOR_BGR2HSV)`` produces them. A range with ``hue_min > hue_max``
wraps through red: ``hue_min = 170, hue_max = 10`` accepts 170..179 and 0..10.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

_HUE_LIMIT = 179
_CHANNEL_LIMIT = 255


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

    @classmethod
    def from_mapping(cls, values: Mapping[str, int]) -> HsvRange:
        """Build from a mapping with the field names (e.g. a YAML block); unknown keys raise."""
        unknown = set(values) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f'unknown HSV range keys: {", ".join(sorted(unknown))}')
        return cls(**values)

    def as_dict(self) -> dict:
        """Return the thresholds as a plain dict (the YAML form)."""
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    @property
    def wraps(self) -> bool:
        """Tell whether the hue interval passes through 0 (red)."""
        return self.hue_min > self.hue_max

    def bounds(self) -> list:
        """``(low, high)`` uint8 triples for ``cv2.inRange``: one pair, two when wrapping."""
        if self.wraps:
            hues = [(self.hue_min, _HUE_LIMIT), (0, self.hue_max)]
        else:
            hues = [(self.hue_min, self.hue_max)]
        return [(np.array([h_low, self.sat_min, self.val_min], np.uint8),
                 np.array([h_high, self.sat_max, self.val_max], np.uint8))
                for h_low, h_high in hues]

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
