"""
trajectory_node: serves a Bernstein-Bezier reference (eqs 41-61) to the controller.

Publishes (latched, TRANSIENT_LOCAL depth 1, as nav2 does for maps and plans):
  ``reference``       trajectory_msgs/MultiDOFJointTrajectory, the reference sampled at knots
                      (px, px/s, px/s^2 in ``translation``/``velocities``/``accelerations``);
                      ``header.stamp`` is when its ``t = 0`` is, zero while stopped.
  ``reference_path``  nav_msgs/Path of the same curve, for viewing (px).
  ``goal_status``     action_msgs/GoalStatus of the newest goal: ACCEPTED, EXECUTING, then
                      SUCCEEDED, ABORTED (the reason in the log and on ``/diagnostics``) or
                      CANCELED (replaced by a newer goal, or ``~/stop``).
Subscribes ``goal_pose`` (geometry_msgs/PoseStamped: drive there and stop facing its yaw; a
zero quaternion means any heading) and ``waypoints`` (nav_msgs/Path: pass its poses in order,
stop at the last), in ``floor_frame_id`` (m, floor yaw) or ``image`` (px, image angles);
``header.stamp`` zero means now. A goal is planned by :mod:`visual_tracking.core.goal_planner`
from the running reference at ``now + replan_lead`` (a C2 hand-over on the same ``t = 0``),
or from the controller's ``odometry`` at rest, and keeps ``min_separation`` from the robots
whose references ``keep_clear_of`` names (the plan that came first has right of way:
:mod:`visual_tracking.core.keep_clear`). ``start_at`` (builtin_interfaces/Time) sets
``t = 0`` of the loaded reference, or the start of the next goal. A goal is reached once
its plan has ended, the controller's ``odometry`` is at rest within ``xy_goal_tolerance``
and ``yaw_goal_tolerance``, and its ``tracking_state`` (std_msgs/String, latched) is not
the final approach (the robot may pause between the approach's moves); a goal that cannot
be planned (where the robot stands) is reached at once if the robot rests within them. A
goal from rest that comes before the controller's first ``odometry`` is held (ACCEPTED) and
planned when that comes; none within ``goal_timeout``: ABORTED.
``/diagnostics`` (diagnostic_msgs/DiagnosticArray) has ``<node>: goal`` every second and on
each goal change: what the reference does and the newest goal's report (ERROR while that goal
is ABORTED), beside ``<node>: health`` (nodes/health.py).
Services: ``~/start`` (re)starts the reference ``start_delay`` s from now; ``~/stop`` stops it
(during a goal: brakes along a feasible curve to rest, and the goal is CANCELED).
Setting ``trajectory_file`` at runtime loads that file; a bad file is refused with the
reason and the current reference is kept. Empty (the default), the node starts idle and
waits for goals.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Optional, Sequence
import uuid

from action_msgs.msg import GoalStatus
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Odometry, Path as PathMessage
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header, String
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.core.bezier import Reference
from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.goal_planner import (braking_target, floor_state, FloorState,
                                               GoalPlanner, GoalRefused, PlannerConfig,
                                               PoseTarget, SplicedReference)
from visual_tracking.core.hermite import knot_times
from visual_tracking.core.keep_clear import plan_clear_of, Track
from visual_tracking.core.limits import CommandLimits
from visual_tracking.core.settings import settings_from
from visual_tracking.file_schema import load_trajectory, ScenarioError
from visual_tracking.nodes.clock_probe import ClockProbe
from visual_tracking.nodes.health import HealthyNode
from visual_tracking.nodes.messages import (path_message, quaternion_yaw,
                                            reference_from_message, reference_message,
                                            seconds_to_stamp, SETTLING_STATE,
                                            stamp_to_seconds, UNKNOWN_VARIANCE)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterRefusal, ParameterSpec, settings_specs)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.paths import config_file

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def resolve_trajectory_file(name: str) -> Path:
    """
    Find the file ``trajectory_file`` names: a bare name in ``config/``, a path as given.

    A bare name (no directory part) is always the shipped one, whatever the working
    directory holds, so the same setting loads the same file wherever the node is started
    (``./NAME`` is the file in the working directory). A path that does not exist is refused:
    falling back to a shipped file of the same name would run another trajectory.
    """
    if not os.path.dirname(name):
        try:
            return config_file(name)
        except FileNotFoundError as error:
            raise ScenarioError(f'trajectory file {name!r} (a bare name, looked up in the '
                                f"package's config/): {error}") from None
    path = Path(name).expanduser()
    if not path.is_file():
        raise ScenarioError(f'trajectory file {name!r}: no such file ({path.absolute()}); a '
                            "bare name is looked up in the package's config/")
    return path


TRAJECTORY_PARAMETERS = [
    ParameterSpec('trajectory_file', '',
                  'YAML with a `trajectory` section (scenario format); a bare name (no '
                  "directory part) is the package's config/NAME, ./NAME the one in the working "
                  'directory; a path that does not exist stops the node; empty: start idle and '
                  'wait for goals'),
    homography_spec('used to see a world-frame trajectory in the image (eq 61)',
                    required='when the trajectory is in the world frame', read_only=True,
                    check=check_homography),
    ParameterSpec('knot_spacing', 0.05, 'spacing (s) of the published reference samples; '
                  'segment breaks are always knots', 1e-3, 10.0, read_only=True),
    ParameterSpec('path_resolution', 0.1, 'spacing (s) of reference_path poses', 1e-3, 10.0,
                  read_only=True),
    ParameterSpec('frame_id', 'camera', 'frame of the image the reference is in',
                  read_only=True),
    ParameterSpec('autostart', True, 'start the reference as soon as it is loaded'),
    ParameterSpec('start_delay', 1.0, 'time (s) from a start request to t = 0 of the '
                  'reference, so subscribers see it before it runs', 0.0, 60.0),
    ParameterSpec('floor_frame_id', 'floor', 'frame of goals in m (floor yaw); goals in '
                  'frame "image" are in px (image angles)', read_only=True),
    ParameterSpec('image_width', 640, 'width of the camera image (px), for view_margin', 8,
                  8192, read_only=True),
    ParameterSpec('image_height', 480, 'height of the camera image (px), for view_margin', 8,
                  8192, read_only=True),
    ParameterSpec('replan_lead', 0.2, 'a goal takes over this long (s) after it arrives: at '
                  'least one control sample plus the planning time', 0.0, 10.0),
    ParameterSpec('xy_goal_tolerance', 0.02, 'a goal is reached when the estimate is this '
                  'close (m) once the plan has ended', 1e-4, 10.0),
    ParameterSpec('yaw_goal_tolerance', 0.15, 'and faces the goal yaw this closely (rad)',
                  1e-4, math.pi),
    ParameterSpec('goal_timeout', 5.0, 'a goal not reached this long (s) after its plan '
                  'ended is ABORTED', 0.0, 600.0),
    ParameterSpec('keep_clear_of', [], "the other robots' reference topics (e.g. "
                  '/r2/reference): a new plan keeps min_separation from where they will be',
                  read_only=True),
    ParameterSpec('min_separation', 0.20, 'robot centres of a new plan and of keep_clear_of '
                  'stay this far apart (m)', 0.0, 10.0),
    ParameterSpec('max_wait', 3.0, 'a plan too close to another is first delayed by up to '
                  'this (s), then slowed, then given a detour waypoint', 0.0, 60.0),
    *settings_specs(CommandLimits),
    *settings_specs(PlannerConfig),
]

#: ``header.frame_id`` of goals given in the image (px, image angles).
IMAGE_FRAME = 'image'
#: How much (s) of a running reference's past is still published.
KEPT_PAST = 1.0
#: How often (s) a goal's progress is checked.
GOAL_CHECK_PERIOD = 0.05


@dataclass
class ActiveGoal:
    """The goal being driven to: its id, stamp, pose, and when its plan runs (clock s)."""

    goal_id: bytes
    stamp: Time
    target: PoseTarget
    switch: float
    end: float
    status: int = GoalStatus.STATUS_ACCEPTED


class NoEstimateYet(GoalRefused):
    """No odometry from the controller yet: a goal from rest has no start to plan from."""


@dataclass(frozen=True)
class HeldGoal:
    """
    A goal that came before the controller's first ``odometry``: planned when that comes.

    A client that sends a goal as soon as the nodes are up (under load, before the
    controller has its first frame) has it driven, not refused; ``deadline`` (clock s) is
    its arrival plus ``goal_timeout``, after which it is ABORTED.
    """

    goal_id: bytes
    stamp: Time
    requested: float
    targets: list[PoseTarget]
    deadline: float


@dataclass(frozen=True)
class Odometry2D:
    """The controller's estimate as ``odometry`` gave it: floor m, rad (None: unknown)."""

    position: tuple[float, float]
    heading: Optional[float]
    moving: bool
    """Whether the robot is still told to move (a goal is reached only at rest)."""


def _yaw_given(pose: Pose) -> bool:
    """Whether a pose's orientation says anything: a zero quaternion means a free heading."""
    q = pose.orientation
    return (q.x, q.y, q.z, q.w) != (0.0, 0.0, 0.0, 0.0)


class TrajectoryNode(HealthyNode):
    """Publishes a latched, restartable reference: from a file, or planned to each goal."""

    def __init__(self, **kwargs) -> None:
        super().__init__('trajectory_node', **kwargs)
        self._candidates: dict[str, Reference] = {}
        #: The file each trajectory_file value was found as, for the log.
        self._loaded: dict[str, Path] = {}
        self.parameters = declare(self, TRAJECTORY_PARAMETERS, self._apply)
        homography = self.parameters['homography']
        self._homography = None if homography is None else np.reshape(homography, (3, 3))
        try:
            self.reference: Optional[Reference] = self._load(self.parameters['trajectory_file'])
        except ScenarioError as error:
            raise ParameterRefusal(self, [f'parameter trajectory_file: {error}']) from None
        # Registered after the first load: a file set at runtime is loaded (and refused with
        # the reason) before it is accepted.
        self.add_on_set_parameters_callback(self._check_file)
        if self.reference is not None:
            self._log_loaded(self.parameters['trajectory_file'])
        self._start: Optional[float] = None
        self._next_start: Optional[float] = None
        self.goal: Optional[ActiveGoal] = None
        self.held: Optional[HeldGoal] = None
        self.odometry: Optional[Odometry2D] = None
        self.reference_publisher = self.create_publisher(MultiDOFJointTrajectory, 'reference',
                                                         LATCHED)
        self.path_publisher = self.create_publisher(PathMessage, 'reference_path', LATCHED)
        self.goal_status_publisher = self.create_publisher(GoalStatus, 'goal_status', LATCHED)
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self._clock_probe = ClockProbe(self)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal_pose, 10)
        self.create_subscription(PathMessage, 'waypoints', self._on_waypoints, 10)
        self.create_subscription(Odometry, 'odometry', self._on_odometry, 10)
        #: The controller's state; None until it says one (a controller without the topic is
        #: judged by its odometry alone).
        self.tracking_state: Optional[str] = None
        self.create_subscription(String, 'tracking_state', self._on_tracking_state, LATCHED)
        self.create_subscription(Time, 'start_at', self._on_start_at, 10)
        self._tracks: dict[str, Track] = {}
        for topic in self.parameters['keep_clear_of']:
            self.create_subscription(MultiDOFJointTrajectory, topic,
                                     lambda message, topic=topic: self._on_other_reference(
                                         topic, message), LATCHED)
        self.create_timer(GOAL_CHECK_PERIOD, self._check_goal)
        #: The ``goal`` part's level, text and values as the newest goal's report left them.
        self._goal_report = (DiagnosticStatus.OK, 'no goal yet', [])
        self.publish_diagnostics_periodically(lambda: [self._goal_status()])
        if self.reference is None:
            self.get_logger().info('no trajectory_file: idle, waiting for goals')
        elif self.parameters['autostart']:
            self.start()
        else:
            self.publish()

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _load(self, name: str) -> Optional[Reference]:
        if not name:
            return None
        path = resolve_trajectory_file(name)
        reference = load_trajectory(path, self._homography)
        self._loaded[name] = path
        return reference

    def _check_file(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'trajectory_file':
                try:
                    self._candidates[parameter.value] = self._load(parameter.value)
                except ScenarioError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changed: dict) -> None:
        if 'trajectory_file' in changed:
            name = changed['trajectory_file']
            loaded = self._candidates.pop(name)
            self._end_goal(GoalStatus.STATUS_CANCELED, f'replaced by trajectory file {name!r}')
            if loaded is None:
                self.stop()  # no file: the current reference (if any) stops, goals may come
                return
            self.reference = loaded
            self._log_loaded(name)
            if self.parameters['autostart']:
                self.start()
            else:
                self.stop()

    def _log_loaded(self, name: str) -> None:
        self.get_logger().info(f'trajectory_file {name}: loaded {self._loaded[name].resolve()} '
                               f'({self.reference.duration:.2f} s)')

    @property
    def start_time(self) -> Optional[float]:
        """Clock time (s) of the served reference's t = 0, None while it is not running."""
        return self._start

    @property
    def next_start(self) -> Optional[float]:
        """Clock time (s) a ``start_at`` set for the next goal, None if none is waiting."""
        return self._next_start

    def start(self) -> None:
        """Run the reference from ``start_delay`` s after now."""
        if self.reference is None:
            return
        self._start = self._now() + self.parameters['start_delay']
        self.publish()
        self.get_logger().info(f'reference starts at t = {self._start:.3f} s')

    def stop(self) -> None:
        """Publish the reference as not running."""
        self._start = None
        self.publish()

    def publish(self) -> None:
        """Publish the reference and its path (latched)."""
        if self.reference is None:
            return
        knots = knot_times(self.reference.duration, self.parameters['knot_spacing'],
                           getattr(self.reference, 'breaks', ()))
        if self._start is not None:
            # A reference replanned all game long keeps its t = 0: only the recent past of
            # it is sent, or the message would grow with every goal.
            past = self._now() - self._start - KEPT_PAST
            knots = np.concatenate([[past], knots[knots > past]]) if (
                past > 0.0 and knots[-2] > past) else knots
        start = None if self._start is None else seconds_to_stamp(self._start)
        frame = self.parameters['frame_id']
        self.reference_publisher.publish(reference_message(self.reference, knots, start, frame))
        path_times = knot_times(self.reference.duration, self.parameters['path_resolution'])
        self.path_publisher.publish(path_message(self.reference, path_times,
                                                 self.get_clock().now().to_msg(), frame))

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response):
        if self.reference is None:
            response.success = False
            response.message = 'no reference: no trajectory_file and no goal yet'
            return response
        self.start()
        response.success = True
        response.message = f'reference starts at t = {self._start:.3f} s'
        return response

    def _on_stop(self, _request: Trigger.Request, response: Trigger.Response):
        response.success = True
        if self.goal is not None and self._brake():
            response.message = 'braking to rest along a feasible curve; goal canceled'
        else:
            self.stop()
            response.message = 'reference stopped'
        self._end_goal(GoalStatus.STATUS_CANCELED, 'stopped (~/stop)')
        return response

    def _on_start_at(self, message: Time) -> None:
        start = stamp_to_seconds(message)
        if self.reference is not None and self.goal is None:
            self._start = start
            self.publish()
            self.get_logger().info(f'start_at: reference starts at t = {start:.3f} s')
        else:
            self._next_start = start
            self.get_logger().info(f'start_at: the next goal starts at t = {start:.3f} s')

    def _on_odometry(self, message: Odometry) -> None:
        pose = message.pose
        known = pose.covariance[35] < UNKNOWN_VARIANCE
        twist = message.twist.twist
        self.odometry = Odometry2D((pose.pose.position.x, pose.pose.position.y),
                                   quaternion_yaw(pose.pose.orientation) if known else None,
                                   twist.linear.x != 0.0 or twist.angular.z != 0.0)
        held, self.held = self.held, None
        if held is not None:
            self._plan_goal(held.goal_id, held.stamp, held.requested, held.targets, held=True)

    def _on_tracking_state(self, message: String) -> None:
        self.tracking_state = message.data

    # Goals ------------------------------------------------------------------------------

    def _on_goal_pose(self, message: PoseStamped) -> None:
        self._request(message.header, [message.pose])

    def _on_waypoints(self, message: PathMessage) -> None:
        self._request(message.header, [stamped.pose for stamped in message.poses])

    def _request(self, header: Header, poses: Sequence[Pose]) -> None:
        """Plan to a new goal; refused with the reason (ABORTED), else it replaces the old."""
        now = self._now()
        stamp = header.stamp if stamp_to_seconds(header.stamp) > 0.0 else seconds_to_stamp(now)
        goal_id = uuid.uuid4().bytes
        requested = stamp_to_seconds(stamp)
        if self._next_start is not None:
            requested, self._next_start = max(requested, self._next_start), None
        try:
            targets = self._targets(header.frame_id, poses)
        except GoalRefused as error:
            self._report(goal_id, stamp, GoalStatus.STATUS_ABORTED, f'goal refused: {error}')
            return
        self._plan_goal(goal_id, stamp, requested, targets)

    def _plan_goal(self, goal_id: bytes, stamp: Time, requested: float,
                   targets: list[PoseTarget], held: bool = False) -> None:
        """
        Plan to ``targets`` from clock ``requested`` on; refused with the reason (ABORTED).

        The plan replaces the goal being driven (CANCELED). ``held``: the goal was accepted
        before (a :class:`HeldGoal`), and is not announced again.
        """
        # Under simulated time the node's clock stands still while it plans: the probe's
        # does not (a goal planned on a stale clock took over 0.35 s in the past).
        now = self._clock_probe.now()
        try:
            lead = self.parameters['replan_lead']
            reference, start, switch, duration = self._plan_from(max(requested, now + lead),
                                                                 targets)
            finished = self._clock_probe.now()
            if finished > switch:
                # Planning (keeping clear, on a loaded machine) outlasted replan_lead: the
                # plan would take over in the past, from a state the robot has left. Plan
                # once more, to take over as long after now as this plan took.
                took = finished - now
                self.get_logger().warning(f'planning took {took:.3f} s, more than replan_lead '
                                          f'({lead} s): planned again to start later')
                reference, start, switch, duration = self._plan_from(
                    max(requested, finished + took + lead), targets)
        except NoEstimateYet as error:
            self._end_goal(GoalStatus.STATUS_CANCELED, 'replaced by a newer goal')
            self.held = HeldGoal(goal_id, stamp, requested, targets,
                                 now + self.parameters['goal_timeout'])
            self._report(goal_id, stamp, GoalStatus.STATUS_ACCEPTED,
                         f'goal accepted, planned once the controller says where the robot is '
                         f'({error})')
            return
        except GoalRefused as error:
            there = self._reached_at_rest(targets)
            if there is None:
                self._report(goal_id, stamp, GoalStatus.STATUS_ABORTED, f'goal refused: {error}')
                return
            # Nothing to plan (the goal where the robot stands, or no way to keep clear of
            # it), and the robot rests there within the tolerances: it is reached.
            self._end_goal(GoalStatus.STATUS_CANCELED, 'replaced by a newer goal')
            self._report(goal_id, stamp, GoalStatus.STATUS_ACCEPTED, 'goal accepted: the '
                         'robot is there')
            self._report(goal_id, stamp, GoalStatus.STATUS_SUCCEEDED,
                         f'goal reached without a plan ({error}): {there}')
            return
        self._end_goal(GoalStatus.STATUS_CANCELED, 'replaced by a newer goal')
        self.reference, self._start = reference, start
        self.goal = ActiveGoal(goal_id, stamp, targets[-1], switch, switch + duration)
        self.publish()
        planned = f'{len(targets)} pose(s), {duration:.2f} s from t = {switch:.3f} s'
        if held:
            self.get_logger().info(f'held goal planned: {planned}')
        else:
            self._report(goal_id, stamp, GoalStatus.STATUS_ACCEPTED, f'goal accepted: {planned}')

    def _camera(self) -> GroundPlaneCamera:
        if self._homography is None:
            raise GoalRefused('goals need the homography parameter (they are planned on the '
                              'floor)')
        return GroundPlaneCamera(self._homography)

    def _targets(self, frame_id: str, poses: Sequence[Pose]) -> list[PoseTarget]:
        """Return the poses on the floor (m, rad); GoalRefused for a frame not known here."""
        floor_frame = self.parameters['floor_frame_id']
        if frame_id not in (floor_frame, IMAGE_FRAME):
            raise GoalRefused(f'frame {frame_id!r} is neither {floor_frame!r} (m) nor '
                              f'{IMAGE_FRAME!r} (px)')
        if not poses:
            raise GoalRefused('the path has no poses')
        camera = self._camera()
        targets = []
        for index, pose in enumerate(poses):
            point = (pose.position.x, pose.position.y)
            yaw = quaternion_yaw(pose.orientation) if _yaw_given(pose) else None
            if not all(math.isfinite(value) for value in (*point, 0.0 if yaw is None else yaw)):
                raise GoalRefused(f'pose {index} has a non-finite number')
            if frame_id == IMAGE_FRAME:
                try:
                    floor_point = camera.back_project(np.array(point))
                    yaw = None if yaw is None else camera.floor_heading(np.array(point), yaw)
                except HomographyError:
                    raise GoalRefused(f'pose {index} at {point} px does not look at the '
                                      'floor') from None
                point = (float(floor_point[0]), float(floor_point[1]))
            targets.append(PoseTarget(point, yaw))
        return targets

    def _planner(self) -> GoalPlanner:
        values = self.parameters
        return GoalPlanner(self._camera(), (values['image_width'], values['image_height']),
                           settings_from(CommandLimits(), values),
                           settings_from(PlannerConfig(), values))

    def _plan_from(self, switch: float, targets: list[PoseTarget]):
        """
        Plan from the state at clock ``switch``: (reference, its t = 0, switch, duration).

        With a reference running then, the plan starts from its state there and takes over
        on the same ``t = 0`` (a C2 hand-over); otherwise from the estimate at rest. The plan
        keeps clear of the references of ``keep_clear_of`` (delayed, slowed, detoured, or
        stopped ahead and delayed).
        """
        camera = self._camera()
        moving = None
        if self.reference is not None and self._start is not None and (
                self._start <= switch < self._start + self.reference.duration):
            heading = 0.0 if self.odometry is None or self.odometry.heading is None else (
                self.odometry.heading)
            state = floor_state(camera, self.reference, switch - self._start, heading)
            moving = None if state.at_rest else state
        if moving is None:
            if self.odometry is None:
                raise NoEstimateYet('no estimate of the robot yet (no odometry from the '
                                    'controller)')
            position, heading = self.odometry.position, self.odometry.heading
            if heading is None:
                # Unknown (a marker without heading): the controller starts along the plan.
                first = np.asarray(targets[0].position) - np.asarray(position)
                heading = math.atan2(first[1], first[0])
            state = FloorState(position, heading=heading)
        cleared = plan_clear_of(self._planner(), state, targets, switch,
                                list(self._tracks.values()), self.parameters['min_separation'],
                                self.parameters['max_wait'], can_wait=moving is None)
        if cleared.how != 'clear':
            self.get_logger().info(f'goal planned: {cleared.how}')
        plan = cleared.plan
        if moving is not None:
            return (cleared.spliced(self.reference, self._start, switch), self._start, switch,
                    cleared.switch + plan.duration - switch)
        return plan.reference, cleared.switch, cleared.switch, plan.duration

    def _on_other_reference(self, topic: str, message: MultiDOFJointTrajectory) -> None:
        try:
            reference = reference_from_message(message)
        except ValueError as error:
            self.get_logger().warning(f'{topic} ignored: {error}')
            return
        start = stamp_to_seconds(message.header.stamp)
        self._tracks[topic] = Track(reference, start if start > 0.0 else None)

    def _brake(self) -> bool:
        """Replace the running plan by a feasible stop ahead; False if none is possible."""
        now = self._now()
        switch = now + self.parameters['replan_lead']
        if self.reference is None or self._start is None or not (
                self._start <= switch < self._start + self.reference.duration):
            return False
        state = floor_state(self._camera(), self.reference, switch - self._start, 0.0)
        if state.at_rest:
            return False
        planner = self._planner()
        try:
            plan = planner.plan(state, [braking_target(state, planner.limits,
                                                       planner.config.limit_fraction)])
        except GoalRefused as error:
            self.get_logger().warning(f'no feasible braking curve ({error}): stopping')
            return False
        self.reference = SplicedReference(self.reference, plan.reference, switch - self._start)
        self.publish()
        return True

    def _check_goal(self) -> None:
        now = self._now()
        if self.held is not None and now >= self.held.deadline:
            self._end_goal(GoalStatus.STATUS_ABORTED, 'no odometry from the controller within '
                           f'goal_timeout ({self.parameters["goal_timeout"]} s): the goal was '
                           'never planned')
        goal = self.goal
        if goal is None:
            return
        if goal.status == GoalStatus.STATUS_ACCEPTED and now >= goal.switch:
            goal.status = GoalStatus.STATUS_EXECUTING
            self._report(goal.goal_id, goal.stamp, goal.status, 'goal executing')
        if goal.status != GoalStatus.STATUS_EXECUTING or now < goal.end:
            return
        error = self._goal_error(goal.target)
        settling = self.tracking_state == SETTLING_STATE
        if error is not None and not self.odometry.moving and not settling and (
                error[0] <= self.parameters['xy_goal_tolerance']
                and error[1] <= self.parameters['yaw_goal_tolerance']):
            self._end_goal(GoalStatus.STATUS_SUCCEEDED,
                           f'goal reached: {error[0] * 1e3:.1f} mm, {error[1]:.3f} rad off')
        elif now >= goal.end + self.parameters['goal_timeout']:
            off = ('no odometry' if error is None else
                   f'{error[0] * 1e3:.1f} mm and {error[1]:.3f} rad off')
            self._end_goal(GoalStatus.STATUS_ABORTED, f'goal not reached within goal_timeout '
                           f'({self.parameters["goal_timeout"]} s) after its plan: {off}')

    def _reached_at_rest(self, targets: list[PoseTarget]) -> Optional[str]:
        """Say how far off a single goal the robot stands, if at rest within the tolerances."""
        running = self.reference is not None and self._start is not None and (
            self._now() <= self._start + self.reference.duration)
        if len(targets) != 1 or running or self.odometry is None or self.odometry.moving or (
                self.tracking_state == SETTLING_STATE):
            return None
        error = self._goal_error(targets[0])
        if error is None or error[0] > self.parameters['xy_goal_tolerance'] or (
                error[1] > self.parameters['yaw_goal_tolerance']):
            return None
        return f'{error[0] * 1e3:.1f} mm, {error[1]:.3f} rad off'

    def _goal_error(self, target: PoseTarget) -> Optional[tuple[float, float]]:
        """Distance (m) and heading error (rad) of the estimate from ``target``, or None."""
        odometry = self.odometry
        if odometry is None:
            return None
        distance = math.dist(odometry.position, target.position)
        if target.heading is None:
            return distance, 0.0
        if odometry.heading is None:
            return None
        return distance, abs(math.remainder(odometry.heading - target.heading, 2.0 * math.pi))

    def _end_goal(self, status: int, reason: str) -> None:
        """End the goal being driven or held (there is at most one) with ``status``."""
        goal = self.goal or self.held
        self.goal = self.held = None
        if goal is not None:
            self._report(goal.goal_id, goal.stamp, status, reason)

    def _report(self, goal_id: bytes, stamp: Time, status: int, text: str) -> None:
        """Publish a goal's status, log why, and say it on ``~/status``."""
        message = GoalStatus(status=status)
        message.goal_info.goal_id.uuid = list(goal_id)
        message.goal_info.stamp = stamp
        self.goal_status_publisher.publish(message)
        failed = status == GoalStatus.STATUS_ABORTED
        if failed:
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)
        # An ABORTED goal stays an error on every status until the next goal, as goal_status
        # (latched) keeps saying it.
        self._goal_report = (DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK, text,
                             [KeyValue(key='goal_id', value=str(uuid.UUID(bytes=goal_id))),
                              KeyValue(key='goal_status', value=str(status))])
        self.publish_diagnostics([self._goal_status()])

    def _goal_status(self) -> DiagnosticStatus:
        """Return the ``goal`` part: what the reference is doing, and the newest goal's report."""
        level, text, values = self._goal_report
        reference, start, now = self.reference, self._start, self._now()
        if reference is None:
            plan = 'idle, waiting for goals'
        elif start is None:
            plan = f'reference of {reference.duration:.2f} s loaded, not started'
        elif now < start:
            plan = f'reference of {reference.duration:.2f} s starts in {start - now:.2f} s'
        elif now <= start + reference.duration:
            plan = f'reference at t = {now - start:.2f} of {reference.duration:.2f} s'
        else:
            plan = f'reference of {reference.duration:.2f} s ended'
        return self.diagnostic_status('goal', level, f'{plan}; {text}', values)


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking trajectory_node``."""
    spin_node(TrajectoryNode, args, TRAJECTORY_PARAMETERS)
