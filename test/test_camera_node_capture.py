"""
camera_node's own capture as usb_cam names it: what is asked, what is delivered, the end.

A video file written here stands in for the camera (the asking and reading back against a
fake camera is in test_capture.py): a file cannot change its size, so a size asked of it
shows how a camera's refusal is reported.
"""

import cv2
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.parameters import ParameterRefusal

pytestmark = pytest.mark.ros(domain_id=148)

WIDTH, HEIGHT = 64, 48


@pytest.fixture
def video(tmp_path) -> str:
    """Write a 5 frame MJPG video of 64 x 48 px; return its path."""
    path = str(tmp_path / 'frames.avi')
    writer = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (WIDTH, HEIGHT))
    for index in range(5):
        writer.write(np.full((HEIGHT, WIDTH, 3), 40 * index, np.uint8))
    writer.release()
    return path


def camera_with(session, *parameters):
    """Start camera_node with ``parameters`` and collect its ~/status."""
    statuses = []
    probe = session.add(rclpy.create_node('probe', context=session.context))
    probe.create_subscription(DiagnosticArray, '/camera_node/status',
                              lambda array: statuses.append(array.status[0]), 10)
    camera = session.add(CameraNode(context=session.context, parameter_overrides=list(
        parameters)))
    return camera, statuses


def values_of(status):
    return {item.key: item.value for item in status.values}


def test_the_end_of_a_file_is_one_state_not_a_warning_per_second(ros_session, video):
    camera, statuses = camera_with(ros_session, Parameter('source', value=video),
                                   Parameter('capture_rate', value=100.0))
    assert ros_session.spin_until(lambda: camera.source_ended, timeout=5.0)
    # Once the last second holds no frame, the status says why, and at OK: a file ends.
    assert ros_session.spin_until(lambda: statuses and statuses[-1].message == 'source ended',
                                  timeout=5.0)
    assert statuses[-1].level == DiagnosticStatus.OK
    assert all(status.message != 'no frames' for status in statuses)
    assert not any('ended' in reason for reason in camera.misses)


def test_loop_plays_the_file_again_and_the_source_never_ends(ros_session, video):
    camera, statuses = camera_with(ros_session, Parameter('source', value=video),
                                   Parameter('capture_rate', value=100.0),
                                   Parameter('loop', value=True))
    assert ros_session.spin_until(lambda: camera.capture.counts()['loops'] >= 2, timeout=5.0)
    assert ros_session.spin_until(lambda: statuses, timeout=3.0)
    assert not camera.source_ended
    assert statuses[-1].message == 'receiving frames'
    assert int(values_of(statuses[-1])['loops']) >= 1


def test_what_was_asked_and_not_delivered_is_on_the_status(ros_session, video):
    camera, statuses = camera_with(ros_session, Parameter('source', value=video),
                                   Parameter('image_width', value=640),
                                   Parameter('image_height', value=480),
                                   Parameter('pixel_format', value='yuyv'),
                                   Parameter('loop', value=True))
    assert ros_session.spin_until(lambda: statuses, timeout=3.0)
    values = values_of(statuses[-1])
    assert (values['delivered_image_width'], values['delivered_image_height']) == (
        str(WIDTH), str(HEIGHT))
    assert values['delivered_pixel_format'] == 'MJPG'
    assert values['not_delivered'] == (
        f'image_width 640 asked, {WIDTH} delivered; image_height 480 asked, {HEIGHT} delivered; '
        'pixel_format yuyv (YUYV) asked, MJPG delivered')


@pytest.mark.parametrize('parameter, value, reason', [
    ('loop', True, 'loop starts a video file over'),
    ('pixel_format', 'h264', 'pixel_format must be one of yuyv'),
], ids=['loop of a stream', 'unknown pixel_format'])
def test_settings_a_source_cannot_take_are_refused_with_the_reason(ros_session, parameter,
                                                                   value, reason):
    with pytest.raises(ParameterRefusal, match=reason):
        CameraNode(context=ros_session.context, parameter_overrides=[
            Parameter('source', value='rtsp://127.0.0.1:1/none'), Parameter(parameter,
                                                                            value=value)])
