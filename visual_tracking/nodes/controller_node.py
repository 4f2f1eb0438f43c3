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
from visual_tracking.core.rejoin import RejoinConfig
from visual_tracking.core.supervisor import (CommandLimits, Output, SafetyConfig, State,
                                             TrackingSupervisor)
from visual_tracking.nodes.messages import (heading_from_pose, path_message,
                                            reference_from_message, seconds_to_stamp,
                                            stamp_to_seconds)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterSpec, settings_from, settings_specs)
from visual_tracking.nodes.runner import spin_node

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
#: RejoinConfig's settings are parameters ``rejoin.distance``, ``rejoin.policy``, ...
REJOIN_PREFIX = 'rejoin.'


#: The core's settings under their own names (RejoinConfig's with ``rejoin.``), and what only
#: this node has: the homography it believes, marker headings, the command message.
CONTROLLER_PARAMETERS = [
    homography_spec('the controller believes', read_only=True, check=check_homography),
    *settings_specs(ControllerConfig),
    *settings_specs(SafetyConfig),
    *settings_specs(CommandLimits),
    *settings_specs(RejoinConfig, REJOIN_PREFIX),
    ParameterSpec('max_heading_variance', 0.1, 'a marker_pose heading is used if its yaw '
                  'variance is at most this (rad^2)', 0.0, 1e9),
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
        self.supervisor = TrackingSupervisor(camera, *self._configs(self.parameters))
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

    def _configs(self, values: dict) -> tuple:
        """Build the supervisor's settings from parameter ``values`` (by name)."""
        return (settings_from(ControllerConfig(), values), settings_from(CommandLimits(), values),
                settings_from(SafetyConfig(), values),
                settings_from(RejoinConfig(), values, REJOIN_PREFIX))

    def _check_combination(self, parameters):
        """Refuse MPC tunings that make no controller (e.g. Q all zero)."""
        proposed = dict(self.parameters)
        proposed.update({p.name: p.value for p in parameters if p.name in proposed})
        config = settings_from(ControllerConfig(), proposed)
        try:
            ErrorMPC(config.sample_time, config.horizon, config.state_weight,
                     config.input_weight, config.reference_model)
        except ValueError as error:
            return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changed: dict) -> None:
        """Take accepted runtime changes; tracking restarts with the new tuning."""
        self.parameters.update(changed)
        self.supervisor.reconfigure(*self._configs(self.parameters))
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
        if state.nominal:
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
            self._publish_command(Output(0.0, 0.0, State.SHUTDOWN))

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
        status.level = DiagnosticStatus.OK if state.nominal else DiagnosticStatus.WARN
        status.message = state.value
        counters = self.supervisor.counters
        status.values = [KeyValue(key='state', value=state.value)] + [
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
