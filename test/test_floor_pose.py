"""The floor pose of an image measurement, against finite differences and Monte Carlo."""

import math

import numpy as np
import pytest

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.floor_pose import floor_pose

#: An inclined camera with a mirrored image, so that det F < 0 is covered too.
MIRRORED = np.array([[-250.0, 90.0, 320.0], [0.0, -110.0, 420.0], [0.0, 0.3, 1.0]])


@pytest.fixture(params=['camera', 'mirrored'])
def camera(request, homography):
    return GroundPlaneCamera(homography if request.param == 'camera' else MIRRORED)


def test_position_is_the_floor_point_the_image_point_sees(camera):
    floor = np.array([0.3, 0.4])
    pose = floor_pose(camera, camera.project(floor), np.eye(2))
    np.testing.assert_allclose(pose.position, floor, atol=1e-12)
    assert pose.heading is None and pose.heading_variance is None


def test_covariance_matches_monte_carlo(camera):
    rng = np.random.default_rng(3)
    image_point = camera.project(np.array([-0.2, 0.5]))
    image_covariance = np.array([[4.0, 1.0], [1.0, 2.0]])
    samples = rng.multivariate_normal(image_point, image_covariance, 200_000)
    spread = np.cov(camera.back_project(samples).T)
    pose = floor_pose(camera, image_point, image_covariance)
    np.testing.assert_allclose(pose.covariance, spread, rtol=0.03)


def test_heading_and_its_variance_against_finite_differences(camera):
    floor, phi = np.array([0.1, 0.6]), 0.7
    start = camera.project(floor)
    tip = camera.project(floor + 1e-6 * np.array([math.cos(phi), math.sin(phi)]))
    psi = math.atan2(*(tip - start)[::-1])
    pose = floor_pose(camera, start, np.eye(2), psi, 0.01)
    assert pose.heading == pytest.approx(phi, abs=1e-6)
    step = 1e-6
    slope = (floor_pose(camera, start, np.eye(2), psi + step).heading
             - floor_pose(camera, start, np.eye(2), psi - step).heading) / (2 * step)
    assert pose.heading_variance == pytest.approx(slope ** 2 * 0.01, rel=1e-6)


def test_point_above_the_horizon_is_refused(camera):
    horizon_v = -1.0 / 0.3 * 1e3  # far above the image: no floor point
    with pytest.raises(HomographyError):
        floor_pose(camera, np.array([320.0, horizon_v]), np.eye(2))
