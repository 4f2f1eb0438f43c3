"""The paper's Bernstein-Bezier formulas written out independently, as truth for the tests."""

from math import comb, factorial

import numpy as np


def eq43_44(points, derivative, at_end):
    """Return eq 43 (lambda -> 0) or 44 (lambda -> 1): d-th lambda-derivative at an end."""
    order = len(points) - 1
    first = order if at_end else derivative
    total = sum((-1) ** i * comb(derivative, i) * np.asarray(points[first - i])
                for i in range(derivative + 1))
    return comb(order, derivative) * factorial(derivative) * total
