"""Several robots' markers in one frame: TeamPipeline against truth and single pipelines."""

from dataclasses import fields, replace
import re

import cv2
import numpy as np
import pytest

from visual_tracking.core.camera import homography_from_camera, intrinsic_matrix
from visual_tracking.vision import detection
from visual_tracking.vision.aruco import ArucoMarkerDetector
from visual_tracking.vision.hsv import Frame, HsvRange
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.render import (ArucoMarker, DiscMarker, SceneRenderer,
                                           TwoColourMarker)
from visual_tracking.vision.result import WINDOW
from visual_tracking.vision.team import TeamPipeline

TILTED = homography_from_camera(intrinsic_matrix(600.0, 600.0, 320.0, 240.0), [0.0, -1.3, 2.3],
                                [0.0, 0.0, 0.0])
COLOURS = {'red': ((40, 40, 210), (170, 120, 60), (8, 255, 255)),
           'green': ((40, 200, 40), (45, 120, 60), (80, 255, 255)),
           'blue': ((210, 80, 40), (100, 120, 60), (130, 255, 255))}
GREY = (110, 110, 110)
RADIUS_M = 0.04
#: Image radius (px) of a 4 cm disc on this rig is 8..10 px: a detection nearer its own
#: truth than this is that robot's marker, even when partly hidden.
DISC_RADIUS_PX = 8.0
#: cv2.aruco's corners on a 12 cm (26 px) tag here put its centre up to 0.8 px off at some
#: rotations; on 16 cm (35 px) tags within 0.25 px.
TAG_SIDE_M = 0.16


def _colour_config(name, **options):
    _, low, high = COLOURS[name]
    return PipelineConfig(**{'hsv_min': low, 'hsv_max': high, **options})


def _colour_team(**options):
    return {name: _colour_config(name, **options) for name in COLOURS}


def _disc(name):
    return DiscMarker(RADIUS_M, COLOURS[name][0])


def _assert_same(together, alone):
    for field in fields(together):
        mine, theirs = getattr(together, field.name), getattr(alone, field.name)
        if isinstance(mine, np.ndarray):
            np.testing.assert_array_equal(mine, theirs)
        else:
            assert mine == theirs, field.name


def _detect(configs, images):
    """Return the team's detections per frame, each checked equal to its robot's alone."""
    team = TeamPipeline(configs)
    alone = {name: MarkerPipeline(config) for name, config in configs.items()}
    results = []
    for image in images:
        together = team.process(image)
        assert list(together) == list(configs)
        for name, pipeline in alone.items():
            _assert_same(together[name], pipeline.process(image))
        results.append(together)
    return results


def _walk(start, end, count):
    """Return poses (x, y, phi) from ``start`` to ``end`` (m) in ``count`` frames, facing along."""
    start, end = np.asarray(start, float), np.asarray(end, float)
    heading = np.arctan2(*(end - start)[::-1])
    return [(*(start + (end - start) * step / (count - 1)), heading) for step in range(count)]


def test_the_colours_lie_in_their_own_ranges_only():
    ranges = {name: HsvRange(low[0], high[0], low[1], high[1], low[2], high[2])
              for name, (_, low, high) in COLOURS.items()}
    for name, (bgr, _, _) in COLOURS.items():
        hue, sat, val = cv2.cvtColor(np.uint8([[bgr]]), cv2.COLOR_BGR2HSV)[0, 0]
        assert sat >= 120 and val >= 60
        assert [other for other, colour in ranges.items() if colour.hue_contains(hue)] == [name]
        assert not any(ranges[name].overlaps(colour) for other, colour in ranges.items()
                       if other != name)


def test_three_colour_robots_found_and_equal_to_single_pipelines():
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, blur_sigma_px=0.7, seed=1)
    starts = {'red': (-0.5, -0.3), 'green': (0.0, 0.3), 'blue': (0.5, -0.2)}
    paths = {name: _walk(start, np.add(start, (0.15, 0.1)), 12) for name, start in starts.items()}
    scenes = [renderer.render_scene([(paths[name][step], _disc(name)) for name in COLOURS])
              for step in range(12)]
    results = _detect(_colour_team(), [scene.image for scene in scenes])
    for scene, found in zip(scenes, results):
        for name, truth in zip(COLOURS, scene.truths):
            assert found[name].found, found[name].reason
            np.testing.assert_allclose(found[name].position, truth.centre_px, atol=0.5)
    assert all(found[name].search == WINDOW for found in results[1:] for name in COLOURS)


def test_the_full_frame_search_shares_one_coarse_frame(monkeypatch):
    made = []

    def counting(bgr, factor):
        made.append(factor)
        return original(bgr, factor)

    original = detection.coarse_hsv
    monkeypatch.setattr(detection, 'coarse_hsv', counting)
    renderer = SceneRenderer(TILTED, seed=2)
    scene = renderer.render_scene([((-0.3 + 0.3 * index, 0.0, 0.0), _disc(name))
                                   for index, name in enumerate(COLOURS)])
    found = TeamPipeline(_colour_team(tracking=False)).process(scene.image)
    assert all(result.found for result in found.values())
    assert made == [4]


def test_aruco_robots_share_one_tag_detection(monkeypatch):
    ids = {'three': 3, 'seven': 7, 'eleven': 11}
    configs = {name: PipelineConfig(marker_type='aruco', aruco_id=tag)
               for name, tag in ids.items()}
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, seed=3)
    starts = {'three': (-0.5, 0.2), 'seven': (0.0, -0.3), 'eleven': (0.5, 0.25)}
    scenes = [renderer.render_scene([((start[0] + 0.01 * step, start[1], 0.3 * step),
                                      ArucoMarker(TAG_SIDE_M, ids[name]))
                                     for name, start in starts.items()]) for step in range(5)]
    for scene, found in zip(scenes, _detect(configs, [scene.image for scene in scenes])):
        for name, truth in zip(ids, scene.truths):
            assert found[name].found and found[name].marker_id == ids[name], found[name].reason
            np.testing.assert_allclose(found[name].position, truth.centre_px, atol=0.5)
    calls = []
    original = ArucoMarkerDetector._find
    monkeypatch.setattr(ArucoMarkerDetector, '_find',
                        lambda self, bgr: calls.append(bgr.shape) or original(self, bgr))
    untracked = {name: replace(config, tracking=False) for name, config in configs.items()}
    found = TeamPipeline(untracked).process(scenes[0].image)
    assert all(result.found for result in found.values())
    assert calls == [scenes[0].image.shape]


def test_a_two_colour_robot_beside_a_colour_patch_and_a_tag():
    configs = {'pair': _colour_config('red', marker_type='two_colour',
                                      rear_hsv_min=COLOURS['blue'][1],
                                      rear_hsv_max=COLOURS['blue'][2]),
               'green': _colour_config('green'),
               'tag': PipelineConfig(marker_type='aruco', aruco_id=5)}
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, blur_sigma_px=0.7, seed=4)
    pair = TwoColourMarker(0.03, 0.1, COLOURS['red'][0], COLOURS['blue'][0])
    scenes = [renderer.render_scene([((-0.4 + 0.02 * step, 0.1, 0.4 * step), pair),
                                     ((0.1, -0.2 + 0.02 * step, 0.0), _disc('green')),
                                     ((0.5, 0.2, 0.0), ArucoMarker(TAG_SIDE_M, 5))])
              for step in range(8)]
    for scene, found in zip(scenes, _detect(configs, [scene.image for scene in scenes])):
        for name, truth in zip(configs, scene.truths):
            assert found[name].found, found[name].reason
            np.testing.assert_allclose(found[name].position, truth.centre_px, atol=0.5)
        error = np.angle(np.exp(1j * (found['pair'].heading - scene.truths[0].heading_rad)))
        assert abs(error) < 0.03


@pytest.mark.parametrize('second, words', [
    (_colour_config('red'), 'overlapping marker colours'),
    (_colour_config('red', hsv_min=(5, 120, 60), hsv_max=(20, 255, 255)), 'hsv_min [5'),
    (_colour_config('green', hsv_min=(175, 120, 60), hsv_max=(179, 255, 255)), 'disjoint'),
    (_colour_config('green', marker_type='two_colour', rear_hsv_min=(0, 100, 100),
                    rear_hsv_max=(4, 255, 255)), 'rear_hsv_min [0, 100, 100]'),
])
def test_markers_two_robots_could_both_take_are_refused(second, words):
    with pytest.raises(ValueError, match=re.escape(words)) as error:
        TeamPipeline({'striker': _colour_config('red'), 'keeper': second})
    assert "'striker'" in str(error.value) and "'keeper'" in str(error.value)


def test_tag_ids_must_be_given_and_distinct():
    tag = PipelineConfig(marker_type='aruco', aruco_id=4)
    with pytest.raises(ValueError, match="'striker' and 'keeper' both use ArUco id 4"):
        TeamPipeline({'striker': tag, 'keeper': replace(tag, aruco_dictionary='DICT_4X4_100')})
    with pytest.raises(ValueError, match="robot 'keeper': aruco_id must be >= 0"):
        TeamPipeline({'striker': tag, 'keeper': replace(tag, aruco_id=-1)})
    with pytest.raises(ValueError, match="robot 'keeper': marker_type"):
        TeamPipeline({'striker': tag, 'keeper': replace(tag, marker_type='qr')})
    with pytest.raises(ValueError, match='at least one robot'):
        TeamPipeline({})
    # The same hue with disjoint saturation is another colour.
    TeamPipeline({'pale': _colour_config('red', hsv_min=(170, 40, 60), hsv_max=(8, 119, 255)),
                  'vivid': _colour_config('red')})


def test_robots_crossing_keep_their_identities():
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, blur_sigma_px=0.7, seed=5)
    count = 31
    paths = {'red': _walk((-0.3, -0.2), (0.3, 0.2), count),
             'green': _walk((-0.3, 0.2), (0.3, -0.2), count)}
    configs = {name: _colour_config(name) for name in paths}
    # Green is drawn over red: at the middle frame they coincide and red is hidden.
    scenes = [renderer.render_scene([(paths[name][step], _disc(name)) for name in paths])
              for step in range(count)]
    results = _detect(configs, [scene.image for scene in scenes])
    for step, (scene, found) in enumerate(zip(scenes, results)):
        truths = dict(zip(paths, scene.truths))
        apart = np.hypot(*(truths['red'].centre_px - truths['green'].centre_px))
        for name, other in (('red', 'green'), ('green', 'red')):
            if not found[name].found:
                continue
            error = np.hypot(*(found[name].position - truths[name].centre_px))
            assert error < (0.5 if apart > 2 * DISC_RADIUS_PX + 6 else DISC_RADIUS_PX), step
            if apart > 2 * DISC_RADIUS_PX:
                assert error < np.hypot(*(found[name].position - truths[other].centre_px))
    assert all(found['green'].found for found in results)
    middle = results[count // 2]['red']
    assert middle.lost and 'window search' in middle.reason
    assert all(found['red'].found for found in results[:count // 2 - 2]
               + results[count // 2 + 3:])


def test_a_hidden_robot_is_lost_alone_and_found_again():
    renderer = SceneRenderer(TILTED, noise_sigma=2.0, blur_sigma_px=0.7, seed=6)
    paths = {'red': _walk((-0.5, 0.0), (-0.3, 0.1), 15),
             'green': _walk((0.0, -0.3), (0.1, -0.1), 15),
             'blue': _walk((0.4, 0.3), (0.6, 0.2), 15)}
    hidden = range(5, 10)
    scenes = []
    for step in range(15):
        placements = [(paths[name][step], _disc(name)) for name in paths]
        if step in hidden:
            placements.append((paths['blue'][step], DiscMarker(1.5 * RADIUS_M, GREY)))
        scenes.append(renderer.render_scene(placements))
    results = _detect(_colour_team(), [scene.image for scene in scenes])
    for step, (scene, found) in enumerate(zip(scenes, results)):
        for name, truth in zip(paths, scene.truths):
            if name == 'blue' and step in hidden:
                assert found[name].lost and found[name].reason
                continue
            assert found[name].found, (step, name, found[name].reason)
            np.testing.assert_allclose(found[name].position, truth.centre_px, atol=0.5)


def test_a_bad_image_is_reported_for_every_robot():
    found = TeamPipeline(_colour_team()).process(np.zeros((480, 640), np.uint8))
    assert all(result.lost and '1 channels' in result.reason for result in found.values())


def test_the_frame_gives_whole_frame_values_and_converts_them_once(monkeypatch):
    rng = np.random.default_rng(7)
    image = rng.integers(0, 256, (101, 203, 3), np.uint8)
    expected = cv2.cvtColor(image, cv2.COLOR_BGR2HSV)
    frame = Frame(image)
    for _ in range(40):
        x0, x1 = np.sort(rng.integers(0, 204, 2))
        y0, y1 = np.sort(rng.integers(0, 102, 2))
        np.testing.assert_array_equal(frame.hsv((x0, y0, x1, y1)), expected[y0:y1, x0:x1])
    np.testing.assert_array_equal(frame.hsv((0, 0, 203, 101)), expected)
    calls = []
    monkeypatch.setattr(Frame, '_convert', lambda self, *tiles: calls.append(tiles))
    frame.hsv((3, 5, 200, 100))
    assert calls == []
