"""
camera_node: finds each robot's marker in each image and publishes its pixel pose.

Input, with ``source: topic``: ``image_raw`` (sensor_msgs/Image in any encoding of
``vision/image_conversion.py``) or, with ``image_transport: compressed``, that topic as
remapped plus ``/compressed`` (sensor_msgs/CompressedImage, jpeg or png, as image_transport's
compressed plugin publishes it). Both keep only the newest frame (best effort, keep last 1):
a frame that waits while one is processed is replaced by the next, never queued. Otherwise
``source`` is an OpenCV capture (a device index such as ``0``, a video file or a URL) read by
a grab thread that keeps only the newest frame, stamped with its capture time (the driver's
buffer time on V4L2, else the time the grab returned); ``image_width``, ``image_height``,
``pixel_format`` and ``framerate`` are asked of the camera as usb_cam asks them, what it
delivers is logged and on ``~/status``, and ``loop`` starts a video file over at its end.

Intrinsics: with ``source: topic``, ``camera_info`` (sensor_msgs/CameraInfo) beside the
image topic as remapped (``/camera/camera_info`` for ``-r image_raw:=/camera/image_raw``,
unless ``camera_info`` is remapped itself); with an own capture, the camera_calibration
file at ``camera_info_url``, published on ``camera_info`` with each frame's stamp as usb_cam
does. Either wins over ``camera_matrix``/``distortion``/``distortion_model`` when
``undistort`` is true (``plumb_bob``, ``rational_polynomial``, ``equidistant``); any other
model is refused with the reason, logged once and counted on ``~/status``.

Output, per robot: ``marker_pose`` (geometry_msgs/PoseWithCovarianceStamped; position in px,
stamped with the image's capture stamp, frame_id the camera frame; the image heading when
the marker measures it, else a yaw variance of 1e9 rad^2) and, with ``homography`` given,
``floor_pose`` (the same on the floor: m and floor heading, frame ``floor_frame_id``; a
runtime change of ``homography`` applies from the next frame).
With ``robots`` empty these are ``marker_pose`` and ``floor_pose``; for each name ``N`` of
``robots`` they are ``N/marker_pose`` and ``N/floor_pose``, and the robot's marker is set by
``N.marker_type``, ``N.hsv_min`` ... (``N.<name>`` overrides the shared ``<name>`` for that
robot; unset, the shared value applies). A robot not found in a frame is not published
for that frame; the reason is logged (throttled) and counted. ``/diagnostics``
(diagnostic_msgs/DiagnosticArray, 1 Hz), part ``frames`` (hardware_id: the source or the
image topic): frame rate, detection rate per robot, processing time and the age of frames
on arrival. With ``publish_debug_image``, ``debug_image`` shows the detections.
"""

from __future__ import annotations

from dataclasses import replace
import math
import time
from typing import Optional

from builtin_interfaces.msg import Time
import cv2
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo, CompressedImage, Image

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.floor_pose import floor_pose
from visual_tracking.core.settings import settings_from
from visual_tracking.nodes.health import DIAGNOSTICS_PERIOD, HealthyNode
from visual_tracking.nodes.image_messages import image_message
from visual_tracking.nodes.messages import (camera_info_message, floor_pose_message,
                                            intrinsics_from_camera_info,
                                            marker_pose_message, seconds_to_stamp,
                                            stamp_to_seconds)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterRefusal, ParameterSpec, robots_spec,
                                              settings_specs)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.vision.camera_info import (CameraInfoError, CameraIntrinsics,
                                                read_camera_info_url)
from visual_tracking.vision.capture import CaptureRequest, LatestFrameCapture, PIXEL_FORMATS
from visual_tracking.vision.frame_statistics import FrameStatistics
from visual_tracking.vision.image_conversion import (compressed_to_bgr, image_fields_to_bgr,
                                                     ImageFormatError)
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.result import Detection
from visual_tracking.vision.team import TeamPipeline

IMAGE_TRANSPORTS = ('raw', 'compressed')
#: The newest frame only: a frame that waits while another is processed is stale.
NEWEST_FRAME = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.BEST_EFFORT)
#: The pipeline settings a robot may set for itself as ``N.<name>``: its marker, and what
#: depends on the marker's size and mounting. The rest describes the camera or the shared
#: per-frame work (coarse pass, ArUco dictionary) and is one value for all robots.
ROBOT_SETTINGS = ('marker_type', 'hsv_min', 'hsv_max', 'rear_hsv_min', 'rear_hsv_max',
                  'aruco_id', 'max_separation_px', 'position_fraction', 'min_area_px',
                  'max_area_px', 'min_fill_ratio', 'max_elongation', 'motion_margin_px',
                  'marker_height')
ROBOTS = robots_spec('seen by this camera (each N publishes N/marker_pose)')
_PIPELINE_SPECS = settings_specs(PipelineConfig)
#: The pipeline's settings under their own names, and what only this node has: the frame
#: source and transport, the frame ids, the debug image, the floor homography and the team.
CAMERA_PARAMETERS = [
    ParameterSpec('source', 'topic', "'topic' to subscribe image_raw, else an OpenCV capture "
                  'source: device index, video file or URL', read_only=True),
    ParameterSpec('image_transport', 'raw', 'with source topic: raw subscribes image_raw '
                  '(sensor_msgs/Image), compressed subscribes image_raw/compressed '
                  '(sensor_msgs/CompressedImage, jpeg or png)', read_only=True,
                  choices=IMAGE_TRANSPORTS),
    ParameterSpec('capture_rate', 30.0, 'frames per second read from an OpenCV source (a '
                  'video file is paced to it; a camera delivers its own rate: see framerate)',
                  0.1, 1000.0, read_only=True),
    ParameterSpec('image_width', 0, 'own capture: frame width (px) asked of the camera, as '
                  "usb_cam's image_width (CAP_PROP_FRAME_WIDTH); 0: the camera's own", 0,
                  100000, read_only=True),
    ParameterSpec('image_height', 0, 'own capture: frame height (px) asked of the camera, as '
                  "usb_cam's image_height (CAP_PROP_FRAME_HEIGHT); 0: the camera's own", 0,
                  100000, read_only=True),
    ParameterSpec('pixel_format', '', "own capture: what the camera sends, usb_cam's names: "
                  + ', '.join(PIXEL_FORMATS) + " (mjpeg asks for MJPG; CAP_PROP_FOURCC); '': "
                  "the camera's own; frames are BGR whichever", read_only=True,
                  choices=(*PIXEL_FORMATS, '')),
    ParameterSpec('framerate', 0.0, 'own capture: frames per second (Hz) asked of the camera, '
                  "as usb_cam's framerate (CAP_PROP_FPS); 0: the camera's own; a video file "
                  'is paced by capture_rate', 0.0, 1000.0, read_only=True),
    ParameterSpec('loop', False, 'own capture of a video file: start it over at its end '
                  '(refused for other sources)', read_only=True),
    ParameterSpec('camera_info_url', '', 'own capture: camera_calibration YAML of the camera '
                  '(file:///path or a path, as usb_cam takes it): undistorts instead of '
                  'camera_matrix/distortion and is published on camera_info with each frame; '
                  "'': none (with source topic the driver's camera_info is used)",
                  read_only=True),
    ParameterSpec('frame_id', 'camera', 'frame_id of marker_pose (and of captured frames)',
                  read_only=True),
    ParameterSpec('floor_frame_id', 'floor', 'frame_id of floor_pose (published when '
                  'homography is given)', read_only=True),
    ParameterSpec('publish_debug_image', False, 'publish debug_image with the detections'),
    ROBOTS,
    *_PIPELINE_SPECS,
    homography_spec('(for marker_height: the floor point below the marker; and for '
                    'floor_pose)', required='when marker_height > 0, or for floor_pose',
                    check=check_homography),
]


def robot_parameters(names: list[str]) -> list[ParameterSpec]:
    """Return the ``N.<setting>`` specs of robots ``names``: each inherits the shared one."""
    shared = {spec.name: spec for spec in _PIPELINE_SPECS}
    return [replace(shared[setting], name=f'{name}.{setting}', inherits=setting)
            for name in names for setting in ROBOT_SETTINGS]


def pipeline_config(values: dict) -> PipelineConfig:
    """Build the pipeline settings all robots share from camera_node's parameter ``values``."""
    return replace(settings_from(PipelineConfig(), values), homography=values['homography'])


class CameraNode(HealthyNode):
    """Detects every robot's marker per frame and publishes its ``marker_pose``."""

    def __init__(self, **kwargs) -> None:
        super().__init__('camera_node', **kwargs)
        #: The intrinsics of camera_info (or camera_info_url): over the parameters' ones.
        self.camera_info: Optional[CameraIntrinsics] = None
        #: Each reason a camera_info was refused, with how many were.
        self.camera_info_refusals: dict[str, int] = {}
        #: Frames undistorted with a camera_info calibrated for another image size.
        self.calibrated_size_mismatches = 0
        # The robots' names say which N.* parameters there are: declared first, read-only.
        self.robots = list(declare(self, [ROBOTS], complete=False)['robots'])
        shared = [spec for spec in CAMERA_PARAMETERS if spec is not ROBOTS]
        self.parameters = declare(self, shared + robot_parameters(self.robots), self._apply,
                                  combination=self._detector_from)
        self.parameters['robots'] = self.robots
        source = self.parameters['source']
        if self.parameters['camera_info_url']:
            if source == 'topic':
                raise ParameterRefusal(self, [
                    'parameter camera_info_url: read with an own capture only (source: a '
                    "device or file); with source topic the driver's camera_info is used"])
            try:
                self.camera_info = read_camera_info_url(self.parameters['camera_info_url'])
            except CameraInfoError as error:
                raise ParameterRefusal(self, [f'parameter camera_info_url: {error}']) from None
            self._log_camera_info()
        self.pipeline = self._detector_from(self.parameters)
        self.floor_camera = self._floor_camera(self.parameters)
        prefixes = [f'{name}/' for name in self.robots] or ['']
        self.marker_publishers = {
            prefix: self.create_publisher(PoseWithCovarianceStamped, f'{prefix}marker_pose', 10)
            for prefix in prefixes}
        self.floor_publishers = {
            prefix: self.create_publisher(PoseWithCovarianceStamped, f'{prefix}floor_pose', 10)
            for prefix in prefixes}
        self.debug_publisher = self.create_publisher(Image, 'debug_image', NEWEST_FRAME)
        # A window per status: each reports the frames since the one before.
        self.statistics = FrameStatistics(DIAGNOSTICS_PERIOD)
        self.frames = 0
        self.misses: dict[str, int] = {}
        self.capture: Optional[LatestFrameCapture] = None
        #: Set once the own capture's source gave its last frame: a state, not per frame.
        self.source_ended = False
        self.hardware_id = self.resolve_topic_name('image_raw') if source == 'topic' else source
        if source != 'topic':
            self.camera_info_publisher = self.create_publisher(CameraInfo, 'camera_info', 10)
            self._frame_ready = self.create_guard_condition(self._on_captured)
            self.capture = self._open_capture(source)
            self.capture.start()
        elif self.parameters['image_transport'] == 'compressed':
            # image_transport's convention: the base topic as remapped, plus /compressed, so
            # that -r image_raw:=/camera/image_raw takes /camera/image_raw/compressed.
            self.create_subscription(CompressedImage,
                                     f"{self.resolve_topic_name('image_raw')}/compressed",
                                     self._on_compressed, NEWEST_FRAME)
        else:
            self.create_subscription(Image, 'image_raw', self._on_image, NEWEST_FRAME)
        if source == 'topic':
            # Best effort: it matches a driver's reliable and best-effort publishers alike.
            self.create_subscription(CameraInfo, self._camera_info_topic(),
                                     self._on_camera_info, NEWEST_FRAME)
        self.publish_diagnostics_periodically(self._frames_status)

    def _open_capture(self, source: str) -> LatestFrameCapture:
        """Open the own capture with what is asked of it; say what it delivers."""
        values = self.parameters
        try:
            request = CaptureRequest(values['image_width'], values['image_height'],
                                     values['pixel_format'], values['framerate'])
            capture = LatestFrameCapture(source, self._now, rate_limit=values['capture_rate'],
                                         on_frame=self._frame_ready.trigger, request=request,
                                         loop=values['loop'])
        except ValueError as error:
            raise ParameterRefusal(self, [f'parameter source: {error}']) from None
        delivered = capture.delivered
        self.get_logger().info(
            f'capture {source!r} ({capture.backend}) delivers {delivered.width}x'
            f'{delivered.height} px, {delivered.fourcc.strip() or "unknown format"}, '
            f'{delivered.framerate:g} Hz')
        for difference in capture.differences():
            self.get_logger().warning(f'capture {source!r}: {difference} (OpenCV keeps what '
                                      'a camera cannot do without saying so)')
        return capture

    def _camera_info_topic(self) -> str:
        """
        Return ``camera_info`` beside the image topic as remapped (image_transport's rule).

        A remapping of ``camera_info`` itself wins: it is the name the user chose.
        """
        remapped = self.resolve_topic_name('camera_info')
        if remapped != self.resolve_topic_name('camera_info', only_expand=True):
            return remapped
        image_topic = self.resolve_topic_name('image_raw')
        return f"{image_topic.rsplit('/', 1)[0]}/camera_info"

    def _on_camera_info(self, message: CameraInfo) -> None:
        try:
            intrinsics = intrinsics_from_camera_info(message)
        except CameraInfoError as error:
            self._refuse_camera_info(str(error))
            return
        if intrinsics == self.camera_info:
            return  # drivers repeat it with every frame
        previous, self.camera_info = self.camera_info, intrinsics
        try:
            self.pipeline = self._detector_from(self.parameters)
        except ValueError as error:
            self.camera_info = previous
            self._refuse_camera_info(str(error))
            return
        self._log_camera_info()

    def _refuse_camera_info(self, reason: str) -> None:
        """Count a refused camera_info; log each reason once (a driver sends it per frame)."""
        if reason not in self.camera_info_refusals:
            kept = ('the previous camera_info' if self.camera_info is not None
                    else 'camera_matrix/distortion')
            # Without undistort the intrinsics change no measurement: no fault to report.
            log = self.get_logger().error if self.parameters['undistort'] else (
                self.get_logger().info)
            log(f'camera_info refused: {reason}; undistorting with {kept}')
        self.camera_info_refusals[reason] = self.camera_info_refusals.get(reason, 0) + 1

    def _log_camera_info(self) -> None:
        switch = ('' if self.parameters['undistort'] else
                  ' (undistort is false: points are not undistorted until it is true)')
        self.get_logger().info(f'camera_info takes over from camera_matrix/distortion: '
                               f'{self.camera_info.summary()}{switch}')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _robot_configs(self, values: dict) -> dict[str, PipelineConfig]:
        """Each robot's pipeline settings: its own ``N.*`` values over the shared ones."""
        shared = pipeline_config(values)
        if self.camera_info is not None:
            shared = replace(shared, camera_matrix=self.camera_info.camera_matrix,
                             distortion=self.camera_info.distortion,
                             distortion_model=self.camera_info.distortion_model)
        return {name: replace(shared, **{
            setting: values[f'{name}.{setting}'] for setting in ROBOT_SETTINGS
            if values.get(f'{name}.{setting}') is not None})
            for name in self.robots} or {'': shared}

    def _detector_from(self, values: dict) -> MarkerPipeline | TeamPipeline:
        """Build the detector the values give; ValueError if they do not go together."""
        configs = self._robot_configs(values)
        if not self.robots:
            return MarkerPipeline(configs[''])
        return TeamPipeline(configs)

    @staticmethod
    def _floor_camera(values: dict) -> Optional[GroundPlaneCamera]:
        homography = values['homography']
        return None if homography is None else GroundPlaneCamera(np.reshape(homography, (3, 3)))

    def _apply(self, changed: dict) -> None:
        self.pipeline = self._detector_from(self.parameters)
        if 'homography' in changed:
            self.floor_camera = self._floor_camera(self.parameters)

    def _on_image(self, message: Image) -> None:
        try:
            image = image_fields_to_bgr(message.height, message.width, message.encoding,
                                        message.step, message.data, message.is_bigendian)
        except ImageFormatError as error:
            self._missed(f'bad image: {error}')
            return
        self.process_frame(image, message.header.stamp)

    def _on_compressed(self, message: CompressedImage) -> None:
        try:
            image = compressed_to_bgr(message.format, message.data)
        except ImageFormatError as error:
            self._missed(f'bad compressed image: {error}')
            return
        self.process_frame(image, message.header.stamp)

    def _on_captured(self) -> None:
        try:
            frame = self.capture.latest(timeout=0.0)
        except RuntimeError as error:
            self._missed(f'capture failed: {error}')
            return
        if frame is None:
            if self.capture.finished and not self.source_ended:
                self.source_ended = True
                log = (self.get_logger().info if self.capture.is_file
                       else self.get_logger().error)
                log(f'capture source {self.parameters["source"]!r} ended after '
                    f'{self.capture.counts()["frames"]} frames')
            return
        stamp = seconds_to_stamp(frame.stamp)
        if self.camera_info is not None:
            self.camera_info_publisher.publish(camera_info_message(
                self.camera_info, stamp, self.parameters['frame_id']))
        self.process_frame(frame.image, stamp)

    def process_frame(self, image: np.ndarray, stamp: Time) -> None:
        """Detect the markers in a BGR frame captured at ``stamp`` and publish their poses."""
        self.frames += 1
        self._check_calibrated_size(image)
        started = time.perf_counter()
        detections = self._detect(image)
        processing = time.perf_counter() - started
        for prefix, detection in detections.items():
            if not detection.found:
                self._missed(f'{prefix}{detection.reason or "marker not found"}')
                continue
            self._publish_pose(prefix, detection, stamp)
        self.statistics.record(self._now(), stamp_to_seconds(stamp), processing,
                               {prefix.rstrip('/'): detection.found for prefix, detection in
                                detections.items()})
        if self.parameters['publish_debug_image']:
            self._publish_debug(image, detections, stamp)

    def _check_calibrated_size(self, image: np.ndarray) -> None:
        """Count and say when frames are not the size the undistorting camera_info is for."""
        info = self.camera_info
        if info is None or not info.width or not self.parameters['undistort']:
            return
        height, width = image.shape[:2]
        if (width, height) == (info.width, info.height):
            return
        # A warning, not a refusal: the driver's mode may be right and the calibration old.
        self.calibrated_size_mismatches += 1
        self.get_logger().warning(
            f'frames are {width}x{height} px, camera_info is calibrated for {info.width}x'
            f'{info.height}: its K does not fit them and the points are undistorted wrongly; '
            'calibrate this mode or ask the camera for the calibrated size',
            throttle_duration_sec=10.0)

    def _detect(self, image: np.ndarray) -> dict[str, Detection]:
        """Each robot's detection, by topic prefix (``''`` for the single robot)."""
        if not self.robots:
            return {'': self.pipeline.process(image)}
        return {f'{name}/': detection for name, detection in self.pipeline.process(image).items()}

    def _publish_pose(self, prefix: str, detection: Detection, stamp: Time) -> None:
        deviation = detection.position_std_px or 0.5
        heading_variance = (detection.heading_std_rad or 0.05) ** 2
        frame_id = self.parameters['frame_id']
        self.marker_publishers[prefix].publish(marker_pose_message(
            stamp, frame_id, tuple(detection.position), deviation ** 2, detection.heading,
            heading_variance))
        if self.floor_camera is None:
            return
        try:
            pose = floor_pose(self.floor_camera, np.asarray(detection.position),
                              deviation ** 2 * np.eye(2), detection.heading, heading_variance)
        except HomographyError:
            self._missed(f'{prefix}floor_pose: the marker is above the floor horizon')
            return
        self.floor_publishers[prefix].publish(floor_pose_message(
            stamp, self.parameters['floor_frame_id'], pose))

    def _missed(self, reason: str) -> None:
        self.misses[reason] = self.misses.get(reason, 0) + 1
        self.get_logger().warning(f'no marker: {reason}', throttle_duration_sec=2.0)

    def _frames_status(self) -> list[DiagnosticStatus]:
        summary = self.statistics.summary(self._now())
        level = DiagnosticStatus.OK if summary['frames'] else DiagnosticStatus.WARN
        message = 'receiving frames' if summary['frames'] else 'no frames'
        if self.source_ended and not summary['frames']:
            # The end of a file is expected; a camera that stops giving frames is a fault.
            level = DiagnosticStatus.OK if self.capture.is_file else DiagnosticStatus.ERROR
            message = 'source ended'
        values = [KeyValue(key=key, value=f'{value:g}') for key, value in summary.items()]
        values += [KeyValue(key=f'missed {reason}', value=str(count))
                   for reason, count in sorted(self.misses.items())]
        values += self._camera_values()
        return [self.diagnostic_status('frames', level, message, values)]

    def _camera_values(self) -> list[KeyValue]:
        """Return what the camera delivers and which intrinsics undistort, for ``~/status``."""
        values = [KeyValue(key='intrinsics', value=(
            'camera_info' if self.camera_info is not None else 'parameters'))]
        values += [KeyValue(key=f'camera_info refused: {reason}', value=str(count))
                   for reason, count in sorted(self.camera_info_refusals.items())]
        if self.calibrated_size_mismatches:
            values.append(KeyValue(key='frames not of the calibrated size',
                                   value=str(self.calibrated_size_mismatches)))
        if self.capture is None:
            return values
        delivered = self.capture.delivered
        values += [KeyValue(key='delivered_image_width', value=str(delivered.width)),
                   KeyValue(key='delivered_image_height', value=str(delivered.height)),
                   KeyValue(key='delivered_pixel_format', value=delivered.fourcc.strip()),
                   KeyValue(key='delivered_framerate', value=f'{delivered.framerate:g}'),
                   KeyValue(key='not_delivered', value='; '.join(self.capture.differences())),
                   KeyValue(key='loops', value=str(self.capture.counts()['loops']))]
        return values

    def _publish_debug(self, image: np.ndarray, detections: dict[str, Detection],
                       stamp: Time) -> None:
        canvas = image.copy()
        misses = []
        for prefix, detection in detections.items():
            if not detection.found:
                misses.append(f'{prefix}{detection.reason}')
                continue
            centre = tuple(int(round(c)) for c in detection.position)
            radius = max(int(round(detection.radius_px)), 4)
            cv2.circle(canvas, centre, radius, (0, 255, 0), 1)
            if prefix:
                cv2.putText(canvas, prefix.rstrip('/'), (centre[0] + radius, centre[1]),
                            cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 255, 0), 1)
            if detection.heading is not None:
                tip = (int(round(centre[0] + 2 * radius * math.cos(detection.heading))),
                       int(round(centre[1] + 2 * radius * math.sin(detection.heading))))
                cv2.line(canvas, centre, tip, (0, 255, 0), 1)
        for row, miss in enumerate(misses):
            cv2.putText(canvas, miss[:60], (5, 20 + 16 * row), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                        (0, 0, 255), 1)
        self.debug_publisher.publish(image_message(canvas, stamp, self.parameters['frame_id']))

    def destroy_node(self) -> None:
        """Stop the grab thread and release the capture device with the node."""
        if self.capture is not None:
            self.capture.stop()
        super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking camera_node``."""
    spin_node(CameraNode, args, CAMERA_PARAMETERS)
