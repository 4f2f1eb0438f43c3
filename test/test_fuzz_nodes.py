"""
Property-based fuzzing of the nodes' message and parameter handlers (issue 6).

The conversion of reference messages that the controller relies on is fuzzed here too.

One rclpy context for the module (no discovery beyond the process, a domain of its own);
each node is created once and its handlers are called directly, so no DDS round trip is
needed and the thousands of generated inputs run in seconds. The controller runs on
simulated time set by the test through its ROS clock.
"""

import math
import os
import tempfile

from builtin_interfaces.msg import Duration, Time
import cv2
from geometry_msgs.msg import PoseWithCovarianceStamped, Transform, Twist, TwistStamped
from hypothesis import event, example, given, HealthCheck, settings
from hypothesis import strategies as st
import numpy as np
import pytest
import rclpy.logging
from rclpy.parameter import Parameter
from rclpy.time import Time as RclpyTime
from ros_harness import rig_arguments
from sensor_msgs.msg import Image
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visual_tracking.core.hermite import knot_times
from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS, CameraNode
from visual_tracking.nodes.controller_node import CONTROLLER_PARAMETERS, ControllerNode
from visual_tracking.nodes.messages import (IMAGE_JOINT, reference_from_message, reference_message,
                                            seconds_to_stamp, stamp_to_seconds)
from visual_tracking.nodes.parameters import ParameterSpec
from visual_tracking.nodes.sim_robot_node import SIM_PARAMETERS, SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode
from visual_tracking.paths import config_file
from visual_tracking.sim.scenario import load_scenario
from visual_tracking.vision.image_conversion import bgr_to_image_fields, BYTES_PER_PIXEL
import yaml

pytestmark = pytest.mark.ros(domain_id=100 + os.getpid() % 100)  # a domain of this run's own

FUZZ = settings(max_examples=1000, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
RIG = rig_arguments()
REFERENCE = load_scenario(config_file('paper_scenario.yaml')).experiment.reference
TOLERANCE = 1e-9

any_float = st.floats(allow_nan=True, allow_infinity=True)
#: Marker coordinates: any float, with the non-finite ones drawn often.
position_float = st.one_of(st.floats(), st.sampled_from([math.nan, math.inf, -math.inf]))


@pytest.fixture(scope='module')
def context(module_ros_session):
    """Return the module's rclpy context, private to this process and test run."""
    return module_ros_session.context


def quiet(node):
    """Silence the node's log (thousands of refused inputs are logged by design)."""
    node.get_logger().set_level(rclpy.logging.LoggingSeverity.FATAL)
    return node


def release(node):
    """Destroy ``node``, its logger back at the default level: loggers outlive their nodes."""
    node.get_logger().set_level(rclpy.logging.LoggingSeverity.UNSET)
    node.destroy_node()


class SimulatedClock:
    """Drives a node's ROS clock (use_sim_time) from the test."""

    def __init__(self, node, start: float = 100.0) -> None:
        self.clock = node.get_clock()
        assert self.clock.ros_time_is_active
        self.now = start
        self.set_time(start)

    def set_time(self, seconds: float) -> None:
        """Set simulated time (s)."""
        self.now = seconds
        self.clock.set_ros_time_override(RclpyTime(nanoseconds=int(round(seconds * 1e9))))


class Recorder:
    """Wraps a publisher's ``publish`` to keep every message published."""

    def __init__(self, publisher) -> None:
        self.messages = []
        self._publish = publisher.publish
        publisher.publish = self.publish

    def publish(self, message) -> None:
        """Record, then publish as usual."""
        self.messages.append(message)
        self._publish(message)


@pytest.fixture(scope='module')
def controller(context):
    """Return ``(node, clock, recorder, state)`` for the rig's controller on sim time."""
    node = quiet(ControllerNode(context=context, cli_args=RIG))
    clock = SimulatedClock(node)
    recorder = Recorder(node.command_publisher)
    state = {'command': (0.0, 0.0)}
    yield node, clock, recorder, state
    release(node)


@pytest.fixture(scope='module')
def camera(context):
    """Return the rig's camera node (image_raw subscriber) with a marker_pose recorder."""
    node = quiet(CameraNode(context=context, cli_args=RIG))
    recorder = Recorder(node.marker_publishers[''])
    yield node, recorder
    release(node)


@pytest.fixture(scope='module')
def sim_robot(context):
    """Return the rig's simulated robot, stepped by ``advance`` (no images: fast)."""
    node = quiet(SimRobotNode(context=context, cli_args=RIG, parameter_overrides=[
        Parameter('real_time_factor', value=0.0), Parameter('publish_image', value=False),
        Parameter('publish_marker_pose', value=True)]))
    yield node
    release(node)


@pytest.fixture(scope='module')
def trajectory(context):
    """Return the rig's trajectory node."""
    node = quiet(TrajectoryNode(context=context, cli_args=RIG))
    yield node
    release(node)


_VALID_REFERENCE = []


def valid_reference(start: float) -> MultiDOFJointTrajectory:
    """
    Return the paper reference as trajectory_node publishes it, from ``start`` (s).

    Built once (500 knots take a while); handlers do not keep the message, so it is reused
    with a new stamp.
    """
    if not _VALID_REFERENCE:
        knots = knot_times(REFERENCE.duration, 0.05, getattr(REFERENCE, 'breaks', ()))
        _VALID_REFERENCE.append(reference_message(REFERENCE, knots, None, 'camera'))
    message = _VALID_REFERENCE[0]
    message.header.stamp = seconds_to_stamp(start)
    return message


def _reference_point(start: float, now: float):
    position, _, _ = REFERENCE.evaluate(np.array(min(max(now - start, 0.0), REFERENCE.duration)))
    return position.tolist()


def marker_message(stamp: Time, x: float, y: float) -> PoseWithCovarianceStamped:
    """Return a marker_pose message with arbitrary content."""
    message = PoseWithCovarianceStamped()
    message.header.stamp = stamp
    message.pose.pose.position.x = x
    message.pose.pose.position.y = y
    return message


def tick_and_check(node, clock, recorder, state, now: float):
    """Tick at ``now``; the robot's command (last published) must be finite and limited."""
    clock.set_time(now)
    before = len(recorder.messages)
    node._on_timer()
    new = recorder.messages[before:]
    assert len(new) <= 1
    previous = state['command']
    if new:
        assert isinstance(new[0], TwistStamped)
        twist = new[0].twist
        command = (twist.linear.x, twist.angular.z)
        assert (twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y) == (0, 0, 0, 0)
    else:
        # Nothing published only once the robot was told to stop: it stays at rest.
        assert previous == (0.0, 0.0)
        command = previous
    limits = node.supervisor.limits
    ts = node.supervisor.config.sample_time
    assert all(math.isfinite(value) for value in command), command
    assert abs(command[0]) <= limits.max_linear_velocity * (1 + TOLERANCE)
    assert abs(command[1]) <= limits.max_angular_velocity * (1 + TOLERANCE)
    assert abs(command[0] - previous[0]) <= limits.max_linear_acceleration * ts * (
        1 + TOLERANCE) + 1e-12
    assert abs(command[1] - previous[1]) <= limits.max_angular_acceleration * ts * (
        1 + TOLERANCE) + 1e-12
    state['command'] = command
    return command


# ControllerNode._on_marker / _on_timer --------------------------------------------------------

stamp_fields = st.tuples(st.integers(0, 2 ** 31 - 1), st.integers(0, 2 ** 32 - 1))
marker_ops = st.tuples(
    st.just('marker'),
    st.one_of(st.floats(-0.6, 0.1), stamp_fields),    # relative to now (s), or raw fields
    st.one_of(st.tuples(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0)),
              st.tuples(position_float, position_float)))
tick_ops = st.tuples(st.just('tick'), st.one_of(st.just(0.1), st.just(0.1),
                                                st.floats(0.0, 0.5), st.floats(-0.3, 0.0)))


@FUZZ
@given(restart=st.booleans(), start_offset=st.floats(-26.0, 1.0),
       ops=st.lists(st.one_of(marker_ops, marker_ops, tick_ops), min_size=1, max_size=40))
def test_controller_marker_and_tick_publish_only_safe_commands(controller, restart,
                                                               start_offset, ops):
    """Arbitrary marker poses (stamps, nan/inf) between ticks: every Twist safe."""
    node, clock, recorder, state = controller
    now = clock.now + 0.1
    clock.set_time(now)
    if restart:
        start = max(now + start_offset, 1e-3)
        node._on_reference(valid_reference(start))
    start = node.supervisor.start_time if node.supervisor.start_time is not None else now
    for op in ops:
        if op[0] == 'marker':
            _, stamp, (dx, dy) = op
            if isinstance(stamp, float):
                stamp = seconds_to_stamp(max(now + stamp, 0.0))
            else:
                stamp = Time(sec=stamp[0], nanosec=stamp[1])
            if abs(dx) <= 3.0 and abs(dy) <= 3.0:
                u, v = _reference_point(start, stamp_to_seconds(stamp))
                dx, dy = u + dx, v + dy
            node._on_marker(marker_message(stamp, dx, dy))
        else:
            now = max(now + op[1], 0.0)
            tick_and_check(node, clock, recorder, state, now)
    tick_and_check(node, clock, recorder, state, now + 0.1)


def test_controller_fuzz_exercised_tracking(controller):
    """The fuzz above really drove the robot (the checks were not vacuous)."""
    node, clock, recorder, state = controller
    speeds = [abs(message.twist.linear.x) for message in recorder.messages]
    assert len(speeds) > 1000 and max(speeds) > 0.1
    assert node.supervisor.counters.dropped['non_finite'] > 100


# ControllerNode._on_reference -----------------------------------------------------------------

def _twist(values):
    twist = Twist()
    twist.linear.x, twist.linear.y = values
    return twist


point_floats = st.one_of(st.floats(-1e3, 1e3), any_float)
vectors = st.lists(st.tuples(point_floats, point_floats), max_size=2)


@st.composite
def trajectories(draw):
    """Build trajectories with arbitrary names, counts, times and values."""
    message = MultiDOFJointTrajectory()
    message.header.stamp = draw(st.one_of(
        st.builds(Time, sec=st.integers(-2 ** 31, 2 ** 31 - 1),
                  nanosec=st.integers(0, 2 ** 32 - 1)),
        st.just(Time()), st.just(seconds_to_stamp(100.0))))
    message.joint_names = draw(st.one_of(st.just([IMAGE_JOINT]),
                                         st.lists(st.text(max_size=6), max_size=3)))
    ordered = draw(st.booleans())
    for index in range(draw(st.integers(0, 10))):
        point = MultiDOFJointTrajectoryPoint()
        if ordered:
            point.time_from_start = Duration(sec=index, nanosec=0)
        else:
            point.time_from_start = Duration(sec=draw(st.integers(-2 ** 31, 2 ** 31 - 1)),
                                             nanosec=draw(st.integers(0, 2 ** 32 - 1)))
        transforms = []
        for _ in range(draw(st.integers(0 if not ordered else 1, 2 if not ordered else 1))):
            transform = Transform()
            transform.translation.x = draw(point_floats)
            transform.translation.y = draw(point_floats)
            transforms.append(transform)
        point.transforms = transforms
        count = (1, 1) if ordered else (0, 2)
        point.velocities = [_twist(v) for v in draw(st.lists(
            st.tuples(point_floats, point_floats), min_size=count[0], max_size=count[1]))]
        point.accelerations = [_twist(v) for v in draw(st.lists(
            st.tuples(point_floats, point_floats), min_size=count[0], max_size=count[1]))]
        message.points.append(point)
    return message


@FUZZ
@given(message=trajectories(), ticks=st.integers(0, 5))
def test_controller_on_reference_never_raises(controller, message, ticks):
    """Malformed references are refused (logged), odd ones run safely; nothing raises."""
    node, clock, recorder, state = controller
    node._on_reference(message)
    for _ in range(ticks):
        tick_and_check(node, clock, recorder, state, clock.now + 0.1)
    # The node keeps working: a good reference and a good marker give a finite command.
    now = clock.now + 0.1
    node._on_reference(valid_reference(now))
    node._on_marker(marker_message(seconds_to_stamp(now), *_reference_point(now, now)))
    tick_and_check(node, clock, recorder, state, now + 0.1)


# reference_from_message ---------------------------------------------------------------------

message_points = st.builds(
    lambda sec, nanosec, transforms, velocities, accelerations: MultiDOFJointTrajectoryPoint(
        time_from_start=Duration(sec=sec, nanosec=nanosec),
        transforms=[Transform() for _ in transforms],
        velocities=[_twist(v) for v in velocities],
        accelerations=[_twist(a) for a in accelerations]),
    st.one_of(st.integers(0, 30), st.integers(-2 ** 31, 2 ** 31 - 1)),
    st.one_of(st.integers(0, 999_999_999), st.integers(0, 2 ** 32 - 1)),
    st.lists(st.none(), min_size=0, max_size=2).map(lambda xs: xs or [None]),
    st.lists(st.tuples(point_floats, point_floats), min_size=0, max_size=2),
    st.lists(st.tuples(point_floats, point_floats), min_size=0, max_size=2))


@st.composite
def converted_trajectories(draw):
    """Build trajectories, mostly well formed in structure, with arbitrary values."""
    message = MultiDOFJointTrajectory()
    message.joint_names = draw(st.one_of(st.just([IMAGE_JOINT]), st.just([IMAGE_JOINT]),
                                         st.lists(st.text(max_size=6), max_size=3)))
    message.points = draw(st.lists(message_points, max_size=12))
    for point in message.points:
        for transform in point.transforms:
            transform.translation.x = draw(point_floats)
            transform.translation.y = draw(point_floats)
    if draw(st.booleans()):
        # A structurally valid one with increasing times, to exercise the interpolation.
        for index, point in enumerate(message.points):
            point.time_from_start = Duration(sec=index, nanosec=0)
            point.velocities = point.velocities[:1] or [_twist((0.0, 0.0))]
            point.accelerations = point.accelerations[:1] or [_twist((0.0, 0.0))]
            point.transforms = point.transforms[:1]
    return message


@FUZZ
@given(message=converted_trajectories())
def test_reference_from_message_raises_only_value_error(message):
    """Malformed trajectories raise ValueError; accepted ones evaluate to finite values."""
    try:
        reference = reference_from_message(message)
    except ValueError as error:
        assert str(error)
        event('refused')
        return
    event('accepted')
    times = np.linspace(reference.start - 1.0, reference.duration + 1.0, 7)
    position, velocity, acceleration = reference.evaluate(times)
    assert position.shape == (7, 2)


# CameraNode._on_image ---------------------------------------------------------------------

def _marker_frame(width: int, height: int, u: int, v: int) -> np.ndarray:
    frame = np.full((height, width, 3), 90, np.uint8)
    cv2.circle(frame, (u, v), 6, (40, 40, 210), -1)
    return frame


@st.composite
def images(draw):
    """Image messages: a real frame with the marker, possibly broken field by field."""
    width, height = draw(st.integers(8, 64)), draw(st.integers(8, 48))
    frame = _marker_frame(width, height, draw(st.integers(0, width - 1)),
                          draw(st.integers(0, height - 1)))
    encoding = draw(st.sampled_from(['bgr8', 'rgb8', 'mono8', 'bgra8', 'rgba8']))
    fields = bgr_to_image_fields(frame, encoding)
    padding = draw(st.integers(0, 4))
    if padding:
        rows = np.frombuffer(fields['data'], np.uint8).reshape(height, fields['step'])
        rows = np.hstack([rows, np.zeros((height, padding), np.uint8)])
        fields['step'] += padding
        fields['data'] = rows.tobytes()
    message = Image(height=fields['height'], width=fields['width'], encoding=encoding,
                    step=fields['step'], is_bigendian=draw(st.integers(0, 255)))
    message.data = fields['data']
    if draw(st.booleans()):
        message.height = draw(st.one_of(st.integers(0, 100), st.integers(0, 2 ** 32 - 1)))
    if draw(st.booleans()):
        message.width = draw(st.one_of(st.integers(0, 100), st.integers(0, 2 ** 32 - 1)))
    if draw(st.booleans()):
        message.step = draw(st.one_of(st.integers(0, 400), st.integers(0, 2 ** 32 - 1)))
    if draw(st.booleans()):
        message.encoding = draw(st.one_of(st.sampled_from(sorted(BYTES_PER_PIXEL)),
                                          st.text(max_size=10), st.just('16UC1')))
    if draw(st.booleans()):
        message.data = draw(st.binary(max_size=2000))
    message.header.stamp = Time(sec=draw(st.integers(0, 2 ** 31 - 1)),
                                nanosec=draw(st.integers(0, 999_999_999)))
    return message


@FUZZ
@given(message=images(), debug=st.booleans())
def test_camera_on_image_never_raises(camera, message, debug):
    """Any Image (encoding, size, step, data length): a detection or a counted miss."""
    node, recorder = camera
    if debug != node.parameters['publish_debug_image']:
        assert node.set_parameters([Parameter('publish_debug_image', value=debug)])[0].successful
    frames, misses = node.frames, sum(node.misses.values())
    published = len(recorder.messages)
    node._on_image(message)
    found = len(recorder.messages) - published
    assert found in (0, 1)
    if found:
        pose = recorder.messages[-1].pose.pose.position
        assert math.isfinite(pose.x) and math.isfinite(pose.y)
        assert recorder.messages[-1].header.stamp == message.header.stamp
    else:
        assert sum(node.misses.values()) == misses + 1
    assert node.frames - frames in (0, 1)


def test_camera_fuzz_exercised_detection(camera):
    """The fuzz above found the marker in many frames and refused many bad ones."""
    node, recorder = camera
    assert len(recorder.messages) > 100
    assert sum(count for reason, count in node.misses.items() if reason.startswith('bad')) > 100


# SimRobotNode._on_command ------------------------------------------------------------------

twist_values = st.one_of(st.floats(-3.0, 3.0), any_float)


@FUZZ
@given(values=st.lists(twist_values, min_size=6, max_size=6), stamped=st.booleans(),
       steps=st.lists(st.floats(0.0, 0.2), min_size=1, max_size=3))
def test_sim_robot_pose_stays_finite_under_any_command(sim_robot, values, stamped, steps):
    """NaN/inf/huge Twists never make the simulated pose non-finite."""
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.linear.z = values[:3]
    twist.angular.x, twist.angular.y, twist.angular.z = values[3:]
    message = TwistStamped(twist=twist) if stamped else twist
    sim_robot._on_command(message)
    assert all(math.isfinite(value) for value in sim_robot.command)
    for step in steps:
        sim_robot.advance(step)
        assert np.all(np.isfinite(sim_robot.pose)), sim_robot.pose
    assert math.isfinite(sim_robot.sim_time)


# Parameters --------------------------------------------------------------------------------

generic_values = st.one_of(
    st.none(), st.booleans(), st.integers(-2 ** 63, 2 ** 63 - 1), st.integers(), any_float,
    st.text(max_size=16), st.lists(st.booleans(), max_size=9),
    st.lists(st.integers(-300, 300), max_size=12), st.lists(st.integers(), max_size=4),
    st.lists(any_float, max_size=12), st.lists(st.text(max_size=4), max_size=4),
    st.lists(st.binary(min_size=1, max_size=1), max_size=4))


def typed_values(spec):
    """Values of the parameter's own type, in and around its range and length."""
    default = spec.default
    low = spec.minimum if spec.minimum is not None else -1e6
    high = spec.maximum if spec.maximum is not None else 1e6
    if isinstance(default, bool):
        return st.booleans()
    if isinstance(default, int):
        return st.one_of(st.integers(int(low) - 3, int(high) + 3),
                         st.sampled_from([int(low), int(high), int(low) - 1, int(high) + 1]))
    if isinstance(default, float):
        return st.one_of(st.floats(low - abs(low) - 1.0, high + abs(high) + 1.0),
                         st.sampled_from([low, high, math.nextafter(low, -math.inf),
                                          math.nextafter(high, math.inf), default]), any_float)
    if isinstance(default, str):
        return st.one_of(st.just(default), st.text(max_size=20))
    if default == []:  # a list of names (robots)
        return st.lists(st.text(max_size=8), max_size=4)
    element = default[0] if default else 0.0
    length = spec.length if spec.length is not None else len(default)
    sizes = st.one_of(st.just(length), st.integers(0, length + 2))
    if isinstance(element, int):
        values = st.integers(int(low) - 2, int(high) + 2)
    else:
        values = st.one_of(st.floats(low - 1.0, high + 1.0), st.sampled_from(
            [float(x) for x in default]), any_float)
    return sizes.flatmap(lambda size: st.lists(values, min_size=size, max_size=size))


def parameter_changes(specs):
    """``(spec, value)`` for every declared parameter of a node: any type, or its own."""
    return st.sampled_from(specs).flatmap(
        lambda spec: st.tuples(st.just(spec), st.one_of(generic_values, typed_values(spec))))


#: What a float parameter also takes, as people write YAML: 1 for 1.0 (issue: real rig).
_WIDENED = {(Parameter.Type.INTEGER, Parameter.Type.DOUBLE),
            (Parameter.Type.INTEGER_ARRAY, Parameter.Type.DOUBLE_ARRAY)}


def _same_type(spec, value, widened: bool = True) -> bool:
    try:
        given = Parameter.Type.from_parameter_value(value)
        declared = Parameter.Type.from_parameter_value(spec.default)
    except TypeError:
        return False
    return given == declared or (widened and (given, declared) in _WIDENED)


def out_of_range(spec, value) -> bool:
    """Whether ``value`` breaks the spec's range or length (checked here, independently)."""
    if isinstance(value, (list, tuple)):
        if spec.length is not None and len(value) != spec.length:
            return True
        numbers = value
    else:
        numbers = [value]
    for number in numbers:
        if isinstance(number, bool) or not isinstance(number, (int, float)):
            continue
        if not math.isfinite(number):
            return True
        if spec.minimum is not None and number < spec.minimum:
            return True
        if spec.maximum is not None and number > spec.maximum:
            return True
    return False


def fuzz_parameter(node, specs, spec, value):
    """Set one parameter; check the result, the stored values and the reason."""
    try:
        parameter = Parameter(spec.name, value=value)
    except (TypeError, ValueError):
        return None  # not a parameter value at all: no client can send it
    before = {s.name: node.get_parameter(s.name).value for s in specs}
    results = node.set_parameters([parameter])
    assert len(results) == 1
    result = results[0]
    must_refuse = spec.read_only or not _same_type(spec, value) or out_of_range(spec, value)
    if must_refuse:
        assert not result.successful, (spec.name, value)
    if result.successful:
        assert node.get_parameter(spec.name).value == value
        assert node.parameters[spec.name] == value
    else:
        assert result.reason.strip(), (spec.name, value)
        assert node.get_parameter(spec.name).value == before[spec.name]
    for other in specs:
        current = node.get_parameter(other.name).value
        # Stored as declared: an integer given for a float is kept as that float.
        assert _same_type(other, current, widened=False) and not out_of_range(other, current), (
            other.name)
        assert other.reason_to_refuse(current) is None, other.name
    return result


def restore(node, specs, values):
    """Put the writable parameters back as they were before a fuzz run (all at once)."""
    result = node.set_parameters_atomically([Parameter(spec.name, value=values[spec.name])
                                             for spec in specs if not spec.read_only])
    assert result.successful, result.reason


@pytest.fixture
def saved_parameters():
    """Return a function saving a node's parameters; they are restored after the test."""
    saved = []

    def save(node, specs):
        saved.append((node, specs, {s.name: node.get_parameter(s.name).value for s in specs}))
    yield save
    for node, specs, values in saved:
        restore(node, specs, values)


@pytest.fixture
def controller_params(controller, saved_parameters):
    """Return the controller fixture, its parameters saved and restored around the test."""
    saved_parameters(controller[0], CONTROLLER_PARAMETERS)
    return controller


def test_lowered_turn_limits_hold_while_the_robot_turns(controller_params):
    """The case the fuzz test found: omega stayed at -0.611 rad/s under a 1e-6 limit."""
    node, clock, recorder, state = controller_params
    now = clock.now + 0.1
    node._on_reference(valid_reference(now))
    start = node.supervisor.start_time
    for _ in range(60):
        now += 0.1
        node._on_marker(marker_message(seconds_to_stamp(now - 0.05),
                                       *_reference_point(start, now - 0.05)))
        clock.set_time(now)
        node._on_timer()
    turning = node.last_output.angular_velocity
    assert abs(turning) > 0.05
    assert node.set_parameters_atomically([
        Parameter('max_angular_velocity', value=1e-6),
        Parameter('max_angular_acceleration', value=1e-6)]).successful
    for _ in range(3):
        now += 0.1
        node._on_marker(marker_message(seconds_to_stamp(now - 0.05),
                                       *_reference_point(start, now - 0.05)))
        clock.set_time(now)
        node._on_timer()
        assert abs(node.last_output.angular_velocity) <= 1e-6
    state['command'] = (node.last_output.linear_velocity, node.last_output.angular_velocity)


def _controller_spec(name):
    return next(spec for spec in CONTROLLER_PARAMETERS if spec.name == name)


@FUZZ
@given(change=parameter_changes(CONTROLLER_PARAMETERS))
# Found by this test: both turn limits lowered to 1e-6 while the robot turned at -0.611 rad/s
# (the test above leaves it turning) kept omega at -0.611.
@example(change=(_controller_spec('max_angular_acceleration'), 1e-6))
@example(change=(_controller_spec('max_angular_velocity'), 1e-6))
def test_controller_parameters_fuzz(controller_params, change):
    """Any value for any controller parameter: never raises, bad ones refused, keeps working."""
    node, clock, recorder, state = controller_params
    fuzz_parameter(node, CONTROLLER_PARAMETERS, *change)
    # Time goes on by one sample per example; the reference is re-sent only once finished
    # (re-sending it at once would hit the known _last_sample bug, see test_fuzz_core.py).
    now = clock.now + 0.1
    if node.supervisor.reference is None or node.supervisor.state == 'finished':
        node._on_reference(valid_reference(now))
    start = node.supervisor.start_time
    node._on_marker(marker_message(seconds_to_stamp(now - 0.05),
                                   *_reference_point(start, now - 0.05)))
    clock.set_time(now)
    node._on_timer()
    output = node.last_output
    limits = node.supervisor.limits
    # Big MPC horizons and delay buffers are valid but slow: one tick with them is enough.
    if node.parameters['horizon'] > 30 or node.parameters['max_delay_steps'] > 100:
        assert node.set_parameters_atomically([Parameter('horizon', value=5),
                                               Parameter('max_delay_steps', value=20)]).successful
    if output is not None:
        command = (output.linear_velocity, output.angular_velocity)
        assert math.isfinite(command[0]) and math.isfinite(command[1])
        ts = node.supervisor.config.sample_time
        for value, last, speed, rate in zip(
                command, state['command'],
                (limits.max_linear_velocity, limits.max_angular_velocity),
                (limits.max_linear_acceleration, limits.max_angular_acceleration)):
            assert abs(value) <= speed * (1 + TOLERANCE)
            if abs(value - last) > rate * ts * (1 + TOLERANCE) + 1e-12:
                # Across a lowered limit only the speed limit may break the rate limit, and
                # only to slow the robot down (CommandLimits.apply), never to reverse it.
                assert abs(value) == pytest.approx(speed, rel=TOLERANCE), (value, last)
                assert abs(value) < abs(last) and value * last >= 0.0, (value, last)
        state['command'] = command
    else:
        state['command'] = (0.0, 0.0)


@pytest.fixture
def camera_params(camera, saved_parameters):
    """Return the camera fixture, its parameters saved and restored around the test."""
    saved_parameters(camera[0], CAMERA_PARAMETERS)
    return camera


@FUZZ
@given(change=parameter_changes(CAMERA_PARAMETERS))
def test_camera_parameters_fuzz(camera_params, change):
    """Any value for any camera parameter: never raises, bad ones refused, keeps detecting."""
    node, _ = camera_params
    fuzz_parameter(node, CAMERA_PARAMETERS, *change)
    node._on_image(Image(**bgr_to_image_fields(_marker_frame(64, 48, 30, 20))))


@pytest.mark.parametrize('settings', [
    [('undistort', True), ('distortion', [0.1])],
    [('marker_height', 2.0)],
], ids=['distortion_of_length_1', 'marker_above_camera'])
def test_camera_refuses_point_corrections_it_cannot_apply(camera_params, settings):
    """Unusable correction settings: refused, or the node keeps detecting."""
    node, recorder = camera_params
    for name, value in settings:
        node.set_parameters([Parameter(name, value=value)])
    published = len(recorder.messages)
    node._on_image(Image(**bgr_to_image_fields(_marker_frame(64, 48, 30, 20))))
    assert len(recorder.messages) == published + 1


@pytest.fixture
def sim_params(sim_robot, saved_parameters):
    """Return the sim robot, its parameters saved and restored around the test."""
    saved_parameters(sim_robot, SIM_PARAMETERS)
    return sim_robot


@FUZZ
@given(change=parameter_changes(SIM_PARAMETERS))
def test_sim_robot_parameters_fuzz(sim_params, change):
    """Any value for any sim robot parameter: never raises, bad ones refused, keeps running."""
    fuzz_parameter(sim_params, SIM_PARAMETERS, *change)
    sim_params.advance(0.05)
    assert np.all(np.isfinite(sim_params.pose))


#: The trajectory node's rules (its specs are built inside its __init__):
#: minimum, maximum, read_only, length.
TRAJECTORY_RULES = {
    'trajectory_file': (None, None, False, None),
    'homography': (None, None, True, 9),
    'knot_spacing': (1e-3, 10.0, True, None),
    'path_resolution': (1e-3, 10.0, True, None),
    'frame_id': (None, None, True, None),
    'autostart': (None, None, False, None),
    'start_delay': (0.0, 60.0, False, None),
    'floor_frame_id': (None, None, True, None),
    'image_width': (8, 8192, True, None),
    'image_height': (8, 8192, True, None),
    'replan_lead': (0.0, 10.0, False, None),
    'xy_goal_tolerance': (1e-4, 10.0, False, None),
    'yaw_goal_tolerance': (1e-4, math.pi, False, None),
    'goal_timeout': (0.0, 600.0, False, None),
    'keep_clear_of': (None, None, True, None),
    'min_separation': (0.0, 10.0, False, None),
    'max_wait': (0.0, 60.0, False, None),
    'max_linear_velocity': (1e-6, 100.0, False, None),
    'max_angular_velocity': (1e-6, 1000.0, False, None),
    'max_linear_acceleration': (1e-6, 1000.0, False, None),
    'max_angular_acceleration': (1e-6, 1e5, False, None),
    'limit_fraction': (0.01, 1.0, False, None),
    'view_margin': (0.0, 1000.0, False, None),
    'leg_order': (5, 15, False, None),
    'check_samples': (8, 1000, False, None),
    'longest_plan': (1.0, 1e4, False, None),
}
TRAJECTORY_FILES = st.sampled_from(['paper_scenario.yaml', 'sim_rig.yaml', '', '.', '/',
                                    '/dev/null', '../setup.py', 'no_such_file.yaml',
                                    str(config_file('paper_scenario.yaml'))])


def trajectory_specs(node):
    """Return specs equivalent to the trajectory node's own (defaults as the rig sets them)."""
    assert sorted(node.parameters) == sorted(TRAJECTORY_RULES)
    return [ParameterSpec(name, node.get_parameter(name).value, name, *rules)
            for name, rules in TRAJECTORY_RULES.items()]


@pytest.fixture
def trajectory_params(trajectory, saved_parameters):
    """Return the trajectory node and its specs, parameters restored after the test."""
    specs = trajectory_specs(trajectory)
    saved_parameters(trajectory, specs)
    return trajectory, specs


@FUZZ
@given(data=st.data())
def test_trajectory_parameters_fuzz(trajectory_params, data):
    """Any value for any trajectory parameter (file names too): never raises, keeps serving."""
    node, specs = trajectory_params
    spec = data.draw(st.sampled_from(specs))
    values = st.one_of(generic_values, typed_values(spec))
    if spec.name == 'trajectory_file':
        values = st.one_of(values, TRAJECTORY_FILES)
    result = fuzz_parameter(node, specs, spec, data.draw(values))
    assert node.reference.duration > 0.0
    if result is not None and result.successful and spec.name == 'start_delay':
        node.start()  # still serves: publishes with the new delay


def test_trajectory_file_with_overflowing_duration_is_refused(trajectory):
    """A trajectory file with ``segment_durations: [1e300, ...]`` is refused with a reason."""
    with open(config_file('paper_scenario.yaml'), encoding='utf-8') as stream:
        document = yaml.safe_load(stream)
    document['trajectory']['segment_durations'][0] = 1e300
    with tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=False) as stream:
        yaml.safe_dump(document, stream)
    try:
        result = trajectory.set_parameters([Parameter('trajectory_file', value=stream.name)])[0]
        assert not result.successful and result.reason
    finally:
        os.unlink(stream.name)
