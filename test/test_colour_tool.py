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


#: Known patches on a grey floor (BGR, centre u, v, radius px): red wraps through hue 0.
PATCHES = {'red': ((40, 40, 210), (80, 60), 14), 'green': ((40, 200, 40), (200, 60), 14),
           'blue': ((210, 80, 40), (140, 150), 14)}


def _patches_photo(tmp_path):
    """Write a 240 x 200 photo of the patches, noise 3 grey levels; return it, true masks."""
    rng = np.random.default_rng(3)
    image = np.full((200, 240, 3), 128.0)
    truth = {}
    rows, columns = np.mgrid[0:200, 0:240]
    for name, (bgr, (u, v), radius) in PATCHES.items():
        truth[name] = (columns - u) ** 2 + (rows - v) ** 2 <= radius ** 2
        image[truth[name]] = bgr
    image = np.clip(image + rng.normal(0.0, 3.0, image.shape), 0, 255).astype(np.uint8)
    path = tmp_path / 'patches.png'
    cv2.imwrite(str(path), image)
    return path, truth


@pytest.mark.parametrize('name', list(PATCHES))
def test_at_pixel_picks_that_patch_for_the_named_robot(tmp_path, capsys, name):
    photo, truth = _patches_photo(tmp_path)
    mask_path = tmp_path / 'mask.png'
    u, v = PATCHES[name][1]
    assert main([str(photo), '--at', f'{u + 3},{v - 2}', '--robot', 'r2',
                 '--mask', str(mask_path)]) == 0
    parameters = yaml.safe_load(capsys.readouterr().out)['camera_node']['ros__parameters']
    assert list(parameters) == ['r2.hsv_min', 'r2.hsv_max']
    mask = cv2.imread(str(mask_path), cv2.IMREAD_GRAYSCALE) > 0
    # The thresholds select this patch (its rim may blend with the floor) and nothing else.
    assert np.count_nonzero(mask & truth[name]) > 0.9 * np.count_nonzero(truth[name])
    assert np.count_nonzero(mask & ~truth[name]) == 0
    hue_min, hue_max = parameters['r2.hsv_min'][0], parameters['r2.hsv_max'][0]
    assert (hue_min > hue_max) == (name == 'red')


def test_at_pixel_refuses_the_floor_and_outside_the_image(tmp_path, capsys):
    photo, _ = _patches_photo(tmp_path)
    assert main([str(photo), '--at', '5,190']) == 2
    assert 'is grey' in capsys.readouterr().err
    assert main([str(photo), '--at', '240,10']) == 2
    assert 'not inside the 240 x 200 image' in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(photo), '--at', '12'])


@pytest.mark.ros
def test_robot_names_parameters_camera_node_declares_for_that_robot(tmp_path, capsys):
    from visual_tracking.nodes.camera_node import robot_parameters
    photo, _ = _patches_photo(tmp_path)
    declared = {spec.name for spec in robot_parameters(['r1', 'r3'])}
    for extra in ([], ['--rear']):
        assert main([str(photo), '--at', '80,60', '--robot', 'r3', *extra]) == 0
        printed = yaml.safe_load(capsys.readouterr().out)['camera_node']['ros__parameters']
        assert set(printed) <= declared and all(name.startswith('r3.') for name in printed)
