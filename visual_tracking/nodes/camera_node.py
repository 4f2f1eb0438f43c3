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

from dataclasses import replace
import math

from builtin_interfaces.msg import Time
import cv2
from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from visual_tracking.nodes.messages import image_message, marker_pose_message
from visual_tracking.nodes.parameters import (declare, homography_spec, ParameterSpec,
                                              settings_from, settings_specs)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.vision.image_conversion import image_fields_to_bgr, ImageFormatError
from visual_tracking.vision.pipeline import MarkerPipeline, PipelineConfig
from visual_tracking.vision.result import Detection


#: What a pipeline parameter needs beyond its setting: the pipeline takes any distortion
#: length cv2 accepts and checks it itself, so the parameter has no fixed length.
_PIPELINE_RULES = {'distortion': {'length': None}}
#: The pipeline's settings under their own names, and what only this node has: the frame
#: source, the frame id, the debug image and the floor homography (for ``marker_height``).
CAMERA_PARAMETERS = [
    ParameterSpec('source', 'topic', "'topic' to subscribe image_raw, else an OpenCV capture "
                  'source: device index, video file or URL', read_only=True),
    ParameterSpec('capture_rate', 30.0, 'frames per second read from an OpenCV source', 0.1,
                  1000.0, read_only=True),
    ParameterSpec('frame_id', 'camera', 'frame_id of marker_pose (and of captured frames)',
                  read_only=True),
    ParameterSpec('publish_debug_image', False, 'publish debug_image with the detection'),
    *(replace(spec, **_PIPELINE_RULES.get(spec.name, {}))
      for spec in settings_specs(PipelineConfig)),
    homography_spec('(for marker_height: the floor point below the marker)',
                    required='when marker_height > 0'),
]


class CameraNode(Node):
    """Detects the marker per frame and publishes ``marker_pose``."""

    def __init__(self, **kwargs) -> None:
        super().__init__('camera_node', **kwargs)
        self.parameters = declare(self, CAMERA_PARAMETERS, self._apply,
                                  combination=self._pipeline_from)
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
        """Build the pipeline's settings from parameter ``values`` (by name)."""
        return replace(settings_from(PipelineConfig(), values), homography=values['homography'])

    @classmethod
    def _pipeline_from(cls, values: dict) -> MarkerPipeline:
        """Build the pipeline the values give; ValueError if they do not go together."""
        return MarkerPipeline(cls._pipeline_config(values))

    def _apply(self, changed: dict) -> None:
        self.pipeline = MarkerPipeline(self._pipeline_config(self.parameters))

    def _on_image(self, message: Image) -> None:
        try:
            image = image_fields_to_bgr(message.height, message.width, message.encoding,
                                        message.step, message.data, message.is_bigendian)
        except ImageFormatError as error:
            self._missed(f'bad image: {error}')
            return
        self.process_frame(image, message.header.stamp)

    def _on_capture(self) -> None:
        stamp = self.get_clock().now().to_msg()
        ok, image = self.capture.read()
        if not ok:
            self._missed('capture returned no frame')
            return
        self.process_frame(image, stamp)

    def process_frame(self, image: np.ndarray, stamp: Time) -> None:
        """Detect the marker in a BGR frame captured at ``stamp`` and publish its pose."""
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
