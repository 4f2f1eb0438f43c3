"""
vt-colour on rendered photos: the suggested thresholds select the marker only.

The tool needs no ROS; the tests that check its printout against camera_node's declarations
import the node (and so rclpy) and are marked ``ros``.
"""

import cv2
import numpy as np
import pytest

from visual_tracking.core.camera import homography_from_camera, intrinsic_matrix
from visual_tracking.tools.colour import main, suggest_range
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.render import DiscMarker, SceneRenderer
import yaml

H = homography_from_camera(intrinsic_matrix(600.0, 600.0, 320.0, 240.0), [0.0, -1.3, 2.3],
                           [0.0, 0.0, 0.0])


def _photo(tmp_path, colour):
    frame = SceneRenderer(H, noise_sigma=2.0, seed=1).render((0.0, 0.0, 0.0),
                                                             DiscMarker(0.05, colour))
    path = tmp_path / 'photo.png'
    cv2.imwrite(str(path), frame.image)
    u, v = np.round(frame.truth.centre_px).astype(int)
    return path, [str(value) for value in (u - 20, v - 20, 40, 40)], (u, v)


def _camera_node_parameters(output):
    """Parse the printed ``camera_node`` parameters; check them against its declarations."""
    from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS
    printed = yaml.safe_load(output)
    assert list(printed) == ['camera_node'] and list(printed['camera_node']) == [
        'ros__parameters']
    parameters = printed['camera_node']['ros__parameters']
    defaults = {spec.name: spec.default for spec in CAMERA_PARAMETERS}
    for name, value in parameters.items():
        # Same name, length and element type (int) as the declared parameter.
        assert [type(element) for element in value] == [type(d) for d in defaults[name]]
    return parameters


@pytest.mark.ros
@pytest.mark.parametrize('colour, wraps', [((40, 40, 210), True), ((200, 120, 30), False)])
def test_thresholds_and_mask(tmp_path, capsys, colour, wraps):
    photo, roi, (u, v) = _photo(tmp_path, colour)
    mask_path = tmp_path / 'mask.png'
    assert main([str(photo), '--roi', *roi, '--mask', str(mask_path)]) == 0
    parameters = _camera_node_parameters(capsys.readouterr().out)
    assert list(parameters) == ['hsv_min', 'hsv_max']
    # The camera node's own reading of the triples gives the range the mask was made with.
    hsv_range = MarkerPipeline(PipelineConfig(**parameters)).detector.parameters.hsv
    assert hsv_range.wraps == wraps
    mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE)
    assert mask[v, u] == 255
    # A 5 cm disc is ~370 px here; the floor (grey) stays out of the mask.
    assert 250 < np.count_nonzero(mask) < 600


@pytest.mark.ros
def test_rear_patch_names_the_rear_parameters(tmp_path, capsys):
    photo, roi, _ = _photo(tmp_path, (200, 120, 30))
    assert main([str(photo), '--roi', *roi, '--rear']) == 0
    parameters = _camera_node_parameters(capsys.readouterr().out)
    assert list(parameters) == ['rear_hsv_min', 'rear_hsv_max']
    pipeline = MarkerPipeline(PipelineConfig(marker_type='two_colour', **parameters))
    rear = pipeline.detector.rear.parameters.hsv
    assert [rear.hue_min, rear.sat_min, rear.val_min] == parameters['rear_hsv_min']
    assert [rear.hue_max, rear.sat_max, rear.val_max] == parameters['rear_hsv_max']


def test_red_percentiles_wrap_through_zero():
    hues = np.array([176, 177, 178, 179, 0, 1, 2, 3] * 10)
    pixels = np.column_stack([hues, np.full(80, 200), np.full(80, 180)])
    hsv_range = suggest_range(pixels, percentile=0.0, hue_margin=2)
    assert (hsv_range.hue_min, hsv_range.hue_max) == (174, 5)


def test_bad_input_exits_nonzero(tmp_path, capsys):
    photo, _, _ = _photo(tmp_path, (40, 40, 210))
    assert main([str(photo), '--roi', '600', '400', '100', '100']) == 2
    assert 'not inside' in capsys.readouterr().err
    assert main([str(tmp_path / 'none.png'), '--roi', '0', '0', '5', '5']) == 2
    assert 'cannot read image' in capsys.readouterr().err
