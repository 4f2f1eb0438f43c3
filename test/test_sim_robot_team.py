"""
sim_robot_node with ``robots: [r1, r2]``: two robots under one camera, on simulated time.

In one process: the node owns the clock and is stepped by the test. Each robot has its own
``N/cmd_vel``, ``N/ground_truth``, ``N/ground_truth_image`` and ``N/marker_pose``; both are
rendered into the one ``image_raw``.
"""

from geometry_msgs.msg import PointStamped, PoseStamped, PoseWithCovarianceStamped, TwistStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import qos_profile_sensor_data
from ros_harness import rig_arguments
from sensor_msgs.msg import Image

from visual_tracking.core.robot import integrate_unicycle
from visual_tracking.nodes.messages import quaternion_yaw, stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.unknown_parameters import check_node_parameters
from visual_tracking.vision.image_conversion import image_fields_to_bgr
from visual_tracking.vision.render import ArucoMarker, DiscMarker

pytestmark = pytest.mark.ros(domain_id=102)

ROBOTS = ('r1', 'r2')
START = {'r1': [-0.6, 0.3, 0.5], 'r2': [0.4, 0.8, -2.5]}
COLOUR = {'r1': [40, 40, 210], 'r2': [210, 80, 40]}


def team_overrides(*extra):
    """Two robots, stepped by the test, publishing marker_pose (the rig file's values lose)."""
    overrides = [Parameter('robots', value=list(ROBOTS)),
                 Parameter('real_time_factor', value=0.0),
                 Parameter('publish_marker_pose', value=True)]
    for name in ROBOTS:
        overrides += [Parameter(f'{name}.initial_pose', value=START[name]),
                      Parameter(f'{name}.marker_colour_bgr', value=COLOUR[name])]
    return overrides + list(extra)


@pytest.fixture
def team(ros_session):
    session = ros_session
    simulator = session.add(SimRobotNode(context=session.context, cli_args=rig_arguments(),
                                         parameter_overrides=team_overrides()))
    probe = session.add(rclpy.create_node('probe', context=session.context))
    probe.truth = {name: [] for name in ROBOTS}
    probe.truth_image = {name: {} for name in ROBOTS}
    probe.markers = {name: [] for name in ROBOTS}
    probe.images = []
    for name in ROBOTS:
        probe.create_subscription(PoseStamped, f'{name}/ground_truth',
                                  lambda m, name=name: probe.truth[name].append(m), 50)
        probe.create_subscription(
            PointStamped, f'{name}/ground_truth_image', lambda m, name=name: probe.truth_image[
                name].update({stamp_to_seconds(m.header.stamp): (m.point.x, m.point.y)}), 50)
        probe.create_subscription(PoseWithCovarianceStamped, f'{name}/marker_pose',
                                  lambda m, name=name: probe.markers[name].append(m), 50)
    probe.create_subscription(Image, 'image_raw', probe.images.append, qos_profile_sensor_data)
    probe.command = probe.create_publisher(TwistStamped, 'r1/cmd_vel', 10)
    return session, simulator, probe


def floor_pose(message):
    """Return ``(x, y, phi)`` of a ground_truth message (m, m, rad)."""
    pose = message.pose
    return np.array([pose.position.x, pose.position.y, quaternion_yaw(pose.orientation)])


def test_each_robot_has_its_own_topics_and_one_image(team):
    _, simulator, _ = team
    subscribed = {subscription.topic_name for subscription in simulator.subscriptions}
    published = {publisher.topic_name for publisher in simulator.publishers}
    assert subscribed == {'/r1/cmd_vel', '/r2/cmd_vel'}
    for name in ROBOTS:
        assert {f'/{name}/ground_truth', f'/{name}/ground_truth_image',
                f'/{name}/marker_pose'} <= published
    assert '/image_raw' in published and '/ground_truth' not in published


def test_r1_cmd_vel_moves_only_r1(team):
    session, simulator, probe = team
    command = TwistStamped()
    command.header.stamp = probe.get_clock().now().to_msg()
    command.twist.linear.x, command.twist.angular.z = 0.2, 0.5
    probe.command.publish(command)
    assert session.spin_until(lambda: simulator.rig.robots[0].command == (0.2, 0.5))
    commanded = simulator.sim_time
    # Less than cmd_timeout (0.5 s): r1 drives the whole time.
    session.step_simulation(simulator, commanded + 0.4)
    assert session.spin_until(lambda: probe.truth['r1'] and stamp_to_seconds(
        probe.truth['r1'][-1].header.stamp) >= commanded + 0.35)
    for message in probe.truth['r1']:
        driven = max(stamp_to_seconds(message.header.stamp) - commanded, 0.0)
        expected = integrate_unicycle(np.array(START['r1']), 0.2, 0.5, driven)
        np.testing.assert_allclose(floor_pose(message), expected, atol=1e-6)
    assert all(np.allclose(floor_pose(message), START['r2'], atol=1e-9)
               for message in probe.truth['r2'])
    assert len(probe.truth['r2']) == len(probe.truth['r1'])


def test_ground_truth_and_marker_pose_per_robot(team):
    session, simulator, probe = team
    session.step_simulation(simulator, 1.0)
    assert session.spin_until(lambda: all(probe.markers[name] for name in ROBOTS))
    for index, name in enumerate(ROBOTS):
        expected = simulator.rig.camera.project_point(*START[name][:2])
        assert all(point == pytest.approx(expected) for point in probe.truth_image[name].values())
        measured = [(m.pose.pose.position.x, m.pose.pose.position.y) for m in probe.markers[name]]
        # marker_noise_variance 2 px^2 of the rig file: within 6 sigma.
        assert np.abs(np.subtract(measured, expected)).max() < 6.0 * np.sqrt(2.0)
        assert simulator.rig.robots[index].setup.name == name


def test_the_image_shows_both_markers_at_their_true_points(team):
    session, simulator, probe = team
    session.step_simulation(simulator, 0.6)
    assert session.spin_until(lambda: len(probe.images) >= 3)
    message = probe.images[-1]
    image = image_fields_to_bgr(message.height, message.width, message.encoding, message.step,
                                message.data, message.is_bigendian)
    stamp = stamp_to_seconds(message.header.stamp)
    for name in ROBOTS:
        u, v = np.round(probe.truth_image[name][stamp]).astype(int)
        # The disc's centre: its colour, up to the rendered noise (2 grey levels) and blur.
        assert np.abs(image[v, u].astype(int) - COLOUR[name]).max() < 15, name


def test_per_robot_parameters_inherit_the_plain_ones(ros_session):
    simulator = ros_session.add(SimRobotNode(
        context=ros_session.context, cli_args=rig_arguments(), parameter_overrides=[
            Parameter('robots', value=['a', 'b']),
            Parameter('initial_pose', value=[0.0, 0.5, 0.0]),
            Parameter('b.aruco_id', value=3), Parameter('b.marker_radius', value=0.06)]))
    first, second = (robot.setup for robot in simulator.rig.robots)
    assert first.initial_pose == second.initial_pose == (0.0, 0.5, 0.0)
    assert first.marker == DiscMarker(0.04, (40, 40, 210))  # the rig file's marker
    assert isinstance(second.marker, ArucoMarker)
    assert (second.marker.marker_id, second.marker.side_m) == (3, pytest.approx(0.12))


def test_per_robot_keys_in_a_parameter_file_are_known(ros_session, tmp_path):
    team_file = tmp_path / 'team.yaml'
    team_file.write_text('sim_robot_node:\n  ros__parameters:\n    robots: [r1, r2]\n'
                         '    r1.initial_pose: [-0.6, 0.3, 0.5]\n'
                         '    r2:\n      initial_pose: [0.4, 0.8, -2.5]\n'
                         '      marker_colour_bgr: [210, 80, 40]\n')
    arguments = rig_arguments() + ['--params-file', str(team_file)]
    simulator = ros_session.add(SimRobotNode(context=ros_session.context, cli_args=arguments))
    check_node_parameters(simulator, None, arguments)
    assert [robot.setup.initial_pose for robot in simulator.rig.robots] == [
        tuple(START['r1']), tuple(START['r2'])]
    assert simulator.rig.robots[1].setup.marker.colour_bgr == tuple(COLOUR['r2'])
    stray = tmp_path / 'stray.yaml'
    stray.write_text('sim_robot_node:\n  ros__parameters:\n    r3.initial_pose: [0.0, 0.5, 0.0]\n')
    arguments = arguments + ['--params-file', str(stray)]
    simulator = ros_session.add(SimRobotNode(context=ros_session.context, cli_args=arguments))
    with pytest.raises(ValueError, match='r3.initial_pose'):
        check_node_parameters(simulator, None, arguments)


@pytest.mark.parametrize('robots, reason', [
    (['r1', 'r2', 'r1'], 'r1 given more than once'),
    (['r1', '2nd'], "'2nd' is not a valid ROS name"),
    (['r1', 'a/b'], "'a/b' is not a valid ROS name"),
    ('r1', 'robots must be a list of names'),
], ids=['duplicate', 'leading_digit', 'slash', 'not_a_list'])
def test_bad_robots_are_refused_with_the_reason(ros_session, robots, reason):
    with pytest.raises(ValueError, match=reason):
        SimRobotNode(context=ros_session.context, cli_args=rig_arguments(),
                     parameter_overrides=[Parameter('robots', value=robots)])


def test_a_robot_out_of_view_is_refused_by_name(ros_session):
    with pytest.raises(ValueError, match='r2.initial_pose is not in view'):
        SimRobotNode(context=ros_session.context, cli_args=rig_arguments(),
                     parameter_overrides=team_overrides(
                         Parameter('r2.initial_pose', value=[0.0, -50.0, 0.0])))
