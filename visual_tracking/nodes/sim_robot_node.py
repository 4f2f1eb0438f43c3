"""
sim_robot_node: a simulated robot and overhead camera, so the loop runs without hardware.

The robot integrates the unicycle (eq 2) under the last ``cmd_vel`` (zero after
``cmd_timeout``, like diff_drive_controller). The camera sees it through the TRUE homography:
every ``1 / camera_rate`` s it renders the floor and the marker (noise, blur) and publishes
``image_raw`` (sensor_msgs/Image, bgr8) ``camera_latency`` s later, stamped with the capture
time; frames can be dropped at random. With ``publish_marker_pose`` it also publishes
``marker_pose`` directly (the true image point plus Gaussian noise: vision bypassed).
``ground_truth`` (geometry_msgs/PoseStamped, floor pose in m) and ``ground_truth_image``
(geometry_msgs/PointStamped, px) give the truth at every capture.

Time: with ``publish_clock`` the node owns simulated time and publishes ``/clock``; other
nodes run with ``use_sim_time:=true``. ``real_time_factor`` > 0 advances it on a wall timer
that fast; 0 leaves it to a caller of :meth:`SimRobotNode.advance` (tests step it exactly).
Without ``publish_clock`` it follows its own node clock.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import (PointStamped, PoseStamped, PoseWithCovarianceStamped, Twist,
                               TwistStamped)
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import Image

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.nodes.messages import (image_message, marker_pose_message,
                                            seconds_to_stamp, yaw_quaternion)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterSpec)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.vision.render import DiscMarker, SceneRenderer

#: The rendered marker's defaults are the renderer's own.
_MARKER = DiscMarker()
SIM_PARAMETERS = [
    homography_spec('of the simulated camera (the TRUE one)', read_only=True,
                    check=check_homography),
    ParameterSpec('initial_pose', [0.0, 0.0, 0.0], 'robot start pose x (m), y (m), phi (rad)',
                  length=3, read_only=True),
    ParameterSpec('image_width', 640, 'rendered image width (px)', 8, 8192, read_only=True),
    ParameterSpec('image_height', 480, 'rendered image height (px)', 8, 8192, read_only=True),
    ParameterSpec('marker_radius', _MARKER.radius_m, 'radius of the colour disc on the robot '
                  '(m)', 1e-3, 1.0, read_only=True),
    ParameterSpec('marker_colour_bgr', list(_MARKER.colour_bgr), 'marker colour, 0..255 B, G, '
                  'R', 0, 255, length=3, read_only=True),
    ParameterSpec('render_noise', 2.0, 'pixel noise of the rendered image (grey levels)', 0.0,
                  100.0, read_only=True),
    ParameterSpec('render_blur', 0.7, 'optics blur of the rendered image (px, Gaussian sigma)',
                  0.0, 20.0, read_only=True),
    ParameterSpec('camera_rate', 30.0, 'frames per second', 0.1, 1000.0, read_only=True),
    ParameterSpec('camera_latency', 0.2, 'capture-to-publication delay (s)', 0.0, 10.0),
    ParameterSpec('drop_probability', 0.0, 'chance that a frame is lost', 0.0, 1.0),
    ParameterSpec('publish_image', True, 'publish rendered image_raw frames', read_only=True),
    ParameterSpec('publish_marker_pose', False, 'publish marker_pose directly (vision '
                  'bypassed)', read_only=True),
    ParameterSpec('marker_noise_variance', 2.0, 'noise of the direct marker_pose (px^2)', 0.0,
                  1e6),
    ParameterSpec('publish_clock', False, 'own simulated time and publish /clock',
                  read_only=True),
    ParameterSpec('real_time_factor', 1.0, 'simulated seconds per wall second with '
                  'publish_clock; 0: advanced only by advance() (tests)', 0.0, 1000.0,
                  read_only=True),
    ParameterSpec('physics_step', 0.01, 'integration step (s)', 1e-4, 1.0, read_only=True),
    ParameterSpec('cmd_timeout', 0.5, 'robot stops when cmd_vel is older than this (s)',
                  1e-3, 60.0),
    ParameterSpec('max_linear_velocity', 2.0, 'robot speed limit (m/s)', 1e-3, 100.0),
    ParameterSpec('max_angular_velocity', 20.0, 'robot turn-rate limit (rad/s)', 1e-3, 1000.0),
    ParameterSpec('cmd_vel_stamped', False, 'subscribe cmd_vel as TwistStamped',
                  read_only=True),
    ParameterSpec('camera_frame_id', 'camera', 'frame_id of image_raw and marker_pose',
                  read_only=True),
    ParameterSpec('floor_frame_id', 'floor', 'frame_id of ground_truth', read_only=True),
    ParameterSpec('seed', 0, 'random seed of noise and drops', 0, 2 ** 31 - 1, read_only=True),
]


class SimRobotNode(Node):
    """The simulated rig: robot kinematics, rendered camera frames and ground truth."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_robot_node', **kwargs)
        # Accepted runtime changes land in self.parameters and act from the next step.
        self.parameters = declare(self, SIM_PARAMETERS)
        values = self.parameters
        self.camera = GroundPlaneCamera(np.reshape(values['homography'], (3, 3)))
        self.pose = np.array(values['initial_pose'], dtype=float)
        try:
            self.camera.project(self.pose[:2])
        except HomographyError:
            raise ValueError('initial_pose is not in view of the camera') from None
        self.rng = np.random.default_rng(values['seed'])
        self.marker = DiscMarker(values['marker_radius'], tuple(values['marker_colour_bgr']))
        self.renderer = None
        if values['publish_image']:
            self.renderer = SceneRenderer(
                self.camera.homography, (values['image_width'], values['image_height']),
                blur_sigma_px=values['render_blur'], noise_sigma=values['render_noise'],
                seed=values['seed'])
        self.command = (0.0, 0.0)
        self.command_time = -math.inf
        self.owns_clock = values['publish_clock']
        self.sim_time = 0.0
        self.next_capture = 0.0
        self.outbox: list[tuple[float, object, object]] = []
        self.image_publisher = self.create_publisher(Image, 'image_raw', qos_profile_sensor_data)
        self.marker_publisher = self.create_publisher(PoseWithCovarianceStamped, 'marker_pose',
                                                      10)
        self.truth_publisher = self.create_publisher(PoseStamped, 'ground_truth', 10)
        self.truth_image_publisher = self.create_publisher(PointStamped, 'ground_truth_image',
                                                           10)
        self.clock_publisher = (self.create_publisher(ClockMessage, '/clock', 10)
                                if self.owns_clock else None)
        command_type = TwistStamped if values['cmd_vel_stamped'] else Twist
        self.create_subscription(command_type, 'cmd_vel', self._on_command, 10)
        step = values['physics_step']
        if not self.owns_clock:
            self.sim_time = self._clock_seconds()
            self.next_capture = self.sim_time
            self.create_timer(step, self._follow_clock)
        elif values['real_time_factor'] > 0.0:
            wall = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(step / values['real_time_factor'], lambda: self.advance(step),
                              clock=wall)
        if self.owns_clock:
            self._publish_clock()

    def _clock_seconds(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_command(self, message) -> None:
        twist = message.twist if isinstance(message, TwistStamped) else message
        linear, angular = twist.linear.x, twist.angular.z
        if not (math.isfinite(linear) and math.isfinite(angular)):
            self.get_logger().error(f'non-finite cmd_vel ({linear}, {angular}) ignored: '
                                    'robot stopped')
            self.command = (0.0, 0.0)
            return
        self.command = (linear, angular)
        self.command_time = self.sim_time

    def _follow_clock(self) -> None:
        now = self._clock_seconds()
        if now > self.sim_time:
            self._simulate(now - self.sim_time)

    def advance(self, duration: float) -> None:
        """Advance simulated time by ``duration`` s and publish ``/clock``."""
        self._simulate(duration)
        self._publish_clock()

    def _publish_clock(self) -> None:
        if self.clock_publisher is not None:
            self.clock_publisher.publish(ClockMessage(clock=seconds_to_stamp(self.sim_time)))

    def _simulate(self, duration: float) -> None:
        """Integrate the robot, capture frames when due and publish those whose time came."""
        end = self.sim_time + duration
        while self.sim_time < end - 1e-12:
            until = min(end, self.next_capture) if self.next_capture > self.sim_time else end
            self._drive(until - self.sim_time)
            if self.sim_time >= self.next_capture - 1e-12:
                self._capture()
                self.next_capture += 1.0 / self.parameters['camera_rate']
        self._deliver()

    def _drive(self, duration: float) -> None:
        if duration <= 0.0:
            return
        values = self.parameters
        linear, angular = self.command
        if self.sim_time - self.command_time > values['cmd_timeout']:
            linear, angular = 0.0, 0.0
        linear = float(np.clip(linear, -values['max_linear_velocity'],
                               values['max_linear_velocity']))
        angular = float(np.clip(angular, -values['max_angular_velocity'],
                                values['max_angular_velocity']))
        self.pose = integrate_unicycle(self.pose, linear, angular, duration)
        self.sim_time += duration

    def _capture(self) -> None:
        """Take one frame at the current time; queue it for publication after the latency."""
        stamp = seconds_to_stamp(self.sim_time)
        try:
            true_image = self.camera.project_point(self.pose[0], self.pose[1])
        except HomographyError:
            true_image = None
        self._publish_truth(stamp, true_image)
        if self.rng.random() < self.parameters['drop_probability']:
            return
        due = self.sim_time + self.parameters['camera_latency']
        frame = self.parameters['camera_frame_id']
        if self.renderer is not None:
            rendered = self.renderer.render(self.pose, self.marker)
            self.outbox.append((due, self.image_publisher,
                                image_message(rendered.image, stamp, frame)))
        if self.parameters['publish_marker_pose'] and true_image is not None:
            deviation = math.sqrt(self.parameters['marker_noise_variance'])
            measured = np.array(true_image) + deviation * self.rng.standard_normal(2)
            message = marker_pose_message(stamp, frame, tuple(measured),
                                          self.parameters['marker_noise_variance'], None, 0.0)
            self.outbox.append((due, self.marker_publisher, message))

    def _publish_truth(self, stamp, true_image) -> None:
        truth = PoseStamped()
        truth.header.stamp = stamp
        truth.header.frame_id = self.parameters['floor_frame_id']
        truth.pose.position.x, truth.pose.position.y = float(self.pose[0]), float(self.pose[1])
        truth.pose.orientation = yaw_quaternion(float(self.pose[2]))
        self.truth_publisher.publish(truth)
        if true_image is not None:
            point = PointStamped()
            point.header.stamp = stamp
            point.header.frame_id = self.parameters['camera_frame_id']
            point.point.x, point.point.y = true_image
            self.truth_image_publisher.publish(point)

    def _deliver(self) -> None:
        due = [entry for entry in self.outbox if entry[0] <= self.sim_time + 1e-12]
        self.outbox = [entry for entry in self.outbox if entry[0] > self.sim_time + 1e-12]
        for _, publisher, message in due:
            publisher.publish(message)


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking sim_robot_node``."""
    spin_node(SimRobotNode, args, SIM_PARAMETERS)
