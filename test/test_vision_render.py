"""Synthetic camera images: geometry and photometry against closed-form truth."""

import cv2
import numpy as np
import pytest

from visual_tracking.core.camera import homography_from_camera, intrinsic_matrix
from visual_tracking.vision.render import (ArucoMarker, ClutterPatch, DiscMarker,
                                           polygon_centroid, SceneRenderer,
                                           similar_colour_clutter, TwoColourMarker)

INTRINSICS = intrinsic_matrix(600.0, 600.0, 320.0, 240.0)
# About 30 deg of tilt: the camera 2.3 m up, 1.3 m behind the origin it looks at.
TILTED = homography_from_camera(INTRINSICS, [0.0, -1.3, 2.3], [0.0, 0.0, 0.0])
OVERHEAD = homography_from_camera(INTRINSICS, [0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
FLOOR_GREY = 110


def _project(homography, point):
    homogeneous = homography @ np.array([point[0], point[1], 1.0])
    return homogeneous[:2] / homogeneous[2]


def _flat_renderer(homography, **options):
    return SceneRenderer(homography, floor_grey=FLOOR_GREY, texture_amplitude=0.0, **options)


def _coverage(image, background, colour):
    """Per-pixel marker coverage recovered from a flat floor (red channel, linear blend)."""
    red = image[..., 2].astype(float)
    return (red - background[..., 2]) / (colour[2] - background[..., 2])


def test_polygon_centroid_closed_form():
    triangle = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]])
    np.testing.assert_allclose(polygon_centroid(triangle), [1.0, 1.0])
    square = np.array([[2.0, 2.0], [4.0, 2.0], [4.0, 4.0], [2.0, 4.0]])
    np.testing.assert_allclose(polygon_centroid(square), [3.0, 3.0])


def test_truth_is_homography_of_pose():
    frame = _flat_renderer(TILTED).render((0.2, -0.1, 0.7), DiscMarker())
    np.testing.assert_allclose(frame.truth.centre_px, _project(TILTED, (0.2, -0.1)))
    # Heading: direction from the centre to a point 1 mm ahead, projected.
    ahead = _project(TILTED, (0.2 + 1e-3 * np.cos(0.7), -0.1 + 1e-3 * np.sin(0.7)))
    delta = ahead - frame.truth.centre_px
    assert frame.truth.heading_rad == pytest.approx(np.arctan2(delta[1], delta[0]), abs=1e-3)
    assert frame.truth.visible


def test_antialiased_disc_has_exact_area_and_centroid():
    # Overhead camera: the disc images as a circle of radius 600 * 0.05 / 2 = 15 px.
    colour = (40, 40, 230)
    renderer = _flat_renderer(OVERHEAD)
    for x, y in [(0.0123, -0.0311), (0.1, 0.05)]:
        frame = renderer.render((x, y, 0.0), DiscMarker(0.05, colour))
        weight = _coverage(frame.image, renderer.background, colour)
        rows, cols = np.indices(weight.shape)
        assert weight.sum() == pytest.approx(np.pi * 15.0 ** 2, rel=5e-3)
        centroid = np.array([(weight * cols).sum(), (weight * rows).sum()]) / weight.sum()
        # 1/4 px fill grid and 8-bit rounding: 0.015 px std, 0.04 px worst over 100 poses.
        np.testing.assert_allclose(centroid, _project(OVERHEAD, (x, y)), atol=0.05)


def test_perspective_bias_is_small_and_vanishes_overhead():
    overhead = _flat_renderer(OVERHEAD).render((0.0, 0.0, 0.0), DiscMarker(0.04))
    np.testing.assert_allclose(overhead.truth.patch_centroid_px, overhead.truth.centre_px,
                               atol=1e-6)
    tilted = _flat_renderer(TILTED).render((0.0, 0.5, 0.0), DiscMarker(0.04))
    bias = np.linalg.norm(tilted.truth.patch_centroid_px - tilted.truth.centre_px)
    assert 1e-4 < bias < 0.2


def test_window_blur_equals_full_frame_blur():
    sharp = _flat_renderer(TILTED).render((0.1, 0.1, 0.0), DiscMarker(0.05)).image
    blurred = _flat_renderer(TILTED, blur_sigma_px=1.2).render((0.1, 0.1, 0.0),
                                                               DiscMarker(0.05)).image
    reference = cv2.GaussianBlur(sharp, (9, 9), 1.2)
    assert np.max(np.abs(blurred.astype(int) - reference.astype(int))) <= 1


def test_lighting_and_noise():
    renderer = _flat_renderer(TILTED, noise_sigma=4.0, seed=3)
    image = renderer.render((0.0, 0.0, 0.0), DiscMarker(), gain=1.2, offset=-10.0).image
    floor = image[:100, :100].astype(float) - (1.2 * renderer.background[:100, :100] - 10.0)
    assert abs(floor.mean()) < 0.3
    assert floor.std() == pytest.approx(4.0, rel=0.1)
    dark = _flat_renderer(TILTED).render((0.0, 0.0, 0.0), DiscMarker(), offset=-200.0).image
    assert dark.min() == 0  # saturates, never wraps around


def test_marker_outside_image_is_not_visible():
    frame = _flat_renderer(TILTED).render((30.0, 0.0, 0.0), DiscMarker())
    assert not frame.truth.visible
    behind = _flat_renderer(TILTED).render((0.0, -50.0, 0.0), DiscMarker())
    assert behind.truth.centre_px is None and not behind.truth.visible


def test_two_colour_and_tag_are_drawn():
    two = _flat_renderer(OVERHEAD).render((0.0, 0.0, 0.0), TwoColourMarker(0.03, 0.1))
    # Front (red) ahead along +x floor = +u image for this camera.
    front = np.round(_project(OVERHEAD, (0.05, 0.0))).astype(int)
    rear = np.round(_project(OVERHEAD, (-0.05, 0.0))).astype(int)
    assert two.image[front[1], front[0], 2] > 180 and two.image[rear[1], rear[0], 0] > 180
    tag = _flat_renderer(OVERHEAD).render((0.0, 0.0, 0.0), ArucoMarker(0.1, 3))
    window = tag.image[200:280, 280:360]
    assert window.min() < 20 and window.max() > 240


def test_clutter_is_in_the_background():
    patch = ClutterPatch((0.0, 0.0), (0.1, 0.1), (0, 200, 0))
    renderer = _flat_renderer(OVERHEAD, clutter=[patch])
    assert renderer.background[240, 320, 1] == 200
    assert len(similar_colour_clutter((40, 40, 210), (-1, 1, -1, 1), 8)) == 8


def test_bad_configuration_raises():
    with pytest.raises(ValueError, match='image_size'):
        SceneRenderer(TILTED, image_size=(4, 4))
    with pytest.raises(ValueError, match='pose'):
        _flat_renderer(TILTED).render((0.0, np.nan, 0.0), DiscMarker())
