"""
controller_node: image-based visual servoing of the robot (paper, section 3).

Subscribes ``marker_pose`` (geometry_msgs/PoseWithCovarianceStamped, px, stamped with the
capture time) and ``reference`` (trajectory_msgs/MultiDOFJointTrajectory from
trajectory_node, latched). It runs the tracking supervisor (delayed Kalman filter, error MPC,
compensator, the final approach of :mod:`visual_tracking.core.final_approach` at the end
of a reference that comes to rest (parameters ``final_approach.*``), and the safety rules of
:mod:`visual_tracking.core.supervisor`) every
``sample_time`` (``control_trigger: timer``), or as soon as each ``marker_pose`` arrives
(``control_trigger: measurement``: the measurement is still placed at its capture stamp,
and the estimate predicted to the instant the command applies). In measurement mode a timer
remains as watchdog: with no measurement for 1.5 ``sample_time`` it steps on the prediction
(coasting) and the usual safety rules apply. ``sample_time`` should then be the camera's
frame period: its diagnostics report the measured ``frame_interval`` beside it, and the
median ``image_age_at_command``. It publishes ``cmd_vel`` (geometry_msgs/TwistStamped,
stamped with the node's clock at publish time, frame ``base_frame_id``; Twist with
``cmd_vel_stamped`` false), ``tracking_error`` (geometry_msgs/Vector3Stamped: reference
minus estimate in px, ``z`` = its norm) and, on ``/diagnostics`` as ``<node>: tracking``
(diagnostic_msgs/DiagnosticArray at 1 Hz and on every change of state), the state, the
present tracking error (px), the progress along the reference (fraction done, time to go),
the counts of dropped measurements, of faults and of recoveries (``rejoin``, ``re_anchor``);
WARN, with one warning in the log, while ``rejoin.stall_count`` rejoins within
``rejoin.stall_window`` s make no progress (:class:`~visual_tracking.core.rejoin.RejoinStall`:
a robot whose commands reach nothing).
Every step it publishes ``odometry`` (nav_msgs/Odometry, frame ``floor_frame_id``, child
``base_frame_id``): the estimate predicted to now, on the floor (m, with its covariance), and
the command applied as the twist. A new ``reference`` with the same start stamp that, now,
is where the tracked one is and moves as it does is swapped in without a restart (the
estimate is kept); any other restarts tracking. When it plans a transition back to the
reference (:mod:`visual_tracking.core.rejoin`) it publishes the curve on ``rejoin_path``
(nav_msgs/Path, px, latched) for Foxglove or RViz. ``tracking_state`` (std_msgs/String,
latched) gives the supervisor's state by name on every change (``tracking``,
``final_approach``, ``finished``, ...): trajectory_node waits for the final approach to end
before it judges a goal.
A ``marker_pose`` whose yaw variance is at most ``max_heading_variance`` carries a measured
heading, which the controller starts from and uses at low speed, and whose filter weighs it
at every speed by that variance, put in the filter's units by the message's position variance
(times ``measurement_variance`` over it), times ``heading_variance_scale``.
"""

from __future__ import annotations

from dataclasses import replace
import math

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.control_trigger import CONTROL_TRIGGERS, WATCHDOG_SAMPLES
from visual_tracking.core.controller import ControllerConfig, ControlStep
from visual_tracking.core.final_approach import FinalApproachConfig
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.mpc import ErrorMPC
from visual_tracking.core.rejoin import RejoinConfig, RejoinStall
from visual_tracking.core.settings import settings_from
from visual_tracking.core.supervisor import (APPROACH_PREFIX, Output, REJOIN_PREFIX,
                                             SafetyConfig, State, supervisor_settings,
                                             TrackingSupervisor)
from visual_tracking.core.timing import FrameTiming
from visual_tracking.nodes.health import DIAGNOSTICS_PERIOD, HealthyNode
from visual_tracking.nodes.messages import (BASE_FRAME, heading_from_pose, namespaced_frame,
                                            odometry_message, path_message,
                                            position_variance_from_pose,
                                            reference_from_message, seconds_to_stamp,
                                            stamp_to_seconds)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterSpec, settings_specs)
from visual_tracking.nodes.runner import spin_node

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
#: In measurement mode a frame interval this far (relative) from sample_time is warned about.
FRAME_RATE_TOLERANCE = 0.2
#: The controller's part of ``/diagnostics``: ``<node>: tracking``.
TRACKING_PART = 'tracking'


#: The core's settings under their own names (RejoinConfig's with ``rejoin.``,
#: FinalApproachConfig's with ``final_approach.``), and what only
#: this node has: the homography it believes, marker headings, the command message.
CONTROLLER_PARAMETERS = [
    homography_spec('the controller believes', read_only=True, check=check_homography),
    *settings_specs(ControllerConfig),
    *settings_specs(SafetyConfig),
    *settings_specs(CommandLimits),
    *settings_specs(RejoinConfig, REJOIN_PREFIX),
    *settings_specs(FinalApproachConfig, APPROACH_PREFIX),
    ParameterSpec('control_trigger', 'timer', 'timer: step every sample_time; measurement: '
                  'step on each marker_pose as it arrives (sample_time = the frame period), '
                  'with a watchdog timer', read_only=True, choices=CONTROL_TRIGGERS),
    ParameterSpec('max_heading_variance', 0.1, 'a marker_pose heading is used if its yaw '
                  'variance is at most this (rad^2)', 0.0, 1e9),
    ParameterSpec('cmd_vel_stamped', True, 'publish cmd_vel as geometry_msgs/TwistStamped '
                  "(the only type Jazzy's diff_drive_controller takes); false: Twist (nav2's "
                  'default)', read_only=True),
    ParameterSpec('base_frame_id', BASE_FRAME, 'frame_id of TwistStamped commands; unset: '
                  f'<namespace>/{BASE_FRAME} in a namespace (r1/{BASE_FRAME}), {BASE_FRAME} '
                  'at the root; also child_frame_id of odometry', read_only=True),
    ParameterSpec('floor_frame_id', 'floor', 'frame_id of odometry (the floor, in m)',
                  read_only=True),
    ParameterSpec('rejoin.stall_count', 3, 'this many rejoins within rejoin.stall_window s, '
                  'each planned within rejoin.distance px of where the first started, warn '
                  'that the robot is not doing what it is told (commands reaching nothing)',
                  2, 1000),
    ParameterSpec('rejoin.stall_window', 10.0, 'the time (s) within which '
                  'rejoin.stall_count rejoins without progress warn', 0.1, 3600.0),
]


class ControllerNode(HealthyNode):
    """Runs :class:`TrackingSupervisor` on a timer and publishes its commands."""

    def __init__(self, **kwargs) -> None:
        super().__init__('controller_node', **kwargs)
        base_frame = namespaced_frame(self.get_namespace(), BASE_FRAME)
        self.parameters = declare(self, [replace(spec, default=base_frame)
                                         if spec.name == 'base_frame_id' else spec
                                         for spec in CONTROLLER_PARAMETERS], self._apply,
                                  combination=self._controller_from)
        camera = GroundPlaneCamera(np.reshape(self.parameters['homography'], (3, 3)))
        self._on_arrival = self.parameters['control_trigger'] == 'measurement'
        # The sample grid starts on the tick that starts a reference (stepping on each frame,
        # the frames' arrival): a reference starts at any instant, and a grid a fraction of a
        # sample off the ticks has the estimator predict each command to the wrong instant
        # (the estimate then lags a robot at 0.25 m/s by ~1 cm, and a goal ends that far off).
        self.supervisor = TrackingSupervisor(camera, *self._configs(self.parameters),
                                             aligned=True)
        stamped = self.parameters['cmd_vel_stamped']
        self.command_publisher = self.create_publisher(
            TwistStamped if stamped else Twist, 'cmd_vel', 10)
        self.error_publisher = self.create_publisher(Vector3Stamped, 'tracking_error', 10)
        self.rejoin_publisher = self.create_publisher(Path, 'rejoin_path', LATCHED)
        self.odometry_publisher = self.create_publisher(Odometry, 'odometry', 10)
        self.state_publisher = self.create_publisher(String, 'tracking_state', LATCHED)
        self._published_state: State | None = None
        self._publish_state()
        self._frame_id = 'camera'
        self.create_subscription(PoseWithCovarianceStamped, 'marker_pose', self._on_marker, 10)
        self.create_subscription(MultiDOFJointTrajectory, 'reference', self._on_reference,
                                 LATCHED)
        sample_time = self.parameters['sample_time']
        # The watchdog checks twice a sample, so it steps within 1.5-2 sample times.
        self.timer = self.create_timer(sample_time / 2.0 if self._on_arrival else sample_time,
                                       self._on_timer)
        self.timing = FrameTiming()
        self._last_step = -math.inf
        self.last_output: Output | None = None
        self._last_status = -float('inf')
        self.stall = self._stall_watch()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _configs(self, values: dict) -> tuple:
        """Build the supervisor's settings from parameter ``values`` (by name)."""
        return supervisor_settings(values)

    @staticmethod
    def _controller_from(values: dict) -> ErrorMPC:
        """Build the MPC the values give; ValueError for tunings with no gain (Q all zero)."""
        config = settings_from(ControllerConfig(), values)
        return ErrorMPC(config.sample_time, config.horizon, config.state_weight,
                        config.input_weight, config.reference_model)

    def _stall_watch(self) -> RejoinStall:
        values = self.parameters
        return RejoinStall(values['rejoin.stall_count'], values['rejoin.stall_window'],
                           values[f'{REJOIN_PREFIX}distance'])

    def _apply(self, changed: dict) -> None:
        """Take accepted runtime changes; tracking restarts with the new tuning."""
        self.supervisor.reconfigure(*self._configs(self.parameters))
        self.stall = self._stall_watch()
        self.get_logger().info(f'parameters changed: {sorted(changed)}')

    def _on_marker(self, message: PoseWithCovarianceStamped) -> None:
        position = (message.pose.pose.position.x, message.pose.pose.position.y)
        heading, heading_variance = heading_from_pose(message,
                                                      self.parameters['max_heading_variance'])
        stamp = stamp_to_seconds(message.header.stamp)
        if not self.supervisor.add_measurement(stamp, position, self._now(), heading,
                                               heading_variance,
                                               position_variance_from_pose(message)):
            self.get_logger().debug(f'marker pose dropped: {position}')
            return
        self.timing.frame(stamp)
        if self._on_arrival:
            self._step()

    def _on_timer(self) -> None:
        watchdog = WATCHDOG_SAMPLES * self.parameters['sample_time']
        if not self._on_arrival or self._now() - self._last_step >= watchdog:
            self._step()

    def _on_reference(self, message: MultiDOFJointTrajectory) -> None:
        try:
            reference = reference_from_message(message)
        except ValueError as error:
            self.get_logger().error(f'reference refused, keeping the current one: {error}')
            return
        start = stamp_to_seconds(message.header.stamp)
        self._frame_id = message.header.frame_id or self._frame_id
        running = start > 0.0
        # A reference latched before its start (zero stamp) stops only one that was running.
        was_running = self.supervisor.start_time is not None
        continued = self.supervisor.take_reference(reference if running else None,
                                                   start if running else None, self._now())
        if running:
            happened = f'starts at t = {start:.3f} s'
        else:
            happened = 'stopped' if was_running else 'received, not started yet'
        self.get_logger().info(
            f'reference of {reference.duration:.2f} s {happened}' +
            (', continuing the tracked one (estimate kept)' if continued else ''))
        self._publish_state()

    def _publish_state(self) -> None:
        """Publish ``tracking_state`` when the supervisor's state is not the one last sent."""
        if self.supervisor.state != self._published_state:
            self._published_state = self.supervisor.state
            self.state_publisher.publish(String(data=self.supervisor.state.value))

    def _step(self) -> None:
        """Run the supervisor now and publish what it decides."""
        previous = self.supervisor.state
        self._last_step = self._now()
        output = self.supervisor.tick(self._last_step)
        if self.supervisor.state != previous:
            self._log_transition(previous)
        self._publish_state()
        self.last_output = output
        estimate = self.supervisor.estimate(self._last_step)
        if estimate is not None:
            self.odometry_publisher.publish(odometry_message(
                seconds_to_stamp(self._last_step), self.parameters['floor_frame_id'],
                self.parameters['base_frame_id'], estimate))
        if output is not None:
            self._publish_command(output)
            self.timing.command(self._last_step)
            if output.transition is not None:
                self._publish_transition(output.transition)
                self._note_rejoin(output.transition)
        now = self._now()
        changed = self.supervisor.state != previous
        if changed or not 0.0 <= now - self._last_status < DIAGNOSTICS_PERIOD:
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
        stamp = seconds_to_stamp(self.supervisor.grid_origin + transition.start)
        self.rejoin_publisher.publish(path_message(transition, times, stamp, self._frame_id))
        duration = transition.join - transition.start
        self.get_logger().info(f'rejoining the reference: a {duration:.2f} s transition')

    def _note_rejoin(self, transition) -> None:
        """Count a rejoin towards a stall; say so (rate-limited) while rejoins get nowhere."""
        start, _, _ = transition.evaluate(np.array(transition.start))
        self.stall.rejoined(self._last_step, start)
        if self.stall.stalled(self._last_step):
            self.get_logger().warning(
                f'{self._stall_text()}: is cmd_vel reaching the robot?',
                throttle_duration_sec=self.parameters['rejoin.stall_window'])

    def _stall_text(self) -> str:
        seconds, spread = self.stall.span()
        return (f'{self.stall.count} rejoins in {seconds:.1f} s without progress (all planned '
                f'within {spread:.0f} px of one place)')

    def on_shutdown(self) -> None:
        """Command zero once, on Ctrl-C, if the robot was last told to move."""
        if self.last_output is not None and (self.last_output.linear_velocity
                                             or self.last_output.angular_velocity):
            self._publish_command(Output(0.0, 0.0, State.SHUTDOWN))

    def on_callback_fault(self) -> None:
        """Stop the robot: after a failed callback, the last command is no longer vouched for."""
        self.last_output = Output(0.0, 0.0, self.supervisor.state)
        self._publish_command(self.last_output)

    def _publish_command(self, output: Output) -> None:
        twist = Twist()
        twist.linear.x = output.linear_velocity if math.isfinite(output.linear_velocity) else 0.0
        twist.angular.z = (output.angular_velocity
                           if math.isfinite(output.angular_velocity) else 0.0)
        if self.parameters['cmd_vel_stamped']:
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
            error.vector.x, error.vector.y = tracking_error(output.step)
            error.vector.z = math.hypot(error.vector.x, error.vector.y)
            self.error_publisher.publish(error)

    def _publish_status(self, output: Output | None) -> None:
        state = self.supervisor.state
        level = DiagnosticStatus.OK if state.nominal else DiagnosticStatus.WARN
        message = state.value
        interval, sample_time = self.timing.frame_interval, self.parameters['sample_time']
        if self._on_arrival and interval is not None and abs(
                interval - sample_time) > FRAME_RATE_TOLERANCE * sample_time:
            # Stepping on each frame, the tuning (per sample) is only right at Ts.
            level = DiagnosticStatus.WARN
            message += (f'; frames every {interval * 1e3:.1f} ms, but sample_time is '
                        f'{sample_time * 1e3:.1f} ms')
        stalled = self.stall.stalled(self._now())
        if stalled:
            level = DiagnosticStatus.WARN
            message += f'; {self._stall_text()}'
        counters = self.supervisor.counters
        values = [KeyValue(key='state', value=state.value),
                  KeyValue(key='rejoin_stalled', value=str(stalled).lower())] + [
            KeyValue(key=f'{kind}_{reason}', value=str(count))
            for kind, counts in (('dropped', counters.dropped), ('fault', counters.faults),
                                 ('event', counters.events))
            for reason, count in sorted(counts.items())]
        if output is not None:
            values += [KeyValue(key='linear_velocity', value=f'{output.linear_velocity}'),
                       KeyValue(key='angular_velocity', value=f'{output.angular_velocity}')]
            if output.step is not None:
                values.append(KeyValue(key='tracking_error_px',
                                       value=f'{math.hypot(*tracking_error(output.step)):.2f}'))
        progress = self.supervisor.progress(self._now())
        if progress is not None:
            values += [KeyValue(key='progress', value=f'{progress[0]:.3f}'),
                       KeyValue(key='time_to_go_s', value=f'{progress[1]:.2f}')]
        # The goal's state belongs here beside the progress once goals reach the controller
        # (issue 19: goal_status is trajectory_node's).
        values.append(KeyValue(key='sample_time', value=f'{sample_time}'))
        for key, value in (('frame_interval', self.timing.frame_interval),
                           ('image_age_at_command', self.timing.image_age)):
            if value is not None:
                values.append(KeyValue(key=key, value=f'{value:.4f}'))
        self.publish_diagnostics([self.diagnostic_status(TRACKING_PART, level, message,
                                                         values)])


def tracking_error(step: ControlStep) -> tuple[float, float]:
    """Return the reference minus the estimate (px) of a control step."""
    return (step.reference_position[0] - step.estimated_position[0],
            step.reference_position[1] - step.estimated_position[1])


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking controller_node``."""
    spin_node(ControllerNode, args, CONTROLLER_PARAMETERS)
