"""
controller_node: image-based visual servoing of the robot (paper, section 3).

Subscribes ``marker_pose`` (geometry_msgs/PoseWithCovarianceStamped, px, stamped with the
capture time) and ``reference`` (trajectory_msgs/MultiDOFJointTrajectory from
trajectory_node, latched). Every ``sample_time`` it runs the tracking supervisor (delayed
Kalman filter, error MPC, compensator, and the safety rules of
:mod:`visual_tracking.core.supervisor`) and publishes ``cmd_vel`` (geometry_msgs/Twist, or
TwistStamped with ``publish_twist_stamped``), ``tracking_error`` (geometry_msgs/
Vector3Stamped: reference minus estimate in px, ``z`` = its norm) and ``~/status``
(diagnostic_msgs/DiagnosticArray at 1 Hz and on every change of state: the state, the
counts of dropped measurements, of faults and of recoveries: ``rejoin``, ``re_anchor``).
When it plans a transition back to the reference (:mod:`visual_tracking.core.rejoin`) it
publishes the curve on ``rejoin_path`` (nav_msgs/Path, px, latched) for Foxglove or RViz.
A ``marker_pose`` whose yaw variance is at most ``max_heading_variance`` carries a measured
heading, which the controller starts from and uses at low speed.
"""

from __future__ import annotations

import dataclasses
import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.mpc import ErrorMPC
from visual_tracking.core.rejoin import REJOIN_POLICIES, RejoinConfig
from visual_tracking.core.supervisor import (CommandLimits, Output, SafetyConfig,
                                             TrackingSupervisor)
from visual_tracking.nodes.messages import (heading_from_pose, path_message,
                                            reference_from_message, seconds_to_stamp,
                                            stamp_to_seconds)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterSpec)
from visual_tracking.nodes.runner import spin_node

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


CONTROLLER_PARAMETERS = [
    ParameterSpec('sample_time', 0.1, 'control sample time Ts (s)', 1e-3, 10.0, read_only=True),
    homography_spec('the controller believes', read_only=True, check=check_homography),
    ParameterSpec('horizon', 5, 'MPC prediction horizon h (samples), eq 20', 1, 200),
    ParameterSpec('Q', [1.0, 0.1], 'MPC state weights: position (1/px^2), velocity '
                  '(s^2/px^2), eq 62', 0.0, 1e9, length=2),
    ParameterSpec('R', 0.001, 'MPC input weight (s^4/px^2), eq 62', 1e-12, 1e9),
    ParameterSpec('A_r', [0.65, 0.65], 'diagonal of the reference error model A_r, eq 31',
                  -1.0, 1.0, length=2),
    ParameterSpec('kalman_N', 3.0, 'measurement noise variance N (px^2), eq 63', 1e-9, 1e9),
    ParameterSpec('kalman_V', [0.05, 0.5], 'process noise per sample V: px^2, px^2/s^2, '
                  'eq 63', 0.0, 1e9, length=2),
    ParameterSpec('kalman_P0', [0.05, 0.5], 'initial covariance P0: px^2, px^2/s^2, eq 63',
                  0.0, 1e9, length=2),
    ParameterSpec('max_delay_steps', 20, 'oldest measurement used (samples)', 0, 1000),
    ParameterSpec('measurement_timeout', 0.5, 'stop if no fresh measurement for this long (s)',
                  1e-3, 60.0),
    ParameterSpec('coast_samples', 5, 'samples coasted on the prediction without any usable '
                  'measurement before stopping', 0, 1000),
    ParameterSpec('gate_mahalanobis', 13.8, 'innovation gate: squared Mahalanobis distance '
                  '(chi-square, 2 dof; 13.8 = 99.9 %)', 0.1, 1e9),
    ParameterSpec('max_image_speed', 2000.0, 'gate: largest image speed a measurement may '
                  'imply (px/s)', 1.0, 1e9),
    ParameterSpec('gate_warmup', 10, 'measurements used after a (re)start before the '
                  'innovation gate applies', 0, 10000),
    ParameterSpec('max_future', 0.05, 'stamps further than this in the future are dropped (s)',
                  0.0, 10.0),
    ParameterSpec('max_consecutive_outliers', 3, 'this many measurements in a row outside '
                  'the gate that lie on one constant-velocity line re-anchor the estimate on '
                  'it (the estimate, not the camera, is off); 0: never', 0, 1000),
    ParameterSpec('reanchor_residual', 8.0, 're-anchor only if that line misses none of them '
                  'by more than this (px)', 0.1, 1e6),
    ParameterSpec('heading_speed', 0.03, 'below this floor speed (m/s) the heading comes '
                  'from the turn rate or a measured marker heading, not eq 12', 1e-3, 10.0),
    ParameterSpec('max_heading_variance', 0.1, 'a marker_pose heading is used if its yaw '
                  'variance is at most this (rad^2)', 0.0, 1e9),
    ParameterSpec('rejoin_distance', 30.0, 'an estimate this far (px) from the reference '
                  'plans a transition back to it (at a start or resume, and while tracking)',
                  1e-3, 1e6),
    ParameterSpec('rejoin_interval', 1.0, 'shortest time between two transition plans (s)',
                  0.0, 1e3),
    ParameterSpec('rejoin_policy', 'transition', 'after a loss of tracking: transition (join '
                  'the running reference later) or pause (its clock stops while not '
                  'tracking, and resumes where it was lost)',
                  check=lambda value: None if value in REJOIN_POLICIES else
                  f'rejoin_policy must be one of {REJOIN_POLICIES}, got {value!r}'),
    ParameterSpec('rejoin_limit_fraction', 0.8, 'fraction of each command limit a transition '
                  'may use (the rest is left to the feedback)', 0.01, 1.0),
    ParameterSpec('rejoin_longest_join', 15.0, 'longest transition searched for (s)', 0.5,
                  1e3),
    ParameterSpec('max_linear_velocity', 0.5, 'limit on |v| (m/s)', 1e-6, 100.0),
    ParameterSpec('max_angular_velocity', 4.0, 'limit on |omega| (rad/s)', 1e-6, 1000.0),
    ParameterSpec('max_linear_acceleration', 3.0, 'limit on |dv/dt| (m/s^2)', 1e-6, 1000.0),
    ParameterSpec('max_angular_acceleration', 40.0, 'limit on |domega/dt| (rad/s^2)', 1e-6,
                  1e5),
    ParameterSpec('publish_twist_stamped', False, 'publish geometry_msgs/TwistStamped (as '
                  "Jazzy's diff_drive_controller wants) instead of Twist", read_only=True),
    ParameterSpec('base_frame_id', 'base_link', 'frame_id of TwistStamped commands',
                  read_only=True),
]


class ControllerNode(Node):
    """Runs :class:`TrackingSupervisor` on a timer and publishes its commands."""

    def __init__(self, **kwargs) -> None:
        super().__init__('controller_node', **kwargs)
        self.parameters = declare(self, CONTROLLER_PARAMETERS, self._apply)
        camera = GroundPlaneCamera(np.reshape(self.parameters['homography'], (3, 3)))
        self.supervisor = TrackingSupervisor(camera, self._controller_config(),
                                             self._limits(), self._safety(), self._rejoin())
        self.add_on_set_parameters_callback(self._check_combination)
        stamped = self.parameters['publish_twist_stamped']
        self.command_publisher = self.create_publisher(
            TwistStamped if stamped else Twist, 'cmd_vel', 10)
        self.error_publisher = self.create_publisher(Vector3Stamped, 'tracking_error', 10)
        self.status_publisher = self.create_publisher(DiagnosticArray, '~/status', 10)
        self.rejoin_publisher = self.create_publisher(Path, 'rejoin_path', LATCHED)
        self._frame_id = 'camera'
        self.create_subscription(PoseWithCovarianceStamped, 'marker_pose', self._on_marker, 10)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference,
                                 LATCHED)
        self.timer = self.create_timer(self.parameters['sample_time'], self._on_tick)
        self.last_output: Output | None = None
        self._last_status = -float('inf')

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _controller_config(self) -> ControllerConfig:
        values = self.parameters
        return ControllerConfig(
            sample_time=values['sample_time'], horizon=values['horizon'],
            state_weight=tuple(values['Q']), input_weight=values['R'],
            reference_model=tuple(values['A_r']), measurement_variance=values['kalman_N'],
            process_covariance=tuple(values['kalman_V']),
            initial_covariance=tuple(values['kalman_P0']),
            max_delay_steps=values['max_delay_steps'], heading_speed=values['heading_speed'])

    def _rejoin(self) -> RejoinConfig:
        values = self.parameters
        return RejoinConfig(distance=values['rejoin_distance'],
                            interval=values['rejoin_interval'], policy=values['rejoin_policy'],
                            limit_fraction=values['rejoin_limit_fraction'],
                            longest_join=values['rejoin_longest_join'])

    def _limits(self) -> CommandLimits:
        return CommandLimits(**{field.name: self.parameters[field.name]
                                for field in dataclasses.fields(CommandLimits)})

    def _safety(self) -> SafetyConfig:
        return SafetyConfig(**{field.name: self.parameters[field.name]
                               for field in dataclasses.fields(SafetyConfig)})

    def _check_combination(self, parameters):
        """Refuse MPC tunings that make no controller (e.g. Q all zero)."""
        proposed = dict(self.parameters)
        proposed.update({p.name: p.value for p in parameters if p.name in proposed})
        try:
            ErrorMPC(proposed['sample_time'], proposed['horizon'], proposed['Q'],
                     proposed['R'], proposed['A_r'])
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changed: dict) -> None:
        """Take accepted runtime changes; tracking restarts with the new tuning."""
        self.parameters.update(changed)
        self.supervisor.reconfigure(self._controller_config(), self._limits(), self._safety(),
                                    self._rejoin())
        self.get_logger().info(f'parameters changed: {sorted(changed)}')

    def _on_marker(self, message: PoseWithCovarianceStamped) -> None:
        position = (message.pose.pose.position.x, message.pose.pose.position.y)
        heading = heading_from_pose(message, self.parameters['max_heading_variance'])
        if not self.supervisor.add_measurement(stamp_to_seconds(message.header.stamp),
                                               position, self._now(), heading):
            self.get_logger().debug(f'marker pose dropped: {position}')

    def _on_reference(self, message: MultiDOFJointTrajectory) -> None:
        try:
            reference = reference_from_message(message)
        except ValueError as error:
            self.get_logger().error(f'reference refused, keeping the current one: {error}')
            return
        start = stamp_to_seconds(message.header.stamp)
        self._frame_id = message.header.frame_id or self._frame_id
        running = start > 0.0
        self.supervisor.set_reference(reference if running else None, start if running else None)
        self.get_logger().info(
            f'reference of {reference.duration:.2f} s ' +
            (f'starts at t = {start:.3f} s' if running else 'stopped'))

    def _on_tick(self) -> None:
        previous = self.supervisor.state
        output = self.supervisor.tick(self._now())
        if self.supervisor.state != previous:
            self._log_transition(previous)
        self.last_output = output
        if output is not None:
            self._publish_command(output)
            if output.transition is not None:
                self._publish_transition(output.transition)
        now = self._now()
        changed = self.supervisor.state != previous
        if changed or not 0.0 <= now - self._last_status < 1.0:
            # Diagnostics at 1 Hz (and on every change of state), as diagnostic_updater does.
            self._last_status = now
            self._publish_status(output)

    def _log_transition(self, previous: str) -> None:
        state = self.supervisor.state
        counters = self.supervisor.counters
        text = (f'{previous} -> {state} at t = {self._now():.2f} s; dropped so far: '
                f'{dict(counters.dropped)}, faults: {dict(counters.faults)}, '
                f'recoveries: {dict(counters.events)}')
        if state in ('tracking', 'finished', 'idle', 'waiting_for_start'):
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)

    def _publish_transition(self, transition) -> None:
        """Publish the planned transition as a path, every 0.1 s, stamped when it starts."""
        times = np.append(np.arange(transition.start, transition.join, 0.1), transition.join)
        stamp = seconds_to_stamp(self.supervisor.start_time + transition.start)
        self.rejoin_publisher.publish(path_message(transition, times, stamp, self._frame_id))
        duration = transition.join - transition.start
        self.get_logger().info(f'rejoining the reference: a {duration:.2f} s transition')

    def on_shutdown(self) -> None:
        """Command zero once, on Ctrl-C, if the robot was last told to move."""
        if self.last_output is not None and (self.last_output.linear_velocity
                                             or self.last_output.angular_velocity):
            self._publish_command(Output(0.0, 0.0, 'shutdown'))

    def _publish_command(self, output: Output) -> None:
        twist = Twist()
        twist.linear.x = output.linear_velocity if math.isfinite(output.linear_velocity) else 0.0
        twist.angular.z = (output.angular_velocity
                           if math.isfinite(output.angular_velocity) else 0.0)
        if self.parameters['publish_twist_stamped']:
            stamped = TwistStamped()
            stamped.header.stamp = self.get_clock().now().to_msg()
            stamped.header.frame_id = self.parameters['base_frame_id']
            stamped.twist = twist
            self.command_publisher.publish(stamped)
        else:
            self.command_publisher.publish(twist)
        if output.step is not None:
            error = Vector3Stamped()
            error.header.stamp = self.get_clock().now().to_msg()
            error.vector.x = output.step.reference_position[0] - output.step.estimated_position[0]
            error.vector.y = output.step.reference_position[1] - output.step.estimated_position[1]
            error.vector.z = math.hypot(error.vector.x, error.vector.y)
            self.error_publisher.publish(error)

    def _publish_status(self, output: Output | None) -> None:
        status = DiagnosticStatus(name=self.get_fully_qualified_name(),
                                  hardware_id='visual_tracking')
        state = self.supervisor.state
        status.level = DiagnosticStatus.OK if state in (
            'tracking', 'idle', 'finished', 'waiting_for_start') else DiagnosticStatus.WARN
        status.message = state
        counters = self.supervisor.counters
        status.values = [KeyValue(key='state', value=state)] + [
            KeyValue(key=f'{kind}_{reason}', value=str(count))
            for kind, counts in (('dropped', counters.dropped), ('fault', counters.faults),
                                 ('event', counters.events))
            for reason, count in sorted(counts.items())]
        if output is not None:
            status.values += [KeyValue(key='linear_velocity', value=f'{output.linear_velocity}'),
                              KeyValue(key='angular_velocity',
                                       value=f'{output.angular_velocity}')]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.status_publisher.publish(array)


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking controller_node``."""
    spin_node(ControllerNode, args, CONTROLLER_PARAMETERS)
