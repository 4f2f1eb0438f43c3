"""
Refusals that help: an integer for a float is that float, a robot not in robots is named.

The nodes run in this process (in-process ``ros_session`` or their ``main`` with the
arguments a user would type); ``vt-rig --help`` is read without starting ROS.
"""

import re

import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter
from ros_harness import refusal_runner, rig_arguments

from visual_tracking.nodes import camera_node, composition
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.paths import config_file

DOMAIN = 151
pytestmark = pytest.mark.ros(domain_id=DOMAIN)


def _params_file(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return str(path)


def test_integers_in_a_file_for_float_parameters_are_those_floats(tmp_path, ros_session):
    rig_file = _params_file(tmp_path, 'controller_node:\n  ros__parameters:\n'
                            '    sample_time: 1\n    state_weight: [2, 0]\n')
    # A -p rule for the node by name, after the files, beats the rig file's section.
    node = ros_session.add(ControllerNode(context=ros_session.context, cli_args=rig_arguments()
                                          + ['--params-file', rig_file,
                                             '-p', 'controller_node:measurement_variance:=4']))
    for name, value in (('sample_time', 1.0), ('state_weight', [2.0, 0.0]),
                        ('measurement_variance', 4.0)):
        parameter = node.get_parameter(name)
        assert parameter.type_ in (Parameter.Type.DOUBLE, Parameter.Type.DOUBLE_ARRAY)
        assert (list(parameter.value) if name == 'state_weight' else parameter.value) == value
        assert all(type(item) is float for item in (
            parameter.value if name == 'state_weight' else [parameter.value]))
    # ros2 param describe still says DOUBLE.
    assert node.describe_parameter('sample_time').type == ParameterType.PARAMETER_DOUBLE
    assert node.parameters['sample_time'] == 1.0


def test_an_integer_set_at_runtime_for_a_float_parameter_is_that_float(ros_session):
    node = ros_session.add(ControllerNode(context=ros_session.context,
                                          cli_args=rig_arguments()))
    [result] = node.set_parameters([Parameter('measurement_variance', Parameter.Type.INTEGER,
                                              5)])
    assert result.successful, result.reason
    assert node.get_parameter('measurement_variance').value == 5.0
    assert node.get_parameter('measurement_variance').type_ is Parameter.Type.DOUBLE
    assert node.parameters['measurement_variance'] == 5.0
    [result] = node.set_parameters([Parameter('state_weight', Parameter.Type.INTEGER_ARRAY,
                                              [3, 1])])
    assert result.successful, result.reason
    assert list(node.get_parameter('state_weight').value) == [3.0, 1.0]
    # Still refused: a float for an integer, text for a float, and a value out of range.
    for parameter in (Parameter('horizon', Parameter.Type.DOUBLE, 5.5),
                      Parameter('measurement_variance', Parameter.Type.STRING, 'five'),
                      Parameter('measurement_variance', Parameter.Type.INTEGER, -1)):
        [result] = node.set_parameters([parameter])
        assert not result.successful
    assert node.get_parameter('measurement_variance').value == 5.0
    # A parameter outside the table (rclpy's own) still goes through.
    [result] = node.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, False)])
    assert result.successful, result.reason


def test_a_team_node_takes_integers_for_its_robots_float_parameters(tmp_path, ros_session):
    node = ros_session.add(SimRobotNode(context=ros_session.context, cli_args=rig_arguments(
        'robots:=[r1]', 'r1.initial_pose:=[0, 0, 1]', 'r1.marker_radius:=1')))
    assert list(node.get_parameter('r1.initial_pose').value) == [0.0, 0.0, 1.0]
    assert node.get_parameter('r1.marker_radius').value == 1.0


@pytest.fixture
def refusal(monkeypatch, capfd):
    """Run a node's ``main`` with ROS arguments; return its stderr, asserting exit code 2."""
    return refusal_runner(monkeypatch, capfd, DOMAIN)


def test_a_key_of_a_robot_not_in_robots_says_so_and_lists_robots(refusal, tmp_path):
    rig_file = _params_file(tmp_path, 'camera_node:\n  ros__parameters:\n'
                            '    r4.hsv_min: [1, 2, 3]\n    r2.hsv_mn: [1, 2, 3]\n'
                            '    rr.coarse_factr: 2\n')
    stderr = refusal(camera_node.main, '--params-file', str(config_file('soccer_rig_3.yaml')),
                     '--params-file', rig_file)
    assert re.search(r'r4\.hsv_min: unknown \(r4 is not in robots \[r1, r2, r3\]\); in .*'
                     r"section 'camera_node:'", stderr), stderr
    assert 'did you mean r3.hsv_min' not in stderr
    # A robot's own misspelt key still gets the closest name; so does any other near miss.
    assert 'r2.hsv_mn: unknown (did you mean r2.hsv_min?)' in stderr
    assert 'rr.coarse_factr: unknown (rr is not in robots [r1, r2, r3])' in stderr


def test_a_robot_key_without_robots_says_robots_is_empty(refusal):
    stderr = refusal(camera_node.main, '-p', 'r1.hsv_min:=[1, 2, 3]')
    assert 'r1.hsv_min: unknown (r1 is not in robots, which is empty (one robot)' in stderr


def test_vt_rig_help_lists_the_nodes_and_the_sections_they_read(capsys):
    with pytest.raises(SystemExit) as stopped:
        composition.main(['vt-rig', '--help'])
    assert stopped.value.code == 0
    lines = [line.split() for line in capsys.readouterr().out.splitlines()]
    rows = {line[0]: line for line in lines if line}
    assert rows['camera_node'][1:3] == ['/', 'camera_node:']
    assert rows['sim_robot_node'][-1] == 'sim_robot_node:' and '--sim)' in rows[
        'sim_robot_node']
    assert rows['trajectory_node'][1:] == ['/N', '/N/trajectory_node:']
    assert rows['controller_node'][1:] == ['/N', '/N/controller_node:']
    assert '--sim' in rows
