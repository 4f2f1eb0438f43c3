"""
Corrections of a detected image point: lens distortion and marker height.

Order: undistort first (the floor homography ``H`` relates floor points to *ideal*,
undistorted pixels), then correct for the marker's height.

Height correction. ``H`` describes the floor plane ``z = 0``, but a marker mounted at
height ``h`` on the robot projects elsewhere. Let ``C`` be the camera centre (m, world
frame, floor at ``z = 0``, ``C_z > h``) and ``p`` the detected (ideal) pixel. The camera
ray through ``p`` meets the floor at ``F = H^{-1} p`` (dehomogenised), and the elevated
marker ``P`` lies on the same ray: ``P = C + s (F - C)``. ``P_z = h`` gives
``s = (C_z - h) / C_z``, hence ``P_xy = C_xy + (1 - h / C_z) (F_xy - C_xy)``. The floor
point under the marker is ``(P_x, P_y, 0)`` and its image is ``H P_xy``. Only ``H`` and
``C`` are needed; :func:`camera_centre_from_homography` recovers ``C`` from ``H`` and the
intrinsic matrix when the full pose is not at hand. For a camera looking straight down
from height ``Z``, this shrinks offsets from the principal point by ``(Z - h) / Z``.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.settings import one_of
from visual_tracking.core.validation import require_finite
from visual_tracking.vision.camera_info import DISTORTION_MODELS
from visual_tracking.vision.result import Detection


def undistort_image_point(image_point: np.ndarray, camera_matrix: np.ndarray,
                          distortion: np.ndarray,
                          distortion_model: str = 'plumb_bob') -> np.ndarray:
    """
    Ideal (undistorted) pixel(s) of distorted pixel(s) (..., 2), same camera matrix (px).

    ``distortion`` is the coefficient vector of ``distortion_model`` (one of
    :data:`DISTORTION_MODELS`): OpenCV's ``(k1, k2, p1, p2[, k3, ...])``, or the fisheye
    ``(k1, k2, k3, k4)`` for ``equidistant``. Only the point is undistorted, not the image
    (``cv2.undistortPoints`` or ``cv2.fisheye.undistortPoints`` with ``P = camera_matrix``).
    """
    points = require_finite(np.asarray(image_point, dtype=float), 'image_point')
    matrix = require_finite(np.asarray(camera_matrix, dtype=float), 'camera_matrix')
    coefficients = require_finite(np.asarray(distortion, dtype=float).ravel(), 'distortion')
    if matrix.shape != (3, 3) or points.shape[-1] != 2:
        raise ValueError('camera_matrix must be 3x3 and image_point (..., 2)')
    reason = one_of(distortion_model, DISTORTION_MODELS)
    if reason is not None:
        raise ValueError(f'distortion_model {reason}')
    flat = points.reshape(-1, 1, 2)
    if distortion_model == 'equidistant':
        if coefficients.size != 4:
            raise ValueError('the equidistant (fisheye) model has 4 coefficients k1 k2 k3 k4, '
                             f'got {coefficients.size}')
        ideal = cv2.fisheye.undistortPoints(flat, matrix, coefficients, P=matrix)
    else:
        ideal = cv2.undistortPoints(flat, matrix, coefficients, P=matrix)
    return ideal.reshape(points.shape)


def camera_centre_from_homography(homography: np.ndarray, intrinsics: np.ndarray
                                  ) -> np.ndarray:
    """
    Camera centre ``C`` (m, world frame) from ``H = s S [r1 r2 t]`` and ``S`` (eq 4).

    ``S^{-1} H`` is ``[r1 r2 t]`` up to the scale ``s``, fixed by ``|r1| = 1`` (the mean of
    ``|r1|`` and ``|r2|`` for robustness to an imperfect ``H``); ``r3 = r1 x r2`` and
    ``C = -R^T t``. Raises ``ValueError`` if the result is not above the floor.
    """
    matrix = GroundPlaneCamera(homography).homography
    columns = np.linalg.solve(np.asarray(intrinsics, dtype=float), matrix)
    scale = 0.5 * (np.linalg.norm(columns[:, 0]) + np.linalg.norm(columns[:, 1]))
    columns = columns / scale
    r1, r2, t = columns[:, 0], columns[:, 1], columns[:, 2]
    rotation = np.column_stack([r1, r2, np.cross(r1, r2)])
    centre = -rotation.T @ t
    if centre[2] <= 0.0:
        raise ValueError('homography and intrinsics put the camera below the floor')
    return centre


def floor_image_point(image_point: np.ndarray, homography: np.ndarray,
                      camera_centre: np.ndarray, marker_height_m: float) -> np.ndarray:
    """
    Image point(s) (px) of the floor point under a marker seen at ``image_point`` (px).

    ``homography`` is the floor -> image ``H``, ``camera_centre`` the camera centre (m) and
    ``marker_height_m`` the marker's height above the floor (m, below the camera). See the
    module docstring for the derivation.
    """
    camera = GroundPlaneCamera(homography)
    centre = require_finite(np.asarray(camera_centre, dtype=float), 'camera_centre')
    height = float(marker_height_m)
    if centre.shape != (3,):
        raise ValueError(f'camera_centre must be a 3-vector, got shape {centre.shape}')
    if not np.isfinite(height) or height >= centre[2]:
        raise ValueError(f'marker_height_m must be finite and below the camera '
                         f'(z = {centre[2]:g} m), got {marker_height_m!r}')
    floor = camera.back_project(image_point)
    under_marker = centre[:2] + (1.0 - height / centre[2]) * (floor - centre[:2])
    return camera.project(under_marker)


class PointCorrection:
    """
    Undistortion and/or height correction applied to detections (positions and heading).

    The heading is corrected by mapping a point ``step_px`` ahead along it as well.
    """

    def __init__(self, camera_matrix: np.ndarray | None = None,
                 distortion: np.ndarray | None = None,
                 homography: np.ndarray | None = None,
                 camera_centre: np.ndarray | None = None,
                 marker_height_m: float = 0.0, step_px: float = 5.0,
                 distortion_model: str = 'plumb_bob') -> None:
        if (camera_matrix is None) != (distortion is None):
            raise ValueError('camera_matrix and distortion must be given together')
        if marker_height_m != 0.0 and (homography is None or camera_centre is None):
            raise ValueError('a marker height needs the homography and the camera centre')
        self.camera_matrix = camera_matrix
        self.distortion = distortion
        self.distortion_model = distortion_model
        self.homography = homography
        self.camera_centre = camera_centre
        self.marker_height_m = float(marker_height_m)
        self.step_px = float(step_px)

    def correct_point(self, image_point: np.ndarray) -> np.ndarray:
        """Corrected image point(s) (px)."""
        points = np.asarray(image_point, dtype=float)
        if self.camera_matrix is not None:
            points = undistort_image_point(points, self.camera_matrix, self.distortion,
                                           self.distortion_model)
        if self.marker_height_m != 0.0:
            points = floor_image_point(points, self.homography, self.camera_centre,
                                       self.marker_height_m)
        return points

    def apply(self, detection: Detection) -> Detection:
        """Return ``detection`` with corrected position and heading (found ones only)."""
        if not detection.found:
            return detection
        if detection.heading is None:
            return replace(detection, position=self.correct_point(detection.position))
        ahead = detection.position + self.step_px * np.array([np.cos(detection.heading),
                                                              np.sin(detection.heading)])
        position, ahead = self.correct_point(np.vstack([detection.position, ahead]))
        vector = ahead - position
        return replace(detection, position=position,
                       heading=float(np.arctan2(vector[1], vector[0])))
