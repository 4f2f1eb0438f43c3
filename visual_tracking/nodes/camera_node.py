"""
camera_node: finds the robot's marker in each image and publishes its pixel pose.

Input: ``image_raw`` (sensor_msgs/Image, sensor-data QoS) when ``source`` is ``topic``;
otherwise frames captured here from an OpenCV source (a device index such as ``0``, a video
file or a URL) and stamped at capture: when the camera is local this avoids publishing raw
images at all. Output: ``marker_pose`` (geometry_msgs/PoseWithCovarianceStamped; position in
px, stamped with the image's capture stamp, frame_id the camera frame; the image heading
when the marker measures it, else a yaw variance of 1e9 rad^2) and, with
``publish_debug_image``, ``debug_image`` with the detection drawn. A frame without the
marker, or one that is not a usable image, publishes nothing and is logged with its reason
(throttled) and counted.
"""

from __future__ import annotations

import math
from typing import Optional

import cv2
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from visual_tracking.nodes.messages import image_message, marker_pose_message
from visual_tracking.nodes.parameters import declare, homography_spec, ParameterSpec
from visual_tracking.nodes.runner import spin_node
from visual_tracking.vision.image_conversion import image_fields_to_bgr, ImageFormatError
from visual_tracking.vision.pipeline import MARKER_TYPES, MarkerPipeline, PipelineConfig
from visual_tracking.vision.result import Detection


def _check_marker_type(value: str) -> Optional[str]:
    return None if value in MARKER_TYPES else (
        f'marker_type must be one of {", ".join(MARKER_TYPES)}, got {value!r}')


_DEFAULTS = PipelineConfig()
CAMERA_PARAMETERS = [
    ParameterSpec('source', 'topic', "'topic' to subscribe image_raw, else an OpenCV capture "
                  'source: device index, video file or URL', read_only=True),
    ParameterSpec('capture_rate', 30.0, 'frames per second read from an OpenCV source', 0.1,
                  1000.0, read_only=True),
    ParameterSpec('frame_id', 'camera', 'frame_id of marker_pose (and of captured frames)',
                  read_only=True),
    ParameterSpec('publish_debug_image', False, 'publish debug_image with the detection'),
    ParameterSpec('marker_type', _DEFAULTS.marker_type, 'colour_patch | two_colour | aruco',
                  read_only=True, check=_check_marker_type),
    ParameterSpec('hsv_min', list(_DEFAULTS.hsv_min), 'lower HSV bound [hue 0-179, sat, val] '
                  'of the (front) patch; hue min > max wraps through red', 0, 255, length=3),
    ParameterSpec('hsv_max', list(_DEFAULTS.hsv_max), 'upper HSV bound of the (front) patch',
                  0, 255, length=3),
    ParameterSpec('rear_hsv_min', list(_DEFAULTS.rear_hsv_min), 'lower HSV bound of the rear '
                  'patch (two_colour)', 0, 255, length=3),
    ParameterSpec('rear_hsv_max', list(_DEFAULTS.rear_hsv_max), 'upper HSV bound of the rear '
                  'patch (two_colour)', 0, 255, length=3),
    ParameterSpec('max_separation_px', _DEFAULTS.max_separation_px, 'largest distance of the '
                  'two patches (px)', 1.0, 1e5),
    ParameterSpec('position_fraction', _DEFAULTS.position_fraction, "two_colour: the robot's "
                  'point is rear + position_fraction * (front - rear) of the patch centroids: '
                  '0.5 the midpoint (patches symmetric about it), 0 the rear, 1 the front '
                  'patch; outside 0..1 beyond a patch', -1.0, 2.0),
    ParameterSpec('min_area_px', _DEFAULTS.min_area_px, 'smallest patch area (px)', 1.0, 1e8),
    ParameterSpec('max_area_px', _DEFAULTS.max_area_px, 'largest patch area (px)', 1.0, 1e8),
    ParameterSpec('min_fill_ratio', _DEFAULTS.min_fill_ratio, 'patch area over its bounding '
                  'box area, at least', 0.0, 1.0),
    ParameterSpec('max_elongation', _DEFAULTS.max_elongation, 'patch elongation, at most', 1.0,
                  1e3),
    ParameterSpec('open_px', _DEFAULTS.open_px, 'morphological opening kernel (px, 0: off)',
                  0, 51),
    ParameterSpec('coarse_factor', _DEFAULTS.coarse_factor, 'shrink factor of the full-frame '
                  'search (below the marker diameter in px)', 1, 16),
    ParameterSpec('aruco_dictionary', _DEFAULTS.aruco_dictionary, 'cv2.aruco dictionary name'),
    ParameterSpec('aruco_id', _DEFAULTS.aruco_id, 'ArUco id to track (-1: any)', -1, 100000),
    ParameterSpec('tracking', _DEFAULTS.tracking, 'search a window around the last detection '
                  'first'),
    ParameterSpec('motion_margin_px', _DEFAULTS.motion_margin_px, 'tracking window margin '
                  'for motion between frames (px)', 0.0, 1e4),
    ParameterSpec('undistort', _DEFAULTS.undistort, 'undistort detected points with '
                  'camera_matrix and distortion'),
    ParameterSpec('camera_matrix', list(_DEFAULTS.camera_matrix), 'intrinsic matrix, '
                  'row-major (px)', length=9),
    ParameterSpec('distortion', list(_DEFAULTS.distortion), 'OpenCV distortion coefficients '
                  'k1 k2 p1 p2 k3'),
    ParameterSpec('marker_height', _DEFAULTS.marker_height, 'marker height above the floor (m);'
                  ' needs homography and camera_centre', 0.0, 10.0),
    homography_spec('(for marker_height: the floor point below the marker)',
                    required='when marker_height > 0'),
    ParameterSpec('camera_centre', list(_DEFAULTS.camera_centre), 'camera centre above the '
                  'floor x, y, z (m) (for marker_height)', length=3),
]
_PIPELINE_KEYS = tuple(PipelineConfig.__dataclass_fields__)


class CameraNode(Node):
    """Detects the marker per frame and publishes ``marker_pose``."""

    def __init__(self, **kwargs) -> None:
        super().__init__('camera_node', **kwargs)
        self.parameters = declare(self, CAMERA_PARAMETERS, self._apply)
        self.add_on_set_parameters_callback(self._check_pipeline)
        self.pipeline = MarkerPipeline(self._pipeline_config(self.parameters))
        self.marker_publisher = self.create_publisher(PoseWithCovarianceStamped, 'marker_pose',
                                                      10)
        self.debug_publisher = self.create_publisher(Image, 'debug_image',
                                                     qos_profile_sensor_data)
        self.frames = 0
        self.misses: dict[str, int] = {}
        self.capture = None
        source = self.parameters['source']
        if source == 'topic':
            self.create_subscription(Image, 'image_raw', self._on_image,
                                     qos_profile_sensor_data)
        else:
            self.capture = cv2.VideoCapture(int(source) if source.isdigit() else source)
            if not self.capture.isOpened():
                raise ValueError(f'source: cannot open OpenCV capture {source!r}')
            self.create_timer(1.0 / self.parameters['capture_rate'], self._on_capture)

    @staticmethod
    def _pipeline_config(values: dict) -> PipelineConfig:
        return PipelineConfig(**{key: values[key] for key in _PIPELINE_KEYS})

    def _check_pipeline(self, parameters):
        proposed = dict(self.parameters)
        proposed.update({p.name: p.value for p in parameters if p.name in proposed})
        try:
            MarkerPipeline(self._pipeline_config(proposed))
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changed: dict) -> None:
        self.parameters.update(changed)
        self.pipeline = MarkerPipeline(self._pipeline_config(self.parameters))

    def _on_image(self, message: Image) -> None:
        try:
            image = image_fields_to_bgr(message.height, message.width, message.encoding,
                                        message.step, message.data, message.is_bigendian)
        except ImageFormatError as error:
            self._missed(f'bad image: {error}')
            return
        self._process(image, message.header.stamp)

    def _on_capture(self) -> None:
        stamp = self.get_clock().now().to_msg()
        ok, image = self.capture.read()
        if not ok:
            self._missed('capture returned no frame')
            return
        self._process(image, stamp)

    def _process(self, image: np.ndarray, stamp) -> None:
        self.frames += 1
        detection = self.pipeline.process(image)
        if self.parameters['publish_debug_image']:
            self._publish_debug(image, detection, stamp)
        if not detection.found:
            self._missed(detection.reason or 'marker not found')
            return
        deviation = detection.position_std_px or 0.5
        heading_variance = (detection.heading_std_rad or 0.05) ** 2
        self.marker_publisher.publish(marker_pose_message(
            stamp, self.parameters['frame_id'], tuple(detection.position), deviation ** 2,
            detection.heading, heading_variance))

    def _missed(self, reason: str) -> None:
        self.misses[reason] = self.misses.get(reason, 0) + 1
        self.get_logger().warning(f'no marker: {reason}', throttle_duration_sec=2.0)

    def _publish_debug(self, image: np.ndarray, detection: Detection, stamp) -> None:
        canvas = image.copy()
        if detection.found:
            centre = tuple(int(round(c)) for c in detection.position)
            radius = max(int(round(detection.radius_px)), 4)
            cv2.circle(canvas, centre, radius, (0, 255, 0), 1)
            if detection.heading is not None:
                tip = (int(round(centre[0] + 2 * radius * math.cos(detection.heading))),
                       int(round(centre[1] + 2 * radius * math.sin(detection.heading))))
                cv2.line(canvas, centre, tip, (0, 255, 0), 1)
        else:
            cv2.putText(canvas, detection.reason[:60], (5, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5,
                        (0, 0, 255), 1)
        self.debug_publisher.publish(image_message(canvas, stamp, self.parameters['frame_id']))

    def destroy_node(self) -> None:
        """Release the capture device with the node."""
        if self.capture is not None:
            self.capture.release()
        super().destroy_node()


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking camera_node``."""
    spin_node(CameraNode, args, CAMERA_PARAMETERS)
