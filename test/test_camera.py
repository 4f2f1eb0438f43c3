"""Tests of the ground-plane camera (paper, section 2.2: eqs 3-7 and 12)."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from visual_tracking.core import camera as camera_model
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.file_schema import parse_homography, ScenarioError, Section
from visual_tracking.paths import config_file
import yaml

estimate_homography = camera_model.estimate_homography
homography_from_camera = camera_model.homography_from_camera
intrinsic_matrix = camera_model.intrinsic_matrix

#: Floor rectangle (m) that the tilted camera of conftest sees well in front of it.
FLOOR_LOW = (-1.0, 0.0)
FLOOR_HIGH = (1.0, 2.5)

#: (intrinsics, position, look_at, roll in degrees) of cameras built independently below.
CAMERAS = [
    ((600.0, 600.0, 320.0, 240.0, 0.0), (0.0, -1.2, 2.2), (0.0, 1.0, 0.0), 0.0),
    ((550.0, 620.0, 300.0, 250.0, 3.0), (0.4, -1.0, 1.8), (-0.2, 1.3, 0.0), 0.0),
    ((800.0, 800.0, 640.0, 360.0, 0.0), (-1.5, 0.5, 3.0), (0.3, 1.0, 0.0), 0.0),
    ((600.0, 600.0, 320.0, 240.0, 0.0), (0.2, 0.1, 3.0), (0.0, 0.0, 0.0), 0.0),  # nearly overhead
    # Came out rolled by ~55 deg when image up was floor +y whatever the view direction:
    ((600.0, 600.0, 320.0, 240.0, 0.0), (1.7, -1.5, 2.2), (0.0, 0.2, 0.0), 0.0),
    ((600.0, 600.0, 320.0, 240.0, 0.0), (1.7, -1.5, 2.2), (0.0, 0.2, 0.0), 12.5),
    ((550.0, 620.0, 300.0, 250.0, 3.0), (0.4, -1.0, 1.8), (-0.2, 1.3, 0.0), -30.0),
]

#: The paper scenario's homography as the convention before level cameras gave it: that
#: camera looks along floor +y, where both conventions agree, so it must not change.
PAPER_HOMOGRAPHY = [[249.5670992423109, 94.11764705882352, 320.0],
                    [0.0, -105.88235294117646, 416.4705882352942],
                    [0.0, 0.29411764705882354, 1.0]]

#: Camera optical axes (x right, y down, z forward; REP 103) in a body frame x forward,
#: y left, z up: the columns are right = -y, down = -z, forward = x.
OPTICAL_IN_BODY = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def floor_points(rng, count):
    """Return random floor points (m) in the visible rectangle."""
    return rng.uniform(FLOOR_LOW, FLOOR_HIGH, size=(count, 2))


@pytest.fixture
def mirrored_camera():
    """Return the tilted camera with a mirrored image (fx < 0): det F changes sign."""
    return GroundPlaneCamera(homography_from_camera(
        intrinsic_matrix(-600.0, 600.0, 320.0, 240.0), [0.0, -1.2, 2.2], [0.0, 1.0, 0.0]))


def yaw_pitch(position, look_at):
    """Return the yaw (from floor +x, anticlockwise) and pitch (down) of a view, in rad."""
    dx, dy, dz = np.subtract(look_at, position)
    return np.arctan2(dy, dx), np.arctan2(-dz, np.hypot(dx, dy))


def world_to_camera(yaw, pitch, roll):
    """
    Return the world -> camera rotation ``R`` of a body turned by yaw, pitch, roll (rad).

    Built with scipy, not the core: intrinsic z-y-x Euler angles of a body x forward, y left,
    z up (an aircraft's: positive pitch noses down, positive roll lowers the right side),
    carrying the optical axes of ``OPTICAL_IN_BODY``.
    """
    body_to_world = Rotation.from_euler('ZYX', [yaw, pitch, roll]).as_matrix()
    return (body_to_world @ OPTICAL_IN_BODY).T


def pinhole_pixels(s_matrix, rotation, position, floor):
    """Return the pixels of floor points: ``x = K [R | -R c] X`` written out (eq 3)."""
    projection = s_matrix @ np.column_stack([rotation, -rotation @ np.asarray(position)])
    homogeneous = np.column_stack([floor, np.zeros(len(floor)), np.ones(len(floor))])
    pixels = homogeneous @ projection.T
    return pixels[:, :2] / pixels[:, 2:]


def test_back_project_inverts_project(camera, rng):
    floor = floor_points(rng, 200)
    image = camera.project(floor)
    # Both maps are a 3x3 product and a division: round-off ~1e-15 relative, so 1e-9 m / px
    # is generous and still far below anything physical.
    np.testing.assert_allclose(camera.back_project(image), floor, atol=1e-9)
    np.testing.assert_allclose(camera.project(camera.back_project(image)), image, atol=1e-9)


@pytest.mark.parametrize('intrinsics, position, look_at, roll', CAMERAS)
def test_homography_matches_yaw_pitch_roll_pinhole_projection(intrinsics, position, look_at,
                                                              roll, rng):
    s_matrix = intrinsic_matrix(*intrinsics)
    homography = homography_from_camera(s_matrix, list(position), list(look_at), roll)
    rotation = world_to_camera(*yaw_pitch(position, look_at), np.radians(roll))
    translation = -rotation @ np.asarray(position)
    floor = floor_points(rng, 50)
    projected = GroundPlaneCamera(homography).project(floor)
    # Double precision throughout: 1e-6 px is ~1e4 times the round-off on ~1e3 px.
    np.testing.assert_allclose(projected, pinhole_pixels(s_matrix, rotation, position, floor),
                               atol=1e-6)
    if intrinsics[4] == 0.0:  # OpenCV's camera model has no skew
        floor_3d = np.column_stack([floor, np.zeros(len(floor))])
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


@pytest.mark.parametrize('position, look_at', sorted({(c[1], c[2]) for c in CAMERAS}))
def test_level_camera_sees_a_floor_line_across_its_view_as_an_image_row(position, look_at,
                                                                        intrinsics):
    # A floor line through look_at perpendicular to the horizontal view direction is
    # horizontal: every point has the same depth and height in the level camera's frame.
    yaw, _ = yaw_pitch(position, look_at)
    right = np.array([np.sin(yaw), -np.cos(yaw)])  # the view direction turned by -90 deg
    line = np.asarray(look_at[:2]) + np.linspace(-0.5, 0.5, 11)[:, None] * right
    image = GroundPlaneCamera(homography_from_camera(intrinsics, position, look_at)).project(line)
    np.testing.assert_allclose(image[:, 1], image[0, 1], atol=1e-9)
    assert image[-1, 0] > image[0, 0] + 100.0  # and it runs to the right, across the image


@pytest.mark.parametrize('roll', [7.0, -25.0, 90.0, 180.0])
def test_roll_turns_the_image_by_minus_roll_about_the_principal_point(roll, intrinsics, rng):
    position, look_at = [1.7, -1.5, 2.2], [0.0, 0.2, 0.0]
    level = GroundPlaneCamera(homography_from_camera(intrinsics, position, look_at))
    rolled = GroundPlaneCamera(homography_from_camera(intrinsics, position, look_at, roll))
    floor = rng.uniform(-0.5, 0.5, size=(20, 2)) + look_at[:2]
    centre = intrinsics[:2, 2]
    # Positive roll lowers the camera's right side: the scene turns from +u towards -v.
    angle = -np.radians(roll)
    turn = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    np.testing.assert_allclose(rolled.project(floor) - centre,
                               (level.project(floor) - centre) @ turn.T, atol=1e-9)


@pytest.mark.parametrize('roll', [0.0, 30.0, -90.0])
def test_camera_looking_straight_down_takes_floor_x_as_image_u(roll, intrinsics, rng):
    position, look_at = [0.4, -0.2, 2.0], [0.4, -0.2, 0.0]
    homography = homography_from_camera(intrinsics, position, look_at, roll)
    # The documented choice: the level camera looking along floor +y (yaw 90 deg) pitched
    # down to the vertical, then rolled.
    rotation = world_to_camera(np.pi / 2, np.pi / 2, np.radians(roll))
    floor = rng.uniform(-0.5, 0.5, size=(20, 2)) + look_at[:2]
    np.testing.assert_allclose(GroundPlaneCamera(homography).project(floor),
                               pinhole_pixels(intrinsics, rotation, position, floor),
                               atol=1e-9)
    # And its limit: a camera looking a hair off the vertical towards floor +y.
    tilted = homography_from_camera(intrinsics, position, [0.4, -0.2 + 1e-7, 0.0], roll)
    np.testing.assert_allclose(tilted, homography, atol=1e-4)


def test_straight_down_roll_zero_puts_floor_x_right_and_floor_y_up(intrinsics):
    camera = GroundPlaneCamera(homography_from_camera(intrinsics, [0.0, 0.0, 2.0],
                                                      [0.0, 0.0, 0.0]))
    # f = 600 px at 2 m: 300 px per m.
    np.testing.assert_allclose(camera.project([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]),
                               [[320.0, 240.0], [350.0, 240.0], [320.0, 210.0]], atol=1e-9)


def test_paper_scenario_homography_is_unchanged_by_the_level_convention():
    with open(config_file('paper_scenario.yaml'), encoding='utf-8') as stream:
        camera_section = yaml.safe_load(stream)['camera']
    camera_section.pop('noise_variance', None)
    camera_section.pop('delay_steps', None)
    homography = parse_homography(Section(camera_section, 'camera',
                                          ('intrinsics', 'pose', 'homography')))
    # Computed with the old ``up = floor +y`` construction: round-off only.
    np.testing.assert_allclose(homography, PAPER_HOMOGRAPHY, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('roll, message', [(12.5, None), ('level', 'camera.pose.roll'),
                                           (float('nan'), 'camera.pose.roll')])
def test_scenario_pose_roll_is_read_in_degrees(roll, message, intrinsics):
    section = {'intrinsics': {'fx': 600.0, 'fy': 600.0, 'cx': 320.0, 'cy': 240.0},
               'pose': {'position': [1.7, -1.5, 2.2], 'look_at': [0.0, 0.2, 0.0], 'roll': roll}}
    camera = Section(section, 'camera', ('intrinsics', 'pose'))
    if message is None:
        np.testing.assert_allclose(parse_homography(camera), homography_from_camera(
            intrinsics, [1.7, -1.5, 2.2], [0.0, 0.2, 0.0], roll), rtol=1e-12)
    else:
        with pytest.raises(ScenarioError, match=message):
            parse_homography(camera)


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
    ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0]),  # on the floor
])
def test_homography_from_camera_rejects_impossible_poses(position, look_at, intrinsics):
    with pytest.raises(ValueError):
        homography_from_camera(intrinsics, position, look_at)


def test_homography_from_camera_rejects_a_non_finite_roll(intrinsics):
    with pytest.raises(ValueError, match='roll'):
        homography_from_camera(intrinsics, [0.0, -1.2, 2.2], [0.0, 1.0, 0.0], float('nan'))
