"""
sim_robot_node's names and facts: the ``tick``, the drive's own clip, the tags' dictionary.

``physics_step`` was renamed ``tick`` (the rig integrates the drive exactly, so it is no
integration step) and the drive clip ``max_*_velocity`` took ``drive_`` names apart from
controller_node's command limits. An old name in the node's own section stops it, naming the
new one; ``max_linear_velocity`` in a shared section is controller_node's and only warned about.
The robots' tags are of ``aruco_dictionary`` (camera_node's parameter), their ids that
dictionary's, as OpenCV defines it.
"""

import pytest
from rclpy.parameter import Parameter
from ros_harness import refusal_runner, rig_arguments, SIM_RIG

from visual_tracking.nodes import sim_robot_node
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.sim_robot_node import HELP_PARAMETERS, SimRobotNode
from visual_tracking.nodes.unknown_parameters import check_node_parameters
from visual_tracking.vision.aruco import ArucoMarkerDetector, dictionary_size

# Fast DDS refuses domain ids above 232 (its port arithmetic), so not the 245-249 given.
DOMAIN = 218
pytestmark = pytest.mark.ros(domain_id=DOMAIN)


def _section(tmp_path, section: str, line: str) -> list:
    path = tmp_path / 'old_names.yaml'
    path.write_text(f'{section}:\n  ros__parameters:\n    {line}\n')
    return rig_arguments() + ['--params-file', str(path)]


@pytest.mark.parametrize('line, new', [
    ('physics_step: 0.01', 'tick'),
    ('max_linear_velocity: 1.0', 'drive_max_linear_velocity'),
    ('max_angular_velocity: 5.0', 'drive_max_angular_velocity')])
def test_an_old_name_in_the_simulators_section_is_refused_with_its_new_name(
        ros_session, tmp_path, line, new):
    arguments = _section(tmp_path, 'sim_robot_node', line)
    simulator = ros_session.add(SimRobotNode(context=ros_session.context, cli_args=arguments))
    old = line.split(':')[0]
    with pytest.raises(ValueError, match=f'{old}: unknown \\(renamed to {new}\\)'):
        check_node_parameters(simulator, None, arguments)


def test_physics_step_is_refused_even_in_a_shared_section(ros_session, tmp_path):
    arguments = _section(tmp_path, '/**', 'physics_step: 0.01')
    simulator = ros_session.add(SimRobotNode(context=ros_session.context, cli_args=arguments))
    with pytest.raises(ValueError, match='renamed to tick'):
        check_node_parameters(simulator, None, arguments)


def test_a_shared_max_linear_velocity_is_the_controllers_and_only_warned_about_in_the_simulator(
        ros_session, tmp_path):
    arguments = _section(tmp_path, '/**', 'max_linear_velocity: 0.25')
    simulator = ros_session.add(SimRobotNode(context=ros_session.context, cli_args=arguments))
    warnings = check_node_parameters(simulator, None, arguments)
    assert any('max_linear_velocity: unknown (renamed to drive_max_linear_velocity)' in warning
               for warning in warnings)
    # The shipped rig's controller section sets 0.5; a shared section loses to it.
    shared_only = arguments[-2:]
    controller = ros_session.add(ControllerNode(
        context=ros_session.context, cli_args=['--ros-args', *shared_only],
        parameter_overrides=[Parameter('homography', value=[400.0, 0.0, 320.0, 0.0, 400.0,
                                                            240.0, 0.0, 0.0, 1.0])]))
    assert check_node_parameters(controller, None, shared_only) == []
    assert controller.get_parameter('max_linear_velocity').value == 0.25


def test_the_drive_clips_commands_at_drive_max_linear_velocity(ros_session):
    simulator = ros_session.add(SimRobotNode(
        context=ros_session.context,
        cli_args=rig_arguments(), parameter_overrides=[
            Parameter('real_time_factor', value=0.0), Parameter('publish_image', value=False),
            Parameter('cmd_timeout', value=10.0), Parameter('tick', value=0.02),
            Parameter('drive_max_linear_velocity', value=0.1)]))
    assert simulator.get_parameter('tick').value == 0.02
    start = simulator.pose.copy()
    simulator.rig.command(0, 1.0, 0.0)
    simulator.advance(1.0)
    # Straight ahead at the clipped 0.1 m/s for 1 s: 0.1 m along the start heading.
    assert float(((simulator.pose[:2] - start[:2]) ** 2).sum()) ** 0.5 == pytest.approx(0.1)


@pytest.mark.parametrize('dictionary, size', [('DICT_4X4_50', 50), ('DICT_6X6_250', 250),
                                              ('DICT_ARUCO_ORIGINAL', 1024)])
def test_a_dictionarys_id_range_is_the_number_of_its_tags(dictionary, size):
    # The predefined names say their size, except the original ArUco set (1024 tags).
    assert dictionary_size(dictionary) == size


def test_help_gives_a_robots_tag_ids_of_the_default_dictionary():
    spec = {spec.name: spec for spec in HELP_PARAMETERS}['N.aruco_id']
    assert (spec.minimum, spec.maximum) == (-1, 49)
    assert {spec.name: spec for spec in HELP_PARAMETERS}['aruco_dictionary'].default == (
        'DICT_4X4_50')


def _tagged_robot(session, dictionary: str, tag: int) -> SimRobotNode:
    return session.add(SimRobotNode(
        context=session.context, cli_args=rig_arguments(), parameter_overrides=[
            Parameter('real_time_factor', value=0.0), Parameter('robots', value=['r1']),
            Parameter('aruco_dictionary', value=dictionary),
            Parameter('r1.aruco_id', value=tag), Parameter('r1.marker_radius', value=0.08)]))


def test_the_simulator_renders_a_tag_of_the_dictionary_it_is_given(ros_session):
    simulator = _tagged_robot(ros_session, 'DICT_6X6_250', 200)
    frames = simulator.rig.advance(0.5).frames
    assert frames
    found = ArucoMarkerDetector('DICT_6X6_250', marker_id=200).detect(frames[-1].image)
    assert found.found, found.reason


@pytest.mark.parametrize('dictionary, tag, reason', [
    ('DICT_4X4_50', 50, 'r1.aruco_id out of range. Min: -1, Max: 49, value: 50'),
    ('DICT_4X4_5O', 3, 'dictionary must name a cv2.aruco predefined dictionary such as '
                       "DICT_4X4_50, got 'DICT_4X4_5O'")])
def test_a_tag_outside_the_dictionary_or_no_dictionary_is_refused_at_start(
        monkeypatch, capfd, dictionary, tag, reason):
    refusal = refusal_runner(monkeypatch, capfd, DOMAIN)
    stderr = refusal(sim_robot_node.main, '--params-file', SIM_RIG, '-p', 'robots:=[r1]',
                     '-p', f'aruco_dictionary:={dictionary}', '-p', f'r1.aruco_id:={tag}')
    assert reason in stderr, stderr
