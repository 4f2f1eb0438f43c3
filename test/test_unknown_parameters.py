"""Parameters a node never declares: refused from its own sections, warned about if shared."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest

from visual_tracking.nodes.unknown_parameters import (check_node_parameters,
                                                      find_overridden_rules,
                                                      find_unknown_parameters,
                                                      find_unmatched_sections,
                                                      ROS_OWN_PARAMETERS)
from visual_tracking.parameter_files import (parse_ros_arguments, read_params_file,
                                             section_matches)

CONTROLLER = ['sample_time', 'horizon', 'measurement_variance', 'max_linear_velocity',
              'use_sim_time', 'cmd_vel_stamped']

#: Where the console scripts are: next to this interpreter (pip install into the venv).
BIN = Path(sys.executable).parent
#: A homography for a node's section: the nodes that declare one refuse to start without it.
HOMOGRAPHY = ('    homography: [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,\n'
              '                 0.0, 0.2941176471, 1.0]\n')


def write(tmp_path, text, name='params.yaml'):
    """Write a parameter file and return its path as a string."""
    path = tmp_path / name
    path.write_text(text)
    return str(path)


# --- the rule, without DDS -------------------------------------------------------------------

def test_a_misspelt_key_in_the_nodes_section_is_an_error_naming_it_and_the_fix(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n'
                           '    sample_tme: 0.1\n    horizon: 5\n')
    errors, warnings = find_unknown_parameters('/controller_node', CONTROLLER,
                                               ['sample_tme', 'horizon'], [path])
    assert warnings == []
    assert len(errors) == 1
    assert errors[0].startswith('sample_tme: unknown (did you mean sample_time?); in ')
    assert path in errors[0]
    assert "section 'controller_node:'" in errors[0]


def test_a_namespaced_section_is_the_nodes_own(tmp_path):
    path = write(tmp_path, '/r1/controller_node:\n  ros__parameters:\n    horizn: 5\n')
    errors, warnings = find_unknown_parameters('/r1/controller_node', CONTROLLER, ['horizn'],
                                               [path])
    assert warnings == []
    assert "section '/r1/controller_node:'" in errors[0]
    assert 'horizn: unknown (did you mean horizon?)' in errors[0]


def test_namespace_levels_nested_in_the_file_make_one_section(tmp_path):
    path = write(tmp_path, 'r1:\n  controller_node:\n    ros__parameters:\n      horizn: 5\n')
    assert read_params_file(path) == [('r1/controller_node', ['horizn'])]
    errors, _ = find_unknown_parameters('/r1/controller_node', CONTROLLER, ['horizn'], [path])
    assert "section 'r1/controller_node:'" in errors[0]


def test_an_unknown_key_in_a_wildcard_section_is_only_a_warning(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    use_sim_time: true\n'
                           '    camera_rate: 20.0\n')
    errors, warnings = find_unknown_parameters('/controller_node', CONTROLLER,
                                               ['use_sim_time', 'camera_rate'], [path])
    assert errors == []
    assert len(warnings) == 1
    assert 'camera_rate: unknown' in warnings[0]
    assert "section '/**:'" in warnings[0]


@pytest.mark.parametrize('section', ['/r1/*', '/**/controller_node', '/*/controller_node'])
def test_other_wildcard_sections_are_shared_too(tmp_path, section):
    path = write(tmp_path, f'{section}:\n  ros__parameters:\n    horizn: 5\n')
    errors, warnings = find_unknown_parameters('/r1/controller_node', CONTROLLER, ['horizn'],
                                               [path])
    assert errors == []
    assert f"section '{section}:'" in warnings[0]
    assert 'did you mean horizon?' in warnings[0]


def test_a_key_in_both_a_shared_and_the_own_section_is_an_error(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    horizn: 5\n'
                           'controller_node:\n  ros__parameters:\n    horizn: 6\n')
    errors, warnings = find_unknown_parameters('/controller_node', CONTROLLER, ['horizn'],
                                               [path])
    assert warnings == []
    assert len(errors) == 1
    assert "section 'controller_node:'" in errors[0]


def test_a_renamed_parameter_is_an_error_with_its_new_name_in_any_section(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n'
                           '    publish_twist_stamped: true\n'
                           '/**:\n  ros__parameters:\n    publish_twist_stamped: true\n')
    errors, warnings = find_unknown_parameters('/controller_node', CONTROLLER,
                                               ['publish_twist_stamped'], [path])
    assert warnings == []
    assert errors == [f'publish_twist_stamped: unknown (renamed to cmd_vel_stamped); in {path}, '
                      f"section '{section}:'" for section in ('controller_node', '/**')]


def test_the_old_name_is_only_renamed_for_a_node_that_has_the_new_one(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    publish_twist_stamped: true\n')
    errors, warnings = find_unknown_parameters('/camera_node', ['source', 'robots'],
                                               ['publish_twist_stamped'], [path])
    assert errors == []
    assert 'renamed' not in warnings[0]


def test_nested_parameter_names_are_joined_with_dots(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n'
                           '    gains:\n      kp: 1.0\n      kq: 2.0\n')
    errors, _ = find_unknown_parameters('/controller_node', ['gains.kp', 'gains.ki'],
                                        ['gains.kp', 'gains.kq'], [path])
    assert len(errors) == 1
    assert errors[0].startswith('gains.kq: unknown (did you mean gains.kp?)')


def test_each_unknown_key_is_reported_and_a_hopeless_one_gets_no_suggestion(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n'
                           '    sample_tme: 0.1\n    xyzzy: 1\n')
    errors, _ = find_unknown_parameters('/controller_node', CONTROLLER,
                                        ['sample_tme', 'xyzzy'], [path])
    assert len(errors) == 2
    assert errors[1].startswith('xyzzy: unknown (no declared parameter is close)')


def test_declared_and_rclpy_own_names_are_never_reported(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n    horizon: 5\n'
                           '    use_sim_time: true\n    start_type_description_service: true\n')
    assert find_unknown_parameters(
        '/controller_node', ['horizon'],
        ['horizon', 'use_sim_time', 'start_type_description_service'], [path]) == ([], [])


def test_a_near_miss_of_a_missing_required_parameter_suggests_it_as_required(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n    homograpy: 1\n'
                           '    horizn: 5\n')
    errors, _ = find_unknown_parameters('/controller_node', CONTROLLER + ['homography'],
                                        ['homograpy', 'horizn'], [path], missing=['homography'])
    assert errors[0].startswith('homograpy: unknown (did you mean homography, which is '
                                'required?)')
    assert errors[1].startswith('horizn: unknown (did you mean horizon?)')


def test_sections_that_reach_no_node_of_the_package_are_found_with_the_closest_node(tmp_path):
    sections = ['controler_node', '/r1/camera_nod', '/**', '/r1/*', '/**/controler_node',
                '/r2/controller_node', 'trajectory_node', 'sim_robot_node', 'camera_node',
                'planner']
    nested = 'r3:\n  trajectory_nod:\n    ros__parameters:\n      horizon: 5\n'
    path = write(tmp_path, ''.join(f'{section}:\n  ros__parameters:\n    horizon: 5\n'
                                   for section in sections) + nested)
    assert find_unmatched_sections([path]) == [
        f"section '{section}:' in {path} names no node of this package, so its values reach "
        f'no node ({hint})' for section, hint in [
            ('controler_node', 'did you mean controller_node?'),
            ('/r1/camera_nod', 'did you mean camera_node?'),
            ('planner', 'the nodes are camera_node, controller_node, trajectory_node, '
                        'sim_robot_node'),
            ('r3/trajectory_nod', 'did you mean trajectory_node?')]]


def test_a_rule_whose_value_the_node_did_not_get_names_both_values_and_the_rule(tmp_path):
    # frame_id differs but no section sets it: not lost to the file, so not reported.
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n    horizon: 5\n'
                           '    cmd_vel_stamped: false\n')
    lines = find_overridden_rules(
        '/controller_node', {'horizon': 5, 'cmd_vel_stamped': False, 'sample_time': 0.2,
                             'input_weight': 1e-3, 'frame_id': 'a'},
        [path], ['cmd_vel_stamped:=true', 'camera_node:horizon:=3', 'sample_time:=0.2',
                 'horizon:=5', 'input_weight:=1e-3', 'frame_id:=b'])
    assert lines == [
        '-p cmd_vel_stamped:=true is overridden: cmd_vel_stamped is False, set by '
        f"section 'controller_node:' of {path}, not True (a -p value counts as a '/**' value: "
        "a node's own section of a parameter file beats it, and a later '/**' value replaces "
        'it); set it in that section instead']


def test_the_last_rule_for_a_name_is_the_one_compared(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n    horizon: 5\n')
    lines = find_overridden_rules('/controller_node', {'horizon': 5}, [path],
                                  ['horizon:=5', 'controller_node:horizon:=[3, 4]'])
    assert len(lines) == 1
    assert lines[0].startswith('-p controller_node:horizon:=[3, 4] is overridden: horizon is '
                               '5, set by')
    assert 'not [3, 4]' in lines[0]


def test_keys_are_read_as_written_not_as_yaml_booleans(tmp_path):
    path = write(tmp_path, 'controller_node:\n  ros__parameters:\n    on: 1\n    no: 2\n')
    assert read_params_file(path) == [('controller_node', ['on', 'no'])]


def test_a_command_line_rule_is_an_error_and_other_nodes_rules_do_not_count():
    errors, warnings = find_unknown_parameters(
        '/controller_node', CONTROLLER, ['horizn', 'sampletime'], [],
        ['horizn:=5', 'controller_node:sampletime:=0.1', 'camera_node:sampletime:=0.2'])
    assert warnings == []
    assert errors == [
        "horizn: unknown (did you mean horizon?); on the command line ('-p horizn:=5')",
        'sampletime: unknown (did you mean sample_time?); '
        "on the command line ('-p controller_node:sampletime:=0.1')"]


def test_an_unknown_name_from_nowhere_known_is_still_an_error():
    errors, _ = find_unknown_parameters('/controller_node', CONTROLLER, ['horizn'], [])
    assert 'horizn: unknown (did you mean horizon?); given, not in any parameter file or -p ' \
        'rule found' == errors[0]


@pytest.mark.parametrize('section, node, matches', [
    ('controller_node', '/controller_node', True),
    ('controller_node', '/r1/controller_node', False),
    ('/r1/controller_node', '/r1/controller_node', True),
    ('/**', '/r1/a/controller_node', True),
    ('/r1/*', '/r1/controller_node', True),
    ('/r1/*', '/r1/a/controller_node', False),
    ('/r1/*', '/r2/controller_node', False),
    ('/**/controller_node', '/controller_node', True),
    ('/**/controller_node', '/r1/a/controller_node', True),
    ('/**/controller_node', '/r1/camera_node', False),
])
def test_sections_match_nodes_by_the_ros_wildcard_rules(section, node, matches):
    assert section_matches(section, node) is matches


def test_only_the_ros_sections_of_the_arguments_are_read():
    arguments = ['prog', '--params-file', 'not_ros.yaml', '--ros-args', '--params-file', 'a.yaml',
                 '-r', '__ns:=/r1', '-p', 'x:=1', '--', '-p', 'y:=2', '--ros-args', '--param',
                 'z:=3', '--params-file', 'b.yaml']
    found = parse_ros_arguments(arguments)
    assert found.params_files == ['a.yaml', 'b.yaml']
    assert found.parameter_rules == ['x:=1', 'z:=3']
    assert parse_ros_arguments(None) == ([], [])


class _FakeLogger:
    def __init__(self):
        self.warnings = []

    def warning(self, message):
        self.warnings.append(message)


class _FakeNode:
    """The few Node methods check_node_parameters uses, to test it without DDS."""

    def __init__(self, declared):
        self._declared = dict.fromkeys(declared)
        self.logger = _FakeLogger()

    def get_fully_qualified_name(self):
        return '/controller_node'

    def get_parameters_by_prefix(self, prefix):
        return self._declared

    def get_logger(self):
        return self.logger


def test_check_node_parameters_raises_on_errors_and_logs_shared_ones(tmp_path):
    own = write(tmp_path, 'controller_node:\n  ros__parameters:\n    sample_tme: 0.1\n', 'a.yaml')
    shared = write(tmp_path, '/**:\n  ros__parameters:\n    camera_rate: 20.0\n', 'b.yaml')
    node = _FakeNode(CONTROLLER)
    with pytest.raises(ValueError, match=r'(?s)cannot start.*sample_tme: unknown.*sample_time'):
        check_node_parameters(node, ['x', '--ros-args', '--params-file', shared],
                              cli_args=['--ros-args', '--params-file', own])
    assert len(node.logger.warnings) == 1
    assert 'camera_rate' in node.logger.warnings[0]
    quiet = _FakeNode(CONTROLLER)
    check_node_parameters(quiet, ['--ros-args', '--params-file', shared])
    assert len(quiet.logger.warnings) == 1


@pytest.mark.ros(domain_id=76)
def test_the_section_rules_agree_with_rclpy(tmp_path, ros_session):
    """Each section holds one parameter: rclpy gives the node exactly those we match."""
    from rclpy.node import Node
    sections = ['controller_node', '/controller_node', '/r1/controller_node', '/**', '/r1/*',
                '/*', '/**/controller_node', '/*/controller_node', '/r1/**', 'r1/controller_node']
    path = write(tmp_path, ''.join(f'{section}:\n  ros__parameters:\n    p{index}: 1\n'
                                   for index, section in enumerate(sections)))
    for namespace in ('', '/r1', '/r1/a'):
        node = Node('controller_node', namespace=namespace, context=ros_session.context,
                    cli_args=['--ros-args', '--params-file', path],
                    automatically_declare_parameters_from_overrides=True)
        try:
            name = node.get_fully_qualified_name()
            expected = {f'p{index}' for index, section in enumerate(sections)
                        if section_matches(section, name)}
            given = set(node.get_parameters_by_prefix('')) - ROS_OWN_PARAMETERS
            assert given == expected, name
        finally:
            node.destroy_node()


# --- the four nodes, started as `ros2 run` would -------------------------------------------

def node_environment(domain_id):
    """Discovery on this machine only, on a domain of this test's own."""
    return dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
                ROS_DOMAIN_ID=str(domain_id))


@pytest.mark.ros
@pytest.mark.parametrize('node, domain_id, content, unknown, section, suggested', [
    ('controller_node', 70,
     'controller_node:\n  ros__parameters:\n    horizon: 5\n    sample_tme: 0.1\n' + HOMOGRAPHY,
     'sample_tme', 'controller_node:', 'sample_time'),
    ('camera_node', 71,
     '/camera_node:\n  ros__parameters:\n    source: topic\n    hsv_mn: [170, 120, 60]\n',
     'hsv_mn', '/camera_node:', 'hsv_min'),
    ('trajectory_node', 72,
     '/**:\n  ros__parameters:\n    use_sim_time: false\n'
     'trajectory_node:\n  ros__parameters:\n    trajectory_file: paper_scenario.yaml\n'
     + HOMOGRAPHY + '    knot_spaceing: 0.05\n',
     'knot_spaceing', 'trajectory_node:', 'knot_spacing'),
    ('sim_robot_node', 73,
     'sim_robot_node:\n  ros__parameters:\n    publish_image: false\n'
     '    camera_latncy: 0.2\n' + HOMOGRAPHY,
     'camera_latncy', 'sim_robot_node:', 'camera_latency'),
], ids=['controller_node', 'camera_node', 'trajectory_node', 'sim_robot_node'])
def test_a_misspelt_key_stops_the_node_with_exit_code_2(tmp_path, node, domain_id, content,
                                                        unknown, section, suggested):
    parameters = write(tmp_path, content)
    result = subprocess.run([str(BIN / node), '--ros-args', '--params-file', parameters],
                            env=node_environment(domain_id), capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2, result.stderr
    assert f'{unknown}: unknown (did you mean {suggested}?)' in result.stderr
    assert parameters in result.stderr
    assert f"section '{section}'" in result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.ros
def test_an_unknown_command_line_parameter_stops_the_node(tmp_path):
    parameters = write(tmp_path, '/r1/controller_node:\n  ros__parameters:\n    horizon: 5\n'
                       + HOMOGRAPHY)
    result = subprocess.run(
        [str(BIN / 'controller_node'), '--ros-args', '-r', '__ns:=/r1', '--params-file',
         parameters, '-p', 'max_velocity:=1.0'],
        env=node_environment(74), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stderr
    assert ('max_velocity: unknown (did you mean max_linear_velocity?); on the command line '
            "('-p max_velocity:=1.0')") in result.stderr
    assert '/r1/controller_node' in result.stderr


@pytest.mark.ros
def test_an_unknown_key_in_a_shared_section_only_warns(tmp_path):
    parameters = write(tmp_path, '/**:\n  ros__parameters:\n    use_sim_time: false\n'
                                 '    camera_rate: 20.0\n'
                                 'controller_node:\n  ros__parameters:\n    horizon: 5\n'
                                 + HOMOGRAPHY)
    process = subprocess.Popen(
        [str(BIN / 'controller_node'), '--ros-args', '--params-file', parameters],
        env=node_environment(75), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True)
    reader.start()
    try:
        deadline = time.monotonic() + 20.0
        while (time.monotonic() < deadline and process.poll() is None
               and not any('camera_rate' in line for line in lines)):
            reader.join(timeout=0.05)
        running = process.poll() is None
        process.send_signal(signal.SIGINT)
        returncode = process.wait(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    reader.join(timeout=5)
    stderr = ''.join(lines)
    assert running, stderr
    assert returncode == 0, stderr
    assert 'camera_rate: unknown' in stderr
    assert "section '/**:'" in stderr
    assert 'WARN' in stderr
