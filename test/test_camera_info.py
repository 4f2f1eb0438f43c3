"""
camera_info: a known lens distortion undistorts the detected points as OpenCV does.

The truth is OpenCV's own: ``cv2.undistortPoints`` (plumb_bob, rational_polynomial) and
``cv2.fisheye.undistortPoints`` (equidistant) of the rendered marker's true centroid, and a
round trip through ``cv2.projectPoints`` / ``cv2.fisheye.distortPoints``. Checked at the
function level (the camera_calibration file, the CameraInfo fields) and through camera_node:
``camera_info`` subscribed beside the image topic, refused models, and the own capture
reading ``camera_info_url`` and publishing ``camera_info`` with its frames.
"""

import array

import cv2
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, Image

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.messages import (camera_info_message, intrinsics_from_camera_info,
                                            seconds_to_stamp, stamp_to_seconds)
from visual_tracking.nodes.parameters import ParameterRefusal
from visual_tracking.vision.camera_info import (calibration_path, CameraInfoError,
                                                read_camera_info_url)
from visual_tracking.vision.geometry import undistort_image_point
from visual_tracking.vision.image_conversion import bgr_to_image_fields
from visual_tracking.vision.render import DiscMarker, SceneRenderer

pytestmark = pytest.mark.ros(domain_id=147)

#: The simulated rig's camera (config/sim_rig.yaml): floor (m) -> image (px).
HOMOGRAPHY = [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
              0.0, 0.2941176471, 1.0]
K = [500.0, 0.0, 322.0, 0.0, 505.0, 238.0, 0.0, 0.0, 1.0]
#: Strong lenses: each moves the test marker by several px, far above detection noise.
LENSES = {'plumb_bob': [-0.32, 0.12, 0.002, -0.003, -0.02],
          'rational_polynomial': [-0.3, 0.1, 0.001, -0.002, 0.0, 0.05, 0.01, 0.0],
          'equidistant': [0.5, 0.1, -0.05, 0.01]}
POSES = [(-1.0, 2.5, 0.0), (0.9, 0.2, 0.4)]  # far from the principal point


def opencv_undistorted(points, model, coefficients):
    """Return OpenCV's ideal pixels of distorted ``points`` (px), for the lens ``model``."""
    matrix = np.reshape(K, (3, 3))
    flat = np.asarray(points, dtype=float).reshape(-1, 1, 2)
    if model == 'equidistant':
        return cv2.fisheye.undistortPoints(flat, matrix, np.array(coefficients),
                                           P=matrix).reshape(-1, 2)
    return cv2.undistortPoints(flat, matrix, np.array(coefficients), P=matrix).reshape(-1, 2)


def opencv_distorted(ideal, model, coefficients):
    """Where a lens ``model`` images the ideal pixels ``ideal`` (px), by OpenCV."""
    matrix = np.reshape(K, (3, 3))
    normalised = np.linalg.solve(matrix, np.column_stack([ideal, np.ones(len(ideal))]).T).T
    if model == 'equidistant':
        return cv2.fisheye.distortPoints(normalised[:, None, :2], matrix,
                                         np.array(coefficients)).reshape(-1, 2)
    projected, _ = cv2.projectPoints(normalised, np.zeros(3), np.zeros(3), matrix,
                                     np.array(coefficients))
    return projected.reshape(-1, 2)


def calibration_yaml(model, coefficients, width=640, height=480):
    """Return a camera_calibration file as its cameracalibrator writes it."""
    rows = lambda values: ', '.join(f'{value!r}' for value in values)  # noqa: E731
    projection = [K[0], 0.0, K[2], 0.0, 0.0, K[4], K[5], 0.0, 0.0, 0.0, 1.0, 0.0]
    return (f'image_width: {width}\nimage_height: {height}\ncamera_name: ceiling\n'
            f'camera_matrix:\n  rows: 3\n  cols: 3\n  data: [{rows(K)}]\n'
            f'distortion_model: {model}\n'
            f'distortion_coefficients:\n  rows: 1\n  cols: {len(coefficients)}\n'
            f'  data: [{rows(coefficients)}]\n'
            'rectification_matrix:\n  rows: 3\n  cols: 3\n'
            '  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n'
            f'projection_matrix:\n  rows: 3\n  cols: 4\n  data: [{rows(projection)}]\n')


def camera_info(model, coefficients):
    message = CameraInfo(width=640, height=480, distortion_model=model, d=list(coefficients),
                         k=K)
    message.header.frame_id = 'camera'
    return message


# --- function level ---------------------------------------------------------------------------

@pytest.mark.parametrize('model', sorted(LENSES))
def test_a_calibration_file_undistorts_as_opencv_does(tmp_path, model):
    path = tmp_path / 'ceiling.yaml'
    path.write_text(calibration_yaml(model, LENSES[model]))
    intrinsics = read_camera_info_url(f'file://{path}')
    assert (intrinsics.width, intrinsics.height) == (640, 480)
    assert intrinsics.distortion_model == model
    ideal = np.array([[40.0, 30.0], [322.0, 238.0], [600.0, 90.0], [500.0, 450.0]])
    distorted = opencv_distorted(ideal, model, LENSES[model])
    assert np.max(np.abs(distorted - ideal)) > 5.0  # the lens matters
    undistorted = undistort_image_point(distorted, np.reshape(intrinsics.camera_matrix, (3, 3)),
                                        np.array(intrinsics.distortion),
                                        intrinsics.distortion_model)
    np.testing.assert_allclose(undistorted, opencv_undistorted(distorted, model, LENSES[model]),
                               atol=1e-9)
    # cv2.undistortPoints inverts the lens iteratively: ~0.06 px off in this lens's corner.
    np.testing.assert_allclose(undistorted, ideal, atol=0.1)


def test_camera_info_fields_round_trip_through_the_message(tmp_path):
    path = tmp_path / 'ceiling.yaml'
    path.write_text(calibration_yaml('plumb_bob', LENSES['plumb_bob']))
    intrinsics = read_camera_info_url(str(path))  # a plain path, as usb_cam also takes
    message = camera_info_message(intrinsics, seconds_to_stamp(7.25), 'ceiling')
    assert stamp_to_seconds(message.header.stamp) == 7.25
    assert message.header.frame_id == 'ceiling'
    assert list(message.k) == K and list(message.d) == LENSES['plumb_bob']
    assert list(message.p)[:3] == [K[0], 0.0, K[2]]
    assert intrinsics_from_camera_info(message) == intrinsics


@pytest.mark.parametrize('model, coefficients, reason', [
    ('kannala_brandt', [0.1, 0.0, 0.0, 0.0], "'kannala_brandt' is not supported"),
    ('', [], "'' is not supported"),
    ('plumb_bob', [0.1] * 8, 'plumb_bob has 0 or 4 or 5 finite distortion coefficients, got 8'),
    ('equidistant', [0.1] * 5, 'equidistant has 4 finite'),
    ('rational_polynomial', [0.1, float('nan')] * 4, 'rational_polynomial has 8 finite'),
], ids=['unknown model', 'no model', 'plumb_bob of 8', 'fisheye of 5', 'nan'])
def test_a_model_that_cannot_undistort_is_refused_with_the_reason(model, coefficients, reason):
    with pytest.raises(CameraInfoError, match=reason.replace('(', r'\(')):
        intrinsics_from_camera_info(camera_info(model, coefficients))


def test_an_uncalibrated_camera_info_is_refused():
    """camera_info_manager without a calibration publishes K all zero."""
    message = camera_info('plumb_bob', [])
    message.k = [0.0] * 9
    with pytest.raises(CameraInfoError, match='not calibrated'):
        intrinsics_from_camera_info(message)


@pytest.mark.parametrize('text, reason', [
    ('image_width: 640\n', 'missing image_height, camera_matrix'),
    (calibration_yaml('plumb_bob', LENSES['plumb_bob']).replace('rows: 3\n  cols: 3\n  data: '
                                                                '[500.0', 'rows: 2\n  cols: 3'
                                                                '\n  data: [500.0'),
     'camera_matrix must be 3x3'),
    ('- not a mapping\n', 'is a mapping'),
    ('image_width: [\n', 'not YAML'),
])
def test_a_bad_calibration_file_is_refused_with_the_reason(tmp_path, text, reason):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(CameraInfoError, match=reason):
        read_camera_info_url(f'file://{path}')


def test_urls_other_than_files_are_refused_with_the_way_to_write_them(tmp_path):
    assert calibration_path('file:///home/me/my%20camera.yaml') == '/home/me/my camera.yaml'
    with pytest.raises(CameraInfoError, match='file:///absolute/path'):
        read_camera_info_url('package://my_rig/config/camera.yaml')
    with pytest.raises(CameraInfoError, match='No such file'):
        read_camera_info_url(f'file://{tmp_path}/missing.yaml')


# --- through camera_node ----------------------------------------------------------------------

def render(pose):
    """Return a frame with the marker at ``pose`` and its true centroid (px)."""
    frame = SceneRenderer(np.reshape(HOMOGRAPHY, (3, 3)), blur_sigma_px=0.7).render(
        pose, DiscMarker())
    return frame.image, frame.truth.patch_centroid_px


def image_message(image, stamp):
    fields = bgr_to_image_fields(image, 'bgr8')
    message = Image(**dict(fields, data=array.array('B', fields['data'])))
    message.header.stamp = seconds_to_stamp(stamp)
    return message


def position(pose):
    return np.array([pose.pose.pose.position.x, pose.pose.pose.position.y])


class Probe:
    """A node that publishes frames and camera_info and collects the poses and status."""

    def __init__(self, session, image_topic='image_raw', info_topic='camera_info'):
        self.session = session
        self.node = session.add(rclpy.create_node('probe', context=session.context))
        self.images = self.node.create_publisher(Image, image_topic, 10)
        self.infos = self.node.create_publisher(CameraInfo, info_topic, 10)
        self.poses, self.status, self.camera_infos = [], [], []
        self.node.create_subscription(PoseWithCovarianceStamped, 'marker_pose',
                                      self.poses.append, 50)
        self.node.create_subscription(DiagnosticArray, '/camera_node/status',
                                      self.status.append, 10)
        self.node.create_subscription(CameraInfo, 'camera_info', self.camera_infos.append, 50)

    def pose_of(self, image, stamp=1.0):
        """Publish a frame until its marker_pose comes back (best effort may lose one)."""
        count = len(self.poses)
        for _ in range(20):
            self.images.publish(image_message(image, stamp))
            if self.session.spin_until(lambda: len(self.poses) > count, timeout=0.5):
                return position(self.poses[-1])
        raise AssertionError('no marker_pose for the frame')

    def send_info(self, message, camera, until):
        """Publish ``message`` until ``until(camera)`` holds (best effort may lose one)."""
        assert self.session.spin_until(lambda: self.infos.publish(message) or until(camera),
                                       timeout=5.0)


def undistorting_camera(session, *more):
    return session.add(CameraNode(context=session.context, parameter_overrides=[
        Parameter('homography', value=HOMOGRAPHY), Parameter('undistort', value=True), *more]))


@pytest.mark.parametrize('model', sorted(LENSES))
def test_camera_info_undistorts_the_marker_as_opencv_does(ros_session, model):
    camera = undistorting_camera(ros_session)
    probe = Probe(ros_session)
    images = [render(pose) for pose in POSES]
    # Before camera_info: the parameters' camera (identity K, no distortion): raw pixels.
    for image, truth in images:
        assert np.linalg.norm(probe.pose_of(image) - truth) < 0.3
    probe.send_info(camera_info(model, LENSES[model]), camera,
                    lambda node: node.camera_info is not None)
    assert camera.camera_info.distortion_model == model
    for image, truth in images:
        expected = opencv_undistorted([truth], model, LENSES[model])[0]
        assert np.linalg.norm(expected - truth) > 2.0  # the lens moves this point
        assert np.linalg.norm(probe.pose_of(image, stamp=2.0) - expected) < 0.35


def test_camera_info_is_beside_the_remapped_image_topic(ros_session):
    camera = ros_session.add(CameraNode(
        context=ros_session.context,
        cli_args=['--ros-args', '-r', 'image_raw:=/ceiling/image_raw'],
        parameter_overrides=[Parameter('homography', value=HOMOGRAPHY),
                             Parameter('undistort', value=True)]))
    infos = [item.topic_name for item in camera.subscriptions if item.msg_type is CameraInfo]
    assert infos == ['/ceiling/camera_info']
    probe = Probe(ros_session, '/ceiling/image_raw', '/ceiling/camera_info')
    probe.send_info(camera_info('plumb_bob', LENSES['plumb_bob']), camera,
                    lambda node: node.camera_info is not None)
    image, truth = render(POSES[0])
    expected = opencv_undistorted([truth], 'plumb_bob', LENSES['plumb_bob'])[0]
    assert np.linalg.norm(probe.pose_of(image) - expected) < 0.35


def test_a_remapped_camera_info_topic_wins(ros_session):
    camera = ros_session.add(CameraNode(context=ros_session.context, cli_args=[
        '--ros-args', '-r', 'image_raw:=/ceiling/image_raw', '-r', 'camera_info:=/lens/info'],
        parameter_overrides=[Parameter('homography', value=HOMOGRAPHY)]))
    assert [item.topic_name for item in camera.subscriptions
            if item.msg_type is CameraInfo] == ['/lens/info']


def test_an_unsupported_model_is_refused_counted_and_not_used(ros_session):
    camera = undistorting_camera(ros_session)
    probe = Probe(ros_session)
    refused = camera_info('kannala_brandt', [0.3, 0.1, 0.0, 0.0])
    for count in (1, 2):
        probe.send_info(refused, camera, lambda node, count=count: sum(
            node.camera_info_refusals.values()) >= count)
    reason, = camera.camera_info_refusals
    assert "distortion_model 'kannala_brandt' is not supported" in reason
    assert camera.camera_info is None and camera.callback_faults == 0
    image, truth = render(POSES[0])
    assert np.linalg.norm(probe.pose_of(image) - truth) < 0.3  # still the parameters' camera
    assert ros_session.spin_until(lambda: probe.status, timeout=3.0)
    values = {item.key: item.value for item in probe.status[-1].status[0].values}
    assert int(values[f'camera_info refused: {reason}']) >= 2
    assert values['intrinsics'] == 'parameters'


def test_frames_of_another_size_than_the_calibration_are_counted(ros_session):
    camera = undistorting_camera(ros_session)
    probe = Probe(ros_session)
    hd = camera_info('plumb_bob', LENSES['plumb_bob'])
    hd.width, hd.height = 1280, 720
    probe.send_info(hd, camera, lambda node: node.camera_info is not None)
    image, _ = render(POSES[0])  # 640 x 480
    probe.pose_of(image)
    assert camera.calibrated_size_mismatches >= 1

    def reported():
        return bool(probe.status) and 'frames not of the calibrated size' in {
            item.key for item in probe.status[-1].status[0].values}
    assert ros_session.spin_until(reported, timeout=3.0)


@pytest.fixture
def video(tmp_path):
    """Write a 10 frame video of the marker moving along x; return it and the centroids."""
    renderer = SceneRenderer(np.reshape(HOMOGRAPHY, (3, 3)), blur_sigma_px=0.7)
    path = tmp_path / 'run.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (640, 480))
    truths = []
    for index in range(10):
        frame = renderer.render((-0.4 + 0.08 * index, 0.9, 0.0), DiscMarker())
        writer.write(frame.image)
        truths.append(frame.truth.patch_centroid_px)
    writer.release()
    return str(path), np.array(truths)


def test_own_capture_publishes_camera_info_url_with_each_frame_and_undistorts(
        ros_session, tmp_path, video):
    path, truths = video
    calibration = tmp_path / 'ceiling.yaml'
    calibration.write_text(calibration_yaml('equidistant', LENSES['equidistant']))
    probe = Probe(ros_session)
    camera = undistorting_camera(ros_session, Parameter('source', value=path),
                                 Parameter('camera_info_url', value=f'file://{calibration}'),
                                 Parameter('frame_id', value='ceiling'))
    assert ros_session.spin_until(lambda: camera.source_ended, timeout=10.0)
    ros_session.spin_until(lambda: False, timeout=0.3)
    assert len(probe.poses) >= 5
    info_stamps = {stamp_to_seconds(info.header.stamp) for info in probe.camera_infos}
    for pose in probe.poses:  # every frame's camera_info, stamped like the frame
        assert stamp_to_seconds(pose.header.stamp) in info_stamps
    info = probe.camera_infos[-1]
    assert (info.header.frame_id, info.distortion_model, info.width) == (
        'ceiling', 'equidistant', 640)
    assert list(info.d) == LENSES['equidistant'] and list(info.k) == K
    expected = opencv_undistorted(truths, 'equidistant', LENSES['equidistant'])
    for pose in probe.poses:
        assert np.min(np.linalg.norm(expected - position(pose), axis=1)) < 0.8


def test_camera_info_url_is_refused_with_the_reason(ros_session, tmp_path, video):
    with pytest.raises(ParameterRefusal, match='own capture only'):
        CameraNode(context=ros_session.context, parameter_overrides=[
            Parameter('camera_info_url', value=f'file://{tmp_path}/c.yaml')])
    bad = tmp_path / 'fisheye.yaml'
    bad.write_text(calibration_yaml('fisheye', [0.1] * 4))
    with pytest.raises(ParameterRefusal, match="camera_info_url.*'fisheye' is not supported"):
        CameraNode(context=ros_session.context, parameter_overrides=[
            Parameter('source', value=video[0]),
            Parameter('camera_info_url', value=f'file://{bad}')])
