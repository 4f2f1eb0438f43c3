"""
camera_node: finds each robot's marker in each image and publishes its pixel pose.

Input, with ``source: topic``: ``image_raw`` (sensor_msgs/Image in any encoding of
``vision/image_conversion.py``) or, with ``image_transport: compressed``, that topic as
remapped plus ``/compressed`` (sensor_msgs/CompressedImage, jpeg or png, as image_transport's
compressed plugin publishes it). Both keep only the newest frame (best effort, keep last 1):
a frame that waits while one is processed is replaced by the next, never queued. Otherwise
``source`` is an OpenCV capture (a device index such as ``0``, a video file or a URL) read by
a grab thread that keeps only the newest frame, stamped with its capture time (the driver's
buffer time on V4L2, else the time the grab returned).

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
from sensor_msgs.msg import CompressedImage, Image

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.floor_pose import floor_pose
from visual_tracking.nodes.health import HealthyNode
from visual_tracking.nodes.image_messages import image_message
from visual_tracking.nodes.messages import (floor_pose_message,
                                            marker_pose_message, seconds_to_stamp,
                                            stamp_to_seconds)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterSpec, robots_spec, settings_from,
                                              settings_specs)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.vision.capture import LatestFrameCapture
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
#: What a pipeline parameter needs beyond its setting: the pipeline takes any distortion
#: length cv2 accepts and checks it itself, so the parameter has no fixed length.
_PIPELINE_RULES = {'distortion': {'length': None}}
#: The pipeline settings a robot may set for itself as ``N.<name>``: its marker, and what
#: depends on the marker's size and mounting. The rest describes the camera or the shared
#: per-frame work (coarse pass, ArUco dictionary) and is one value for all robots.
ROBOT_SETTINGS = ('marker_type', 'hsv_min', 'hsv_max', 'rear_hsv_min', 'rear_hsv_max',
                  'aruco_id', 'max_separation_px', 'position_fraction', 'min_area_px',
                  'max_area_px', 'min_fill_ratio', 'max_elongation', 'motion_margin_px',
                  'marker_height')
#: How often the ``frames`` diagnostics are published (s).
STATUS_PERIOD = 1.0
ROBOTS = robots_spec('seen by this camera (each N publishes N/marker_pose)')
_PIPELINE_SPECS = [replace(spec, **_PIPELINE_RULES.get(spec.name, {}))
                   for spec in settings_specs(PipelineConfig)]
#: The pipeline's settings under their own names, and what only this node has: the frame
#: source and transport, the frame ids, the debug image, the floor homography and the team.
CAMERA_PARAMETERS = [
    ParameterSpec('source', 'topic', "'topic' to subscribe image_raw, else an OpenCV capture "
                  'source: device index, video file or URL', read_only=True),
    ParameterSpec('image_transport', 'raw', 'with source topic: raw subscribes image_raw '
                  '(sensor_msgs/Image), compressed subscribes image_raw/compressed '
                  '(sensor_msgs/CompressedImage, jpeg or png)', read_only=True,
                  check=lambda value: None if value in IMAGE_TRANSPORTS else (
                      f'image_transport must be one of {", ".join(IMAGE_TRANSPORTS)}, '
                      f'got {value!r}')),
    ParameterSpec('capture_rate', 30.0, 'frames per second read from an OpenCV source (a '
                  'video file is paced to it; a camera delivers its own rate)', 0.1, 1000.0,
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


class CameraNode(HealthyNode):
    """Detects every robot's marker per frame and publishes its ``marker_pose``."""

    def __init__(self, **kwargs) -> None:
        super().__init__('camera_node', **kwargs)
        # The robots' names say which N.* parameters there are: declared first, read-only.
        self.robots = list(declare(self, [ROBOTS], complete=False)['robots'])
        shared = [spec for spec in CAMERA_PARAMETERS if spec is not ROBOTS]
        self.parameters = declare(self, shared + robot_parameters(self.robots), self._apply,
                                  combination=self._detector_from)
        self.parameters['robots'] = self.robots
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
        self.statistics = FrameStatistics(STATUS_PERIOD)
        self.frames = 0
        self.misses: dict[str, int] = {}
        self.capture: Optional[LatestFrameCapture] = None
        source = self.parameters['source']
        self.hardware_id = self.resolve_topic_name('image_raw') if source == 'topic' else source
        if source != 'topic':
            self._frame_ready = self.create_guard_condition(self._on_captured)
            self.capture = LatestFrameCapture(
                int(source) if source.isdigit() else source, self._now,
                rate_limit=self.parameters['capture_rate'], on_frame=self._frame_ready.trigger)
            self.capture.start()
        elif self.parameters['image_transport'] == 'compressed':
            # image_transport's convention: the base topic as remapped, plus /compressed, so
            # that -r image_raw:=/camera/image_raw takes /camera/image_raw/compressed.
            self.create_subscription(CompressedImage,
                                     f"{self.resolve_topic_name('image_raw')}/compressed",
                                     self._on_compressed, NEWEST_FRAME)
        else:
            self.create_subscription(Image, 'image_raw', self._on_image, NEWEST_FRAME)
        self.create_timer(STATUS_PERIOD, self._publish_status)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @staticmethod
    def _pipeline_config(values: dict) -> PipelineConfig:
        """Build the shared pipeline settings from parameter ``values`` (by name)."""
        return replace(settings_from(PipelineConfig(), values), homography=values['homography'])

    def _robot_configs(self, values: dict) -> dict[str, PipelineConfig]:
        """Each robot's pipeline settings: its own ``N.*`` values over the shared ones."""
        shared = self._pipeline_config(values)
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
            if self.capture.finished:
                self._missed('capture source ended')
            return
        self.process_frame(frame.image, seconds_to_stamp(frame.stamp))

    def process_frame(self, image: np.ndarray, stamp: Time) -> None:
        """Detect the markers in a BGR frame captured at ``stamp`` and publish their poses."""
        self.frames += 1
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

    def _publish_status(self) -> None:
        summary = self.statistics.summary(self._now())
        values = [KeyValue(key=key, value=f'{value:g}') for key, value in summary.items()]
        values += [KeyValue(key=f'missed {reason}', value=str(count))
                   for reason, count in sorted(self.misses.items())]
        self.publish_diagnostics([self.diagnostic_status(
            'frames', DiagnosticStatus.OK if summary['frames'] else DiagnosticStatus.WARN,
            'receiving frames' if summary['frames'] else 'no frames', values)])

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
