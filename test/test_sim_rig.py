"""The ROS-free simulated rig: robots, one camera, its schedule, latency, drops and faults."""

import math

import cv2
import numpy as np
import pytest

from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.sim.simulated_rig import (CameraSettings, DriveLimits, FrameFaults,
                                               RobotSetup, SimulatedRig, UNLIMITED_DRIVE)
from visual_tracking.vision.detection import ColourPatchDetector, ColourPatchParameters
from visual_tracking.vision.hsv import HsvRange
from visual_tracking.vision.patch import PatchGate
from visual_tracking.vision.render import DiscMarker, SceneRenderer

RED, BLUE, GREEN = (40, 40, 210), (200, 120, 30), (40, 200, 40)
#: Three robots around the floor point the conftest camera looks at, (0, 1) m.
TEAM = (RobotSetup('r1', (-0.5, 0.8, 0.3), DiscMarker(0.04, RED)),
        RobotSetup('r2', (0.4, 1.2, -2.0), DiscMarker(0.04, BLUE)),
        RobotSetup('r3', (0.0, 1.0, 1.5), DiscMarker(0.04, GREEN)))


def _rig(camera, robots=TEAM, **options):
    options.setdefault('rng', np.random.default_rng(5))
    return SimulatedRig(camera, robots, **options)


def _run(rig, duration, step=1.0 / 60.0):
    """Advance ``rig`` by ``duration`` s in steps; return all captures and (frame, time)."""
    captures, frames = [], []
    end = rig.time + duration
    while rig.time < end - 1e-12:
        advance = rig.advance(min(step, end - rig.time))
        captures += advance.captures
        frames += [(frame, rig.time) for frame in advance.frames]
    return captures, frames


def test_every_robot_integrates_exactly_like_the_unicycle(camera):
    rig = _rig(camera, limits=UNLIMITED_DRIVE)
    commands = [(0.3, 0.5), (-0.2, 0.0), (0.0, -1.5)]
    for index, command in enumerate(commands):
        assert rig.command(index, *command)
    # Steps that straddle the capture instants: the arcs are split there and must compose.
    _run(rig, 1.3, step=0.07)
    for setup, command, robot in zip(TEAM, commands, rig.robots):
        expected = integrate_unicycle(np.array(setup.initial_pose), *command, 1.3)
        np.testing.assert_allclose(robot.pose, expected, atol=1e-12)


def test_speed_limits_clip_each_command(camera):
    limits = DriveLimits(cmd_timeout=10.0, drive_max_linear_velocity=0.1,
                         drive_max_angular_velocity=0.2)
    rig = _rig(camera, limits=limits)
    rig.command(0, 5.0, -3.0)
    rig.advance(0.5)
    expected = integrate_unicycle(np.array(TEAM[0].initial_pose), 0.1, -0.2, 0.5)
    np.testing.assert_allclose(rig.robots[0].pose, expected, atol=1e-12)


def test_cmd_timeout_stops_a_robot_at_that_instant(camera):
    rig = _rig(camera, limits=DriveLimits(cmd_timeout=0.3))
    rig.command(0, 0.2, 0.4)
    rig.advance(0.1)
    rig.command(1, 0.1, 0.0)
    _run(rig, 0.9)
    np.testing.assert_allclose(rig.robots[0].pose, integrate_unicycle(
        np.array(TEAM[0].initial_pose), 0.2, 0.4, 0.3), atol=1e-12)
    np.testing.assert_allclose(rig.robots[1].pose, integrate_unicycle(
        np.array(TEAM[1].initial_pose), 0.1, 0.0, 0.3), atol=1e-12)
    # Never commanded: never moved.
    np.testing.assert_array_equal(rig.robots[2].pose, TEAM[2].initial_pose)


def test_a_non_finite_command_is_refused_and_stops_the_robot(camera):
    rig = _rig(camera)
    rig.command(0, 0.2, 0.0)
    rig.advance(0.1)
    assert not rig.command(0, math.nan, 0.0)
    assert rig.robots[0].command == (0.0, 0.0)
    before = rig.robots[0].pose
    rig.advance(0.2)
    np.testing.assert_array_equal(rig.robots[0].pose, before)


def test_robots_pass_through_each_other(camera):
    head_on = (RobotSetup('a', (-0.3, 1.0, 0.0), DiscMarker(0.04, RED)),
               RobotSetup('b', (0.3, 1.0, math.pi), DiscMarker(0.04, BLUE)))
    rig = _rig(camera, head_on, renderer=SceneRenderer(camera.homography, texture_amplitude=0.0),
               camera_settings=CameraSettings(camera_rate=10.0, camera_latency=0.0),
               limits=UNLIMITED_DRIVE)
    rig.command(0, 0.3, 0.0)
    rig.command(1, 0.3, 0.0)
    captures, frames = _run(rig, 2.0, step=0.05)
    for setup, robot in zip(head_on, rig.robots):
        np.testing.assert_allclose(robot.pose, integrate_unicycle(
            np.array(setup.initial_pose), 0.3, 0.0, 2.0), atol=1e-12)
    # At 1 s both stand on (0, 1): one image point, and the later robot is drawn on top.
    meeting = next(index for index, capture in enumerate(captures)
                   if capture.stamp == pytest.approx(1.0))
    first, second = captures[meeting].image_points
    np.testing.assert_allclose(first, second, atol=1e-9)
    u, v = np.round(first).astype(int)
    assert tuple(frames[meeting][0].image[v, u]) == BLUE


def _detector(colour):
    hue = int(cv2.cvtColor(np.uint8([[colour]]), cv2.COLOR_BGR2HSV)[0, 0, 0])
    gate = PatchGate(min_area_px=60, max_area_px=1500, min_fill_ratio=0.5, max_elongation=2.5)
    return ColourPatchDetector(ColourPatchParameters(
        HsvRange((hue - 8) % 180, (hue + 8) % 180, 120, 255, 60, 255), gate))


def test_one_frame_shows_every_marker_at_its_true_image_point(camera):
    rig = _rig(camera, renderer=SceneRenderer(camera.homography, noise_sigma=2.0,
                                              blur_sigma_px=0.7, seed=3),
               camera_settings=CameraSettings(camera_latency=0.0))
    for index in range(3):
        rig.command(index, 0.2, 0.8 * (index - 1))
    captures, frames = _run(rig, 0.5)
    assert len(frames) == len(captures) == 16
    for capture, (frame, _) in zip(captures, frames):
        assert frame.stamp == capture.stamp
        for setup, point in zip(TEAM, capture.image_points):
            detection = _detector(setup.marker.colour_bgr).detect(frame.image)
            assert detection.found, (setup.name, detection.reason)
            # The detector's own accuracy (test_vision_detection): 0.25 px RMS.
            assert math.dist(detection.position, point) < 0.5, setup.name


def test_neighbouring_markers_are_both_drawn_whole(camera):
    """Markers 1 cm apart: their windows overlap and are composed as one."""
    pair = (RobotSetup('a', (0.0, 1.0, 0.0), DiscMarker(0.04, RED)),
            RobotSetup('b', (0.09, 1.0, 0.0), DiscMarker(0.04, BLUE)))
    rig = _rig(camera, pair, renderer=SceneRenderer(camera.homography, blur_sigma_px=1.5),
               camera_settings=CameraSettings(camera_latency=0.0))
    advance = rig.advance(0.0)
    image = advance.frames[0].image
    for setup, point in zip(pair, advance.captures[0].image_points):
        detection = _detector(setup.marker.colour_bgr).detect(image)
        assert detection.found, (setup.name, detection.reason)
        assert math.dist(detection.position, point) < 0.5, setup.name


def test_captures_follow_the_camera_schedule_from_the_start_time(camera):
    rig = _rig(camera, camera_settings=CameraSettings(camera_rate=20.0), start_time=3.0)
    captures, _ = _run(rig, 1.0)
    stamps = [capture.stamp for capture in captures]
    np.testing.assert_allclose(stamps, 3.0 + np.arange(21) / 20.0, atol=1e-9)
    # One step over many frame periods still captures every one, each at its instant.
    rig = _rig(camera, camera_settings=CameraSettings(camera_rate=20.0))
    rig.command(0, 0.2, 0.0)
    stamps = [capture.stamp for capture in rig.advance(1.0).captures]
    np.testing.assert_allclose(stamps, np.arange(21) / 20.0, atol=1e-9)


def test_frames_arrive_after_the_latency_stamped_at_capture(camera):
    step = 0.01
    rig = _rig(camera, measure=True, camera_settings=CameraSettings(camera_latency=0.2))
    captures, frames = _run(rig, 2.0, step=step)
    assert len(frames) == len(captures) - 6  # the last 0.2 s of frames are on their way
    for (frame, delivered), capture in zip(frames, captures):
        assert frame.stamp == capture.stamp
        assert frame.arrival == pytest.approx(capture.stamp + 0.2)
        # Delivered by the first step that reaches the arrival.
        assert frame.arrival - 1e-9 <= delivered < frame.arrival + step + 1e-9
    # What an event loop needs to step to the next thing that happens.
    assert rig.next_capture == pytest.approx(2.0 + 1.0 / 30.0)
    assert rig.next_arrival == pytest.approx(captures[len(frames)].stamp + 0.2)
    assert _rig(camera).next_arrival == math.inf


def test_measurement_noise_has_the_set_variance(camera):
    rig = _rig(camera, TEAM[:1], measure=True,
               camera_settings=CameraSettings(camera_latency=0.0, marker_noise_variance=4.0))
    captures, frames = _run(rig, 60.0, step=0.5)
    errors = np.array([np.subtract(frame.measurements[0].position, capture.image_points[0])
                       for capture, (frame, _) in zip(captures, frames)])
    assert len(errors) == 1801
    assert np.abs(errors.mean(axis=0)).max() < 0.15
    np.testing.assert_allclose(errors.var(axis=0), 4.0, rtol=0.1)
    assert frames[0][0].measurements[0].position_variance == 4.0


def test_drops_lose_frames_but_not_the_truth(camera):
    rig = _rig(camera, faults=FrameFaults(drop_probability=0.3))
    captures, frames = _run(rig, 60.0, step=0.5)
    kept = len(frames) / len(captures)
    assert len(captures) == 1801
    # Binomial: standard deviation 0.011 over 1801 frames.
    assert kept == pytest.approx(0.7, abs=0.04)
    rig.faults = FrameFaults(drop_probability=1.0)
    since = rig.time
    captures, frames = _run(rig, 1.0)
    # Only frames already on their way still arrive.
    assert len(captures) == 30 and all(frame.stamp < since for frame, _ in frames)


def test_injected_faults_show_in_the_frames(camera):
    faults = FrameFaults(outlier_probability=0.2, outlier_size=50.0, loss_start=2.0,
                         loss_duration=1.0, latency_jitter=0.03, nan_probability=0.1,
                         reorder_probability=0.2, duplicate_probability=0.2)
    rig = _rig(camera, TEAM[:1], measure=True, faults=faults,
               camera_settings=CameraSettings(marker_noise_variance=0.0))
    captures, frames = _run(rig, 20.0)
    truth = {round(capture.stamp, 9): capture.image_points[0] for capture in captures}
    arrivals = [frame.arrival for frame, _ in frames]
    assert arrivals == sorted(arrivals)
    # Age at arrival: 0.2 +- 0.03 s on time, 0.01 s more if duplicated, 0.45 s more if resent.
    ages = np.array([frame.arrival - frame.stamp for frame, _ in frames])
    late = ages > 0.4
    assert 0.1 < late.mean() < 0.3
    np.testing.assert_allclose(ages[late], 0.65, atol=0.03 + 1e-9)
    on_time = [frame for (frame, _), resent in zip(frames, late) if not resent]
    assert not any(2.0 <= frame.stamp < 3.0 for frame in on_time)
    # A duplicate arrives after its original.
    originals = list({frame.stamp: frame for frame in reversed(on_time)}.values())
    assert 0.1 < 1.0 - len(originals) / len(on_time) < 0.3
    offsets = np.array([np.subtract(frame.measurements[0].position, truth[round(frame.stamp, 9)])
                        for frame in on_time])
    sizes = np.hypot(*offsets.T)
    nan = np.isnan(sizes)
    assert 0.05 < nan.mean() < 0.15
    np.testing.assert_allclose(sizes[~nan & (sizes > 1.0)], 50.0)
    assert 0.1 < np.mean(sizes[~nan] > 1.0) < 0.3
    jitter = np.array([frame.arrival - frame.stamp - 0.2 for frame in originals])
    assert np.abs(jitter).max() <= 0.03 + 1e-9 and np.std(jitter) > 0.01


def test_headings_are_measured_when_their_noise_is_given(camera):
    rig = _rig(camera, TEAM[:1], measure=True, camera_settings=CameraSettings(
        camera_latency=0.0, marker_noise_variance=0.0, heading_noise_variance=0.0))
    frame = rig.advance(0.0).frames[0]
    ahead = camera.project_point(-0.5 + 1e-4 * math.cos(0.3), 0.8 + 1e-4 * math.sin(0.3))
    start = camera.project_point(-0.5, 0.8)
    expected = math.atan2(ahead[1] - start[1], ahead[0] - start[0])
    assert frame.measurements[0].heading == pytest.approx(expected, abs=1e-3)
    assert _rig(camera, measure=True).advance(0.0).frames == []  # latency 0.2 s by default


def test_a_robot_behind_the_camera_has_no_image_point_nor_measurement(camera):
    rig = _rig(camera, (TEAM[0], RobotSetup('away', (0.0, -5.0, 0.0))), measure=True,
               camera_settings=CameraSettings(camera_latency=0.0))
    advance = rig.advance(0.0)
    assert advance.captures[0].image_points[1] is None
    assert advance.frames[0].measurements[1] is None
    assert advance.frames[0].measurements[0] is not None


def test_bad_steps_are_refused(camera):
    rig = _rig(camera)
    for duration in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match='duration'):
            rig.advance(duration)
    with pytest.raises(ValueError, match='robot'):
        SimulatedRig(camera, ())
