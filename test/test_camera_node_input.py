"""
camera_node on what real drivers publish, against the rendered marker's true position.

Every encoding a Jazzy driver may publish, compressed frames (jpeg, png), the node's own
capture of a video file, ``floor_pose`` against the true floor pose, ``/diagnostics`` and the
keep-last-1 image subscription.
"""

import array

import cv2
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy
from sensor_msgs.msg import CompressedImage, Image

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.messages import quaternion_yaw, seconds_to_stamp, stamp_to_seconds
from visual_tracking.vision.image_conversion import bgr_to_image_fields
from visual_tracking.vision.render import (ArucoMarker, DiscMarker, SceneRenderer,
                                           TwoColourMarker)

pytestmark = pytest.mark.ros(domain_id=121)

#: The simulated rig's camera (config/sim_rig.yaml): floor (m) -> image (px).
HOMOGRAPHY = [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
              0.0, 0.2941176471, 1.0]
POSE = (0.2, 0.5, 0.4)
#: The OpenCV codes that turn BGR into a ROS encoding that bgr_to_image_fields does not write.
_PACKED = {'yuyv': cv2.COLOR_BGR2YUV_YUYV, 'uyvy': cv2.COLOR_BGR2YUV_UYVY,
           'yuv422_yuy2': cv2.COLOR_BGR2YUV_YUYV, 'yuv422': cv2.COLOR_BGR2YUV_UYVY}
#: Which BGR channel (0 B, 1 G, 2 R) each Bayer pattern samples at (row % 2, column % 2).
_BAYER = {'bayer_rggb8': ((2, 1), (1, 0)), 'bayer_bggr8': ((0, 1), (1, 2)),
          'bayer_gbrg8': ((1, 0), (2, 1)), 'bayer_grbg8': ((1, 2), (0, 1))}


def _render(marker=None, pose=POSE):
    """Return a frame of ``marker`` at ``pose`` and where the detector should find it (px)."""
    marker = marker or DiscMarker()
    frame = SceneRenderer(np.reshape(HOMOGRAPHY, (3, 3)), blur_sigma_px=0.7).render(pose, marker)
    truth = frame.truth
    return frame.image, (truth.centre_px if isinstance(marker, ArucoMarker)
                         else truth.patch_centroid_px)


def _fields(image, encoding):
    """``sensor_msgs/Image`` fields of a BGR ``image`` in ``encoding``, made independently."""
    if encoding in _PACKED:
        packed = cv2.cvtColor(image, _PACKED[encoding])
        return {'height': image.shape[0], 'width': image.shape[1], 'encoding': encoding,
                'is_bigendian': 0, 'step': 2 * image.shape[1], 'data': packed.tobytes()}
    if encoding in _BAYER:
        mosaic = np.empty(image.shape[:2], np.uint8)
        for row in (0, 1):
            for column in (0, 1):
                channel = _BAYER[encoding][row][column]
                mosaic[row::2, column::2] = image[row::2, column::2, channel]
        return {'height': image.shape[0], 'width': image.shape[1], 'encoding': encoding,
                'is_bigendian': 0, 'step': image.shape[1], 'data': mosaic.tobytes()}
    return bgr_to_image_fields(image, encoding)


class _Rig:
    """A camera_node, a publisher of frames and the poses and status it sends back."""

    def __init__(self, session, overrides=(), homography=HOMOGRAPHY):
        self.session = session
        given = [] if homography is None else [Parameter('homography', value=homography)]
        self.camera = session.add(CameraNode(context=session.context, parameter_overrides=[
            *given, *overrides]))
        self.probe = session.add(session_node(session, 'probe'))
        self.images = self.probe.create_publisher(Image, 'image_raw', 10)
        self.compressed = self.probe.create_publisher(CompressedImage, 'image_raw/compressed', 10)
        self.poses, self.floor, self.status = [], [], []
        self.probe.create_subscription(PoseWithCovarianceStamped, 'marker_pose',
                                       self.poses.append, 10)
        self.probe.create_subscription(PoseWithCovarianceStamped, 'floor_pose',
                                       self.floor.append, 10)
        self.probe.create_subscription(DiagnosticArray, '/diagnostics', lambda message:
                                       self.status.extend(
                                           status for status in message.status
                                           if status.name == '/camera_node: frames'), 10)

    def send(self, message, publisher) -> PoseWithCovarianceStamped:
        """Publish a frame until its marker_pose comes back (best effort may lose one)."""
        count = len(self.poses)
        for _ in range(20):
            publisher.publish(message)
            if self.session.spin_until(lambda: len(self.poses) > count, timeout=0.5):
                return self.poses[-1]
        raise AssertionError(f'no marker_pose for the frame; missed: {self.camera.misses}')


def session_node(session, name):
    return rclpy.create_node(name, context=session.context)


@pytest.fixture
def rig(ros_session):
    return _Rig(ros_session)


def _image_message(fields, stamp):
    message = Image(**dict(fields, data=array.array('B', fields['data'])))
    message.header.stamp = seconds_to_stamp(stamp)
    return message


@pytest.mark.parametrize('encoding', ['bgr8', 'rgb8', 'bgra8', 'rgba8', 'yuyv', 'uyvy',
                                      'yuv422_yuy2', 'yuv422', 'bayer_rggb8', 'bayer_bggr8',
                                      'bayer_gbrg8', 'bayer_grbg8'])
def test_every_colour_encoding_gives_the_true_position(rig, encoding):
    image, truth = _render()
    pose = rig.send(_image_message(_fields(image, encoding), 12.5), rig.images)
    assert stamp_to_seconds(pose.header.stamp) == pytest.approx(12.5)
    found = np.array([pose.pose.pose.position.x, pose.pose.pose.position.y])
    # Chroma is subsampled 2:1 in 4:2:2 and Bayer frames: the edge moves a little.
    assert np.linalg.norm(found - truth) < (0.3 if encoding[:3] in ('bgr', 'rgb') else 0.8)


def test_a_wrong_bayer_pattern_is_not_taken_for_the_marker(rig):
    """The check above can fail: a red disc read as the wrong pattern is not red."""
    image, _ = _render()
    fields = dict(_fields(image, 'bayer_rggb8'), encoding='bayer_bggr8')
    rig.images.publish(_image_message(fields, 1.0))
    rig.session.spin_until(lambda: rig.camera.frames > 0, timeout=3.0)
    assert rig.camera.frames == 1 and not rig.poses


def test_mono8_with_an_aruco_marker(ros_session):
    rig = _Rig(ros_session, [Parameter('marker_type', value='aruco')])
    image, truth = _render(ArucoMarker(side_m=0.12))
    pose = rig.send(_image_message(_fields(image, 'mono8'), 3.0), rig.images)
    found = np.array([pose.pose.pose.position.x, pose.pose.pose.position.y])
    assert np.linalg.norm(found - truth) < 0.5


@pytest.mark.parametrize('extension, compressed_format, tolerance', [
    ('.jpg', 'bgr8; jpeg compressed bgr8', 0.6), ('.png', 'rgb8; png compressed bgr8', 0.3),
    ('.jpg', 'jpeg', 0.6)])
def test_compressed_frames(ros_session, extension, compressed_format, tolerance):
    rig = _Rig(ros_session, [Parameter('image_transport', value='compressed')])
    image, truth = _render()
    ok, encoded = cv2.imencode(extension, image)
    assert ok
    message = CompressedImage(format=compressed_format, data=array.array('B', encoded.tobytes()))
    message.header.stamp = seconds_to_stamp(4.0)
    pose = rig.send(message, rig.compressed)
    found = np.array([pose.pose.pose.position.x, pose.pose.pose.position.y])
    assert np.linalg.norm(found - truth) < tolerance


def test_bad_compressed_frames_are_counted_not_fatal(ros_session):
    rig = _Rig(ros_session, [Parameter('image_transport', value='compressed')])
    bad_frames = (('jpeg', b'not a jpeg'), ('theora', b'\x00' * 10))
    for count, (compressed_format, data) in enumerate(bad_frames, 1):
        # One at a time: the subscription keeps only the newest frame.
        rig.compressed.publish(CompressedImage(format=compressed_format,
                                               data=array.array('B', data)))
        assert rig.session.spin_until(
            lambda count=count: sum(rig.camera.misses.values()) >= count, timeout=3.0)
    assert all(reason.startswith('bad compressed image') for reason in rig.camera.misses)
    assert not rig.poses


def test_floor_pose_is_the_true_floor_pose(ros_session):
    rig = _Rig(ros_session, [Parameter('marker_type', value='two_colour')])
    image, _ = _render(TwoColourMarker())
    rig.send(_image_message(_fields(image, 'bgr8'), 2.0), rig.images)
    assert rig.session.spin_until(lambda: rig.floor, timeout=2.0)
    floor = rig.floor[-1]
    assert floor.header.frame_id == 'floor'
    position = np.array([floor.pose.pose.position.x, floor.pose.pose.position.y])
    assert np.linalg.norm(position - POSE[:2]) < 0.003
    assert quaternion_yaw(floor.pose.pose.orientation) == pytest.approx(POSE[2], abs=0.05)
    covariance = np.reshape(floor.pose.covariance, (6, 6))
    assert 0.0 < covariance[0, 0] < 1e-4 and 0.0 < covariance[5, 5] < 0.1


def test_status_reports_rate_detections_and_age(rig):
    image, _ = _render()
    fields = _fields(image, 'bgr8')
    clock = rig.camera.get_clock()
    for _ in range(5):
        stamp = clock.now().nanoseconds * 1e-9 - 0.05
        rig.send(_image_message(fields, stamp), rig.images)
    assert rig.session.spin_until(lambda: rig.status, timeout=3.0)
    values = {item.key: item.value for item in rig.status[-1].values}
    assert int(values['frames']) >= 1
    assert float(values['detection_rate']) == 1.0
    assert 50.0 <= float(values['frame_age_ms_median']) < 1000.0
    assert float(values['processing_ms_max']) > 0.0


def test_images_are_subscribed_keep_last_one(rig):
    subscription, = [item for item in rig.camera.subscriptions if item.topic_name == '/image_raw']
    assert subscription.qos_profile.history == HistoryPolicy.KEEP_LAST
    assert subscription.qos_profile.depth == 1


def test_own_capture_of_a_video_file(ros_session, tmp_path):
    renderer = SceneRenderer(np.reshape(HOMOGRAPHY, (3, 3)), blur_sigma_px=0.7)
    path = tmp_path / 'run.avi'
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), 30.0, (640, 480))
    truths = []
    for index in range(12):
        frame = renderer.render((0.02 * index, 0.5, 0.0), DiscMarker())
        writer.write(frame.image)
        truths.append(frame.truth.patch_centroid_px)
    writer.release()
    node = session_node(ros_session, 'probe')
    poses = []
    node.create_subscription(PoseWithCovarianceStamped, 'marker_pose', poses.append, 50)
    ros_session.add(node)
    before = node.get_clock().now().nanoseconds * 1e-9
    camera = ros_session.add(CameraNode(context=ros_session.context, parameter_overrides=[
        Parameter('source', value=str(path)), Parameter('capture_rate', value=30.0)]))
    assert ros_session.spin_until(lambda: camera.source_ended, timeout=10.0)
    ros_session.spin_until(lambda: False, timeout=0.2)
    stamps = [stamp_to_seconds(pose.header.stamp) for pose in poses]
    assert len(poses) >= 8  # paced at 30 fps, a loaded machine may skip a frame or two
    assert all(later > earlier for earlier, later in zip(stamps, stamps[1:]))
    assert stamps[0] >= before
    found = [(pose.pose.pose.position.x, pose.pose.pose.position.y) for pose in poses]
    # Each pose is one of the frames, in order (MJPG moves edges a little).
    indices = [int(np.argmin([np.hypot(*(np.array(point) - truth)) for truth in truths]))
               for point in found]
    assert indices == sorted(indices) and len(set(indices)) == len(indices)
    assert all(np.hypot(*(np.array(point) - truths[index])) < 0.8
               for point, index in zip(found, indices))


def test_compressed_input_follows_the_remapped_image_topic(ros_session):
    """image_transport's convention: the remapped base topic plus /compressed."""
    from test_launch_files import launched
    camera_remap, = [node.remappings for node in launched('real_rig.launch.py').nodes
                     if node.name == 'camera_node']
    # The launch file's remapping, with a driver's topic for its image_topic argument.
    rules = [f"{source}:={target.replace('$(image_topic)', '/camera/image_raw')}"
             for source, target in camera_remap]
    camera = ros_session.add(CameraNode(
        context=ros_session.context, cli_args=['--ros-args', *[
            item for rule in rules for item in ('-r', rule)]],
        parameter_overrides=[Parameter('homography', value=HOMOGRAPHY),
                             Parameter('image_transport', value='compressed')]))
    assert [item.topic_name for item in camera.subscriptions
            if item.msg_type is CompressedImage] == ['/camera/image_raw/compressed']
    probe = ros_session.add(session_node(ros_session, 'probe'))
    frames = probe.create_publisher(CompressedImage, '/camera/image_raw/compressed', 10)
    poses = []
    probe.create_subscription(PoseWithCovarianceStamped, 'marker_pose', poses.append, 10)
    image, truth = _render()
    message = CompressedImage(format='png', data=array.array(
        'B', cv2.imencode('.png', image)[1].tobytes()))
    assert ros_session.spin_until(lambda: frames.publish(message) or poses, timeout=5.0)
    found = np.array([poses[-1].pose.pose.position.x, poses[-1].pose.pose.position.y])
    assert np.linalg.norm(found - truth) < 0.3


def _floor_point(floor):
    return np.array([floor.pose.pose.position.x, floor.pose.pose.position.y])


def test_floor_pose_starts_and_follows_a_runtime_homography(ros_session):
    rig = _Rig(ros_session, homography=None)
    image, _ = _render()
    frame = _image_message(_fields(image, 'bgr8'), 2.0)
    rig.send(frame, rig.images)
    rig.session.spin_until(lambda: rig.floor, timeout=0.3)
    assert not rig.floor  # no homography: no floor pose
    assert rig.camera.set_parameters([Parameter('homography', value=HOMOGRAPHY)])[0].successful
    rig.send(frame, rig.images)
    assert rig.session.spin_until(lambda: rig.floor, timeout=2.0)
    assert np.linalg.norm(_floor_point(rig.floor[-1]) - POSE[:2]) < 0.003
    # Half the pixels per metre: the same image point is twice as far on the floor.
    halved = (np.reshape(HOMOGRAPHY, (3, 3)) @ np.diag([0.5, 0.5, 1.0])).ravel().tolist()
    assert rig.camera.set_parameters([Parameter('homography', value=halved)])[0].successful
    count = len(rig.floor)
    rig.send(frame, rig.images)
    assert rig.session.spin_until(lambda: len(rig.floor) > count, timeout=2.0)
    assert np.linalg.norm(_floor_point(rig.floor[-1]) - 2.0 * np.array(POSE[:2])) < 0.006
