"""
Ground-plane camera model: the homography between floor and image (paper, section 2.2).

Conventions
-----------
* Floor points ``p_w = [x, y]`` are in metres, image points ``p_p = [u, v]`` in pixels.
* ``H`` maps homogeneous floor points to homogeneous image points, ``lambda p_p = H p_w``
  (eq 4); ``lambda = h3^T p_w`` is the depth of the floor point along the optical axis
  (up to the scale of ``H``), so it must be positive for points the camera can see.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from visual_tracking.core.validation import require_finite

#: Condition number above which a homography is treated as singular.
_MAX_CONDITION = 1e12

#: Below this ``|f x e_z|`` (sine of the angle to the vertical) the optical axis is vertical.
_VERTICAL_AXIS = 1e-9


class JacobianEntries(NamedTuple):
    """``F`` (px/m) and ``dF/dt`` (px/(m s)) row-major, and the floor velocity (m/s)."""

    f00: float
    f01: float
    f10: float
    f11: float
    rate00: float
    rate01: float
    rate10: float
    rate11: float
    floor_dx: float
    floor_dy: float


class HomographyError(ValueError):
    """A homography is singular, non-finite, or puts the floor behind the camera."""


def _as_points(points: np.ndarray, name: str) -> np.ndarray:
    array = require_finite(np.asarray(points, dtype=float), name)
    if array.shape[-1] != 2:
        raise ValueError(f'{name} must have shape (..., 2), got {array.shape}')
    return array


def validate_homography(homography: np.ndarray) -> np.ndarray:
    """
    Return ``homography`` as a float 3x3 array, unchanged.

    Raises :class:`HomographyError` if it is not 3x3, not finite or (numerically) singular.
    """
    matrix = np.asarray(homography, dtype=float)
    if matrix.shape != (3, 3):
        raise HomographyError(f'homography must be 3x3, got shape {matrix.shape}')
    if not np.all(np.isfinite(matrix)):
        raise HomographyError('homography has non-finite entries')
    if np.linalg.cond(matrix) > _MAX_CONDITION:
        raise HomographyError('homography is singular (condition number too large)')
    return matrix


@dataclass(frozen=True)
class GroundPlaneCamera:
    """
    A camera that sees the floor plane through the homography ``H`` (eqs 4-7, 12).

    ``H`` is defined up to scale; its sign must make the depth ``lambda = h3^T p_w`` positive
    on the visible floor, as ``S [r1 r2 t]`` of eq 4 does (``estimate_homography`` and
    ``homography_from_camera`` return it so). Floor points with ``lambda <= 0`` are behind
    the camera and are rejected.
    """

    homography: np.ndarray

    def __post_init__(self) -> None:
        matrix = validate_homography(self.homography)
        object.__setattr__(self, 'homography', matrix)
        object.__setattr__(self, '_inverse', np.linalg.inv(matrix))
        object.__setattr__(self, '_rows', matrix.tolist())
        object.__setattr__(self, '_inverse_rows', self._inverse.tolist())

    @property
    def inverse(self) -> np.ndarray:
        """Image -> floor homography ``H^{-1}``."""
        return self._inverse

    def depth(self, floor_point: np.ndarray) -> np.ndarray:
        """Projective depth ``lambda = h3^T p_w`` of floor points (eq 4), shape ``(...)``."""
        floor = _as_points(floor_point, 'floor_point')
        h3 = self.homography[2]
        return floor @ h3[:2] + h3[2]

    def project(self, floor_point: np.ndarray) -> np.ndarray:
        """
        Image point(s) in px of floor point(s) in m (eq 6).

        Raises :class:`HomographyError` if a point lies on or behind the camera's
        horizon (``lambda <= 0``): such a point has no image.
        """
        floor = _as_points(floor_point, 'floor_point')
        homogeneous = floor @ self.homography[:, :2].T + self.homography[:, 2]
        depth = homogeneous[..., 2]
        if np.any(depth <= 0.0):
            raise HomographyError('floor point is on or behind the camera horizon (lambda <= 0)')
        return homogeneous[..., :2] / depth[..., None]

    def project_point(self, x: float, y: float) -> tuple[float, float]:
        """:meth:`project` of one floor point in scalars, for per-sample loops (px)."""
        h = self._rows
        depth = h[2][0] * x + h[2][1] * y + h[2][2]
        if not depth > 0.0:
            raise HomographyError('floor point is on or behind the camera horizon (lambda <= 0)')
        return ((h[0][0] * x + h[0][1] * y + h[0][2]) / depth,
                (h[1][0] * x + h[1][1] * y + h[1][2]) / depth)

    def back_project(self, image_point: np.ndarray) -> np.ndarray:
        """
        Floor point(s) in m seen at image point(s) in px (inverse of eq 6).

        Raises :class:`HomographyError` if the pixel looks at or above the horizon, so that
        its ray never meets the floor in front of the camera.
        """
        image = _as_points(image_point, 'image_point')
        homogeneous = image @ self._inverse[:, :2].T + self._inverse[:, 2]
        scale = homogeneous[..., 2]
        floor = homogeneous[..., :2] / np.where(scale == 0.0, np.nan, scale)[..., None]
        if np.any(~np.isfinite(floor)) or np.any(self.depth(np.nan_to_num(floor)) <= 0.0):
            raise HomographyError('image point looks at or above the horizon of the floor')
        return floor

    def back_project_point(self, u: float, v: float) -> tuple[float, float]:
        """:meth:`back_project` of one image point in scalars, for per-sample loops (m)."""
        h = self._inverse_rows
        scale = h[2][0] * u + h[2][1] * v + h[2][2]
        if not scale > 0.0:
            raise HomographyError('image point looks at or above the horizon of the floor')
        return ((h[0][0] * u + h[0][1] * v + h[0][2]) / scale,
                (h[1][0] * u + h[1][1] * v + h[1][2]) / scale)

    def jacobian(self, image_point: np.ndarray) -> np.ndarray:
        """
        Image Jacobian ``F = d(u, v) / d(x, y)`` at one image point (eq 7), px/m, 2x2.

        Eq 7 in the paper prints the prefactor as ``1 / p_w^T (h3 h2^T - h1 h3^T)``; the
        derivative of eq 6 has ``1 / (h3^T p_w)^2`` there instead. Dividing the numerator
        ``(h3^T p_w) h_i^T - (h_i^T p_w) h3^T`` by it gives the form used here,
        ``F_ij = (h_ij - p_i h_3j) / lambda``, which needs only the image point: the depth
        follows from ``H^{-1} [u, v, 1]^T = [x, y, 1]^T / lambda``.
        """
        return self.jacobian_with_rate(image_point, (0.0, 0.0))[0]

    def jacobian_rate(self, image_point: np.ndarray, image_velocity: np.ndarray) -> np.ndarray:
        """Time derivative ``dF/dt`` along a motion with image velocity ``pdot`` (eq 9)."""
        return self.jacobian_with_rate(image_point, image_velocity)[1]

    def jacobian_with_rate(self, image_point: np.ndarray,
                           image_velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``F`` (px/m) and ``dF/dt`` (px/(m s)) at one image point and velocity (eqs 7, 9)."""
        entries = self.jacobian_entries(image_point, image_velocity)
        return (np.array(entries[:4]).reshape(2, 2), np.array(entries[4:8]).reshape(2, 2))

    def jacobian_entries(self, image_point: np.ndarray,
                         image_velocity: np.ndarray) -> JacobianEntries:
        """
        Row-major entries of ``F`` and ``dF/dt``, then ``F^{-1} pdot``, for the control step.

        With ``F = M / lambda``, ``M_ij = h_ij - p_i h_3j``: ``dM_ij/dt = -pdot_i h_3j`` and
        ``dlambda/dt = h3[:2]^T F^{-1} pdot``, so ``dF/dt = (dM/dt - F dlambda/dt) / lambda``.
        The floor velocity ``F^{-1} pdot`` (m/s) needed on the way is returned too.
        """
        du, dv = float(image_velocity[0]), float(image_velocity[1])
        f00, f01, f10, f11, inverse_depth = self._jacobian_scalars(float(image_point[0]),
                                                                   float(image_point[1]))
        h20, h21, _ = self._rows[2]
        determinant = f00 * f11 - f01 * f10
        floor_dx = (f11 * du - f01 * dv) / determinant
        floor_dy = (f00 * dv - f10 * du) / determinant
        depth_rate = h20 * floor_dx + h21 * floor_dy
        return JacobianEntries(f00, f01, f10, f11,
                               (-du * h20 - f00 * depth_rate) * inverse_depth,
                               (-du * h21 - f01 * depth_rate) * inverse_depth,
                               (-dv * h20 - f10 * depth_rate) * inverse_depth,
                               (-dv * h21 - f11 * depth_rate) * inverse_depth,
                               floor_dx, floor_dy)

    def jacobian_point(self, u: float, v: float) -> tuple[float, float, float, float]:
        """Row-major entries of ``F`` (px/m, eq 7) at one image point, in scalars."""
        return self._jacobian_scalars(u, v)[:4]

    def _jacobian_scalars(self, u: float, v: float) -> tuple[float, ...]:
        """``F_ij = (h_ij - p_i h_3j) / lambda`` (:meth:`jacobian`), and ``1 / lambda``."""
        (h00, h01, _), (h10, h11, _), (h20, h21, _) = self._rows
        inverse = self._inverse_rows[2]
        inverse_depth = inverse[0] * u + inverse[1] * v + inverse[2]
        if not inverse_depth > 0.0:
            raise HomographyError('image point looks at or above the horizon of the floor')
        return ((h00 - u * h20) * inverse_depth, (h01 - u * h21) * inverse_depth,
                (h10 - v * h20) * inverse_depth, (h11 - v * h21) * inverse_depth, inverse_depth)

    def floor_velocity(self, image_point: np.ndarray, image_velocity: np.ndarray) -> np.ndarray:
        """Floor velocity ``[xdot, ydot]`` in m/s of an image motion: ``F^{-1} pdot`` (eq 7)."""
        velocity = _as_points(image_velocity, 'image_velocity')
        return np.linalg.solve(self.jacobian(image_point), velocity)

    def floor_heading(self, image_point: np.ndarray, image_heading: float) -> float:
        """
        Floor heading (rad) of a direction seen at ``image_heading`` (rad) at ``image_point``.

        A floor direction ``d`` appears as ``F d`` (eq 7), so the image direction
        ``[cos psi, sin psi]`` is the floor direction ``F^{-1} [cos psi, sin psi]``.
        """
        direction = self.floor_velocity(image_point, np.array([np.cos(image_heading),
                                                               np.sin(image_heading)]))
        return float(np.arctan2(direction[1], direction[0]))

    def heading(self, image_point: np.ndarray, image_velocity: np.ndarray) -> np.ndarray:
        """
        Floor heading ``phi`` in rad of a robot moving forward with image velocity (eq 12).

        Eq 12 gives ``tan(phi)`` as a ratio of the components of ``adj(F) pdot``; the
        ratio loses the quadrant (and ``adj(F) = det(F) F^{-1}`` flips it when the image is
        mirrored, ``det F < 0``), so ``atan2`` of ``F^{-1} pdot`` is taken instead.
        """
        floor_velocity = self.floor_velocity(image_point, image_velocity)
        return np.arctan2(floor_velocity[..., 1], floor_velocity[..., 0])


def homography_from_camera(
    intrinsics: np.ndarray, position: np.ndarray, look_at: np.ndarray, roll: float = 0.0,
) -> np.ndarray:
    """
    Floor -> image homography ``H = S [r1 r2 t]`` of a level pinhole camera (eqs 3-4).

    ``intrinsics`` is ``S`` (3x3, px), ``position`` the camera centre ``c`` and ``look_at`` a
    point on its optical axis (both m; the floor is ``z = 0``, ``z`` up). The rows of the
    world -> camera rotation ``R`` (``t = -R c``) are the camera axes in floor coordinates:

    * forward ``f = (look_at - c) / |look_at - c|``, seen at the principal point;
    * right ``r = f x e_z / |f x e_z|``, image ``+u``: parallel to the floor, so the camera is
      level (a horizontal line across the view direction is an image row);
    * down ``d = f x r``, image ``+v``.

    ``roll`` (degrees) then turns the camera about ``f``, right-handed as an aircraft's roll:
    ``r <- cos(roll) r + sin(roll) d``, ``d <- cos(roll) d - sin(roll) r``, so positive roll
    lowers the image's right side and the scene turns by ``-roll`` about the principal point
    (from ``+u`` towards ``-v``: counter-clockwise on screen) when pixels are square.

    A vertical optical axis (straight down or up) has no level orientation: there roll 0
    takes ``r`` along floor ``+x`` (image up is floor ``+y`` looking down), the limit of a
    level camera looking along floor ``+y`` that pitches to the vertical. Raises
    ``ValueError`` for a camera on or below the floor or a ``look_at`` equal to ``position``.
    """
    s_matrix = require_finite(np.asarray(intrinsics, dtype=float), 'intrinsics')
    centre = require_finite(np.asarray(position, dtype=float), 'position')
    target = require_finite(np.asarray(look_at, dtype=float), 'look_at')
    angle = np.radians(float(require_finite(np.asarray(roll, dtype=float), 'roll')))
    if s_matrix.shape != (3, 3) or centre.shape != (3,) or target.shape != (3,):
        raise ValueError('intrinsics must be 3x3, position and look_at 3-vectors')
    if centre[2] <= 0.0:
        raise ValueError('camera must be above the floor (position z > 0)')
    forward = target - centre
    if np.linalg.norm(forward) == 0.0:
        raise ValueError('look_at must differ from the camera position')
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < _VERTICAL_AXIS:
        # Floor +x made orthogonal to the (nearly) vertical axis, so R stays a rotation.
        right = np.array([1.0, 0.0, 0.0]) - forward * forward[0]
    right = right / np.linalg.norm(right)
    down = np.cross(forward, right)
    right, down = (np.cos(angle) * right + np.sin(angle) * down,
                   np.cos(angle) * down - np.sin(angle) * right)
    rotation = np.vstack([right, down, forward])
    translation = -rotation @ centre
    homography = s_matrix @ np.column_stack([rotation[:, 0], rotation[:, 1], translation])
    return validate_homography(homography / homography[2, 2]
                               if homography[2, 2] > 0 else homography)


def intrinsic_matrix(fx: float, fy: float, cx: float, cy: float, skew: float = 0.0) -> np.ndarray:
    """Intrinsic matrix ``S`` of eq 3 (all entries in px)."""
    return np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class HomographyEstimate:
    """A homography fitted to point pairs, with the reprojection error of every pair (px)."""

    homography: np.ndarray
    reprojection_errors: np.ndarray

    @property
    def rms_error(self) -> float:
        """Root-mean-square reprojection error in px."""
        return float(np.sqrt(np.mean(self.reprojection_errors ** 2)))


def estimate_homography(image_points: np.ndarray, floor_points: np.ndarray) -> HomographyEstimate:
    """
    Fit the floor -> image homography to >= 4 point pairs (OpenCV DLT + refinement).

    ``image_points`` (N x 2, px) and ``floor_points`` (N x 2, m) correspond row by row.
    Raises ``ValueError`` for fewer than 4 pairs, duplicated points, or a degenerate set
    (collinear points that leave the homography undetermined).
    """
    image = _as_points(image_points, 'image_points')
    floor = _as_points(floor_points, 'floor_points')
    if image.ndim != 2 or image.shape != floor.shape:
        raise ValueError('image_points and floor_points must both be N x 2 with the same N')
    if len(image) < 4:
        raise ValueError(f'a homography needs at least 4 point pairs, got {len(image)}')
    for name, points in (('image_points', image), ('floor_points', floor)):
        if len(np.unique(np.round(points, 9), axis=0)) < len(points):
            raise ValueError(f'{name} has duplicated points')
    if _dlt_null_space_dimension(image, floor) > 1:
        raise ValueError('degenerate point set (too many collinear points): '
                         'the homography is not determined')
    # Imported here, the one use: the nodes that only map points (trajectory_node,
    # controller_node) then do not load OpenCV (about 15 MB each).
    import cv2
    matrix, _ = cv2.findHomography(floor, image, method=0)
    if matrix is None:
        raise ValueError('OpenCV could not fit a homography to these points (degenerate set)')
    # Fix the free sign and scale of H: positive depth on the (visible) calibration points.
    depths = floor @ matrix[2, :2] + matrix[2, 2]
    matrix = matrix * np.sign(np.median(depths)) / np.linalg.norm(matrix)
    camera = GroundPlaneCamera(matrix)
    errors = np.linalg.norm(camera.project(floor) - image, axis=1)
    return HomographyEstimate(camera.homography, errors)


def leave_one_out_errors(image_points: np.ndarray, floor_points: np.ndarray) -> np.ndarray:
    """
    Each pair's reprojection error (px) under the homography fitted to all the other pairs.

    The fit's own reprojection error is 0 for 4 pairs and flatters any small set: a point
    left out of the fit tests it. Needs >= 5 pairs; NaN where the others are degenerate.
    """
    image = _as_points(image_points, 'image_points')
    floor = _as_points(floor_points, 'floor_points')
    if len(image) < 5:
        raise ValueError(f'leaving one out needs at least 5 point pairs, got {len(image)}')
    errors = np.full(len(image), np.nan)
    for index in range(len(image)):
        others = np.arange(len(image)) != index
        try:
            fit = GroundPlaneCamera(estimate_homography(image[others], floor[others]).homography)
            errors[index] = np.linalg.norm(fit.project(floor[index]) - image[index])
        except ValueError:  # a HomographyError too
            continue  # the others determine no homography, or put this point past the horizon
    return errors


def _normalising_transform(points: np.ndarray) -> np.ndarray:
    """Hartley normalisation: centroid to the origin, mean distance sqrt(2)."""
    centroid = points.mean(axis=0)
    spread = np.mean(np.linalg.norm(points - centroid, axis=1))
    scale = np.sqrt(2.0) / spread if spread > 0 else 1.0
    return np.array([[scale, 0.0, -scale * centroid[0]],
                     [0.0, scale, -scale * centroid[1]],
                     [0.0, 0.0, 1.0]])


def _dlt_null_space_dimension(image: np.ndarray, floor: np.ndarray) -> int:
    """
    Dimension of the null space of the (normalised) DLT system for H.

    A homography is determined exactly when it is 1; collinear configurations raise it.
    """
    rows = []
    image_h = np.column_stack([image, np.ones(len(image))]) @ _normalising_transform(image).T
    floor_h = np.column_stack([floor, np.ones(len(floor))]) @ _normalising_transform(floor).T
    for (u, v, _), point in zip(image_h, floor_h):
        rows.append(np.concatenate([point, np.zeros(3), -u * point]))
        rows.append(np.concatenate([np.zeros(3), point, -v * point]))
    singular = np.linalg.svd(np.array(rows), compute_uv=False)
    padded = np.concatenate([singular, np.zeros(9 - len(singular))])
    return int(np.sum(padded < 1e-8 * padded[0]))
