"""Tests of the ground-plane camera (paper, section 2.2: eqs 3-7 and 12)."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visual_tracking.core import camera as camera_model
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError

estimate_homography = camera_model.estimate_homography
homography_from_camera = camera_model.homography_from_camera
intrinsic_matrix = camera_model.intrinsic_matrix

#: Floor rectangle (m) that the tilted camera of conftest sees well in front of it.
FLOOR_LOW = (-1.0, 0.0)
FLOOR_HIGH = (1.0, 2.5)

#: (intrinsics, position, look_at) of cameras built independently with OpenCV below.
CAMERAS = [
    ((600.0, 600.0, 320.0, 240.0, 0.0), (0.0, -1.2, 2.2), (0.0, 1.0, 0.0)),
    ((550.0, 620.0, 300.0, 250.0, 3.0), (0.4, -1.0, 1.8), (-0.2, 1.3, 0.0)),
    ((800.0, 800.0, 640.0, 360.0, 0.0), (-1.5, 0.5, 3.0), (0.3, 1.0, 0.0)),
    ((600.0, 600.0, 320.0, 240.0, 0.0), (0.2, 0.1, 3.0), (0.0, 0.0, 0.0)),  # nearly overhead
]


def floor_points(rng, count):
    """Return random floor points (m) in the visible rectangle."""
    return rng.uniform(FLOOR_LOW, FLOOR_HIGH, size=(count, 2))


@pytest.fixture
def mirrored_camera():
    """Return the tilted camera with a mirrored image (fx < 0): det F changes sign."""
    return GroundPlaneCamera(homography_from_camera(
        intrinsic_matrix(-600.0, 600.0, 320.0, 240.0), [0.0, -1.2, 2.2], [0.0, 1.0, 0.0]))


def opencv_pose(position, look_at):
    """
    Return the world -> camera rotation and translation, built with scipy, not the core.

    The optical axis (camera z) points at ``look_at``; the camera's -y axis (image up) is
    the part of the floor's +y direction orthogonal to the optical axis.
    """
    forward = np.subtract(look_at, position)
    forward = forward / np.linalg.norm(forward)
    up = np.array([0.0, 1.0, 0.0])
    up_perpendicular = up - forward * (forward @ up)
    up_perpendicular /= np.linalg.norm(up_perpendicular)
    camera_to_world, _ = Rotation.align_vectors(
        [forward, up_perpendicular], [[0.0, 0.0, 1.0], [0.0, -1.0, 0.0]], weights=[np.inf, 1.0])
    rotation = camera_to_world.as_matrix().T
    return rotation, -rotation @ np.asarray(position)


def test_back_project_inverts_project(camera, rng):
    floor = floor_points(rng, 200)
    image = camera.project(floor)
    # Both maps are a 3x3 product and a division: round-off ~1e-15 relative, so 1e-9 m / px
    # is generous and still far below anything physical.
    np.testing.assert_allclose(camera.back_project(image), floor, atol=1e-9)
    np.testing.assert_allclose(camera.project(camera.back_project(image)), image, atol=1e-9)


@pytest.mark.parametrize('intrinsics, position, look_at', CAMERAS)
def test_homography_matches_opencv_pinhole_projection(intrinsics, position, look_at, rng):
    s_matrix = intrinsic_matrix(*intrinsics)
    homography = homography_from_camera(s_matrix, list(position), list(look_at))
    rotation, translation = opencv_pose(position, look_at)
    floor = floor_points(rng, 50)
    floor_3d = np.column_stack([floor, np.zeros(len(floor))])
    projected = GroundPlaneCamera(homography).project(floor)
    # Eq 3 written out: lambda p_p = S [R t] p_w for the 3D points z = 0.
    camera_frame = floor_3d @ rotation.T + translation
    pixels = camera_frame @ s_matrix.T
    # Double precision throughout: 1e-6 px is ~1e4 times the round-off on ~1e3 px.
    np.testing.assert_allclose(projected, pixels[:, :2] / pixels[:, 2:], atol=1e-6)
    if intrinsics[4] == 0.0:  # OpenCV's camera model has no skew
        expected, _ = cv2.projectPoints(floor_3d, cv2.Rodrigues(rotation)[0], translation,
                                        s_matrix, None)
        np.testing.assert_allclose(projected, expected[:, 0], atol=1e-6)
    # H = S [r1 r2 t] of eq 4, up to a positive scale.
    built = s_matrix @ np.column_stack([rotation[:, 0], rotation[:, 1], translation])
    np.testing.assert_allclose(homography / homography[2, 2], built / built[2, 2], rtol=1e-9,
                               atol=1e-9)
    # The optical axis meets the floor at look_at, seen at the principal point.
    np.testing.assert_allclose(GroundPlaneCamera(homography).project(list(look_at[:2])),
                               intrinsics[2:4], atol=1e-9)


@pytest.mark.parametrize('fixture', ['camera', 'mirrored_camera'])
def test_jacobian_matches_central_differences_of_project(fixture, request, rng):
    camera = request.getfixturevalue(fixture)
    step = 1e-6  # m: truncation ~ step^2 * |d3p| ~ 1e-9 px/m, round-off ~ 1e-16 * 600 / step
    for floor in floor_points(rng, 20):
        image = camera.project(floor)
        columns = [(camera.project(floor + delta) - camera.project(floor - delta)) / (2 * step)
                   for delta in np.eye(2) * step]
        np.testing.assert_allclose(camera.jacobian(image), np.column_stack(columns),
                                   rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize('fixture', ['camera', 'mirrored_camera'])
def test_jacobian_rate_matches_derivative_along_straight_floor_motion(fixture, request, rng):
    camera = request.getfixturevalue(fixture)
    step = 1e-5  # s: central difference of F, truncation ~ step^2 |F'''| ~ 1e-8 relative
    for _ in range(20):
        start = floor_points(rng, 1)[0]
        velocity = rng.uniform(-0.5, 0.5, size=2)  # m/s
        time = 0.7

        def jacobian_at(t, start=start, velocity=velocity):
            return camera.jacobian(camera.project(start + velocity * t))

        image = camera.project(start + velocity * time)
        image_velocity = camera.jacobian(image) @ velocity  # eq 7
        expected = (jacobian_at(time + step) - jacobian_at(time - step)) / (2 * step)
        np.testing.assert_allclose(camera.jacobian_rate(image, image_velocity), expected,
                                   rtol=1e-5, atol=1e-5)


def eq12_tangent(homography, image_point, image_velocity):
    """Return ``tan(phi)`` of eq 12, written out as printed in the paper."""
    h = homography
    u, v = image_point
    du, dv = image_velocity
    numerator = (h[1, 0] - v * h[2, 0]) * du - (h[0, 0] - u * h[2, 0]) * dv
    denominator = (h[0, 1] - u * h[2, 1]) * dv - (h[1, 1] - v * h[2, 1]) * du
    return numerator / denominator


@pytest.mark.parametrize('fixture', ['camera', 'mirrored_camera'])
@pytest.mark.parametrize('heading', [0.4, 1.9, 2.9, -2.8, -1.7, -0.3, 0.0, np.pi / 2])
def test_heading_is_true_floor_heading_of_moving_point(fixture, heading, request, rng):
    camera = request.getfixturevalue(fixture)
    step = 1e-6
    for floor in floor_points(rng, 5):
        direction = np.array([np.cos(heading), np.sin(heading)]) * 0.3
        # Image velocity of the moving floor point by central difference of the projection.
        velocity = (camera.project(floor + direction * step)
                    - camera.project(floor - direction * step)) / (2 * step)
        image = camera.project(floor)
        measured = float(camera.heading(image, velocity))
        # atan2 quadrant is resolved: the wrapped difference must vanish (FD error ~1e-9 rad).
        assert abs(np.angle(np.exp(1j * (measured - heading)))) < 1e-6
        if abs(np.cos(heading)) > 1e-3:
            # Eq 12 agrees on tan(phi) (it cannot tell the quadrant).
            assert eq12_tangent(camera.homography, image, velocity) == pytest.approx(
                np.tan(heading), rel=1e-5, abs=1e-6)


def test_mirrored_camera_flips_the_sign_of_the_jacobian_determinant(mirrored_camera, camera):
    # Image v grows downwards while floor y grows away from the camera: the plain camera
    # already has det F < 0, the mirrored one det F > 0. Both signs are covered above.
    assert np.linalg.det(camera.jacobian(camera.project([0.2, 1.0]))) < 0.0
    assert np.linalg.det(mirrored_camera.jacobian(mirrored_camera.project([0.2, 1.0]))) > 0.0


@pytest.mark.parametrize('scale_u, scale_v', [(250.0, 250.0), (300.0, -200.0), (-150.0, 400.0)])
def test_axis_aligned_homography_has_diagonal_jacobian(scale_u, scale_v, rng):
    # Eq 5: u = s_u x + t_u, v = s_v y + t_v, so F = diag(s_u, s_v) and dF/dt = 0 everywhere.
    camera = GroundPlaneCamera([[scale_u, 0.0, 320.0], [0.0, scale_v, 240.0], [0.0, 0.0, 1.0]])
    for floor in floor_points(rng, 10):
        image = camera.project(floor)
        np.testing.assert_allclose(image, [scale_u * floor[0] + 320.0,
                                           scale_v * floor[1] + 240.0], atol=1e-9)
        np.testing.assert_allclose(camera.jacobian(image), np.diag([scale_u, scale_v]),
                                   atol=1e-9)
        np.testing.assert_allclose(camera.jacobian_rate(image, rng.normal(size=2) * 50),
                                   np.zeros((2, 2)), atol=1e-9)


def normalised(homography):
    """Return ``H`` scaled to unit norm and ``H[2, 2] > 0``: comparable up to scale."""
    matrix = np.asarray(homography, dtype=float)
    return matrix / np.linalg.norm(matrix) * np.sign(matrix[2, 2])


@pytest.mark.parametrize('count', [4, 9, 50])
def test_estimate_homography_recovers_exact_homography(count, homography, camera, rng):
    floor = floor_points(rng, count)
    estimate = estimate_homography(camera.project(floor), floor)
    # OpenCV's findHomography converts the points to float32 (eps 6e-8 on ~500 px and ~2 m):
    # that bounds the recovery at ~1e-5 px / 1e-6 relative, not double precision.
    assert estimate.rms_error < 1e-3
    np.testing.assert_allclose(normalised(estimate.homography), normalised(homography),
                               atol=1e-5)


def test_estimate_homography_from_noisy_points_has_rms_of_the_noise(camera, rng):
    sigma, count = 0.8, 300  # px per axis, point pairs
    floor = floor_points(rng, count)
    exact = camera.project(floor)
    estimate = estimate_homography(exact + sigma * rng.standard_normal(exact.shape), floor)
    # Least squares in the image with 8 free parameters: E[rms^2] = 2 sigma^2 (1 - 4 / N);
    # rms^2 ~ sigma^2 chi2(2N - 8) / N has relative spread 1/sqrt(2N - 8) = 4 %: 15 % band.
    expected = sigma * np.sqrt(2.0 * (1.0 - 4.0 / count))
    assert estimate.rms_error == pytest.approx(expected, rel=0.15)
    # The fitted map is much closer to the truth than one noise sample (~sigma sqrt(8 / N)).
    fitted = GroundPlaneCamera(estimate.homography).project(floor)
    assert np.sqrt(np.mean(np.sum((fitted - exact) ** 2, axis=1))) < 0.5 * sigma


def test_estimate_homography_fixes_sign_for_positive_depth(camera):
    floor = np.array([[0.0, 0.5], [1.0, 0.5], [1.0, 2.0], [-1.0, 2.0], [0.2, 1.1]])
    estimate = estimate_homography(camera.project(floor), floor)
    assert np.all(GroundPlaneCamera(estimate.homography).depth(floor) > 0.0)


SQUARE = [[0.0, 0.5], [1.0, 0.5], [1.0, 1.5], [0.0, 1.5]]


@pytest.mark.parametrize('floor, message', [
    (SQUARE[:3], 'at least 4'),
    ([[0.0, 0.5], [1.0, 0.5], [1.0, 1.5], [1.0, 0.5]], 'duplicated'),
    ([[0.0, 0.5], [0.5, 0.5], [1.0, 0.5], [0.0, 1.5]], 'collinear'),  # 3 of 4 collinear
    ([[0.0, 0.5], [0.5, 0.5], [1.0, 0.5], [1.5, 0.5], [-1.0, 0.5]], 'collinear'),
])
def test_estimate_homography_rejects_degenerate_point_sets(floor, message, camera):
    floor = np.asarray(floor)
    with pytest.raises(ValueError, match=message):
        estimate_homography(camera.project(floor), floor)


def test_estimate_homography_rejects_mismatched_and_non_finite_points(camera):
    floor = np.asarray(SQUARE)
    image = camera.project(floor)
    with pytest.raises(ValueError, match='same N'):
        estimate_homography(image[:3], floor)
    image[1, 0] = np.nan
    with pytest.raises(ValueError, match='finite'):
        estimate_homography(image, floor)


@pytest.mark.parametrize('matrix, message', [
    ([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0], [0.0, 0.0, 1.0]], 'singular'),
    (np.zeros((3, 3)), 'singular'),
    ([[1.0, 0.0, 0.0], [0.0, np.nan, 0.0], [0.0, 0.0, 1.0]], 'non-finite'),
    ([[1.0, 0.0, 0.0], [0.0, np.inf, 0.0], [0.0, 0.0, 1.0]], 'non-finite'),
    (np.eye(2), '3x3'),
])
def test_invalid_homography_is_rejected(matrix, message):
    with pytest.raises(HomographyError, match=message):
        GroundPlaneCamera(matrix)


@pytest.mark.parametrize('floor', [[0.0, -5.0], [[0.0, 1.0], [0.3, -3.5]]])
def test_project_rejects_floor_point_behind_camera(floor, camera):
    # Camera at (y, z) = (-1.2, 2.2) m pitched 45 deg: its focal plane meets the floor at
    # y = -1.2 - 2.2 = -3.4 m, so y = -5 m and y = -3.5 m are behind it.
    with pytest.raises(HomographyError, match='behind'):
        camera.project(floor)


@pytest.mark.parametrize('pixel', [[320.0, -1000.0], [100.0, -360.0], [[320.0, 240.0],
                                                                       [320.0, -500.0]]])
def test_back_project_rejects_pixel_at_or_above_horizon(pixel, camera):
    # Pitch 45 deg, f = 600 px: the horizon is the image row v = 240 - 600 tan(45 deg) = -360.
    with pytest.raises(HomographyError, match='horizon'):
        camera.back_project(pixel)


def test_jacobian_rejects_pixel_above_horizon(camera):
    with pytest.raises(HomographyError, match='horizon'):
        camera.jacobian([320.0, -1000.0])


@pytest.mark.parametrize('position, look_at', [
    ([0.0, 0.0, -1.0], [0.0, 1.0, 0.0]),  # below the floor
    ([0.0, 0.0, 2.0], [0.0, 0.0, 2.0]),  # looks at itself
    ([0.0, 0.0, 2.0], [0.0, 2.0, 2.0]),  # optical axis along up
])
def test_homography_from_camera_rejects_impossible_poses(position, look_at, intrinsics):
    with pytest.raises(ValueError):
        homography_from_camera(intrinsics, position, look_at)
