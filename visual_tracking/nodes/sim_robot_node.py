"""
sim_robot_node: simulated robots and an overhead camera, so the loop runs without hardware.

Each robot integrates the unicycle (eq 2) under its last ``cmd_vel`` (zero after
``cmd_timeout``, like diff_drive_controller). The camera sees the robots through the TRUE
homography: every ``1 / camera_rate`` s it renders the floor and the markers (noise, blur)
into one image and publishes ``image_raw`` (sensor_msgs/Image, bgr8) ``camera_latency`` s
later, stamped with the capture time; frames can be dropped at random. With
``publish_marker_pose`` it also publishes ``marker_pose`` directly (the true image point plus
Gaussian noise: vision bypassed). ``ground_truth`` (geometry_msgs/PoseStamped, floor pose in
m) and ``ground_truth_image`` (geometry_msgs/PointStamped, px) give the truth at every
capture. ``/diagnostics`` (diagnostic_msgs/DiagnosticArray) has ``<node>: simulation`` every
second of the node's clock (the robots, the simulated time, the clock it publishes or
follows) beside ``<node>: health`` (nodes/health.py). The
simulation itself is :mod:`visual_tracking.sim.simulated_rig`; this node packs messages.

Robots: ``robots`` (string array, read-only) names them. Empty (the default): one robot, set
by ``initial_pose``, ``marker_radius`` and ``marker_colour_bgr``, on the topics ``cmd_vel``,
``ground_truth``, ``ground_truth_image`` and ``marker_pose``. ``robots: [r1, r2]``: a team
under the one camera (``image_raw``), each robot N on ``N/cmd_vel``, ``N/ground_truth``,
``N/ground_truth_image`` and ``N/marker_pose`` (relative names: the node's namespace comes
first), with read-only parameters of its own, ``N.*`` in the table below. Names are ROS name
tokens (letters, digits, underscores, not starting with a digit), each once; the node refuses
to start otherwise. A robot's tag (``N.aruco_id``) is of ``aruco_dictionary``, camera_node's
parameter of the same name (a ``/**:`` value gives both nodes the one dictionary); its ids
are that dictionary's (the table gives the default's).

A parameter file may write them ``r1.initial_pose: [...]`` or nest them under ``r1:``; a key
of a robot not in ``robots`` is refused as unknown.

Robots pass through each other: there are no collisions, and where markers overlap in the
image the robot later in ``robots`` is drawn on top.

Time: with ``publish_clock`` the node owns simulated time and publishes ``/clock``; other
nodes run with ``use_sim_time:=true``. ``real_time_factor`` > 0 advances it on a wall timer
that fast; 0 leaves it to a caller of :meth:`SimRobotNode.advance` (tests step it exactly).
Without ``publish_clock`` it follows its own node clock.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import (PointStamped, PoseStamped, PoseWithCovarianceStamped, Twist,
                               TwistStamped)
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMessage
from sensor_msgs.msg import Image

from visual_tracking.core.camera import GroundPlaneCamera
from visual_tracking.core.settings import settings_from
from visual_tracking.nodes.health import HealthyNode
from visual_tracking.nodes.image_messages import image_message
from visual_tracking.nodes.messages import (marker_pose_message,
                                            seconds_to_stamp, yaw_quaternion)
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterSpec, robots_spec, settings_specs)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.sim.simulated_rig import (Advance, CameraSettings, DriveLimits,
                                               FrameFaults, RobotSetup, SimulatedRig)
from visual_tracking.vision.aruco import DEFAULT_DICTIONARY, dictionary_problem, dictionary_size
from visual_tracking.vision.render import ArucoMarker, DiscMarker, Marker, SceneRenderer

#: The rendered marker's defaults are the renderer's own.
_MARKER = DiscMarker()
ROBOTS = robots_spec('under the simulated camera, all in its one image_raw')
INITIAL_POSE = ParameterSpec('initial_pose', [0.0, 0.0, 0.0], 'robot start pose x (m), y (m), '
                             'phi (rad)', length=3, read_only=True)
MARKER_RADIUS = ParameterSpec('marker_radius', _MARKER.radius_m, 'radius of the colour disc '
                              'on the robot (m)', 1e-3, 1.0, read_only=True)
MARKER_COLOUR = ParameterSpec('marker_colour_bgr', list(_MARKER.colour_bgr), 'marker colour, '
                              '0..255 B, G, R', 0, 255, length=3, read_only=True)
ARUCO_DICTIONARY = ParameterSpec('aruco_dictionary', DEFAULT_DICTIONARY, 'cv2.aruco '
                                 "dictionary of the robots' tags, as camera_node's",
                                 read_only=True, check=dictionary_problem)
#: Only per robot (``N.aruco_id``): a team may tell its robots apart by tag.
ARUCO_ID = ParameterSpec('aruco_id', -1, 'id in aruco_dictionary of the tag the robot carries '
                         'instead of the disc, 2 * marker_radius wide; -1: the disc', -1,
                         dictionary_size(DEFAULT_DICTIONARY) - 1, read_only=True)
#: The parameters of the node itself; each robot's (``N.*``) are :func:`robot_specs`.
SIM_PARAMETERS = [
    ROBOTS,
    ARUCO_DICTIONARY,
    homography_spec('of the simulated camera (the TRUE one)', read_only=True,
                    check=check_homography),
    INITIAL_POSE,
    ParameterSpec('image_width', 640, 'rendered image width (px)', 8, 8192, read_only=True),
    ParameterSpec('image_height', 480, 'rendered image height (px)', 8, 8192, read_only=True),
    MARKER_RADIUS,
    MARKER_COLOUR,
    ParameterSpec('render_noise', 2.0, 'pixel noise of the rendered image (grey levels)', 0.0,
                  100.0, read_only=True),
    ParameterSpec('render_blur', 0.7, 'optics blur of the rendered image (px, Gaussian sigma)',
                  0.0, 20.0, read_only=True),
    *settings_specs(CameraSettings),
    *settings_specs(FrameFaults),
    ParameterSpec('publish_image', True, 'publish rendered image_raw frames', read_only=True),
    ParameterSpec('publish_marker_pose', False, 'publish marker_pose directly (vision '
                  'bypassed)', read_only=True),
    ParameterSpec('publish_clock', False, 'own simulated time and publish /clock',
                  read_only=True),
    ParameterSpec('real_time_factor', 1.0, 'simulated seconds per wall second with '
                  'publish_clock; 0: advanced only by advance() (tests)', 0.0, 1000.0,
                  read_only=True),
    ParameterSpec('tick', 0.01, 'the simulated clock advances and /clock is published this '
                  'often (s); frames are captured on their own instants and the drive is '
                  'integrated exactly, whatever the tick', 1e-4, 1.0, read_only=True),
    *settings_specs(DriveLimits),
    ParameterSpec('cmd_vel_stamped', True, 'subscribe cmd_vel as geometry_msgs/TwistStamped '
                  "(as Jazzy's diff_drive_controller); false: Twist", read_only=True),
    ParameterSpec('camera_frame_id', 'camera', 'frame_id of image_raw and marker_pose',
                  read_only=True),
    ParameterSpec('floor_frame_id', 'floor', 'frame_id of ground_truth', read_only=True),
    ParameterSpec('seed', 0, 'random seed of noise and drops', 0, 2 ** 31 - 1, read_only=True),
]


def robot_specs(name: str, dictionary: str = DEFAULT_DICTIONARY) -> list[ParameterSpec]:
    """
    Return robot ``name``'s parameters ``name.*``; unset, each takes the plain one's value.

    ``name.aruco_id`` takes an id of ``dictionary`` (the node's ``aruco_dictionary``).
    """
    return [replace(spec, name=f'{name}.{spec.name}', inherits=spec.name)
            for spec in (INITIAL_POSE, MARKER_RADIUS, MARKER_COLOUR)] + [
        replace(ARUCO_ID, name=f'{name}.{ARUCO_ID.name}',
                maximum=dictionary_size(dictionary) - 1)]


#: What --help lists: the node's parameters, then a robot's as ``N.*``.
HELP_PARAMETERS = [*SIM_PARAMETERS, *robot_specs('N')]


def robot_marker(values: dict) -> Marker:
    """Build the marker that ``marker_radius``, ``marker_colour_bgr``, ``aruco_id`` give."""
    radius = values[MARKER_RADIUS.name]
    tag = values.get(ARUCO_ID.name, ARUCO_ID.default)
    if tag >= 0:
        # A quiet zone a fifth of the side, as on the renderer's default tag.
        return ArucoMarker(side_m=2.0 * radius, marker_id=tag, quiet_m=0.4 * radius,
                           dictionary=values[ARUCO_DICTIONARY.name])
    return DiscMarker(radius, tuple(values[MARKER_COLOUR.name]))


class SimRobotNode(HealthyNode):
    """The simulated rig: robot kinematics, rendered camera frames and ground truth."""

    def __init__(self, **kwargs) -> None:
        super().__init__('sim_robot_node', **kwargs)
        # The team and the dictionary first: the robots' parameters depend on them.
        structure = declare(self, [ROBOTS, ARUCO_DICTIONARY], complete=False)
        names, dictionary = list(structure[ROBOTS.name]), structure[ARUCO_DICTIONARY.name]
        # Accepted runtime changes land in self.parameters and act from the next step. The
        # robots' own are declared in the same call: a refusal then knows every name.
        self.parameters = declare(
            self, [spec for spec in SIM_PARAMETERS if spec not in (ROBOTS, ARUCO_DICTIONARY)]
            + [spec for name in names for spec in robot_specs(name, dictionary)],
            apply=self._apply)
        values = self.parameters
        values[ROBOTS.name], values[ARUCO_DICTIONARY.name] = names, dictionary
        self.names = names or ['']
        self.owns_clock = values['publish_clock']
        self.rig = self._build_rig(self._robot_setups(names))
        topics = [f'{name}/' if name else '' for name in self.names]
        self.image_publisher = self.create_publisher(Image, 'image_raw', qos_profile_sensor_data)
        self.marker_publishers = [self.create_publisher(
            PoseWithCovarianceStamped, f'{topic}marker_pose', 10) for topic in topics]
        self.truth_publishers = [self.create_publisher(PoseStamped, f'{topic}ground_truth', 10)
                                 for topic in topics]
        self.truth_image_publishers = [self.create_publisher(
            PointStamped, f'{topic}ground_truth_image', 10) for topic in topics]
        self.clock_publisher = (self.create_publisher(ClockMessage, '/clock', 10)
                                if self.owns_clock else None)
        command_type = TwistStamped if values['cmd_vel_stamped'] else Twist
        for index, topic in enumerate(topics):
            self.create_subscription(command_type, f'{topic}cmd_vel',
                                     lambda message, index=index: self._on_command(message,
                                                                                   index), 10)
        tick = values['tick']
        if not self.owns_clock:
            self.create_timer(tick, self._follow_clock)
        elif values['real_time_factor'] > 0.0:
            wall = Clock(clock_type=ClockType.STEADY_TIME)
            self.create_timer(tick / values['real_time_factor'], lambda: self.advance(tick),
                              clock=wall)
        if self.owns_clock:
            self._publish_clock()
        # On the node's clock: the wall clock when this node owns simulated time.
        self.publish_diagnostics_periodically(lambda: [self._simulation_status()])

    def _simulation_status(self) -> DiagnosticStatus:
        """Return the ``simulation`` part: the robots simulated, and the clock it runs on."""
        names = [name for name in self.names if name]
        robots = (f'{len(names)} robots simulated ({", ".join(names)})' if names
                  else '1 robot simulated')
        if not self.owns_clock:
            clock = 'following the node clock'
        elif self.parameters['real_time_factor'] > 0.0:
            clock = f'publishing /clock at {self.parameters["real_time_factor"]:g}x real time'
        else:
            clock = 'publishing /clock as advance() is called'
        return self.diagnostic_status(
            'simulation', DiagnosticStatus.OK,
            f'{robots}, simulated time {self.rig.time:.2f} s, {clock}',
            [KeyValue(key='robots', value=str(len(self.names))),
             KeyValue(key='sim_time', value=f'{self.rig.time:.3f}'),
             KeyValue(key='publish_clock', value=str(self.owns_clock).lower())])

    def _robot_setups(self, names: list[str]) -> list[RobotSetup]:
        """Describe the robots: one from the plain parameters, or each from its own ``N.*``."""
        values = self.parameters
        if not names:
            return [RobotSetup('', tuple(values['initial_pose']), robot_marker(values))]
        setups = []
        for name in names:
            prefix = f'{name}.'
            # What a robot does not set for itself, it inherits from the plain parameter.
            own = {**values, **{key[len(prefix):]: value for key, value in values.items()
                                if key.startswith(prefix) and value is not None}}
            setups.append(RobotSetup(name, tuple(own['initial_pose']), robot_marker(own)))
        return setups

    def _build_rig(self, setups: list[RobotSetup]) -> SimulatedRig:
        """Build the simulated rig; refuse a robot that starts out of the camera's view."""
        values = self.parameters
        camera = GroundPlaneCamera(np.reshape(values['homography'], (3, 3)))
        renderer = None
        if values['publish_image']:
            renderer = SceneRenderer(
                camera.homography, (values['image_width'], values['image_height']),
                blur_sigma_px=values['render_blur'], noise_sigma=values['render_noise'],
                seed=values['seed'])
        rig = SimulatedRig(
            camera, setups, renderer, values['publish_marker_pose'],
            settings_from(CameraSettings(), values), settings_from(FrameFaults(), values),
            settings_from(DriveLimits(), values), np.random.default_rng(values['seed']),
            0.0 if self.owns_clock else self._clock_seconds())
        for robot in rig.robots:
            if rig.image_point(robot.pose) is None:
                name = robot.setup.name
                raise ValueError(f'{name + "." if name else ""}initial_pose is not in view of '
                                 'the camera')
        return rig

    @property
    def sim_time(self) -> float:
        """Return simulated time (s)."""
        return self.rig.time

    @property
    def pose(self) -> np.ndarray:
        """Return the first robot's pose x (m), y (m), phi (rad); the only one by default."""
        return self.rig.robots[0].pose

    @property
    def command(self) -> tuple[float, float]:
        """Return the first robot's last command: v (m/s), omega (rad/s)."""
        return self.rig.robots[0].command

    def _apply(self, _changed: dict) -> None:
        rig, values = self.rig, self.parameters
        rig.camera_settings = settings_from(rig.camera_settings, values)
        rig.faults = settings_from(rig.faults, values)
        rig.limits = settings_from(rig.limits, values)

    def _clock_seconds(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_command(self, message, robot: int = 0) -> None:
        twist = message.twist if isinstance(message, TwistStamped) else message
        linear, angular = twist.linear.x, twist.angular.z
        if not self.rig.command(robot, linear, angular):
            topic = f'{self.names[robot]}/cmd_vel' if self.names[robot] else 'cmd_vel'
            self.get_logger().error(f'non-finite {topic} ({linear}, {angular}) ignored: '
                                    'robot stopped')

    def _follow_clock(self) -> None:
        now = self._clock_seconds()
        if now > self.rig.time:
            self._simulate(now - self.rig.time)

    def advance(self, duration: float) -> None:
        """Advance simulated time by ``duration`` s and publish ``/clock``."""
        self._simulate(duration)
        self._publish_clock()

    def _publish_clock(self) -> None:
        if self.clock_publisher is not None:
            self.clock_publisher.publish(ClockMessage(clock=seconds_to_stamp(self.rig.time)))

    def _simulate(self, duration: float) -> None:
        """Run the rig; publish the truth of every capture, then the frames that arrived."""
        self._publish(self.rig.advance(duration))

    def _publish(self, advance: Advance) -> None:
        frame_id = self.parameters['camera_frame_id']
        for capture in advance.captures:
            stamp = seconds_to_stamp(capture.stamp)
            for index, (pose, point) in enumerate(zip(capture.poses, capture.image_points)):
                self._publish_truth(index, stamp, pose, point)
        for frame in advance.frames:
            stamp = seconds_to_stamp(frame.stamp)
            if frame.image is not None:
                self.image_publisher.publish(image_message(frame.image, stamp, frame_id))
            for index, measurement in enumerate(frame.measurements):
                if measurement is not None:
                    self.marker_publishers[index].publish(marker_pose_message(
                        stamp, frame_id, measurement.position, measurement.position_variance,
                        measurement.heading, measurement.heading_variance))

    def _publish_truth(self, robot: int, stamp, pose: np.ndarray,
                       point: Optional[tuple[float, float]]) -> None:
        truth = PoseStamped()
        truth.header.stamp = stamp
        truth.header.frame_id = self.parameters['floor_frame_id']
        truth.pose.position.x, truth.pose.position.y = float(pose[0]), float(pose[1])
        truth.pose.orientation = yaw_quaternion(float(pose[2]))
        self.truth_publishers[robot].publish(truth)
        if point is not None:
            message = PointStamped()
            message.header.stamp = stamp
            message.header.frame_id = self.parameters['camera_frame_id']
            message.point.x, message.point.y = point
            self.truth_image_publishers[robot].publish(message)


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking sim_robot_node``."""
    spin_node(SimRobotNode, args, HELP_PARAMETERS)
