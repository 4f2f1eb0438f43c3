"""Marker detection on rendered images against their known ground truth."""

import cv2
import numpy as np
import pytest

from visual_tracking.core.camera import homography_from_camera, intrinsic_matrix
from visual_tracking.vision.aruco import ArucoMarkerDetector
from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.geometry import (camera_centre_from_homography, floor_image_point,
                                             PointCorrection, undistort_image_point)
from visual_tracking.vision.hsv import HsvRange
from visual_tracking.vision.patch import PatchGate
from visual_tracking.vision.render import (ArucoMarker, ClutterPatch, DiscMarker,
                                           SceneRenderer, similar_colour_clutter,
                                           TwoColourMarker)
from visual_tracking.vision.result import FULL_FRAME, WINDOW
from visual_tracking.vision.tracking import MarkerTracker
from visual_tracking.vision.two_colour import TwoColourDetector

INTRINSICS = intrinsic_matrix(600.0, 600.0, 320.0, 240.0)
CAMERA = [0.0, -1.3, 2.3]
TILTED = homography_from_camera(INTRINSICS, CAMERA, [0.0, 0.0, 0.0])
RED = (40, 40, 210)      # OpenCV hue 0
MAGENTA_RED = (70, 30, 210)  # hue 174: red that lies just below the wrap-around
BLUE = (200, 120, 30)
RED_RANGE = HsvRange(170, 8, 120, 255, 60, 255)
# A 4 cm disc here is 220..300 px of area.
GATE = PatchGate(min_area_px=60, max_area_px=1500, min_fill_ratio=0.5, max_elongation=2.5)
REGION = (-0.9, 0.9, -0.6, 0.6)


def _detector(hsv_range=RED_RANGE, **options):
    return ColourPatchDetector(ColourPatchParameters(hsv_range, GATE, **options))


def _poses(count, seed=0, keep_out=()):
    rng = np.random.default_rng(seed)
    poses = []
    while len(poses) < count:
        pose = np.array([rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5), rng.uniform(-3, 3)])
        if all(np.hypot(*(pose[:2] - patch.centre_m)) > patch.footprint_radius_m + 0.12
               for patch in keep_out):
            poses.append(pose)
    return poses


def test_centroid_accuracy_under_noise_blur_and_lighting():
    renderer = SceneRenderer(TILTED, noise_sigma=3.0, blur_sigma_px=0.8, seed=1)
    detector = _detector()
    errors = []
    for index, pose in enumerate(_poses(40)):
        frame = renderer.render(pose, DiscMarker(0.04, RED), gain=0.7 + 0.015 * index,
                                offset=-10 + index)
        detection = detector.detect(frame.image)
        assert detection.found, detection.reason
        errors.append(detection.position - frame.truth.centre_px)
    rms = np.sqrt(np.mean(np.square(errors)))
    # Edge binarisation gives ~0.06 px (patch.py), noise moves edge pixels about as much,
    # the perspective bias is < 0.08 px here: 0.25 px leaves a 2x margin on the sum.
    assert rms < 0.25
    assert abs(np.mean(errors)) < 0.05


def test_overhead_disc_at_subpixel_positions():
    homography = homography_from_camera(INTRINSICS, [0.0, 0.0, 2.0], [0.0, 0.0, 0.0])
    renderer = SceneRenderer(homography, seed=2)
    for x in np.linspace(0.0, 0.01, 5):
        frame = renderer.render((x, 0.02, 0.0), DiscMarker(0.04, RED))
        expected = homography @ [x, 0.02, 1.0]
        detection = _detector().detect(frame.image)
        np.testing.assert_allclose(detection.position, expected[:2] / expected[2], atol=0.15)
        assert 0.0 < detection.position_std_px < 0.15


def test_red_hue_wrap_around():
    renderer = SceneRenderer(TILTED, seed=3)
    for colour in (RED, MAGENTA_RED):
        frame = renderer.render((0.1, 0.1, 0.0), DiscMarker(0.04, colour))
        hue = cv2.cvtColor(np.uint8([[colour]]), cv2.COLOR_BGR2HSV)[0, 0, 0]
        assert RED_RANGE.hue_contains(hue)
        detection = _detector().detect(frame.image)
        assert detection.found
        np.testing.assert_allclose(detection.position, frame.truth.centre_px, atol=0.3)
    # Without the wrap (0..8 only), the 174-hue marker is invisible.
    frame = renderer.render((0.1, 0.1, 0.0), DiscMarker(0.04, MAGENTA_RED))
    assert not _detector(HsvRange(0, 8, 120, 255, 60, 255)).detect(frame.image).found


def test_similar_colour_clutter_is_rejected():
    clutter = similar_colour_clutter(RED, REGION, count=12, seed=4)
    renderer = SceneRenderer(TILTED, clutter=clutter, noise_sigma=2.0, seed=4)
    detector = _detector()
    empty = renderer.render((40.0, 0.0, 0.0), DiscMarker(0.04, RED))
    lost = detector.detect(empty.image)
    assert not lost.found and 'rejected' in lost.reason
    for pose in _poses(15, seed=4, keep_out=clutter):
        frame = renderer.render(pose, DiscMarker(0.04, RED))
        detection = detector.detect(frame.image)
        assert detection.found, detection.reason
        np.testing.assert_allclose(detection.position, frame.truth.centre_px, atol=0.4)


def test_largest_gated_patch_wins():
    smaller = ClutterPatch((0.4, 0.3), (0.03, 0.03), RED, shape='disc')
    renderer = SceneRenderer(TILTED, clutter=[smaller], seed=5)
    frame = renderer.render((-0.3, -0.2, 0.0), DiscMarker(0.045, RED))
    detection = _detector().detect(frame.image)
    np.testing.assert_allclose(detection.position, frame.truth.centre_px, atol=0.3)


@pytest.mark.parametrize('image, words', [
    (np.zeros((480, 640, 3), np.float32), 'dtype'),
    (np.zeros((480, 640), np.uint8), '1 channels'),
    (np.zeros((480, 640, 4), np.uint8), '4 channels'),
    (np.zeros((4, 4, 3), np.uint8), 'smaller'),
    (np.zeros((480, 640, 3), np.uint8), 'no pixels'),
    ('not an image', 'not a numpy array'),
])
def test_bad_images_give_reasons(image, words):
    for detector in (_detector(), _two_colour_detector(), ArucoMarkerDetector()):
        detection = detector.detect(image)
        assert not detection.found and detection.lost
        if words != 'no pixels' or detector.__class__ is ColourPatchDetector:
            assert words in detection.reason


def test_wrong_size_and_strided_images():
    detector = _detector(image_size=(320, 240))
    assert 'configured for 320 x 240' in detector.detect(np.zeros((480, 640, 3),
                                                                  np.uint8)).reason
    frame = SceneRenderer(TILTED, seed=6).render((0.0, 0.0, 0.0), DiscMarker(0.04, RED))
    strided = np.zeros((480, 640, 6), np.uint8)
    strided[..., ::2] = frame.image
    assert _detector().detect(strided[..., ::2]).found


@pytest.mark.parametrize('build, name', [
    (lambda: HsvRange(0, 200), 'hue_max'),
    (lambda: HsvRange(0, 10, sat_min=300), 'sat_min'),
    (lambda: HsvRange(0, 10, val_min=200, val_max=100), 'val_min'),
    (lambda: PatchGate(min_area_px=100, max_area_px=10), 'min_area_px'),
    (lambda: PatchGate(min_fill_ratio=1.5), 'min_fill_ratio'),
    (lambda: ColourPatchParameters(RED_RANGE, coarse_factor=0), 'coarse_factor'),
    (lambda: ColourPatchParameters(RED_RANGE, image_size=(640, 0)), 'image_size'),
    (lambda: _detector(open_px=-1), 'open_px'),
])
def test_configuration_errors_name_the_parameter(build, name):
    with pytest.raises(ValueError, match=name):
        build()


def test_image_size_is_kept_as_a_pair_of_integers():
    assert ColourPatchParameters(RED_RANGE, GATE, image_size=[640.0, 480]).image_size == (
        640, 480)


def test_tracking_window_then_fallback_then_lost():
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, seed=7)
    tracker = MarkerTracker(_detector(), motion_margin_px=20.0)
    first = tracker.update(renderer.render((0.0, 0.0, 0.0), DiscMarker(0.04, RED)).image)
    assert first.found and first.search == FULL_FRAME and tracker.locked
    near = renderer.render((0.02, 0.01, 0.0), DiscMarker(0.04, RED))
    tracked = tracker.update(near.image)
    assert tracked.search == WINDOW
    np.testing.assert_allclose(tracked.position, near.truth.centre_px, atol=0.3)
    # A wrong prediction: the window misses, the same frame is searched in full.
    far = renderer.render((0.6, 0.4, 0.0), DiscMarker(0.04, RED))
    recovered = tracker.update(far.image, predicted_position=(100.0, 400.0))
    assert recovered.found and recovered.search == FULL_FRAME
    np.testing.assert_allclose(recovered.position, far.truth.centre_px, atol=0.3)
    gone = tracker.update(renderer.render((40.0, 0.0, 0.0), DiscMarker(0.04, RED)).image)
    assert gone.lost and not tracker.locked and 'window search' in gone.reason
    again = tracker.update(far.image)
    assert again.found and again.search == FULL_FRAME


def _two_colour_detector():
    return TwoColourDetector(ColourPatchParameters(RED_RANGE, GATE),
                             ColourPatchParameters(HsvRange(95, 115, 120, 255, 60, 255), GATE),
                             max_separation_px=60.0)


def test_two_colour_marker_heading_and_position():
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, blur_sigma_px=0.7, seed=8)
    detector = _two_colour_detector()
    for pose in _poses(12, seed=8):
        frame = renderer.render(pose, TwoColourMarker(0.03, 0.1, RED, BLUE))
        detection = detector.detect(frame.image)
        assert detection.found, detection.reason
        error = np.angle(np.exp(1j * (detection.heading - frame.truth.heading_rad)))
        # Separation ~25 px and ~0.1 px centroid errors: ~0.006 rad; chord vs tangent of
        # the projected heading adds < 0.005 rad at this tilt.
        assert abs(error) < 0.03
        np.testing.assert_allclose(detection.position, frame.truth.centre_px, atol=0.4)
        assert detection.heading_std_rad < 0.02


def test_aruco_id_centre_and_heading():
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, seed=9)
    detector = ArucoMarkerDetector('DICT_4X4_50', marker_id=7)
    for pose in _poses(4, seed=9):
        frame = renderer.render(pose, ArucoMarker(0.12, 7))
        detection = detector.detect(frame.image)
        assert detection.found and detection.marker_id == 7, detection.reason
        np.testing.assert_allclose(detection.position, frame.truth.centre_px, atol=0.5)
        error = np.angle(np.exp(1j * (detection.heading - frame.truth.heading_rad)))
        # cv2.aruco's corners on a ~26 px tag err by ~0.3 px: 0.024 rad RMS, 0.045 worst.
        assert abs(error) < 0.06
        window = detector.detect(frame.image, (*(detection.position - 40),
                                               *(detection.position + 40)))
        np.testing.assert_allclose(window.position, detection.position, atol=0.05)
    other = ArucoMarkerDetector(marker_id=8).detect(frame.image)
    assert not other.found and 'tag id 8' in other.reason
    with pytest.raises(ValueError, match='dictionary'):
        ArucoMarkerDetector('DICT_NOPE')


def test_height_correction_overhead_closed_form():
    height, marker = 2.5, 0.3
    overhead = homography_from_camera(INTRINSICS, [0.4, -0.2, height], [0.4, -0.2, 0.0])
    centre = camera_centre_from_homography(overhead, INTRINSICS)
    np.testing.assert_allclose(centre, [0.4, -0.2, height], atol=1e-9)
    seen = np.array([[500.0, 100.0], [320.0, 240.0], [10.0, 470.0]])
    corrected = floor_image_point(seen, overhead, centre, marker)
    principal = np.array([320.0, 240.0])
    np.testing.assert_allclose(corrected - principal,
                               (seen - principal) * (height - marker) / height, atol=1e-9)


def test_height_correction_tilted_matches_3d_projection():
    centre = camera_centre_from_homography(TILTED, INTRINSICS)
    np.testing.assert_allclose(centre, CAMERA, atol=1e-9)
    # The image of the 3D point (x, y, h): intersect its ray with the floor by hand.
    point = np.array([0.3, 0.2, 0.25])
    floor_hit = centre + (point - centre) * centre[2] / (centre[2] - point[2])
    seen = TILTED @ [floor_hit[0], floor_hit[1], 1.0]
    expected = TILTED @ [point[0], point[1], 1.0]
    np.testing.assert_allclose(floor_image_point(seen[:2] / seen[2], TILTED, centre, 0.25),
                               expected[:2] / expected[2], atol=1e-9)
    with pytest.raises(ValueError, match='marker_height_m'):
        floor_image_point([320.0, 240.0], TILTED, centre, 5.0)


def test_undistortion_inverts_opencv_projection():
    distortion = np.array([-0.25, 0.08, 0.001, -0.0005, 0.0])
    ideal = np.array([[100.0, 50.0], [320.0, 240.0], [600.0, 430.0]])
    rays = np.column_stack([(ideal - [320.0, 240.0]) / 600.0, np.ones(3)])
    distorted, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), INTRINSICS, distortion)
    recovered = undistort_image_point(distorted.reshape(-1, 2), INTRINSICS, distortion)
    np.testing.assert_allclose(recovered, ideal, atol=1e-3)


def test_point_correction_applies_to_detections():
    renderer = SceneRenderer(TILTED, seed=10)
    detection = _two_colour_detector().detect(
        renderer.render((0.0, 0.0, 0.5), TwoColourMarker(0.03, 0.1, RED, BLUE)).image)
    unchanged = PointCorrection().apply(detection)
    np.testing.assert_allclose(unchanged.position, detection.position)
    centre = camera_centre_from_homography(TILTED, INTRINSICS)
    raised = PointCorrection(homography=TILTED, camera_centre=centre,
                             marker_height_m=0.2).apply(detection)
    expected = floor_image_point(detection.position, TILTED, centre, 0.2)
    np.testing.assert_allclose(raised.position, expected)
    assert abs(raised.heading - detection.heading) < 0.2
    with pytest.raises(ValueError, match='together'):
        PointCorrection(camera_matrix=INTRINSICS)
