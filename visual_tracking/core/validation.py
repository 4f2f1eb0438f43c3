"""Input checks shared by the core: every public entry point rejects non-finite numbers."""

from __future__ import annotations

import numpy as np


def require_finite(values: np.ndarray, name: str) -> np.ndarray:
    """Return ``values`` unchanged, or raise ``ValueError`` naming ``name`` if any is NaN/Inf."""
    array = np.asarray(values)
    if array.dtype.kind not in 'biuf':
        raise ValueError(f'{name} must be numeric, got dtype {array.dtype}')
    if not np.all(np.isfinite(array)):
        raise ValueError(f'{name} must be finite, got {values!r}')
    return array


def require_positive(value: float, name: str) -> float:
    """Return ``value`` as float, or raise ``ValueError`` if it is not a finite number > 0."""
    number = float(value)
    if not np.isfinite(number) or number <= 0.0:
        raise ValueError(f'{name} must be a finite number > 0, got {value!r}')
    return number
