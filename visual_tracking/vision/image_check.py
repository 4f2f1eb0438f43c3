"""Checks that turn unusable images into a reason string instead of an exception."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Smallest image side (px) any detector accepts.
MIN_IMAGE_SIDE_PX = 8


def prepare_bgr(image: object, expected_size: Sequence[int] | None = None
                ) -> tuple[np.ndarray | None, str]:
    """
    Return ``(array, '')`` for a usable ``H x W x 3`` uint8 BGR image, else ``(None, why)``.

    ``expected_size`` is ``(width, height)`` in px when the detector was configured for one
    camera. Arrays whose pixels are not adjacent in memory (e.g. ``image[:, ::2]``) are
    copied, since OpenCV only accepts padded rows, not strided columns.
    """
    if not isinstance(image, np.ndarray):
        return None, f'image is a {type(image).__name__}, not a numpy array'
    if image.dtype != np.uint8:
        return None, f'image dtype is {image.dtype}, expected uint8'
    if image.ndim != 3 or image.shape[2] != 3:
        channels = 1 if image.ndim == 2 else (image.shape[2] if image.ndim == 3 else None)
        return None, (f'image has shape {image.shape} ({channels} channels), '
                      'expected height x width x 3 (BGR)')
    height, width = image.shape[:2]
    if min(height, width) < MIN_IMAGE_SIDE_PX:
        return None, f'image is {width} x {height} px, smaller than {MIN_IMAGE_SIDE_PX} px'
    if expected_size is not None and (width, height) != tuple(expected_size):
        return None, (f'image is {width} x {height} px, configured for '
                      f'{expected_size[0]} x {expected_size[1]} px')
    if image.strides[2] != 1 or image.strides[1] != 3:
        image = np.ascontiguousarray(image)
    return image, ''


def clip_window(window: Sequence[float], width: int, height: int
                ) -> tuple[int, int, int, int] | None:
    """
    Clip a search window ``(x0, y0, x1, y1)`` (px, x1/y1 exclusive) to the image.

    Returns integer bounds, or ``None`` when the window is non-finite or misses the image.
    """
    values = np.asarray(window, dtype=float)
    if values.shape != (4,) or not np.all(np.isfinite(values)):
        return None
    x0 = max(int(np.floor(values[0])), 0)
    y0 = max(int(np.floor(values[1])), 0)
    x1 = min(int(np.ceil(values[2])), width)
    y1 = min(int(np.ceil(values[3])), height)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    return x0, y0, x1, y1
