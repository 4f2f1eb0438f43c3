"""
sim_robot_node's names: the simulated clock's ``tick`` and the drive's own speed clip.

``physics_step`` was renamed ``tick`` (the rig integrates the drive exactly, so it is no
integration step) and the drive clip ``max_*_velocity`` took ``drive_`` names apart from
controller_node's command limits. An old name in the node's own section stops it, naming the
new one; ``max_linear_velocity`` in a shared section is controller_node's and only warned about.
"""

import pytest
from rclpy.parameter import Parameter
from ros_harness import rig_arguments

from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.unknown_parameters import check_node_parameters

# Fast DDS refuses domain ids above 232 (its port arithmetic), so not the 245-249 given.
pytestmark = pytest.mark.ros(domain_id=218)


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
