"""
What a node says at start: every problem in one refusal, files it loads, values that lose.

The nodes' ``main`` runs in this process with the arguments a user would type; a refusal
ends it with ``SystemExit(2)`` before it spins, and its message is read from stderr.
"""

import re

import pytest
from ros_harness import refusal_runner, rig_arguments, SIM_RIG

from visual_tracking.file_schema import ScenarioError
from visual_tracking.nodes import (camera_node, controller_node, sim_robot_node,
                                   trajectory_node)
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.parameters import ParameterRefusal
from visual_tracking.nodes.trajectory_node import resolve_trajectory_file, TrajectoryNode
from visual_tracking.nodes.unknown_parameters import check_node_parameters
from visual_tracking.paths import config_file

DOMAIN = 131
pytestmark = pytest.mark.ros(domain_id=DOMAIN)


@pytest.fixture
def refusal(monkeypatch, capfd):
    """Run a node's ``main`` with ROS arguments; return its stderr, asserting exit code 2."""
    return refusal_runner(monkeypatch, capfd, DOMAIN)


def params_file(tmp_path, text):
    path = tmp_path / 'params.yaml'
    path.write_text(text)
    return str(path)


def problems(stderr):
    """Return the lines of a refusal after its ``cannot start, N problems:`` header."""
    header = re.search(r'cannot start, (\d+) problems?:\n', stderr)
    assert header, stderr
    lines = stderr[header.end():].splitlines()[:int(header.group(1))]
    return [line.strip() for line in lines]


# --- item 3: one refusal with every problem, unknown names first -----------------------------

def test_a_misspelt_key_is_reported_before_the_missing_homography(refusal, tmp_path):
    path = params_file(tmp_path, 'controller_node:\n  ros__parameters:\n    horizn: 7\n')
    lines = problems(refusal(controller_node.main, '--params-file', path))
    assert len(lines) == 2
    assert lines[0] == (f'horizn: unknown (did you mean horizon?); in {path}, section '
                        "'controller_node:'")
    assert lines[1].startswith('parameter homography is required')


def test_a_misspelt_required_parameter_is_named_as_such(refusal, tmp_path):
    path = params_file(tmp_path, 'controller_node:\n  ros__parameters:\n'
                                 '    homograpy: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\n')
    lines = problems(refusal(controller_node.main, '--params-file', path))
    assert lines[0].startswith('homograpy: unknown (did you mean homography, which is required?)')
    assert lines[1].startswith('parameter homography is required')


def test_a_value_of_the_wrong_type_is_one_problem_among_the_others(refusal):
    lines = problems(refusal(controller_node.main, '-p', 'horizon:=5.0', '-p', 'horizn:=7'))
    assert lines[0].startswith('horizn: unknown (did you mean horizon?)')
    assert 'parameter horizon must be of type integer, got 5.0 (double)' in lines
    assert any(line.startswith('parameter homography is required') for line in lines)
    assert len(lines) == 3


def test_a_robots_own_parameter_is_known_when_the_shared_ones_are_refused(refusal):
    # The refusal comes from the shared parameters: r1's own are declared all the same.
    lines = problems(refusal(sim_robot_node.main, '-p', 'robots:=[r1]',
                             '-p', 'r1.initial_pose:=[0.1, 0.2, 0.0]'))
    assert len(lines) == 1
    assert lines[0].startswith('parameter homography is required')


def test_refused_robots_report_no_name_as_unknown(refusal):
    # Which N.* parameters there are depends on robots: with robots refused, none is known.
    lines = problems(refusal(camera_node.main, '-p', 'robots:=[r1, r1]',
                             '-p', 'r1.hsv_min:=[1, 2, 3]'))
    assert lines == ['parameter robots: r1 given more than once']


def test_a_section_naming_no_node_is_in_the_refusal_of_a_node_that_lacks_a_value(refusal,
                                                                                 tmp_path):
    homography = config_file('sim_rig.yaml').read_text().split('homography:')[1].split(']')[0]
    path = params_file(tmp_path, 'controler_node:\n  ros__parameters:\n'
                                 f'    homography: {homography}]\n')
    lines = problems(refusal(controller_node.main, '--params-file', path))
    assert lines[0].startswith('parameter homography is required')
    assert lines[1] == (f"section 'controler_node:' in {path} names no node of this package, "
                        'so its values reach no node (did you mean controller_node?)')


def test_a_section_naming_no_node_is_warned_about_by_a_node_that_starts(ros_session, tmp_path):
    path = params_file(tmp_path, 'controler_node:\n  ros__parameters:\n'
                                 '    max_linear_velocity: 0.3\n')
    arguments = rig_arguments() + ['--params-file', path]
    node = ros_session.add(ControllerNode(context=ros_session.context, cli_args=arguments))
    warnings = check_node_parameters(node, None, arguments)
    assert node.get_parameter('max_linear_velocity').value != 0.3
    assert warnings == [f"section 'controler_node:' in {path} names no node of this package, "
                        'so its values reach no node (did you mean controller_node?)']


# --- item 4: trajectory_file -------------------------------------------------------------

def test_a_missing_path_stops_the_node_naming_it(refusal, tmp_path):
    missing = str(tmp_path / 'rig' / 'paper_scenario.yaml')
    lines = problems(refusal(trajectory_node.main, '-p', f'trajectory_file:={missing}',
                             '-p', 'knot_spaceing:=0.1'))
    assert lines[0].startswith('knot_spaceing: unknown (did you mean knot_spacing?)')
    assert lines[1].startswith(f"parameter trajectory_file: trajectory file '{missing}': "
                               'no such file')


def test_a_missing_path_is_refused_not_replaced_by_the_shipped_file(ros_session, tmp_path):
    missing = str(tmp_path / 'paper_scenario.yaml')
    with pytest.raises(ParameterRefusal, match=re.escape(missing)):
        TrajectoryNode(context=ros_session.context,
                       cli_args=['--ros-args', '-p', f'trajectory_file:={missing}'])


def test_a_bare_name_is_the_shipped_file_whatever_the_working_directory_holds(
        tmp_path, monkeypatch):
    (tmp_path / 'paper_scenario.yaml').write_text('trajectory: {}\n')
    monkeypatch.chdir(tmp_path)
    assert resolve_trajectory_file('paper_scenario.yaml') == config_file('paper_scenario.yaml')
    assert resolve_trajectory_file('./paper_scenario.yaml').resolve() == (
        tmp_path / 'paper_scenario.yaml')
    with pytest.raises(ScenarioError, match='no_such.yaml.*config/'):
        resolve_trajectory_file('no_such.yaml')


def test_the_file_loaded_is_logged_at_start_and_on_a_change(ros_session, tmp_path, capfd):
    shipped = config_file('paper_scenario.yaml')
    node = ros_session.add(TrajectoryNode(context=ros_session.context,
                                          cli_args=rig_arguments()))
    assert f'trajectory_file paper_scenario.yaml: loaded {shipped.resolve()}' in (
        capfd.readouterr().err)
    copy = tmp_path / 'lap.yaml'
    copy.write_text(shipped.read_text())
    from rclpy.parameter import Parameter
    assert node.set_parameters([Parameter('trajectory_file', value=str(copy))])[0].successful
    assert f'trajectory_file {copy}: loaded {copy.resolve()}' in capfd.readouterr().err


# --- item 5: a -p value that a section overrides -------------------------------------------

def test_a_p_value_that_the_nodes_section_overrides_is_warned_about(ros_session):
    arguments = ['--ros-args', '--params-file', SIM_RIG, '-p', 'max_heading_variance:=0.5']
    node = ros_session.add(ControllerNode(context=ros_session.context, cli_args=arguments))
    warnings = check_node_parameters(node, None, arguments)
    assert node.get_parameter('max_heading_variance').value == 0.1
    assert len(warnings) == 1
    assert warnings[0].startswith('-p max_heading_variance:=0.5 is overridden: '
                                  'max_heading_variance is 0.1, set by section '
                                  f"'controller_node:' of {SIM_RIG}, not 0.5")
    assert "a -p value counts as a '/**' value" in warnings[0]


def test_a_p_value_that_wins_is_not_warned_about(ros_session):
    arguments = ['--ros-args', '--params-file', SIM_RIG, '-p', 'base_frame_id:=chassis',
                 '-p', 'controller_node:horizon:=4']
    node = ros_session.add(ControllerNode(context=ros_session.context, cli_args=arguments))
    assert node.get_parameter('horizon').value == 4
    assert node.get_parameter('base_frame_id').value == 'chassis'
    assert check_node_parameters(node, None, arguments) == []
