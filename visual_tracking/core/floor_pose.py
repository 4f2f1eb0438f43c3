"""
A marker's image measurement seen on the floor: position in m, heading in floor angles.

The position is the floor point below the marker, ``H^{-1} [u, v, 1]^T`` (inverse of eq 6).
Its covariance follows to first order through the image Jacobian ``F`` (eq 7): an image
displacement ``dp`` is the floor displacement ``F^{-1} dp``, so
``Sigma_floor = F^{-1} Sigma_image F^{-T}``. An image heading ``psi`` is the floor heading
of the floor direction ``g = F^{-1} [cos psi, sin psi]^T``; its sensitivity is
``dphi/dpsi = det(F^{-1}) / |g|^2`` (the cross product of ``g`` and ``dg/dpsi`` over
``|g|^2``), so a variance scales by its square.
"""

from __future__ import annotations

from typing import NamedTuple, Optional

import numpy as np

from visual_tracking.core.camera import GroundPlaneCamera


class FloorPose(NamedTuple):
    """A pose on the floor with its first-order uncertainty."""

    position: np.ndarray                #: floor point x, y (m)
    covariance: np.ndarray              #: 2x2 position covariance (m^2)
    heading: Optional[float]            #: floor heading (rad), None if not measured
    heading_variance: Optional[float]   #: its variance (rad^2), None if not measured


def floor_pose(camera: GroundPlaneCamera, image_point: np.ndarray,
               image_covariance: np.ndarray, image_heading: Optional[float] = None,
               image_heading_variance: Optional[float] = None) -> FloorPose:
    """
    Map an image measurement (px, px^2, rad, rad^2) onto the floor (m, m^2, rad, rad^2).

    Raises :class:`~visual_tracking.core.camera.HomographyError` for a point at or above
    the horizon, which has no floor point.
    """
    point = np.asarray(image_point, dtype=float)
    position = camera.back_project(point)
    inverse_jacobian = np.linalg.inv(camera.jacobian(point))
    covariance = inverse_jacobian @ np.asarray(image_covariance, dtype=float) @ inverse_jacobian.T
    if image_heading is None:
        return FloorPose(position, covariance, None, None)
    direction = inverse_jacobian @ np.array([np.cos(image_heading), np.sin(image_heading)])
    sensitivity = np.linalg.det(inverse_jacobian) / float(direction @ direction)
    variance = (None if image_heading_variance is None
                else sensitivity ** 2 * float(image_heading_variance))
    return FloorPose(position, covariance, float(np.arctan2(direction[1], direction[0])),
                     variance)
