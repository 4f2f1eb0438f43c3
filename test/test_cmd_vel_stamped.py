"""
Commands as Jazzy's diff_drive_controller takes them: TwistStamped by default, one switch.

The controller publishes ``cmd_vel`` as TwistStamped stamped with its clock at publish time
(diff_drive_controller drops stale stamps) in the frame ``<namespace>/base_link``; the
simulated robot subscribes the same type; ``cmd_vel_stamped`` is the one name of the switch
in both, the shipped files leave it to ``-p``, and the old name is refused as renamed.
"""

from pathlib import Path

from geometry_msgs.msg import Twist, TwistStamped
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.time import Time
from ros_harness import rig_arguments, SIM_RIG

from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import namespaced_frame, stamp_to_seconds
from visual_tracking.nodes.unknown_parameters import check_node_parameters
from visual_tracking.parameter_files import is_shared_section, read_params_file

pytestmark = pytest.mark.ros(domain_id=213)
ROOT = Path(__file__).resolve().parents[1]
#: A homography of the simulated rig's scale: 400 px per metre, the origin at (320, 240).
HOMOGRAPHY = [400.0, 0.0, 320.0, 0.0, 400.0, 240.0, 0.0, 0.0, 1.0]


def _controller(session, namespace: str) -> ControllerNode:
    return session.add(ControllerNode(
        context=session.context, namespace=namespace,
        parameter_overrides=[Parameter('homography', value=HOMOGRAPHY),
                             Parameter('use_sim_time', value=True)]))


@pytest.mark.parametrize('namespace, frame', [('/r1', 'r1/base_link'), ('/', 'base_link'),
                                              ('/team/r2', 'team/r2/base_link')])
def test_a_command_is_twist_stamped_at_publish_time_in_the_robots_base_frame(
        ros_session, namespace, frame):
    controller = _controller(ros_session, namespace)
    probe = ros_session.add(rclpy.create_node('probe', context=ros_session.context))
    received = []
    topic = f'{namespace.rstrip("/")}/cmd_vel'
    probe.create_subscription(TwistStamped, topic, received.append, 10)
    assert ros_session.spin_until(lambda: probe.count_publishers(topic) == 1, timeout=5.0)
    # Simulated time far from the wall clock: the stamp can only come from the node's clock.
    controller.get_clock().set_ros_time_override(Time(seconds=250, nanoseconds=125_000_000))
    controller.on_callback_fault()  # publishes the zero command now
    assert ros_session.spin_until(lambda: received, timeout=5.0)
    assert stamp_to_seconds(received[0].header.stamp) == pytest.approx(250.125)
    assert received[0].header.frame_id == frame
    assert controller.get_parameter('cmd_vel_stamped').value is True


def test_p_cmd_vel_stamped_false_gives_twist_even_with_a_shipped_file(ros_session):
    arguments = rig_arguments('cmd_vel_stamped:=false')
    controller = ros_session.add(ControllerNode(context=ros_session.context,
                                                cli_args=arguments))
    assert controller.command_publisher.msg_type is Twist
    assert check_node_parameters(controller, None, arguments) == []


def test_the_old_name_is_refused_as_renamed_even_in_a_shared_section(ros_session, tmp_path):
    path = tmp_path / 'old.yaml'
    path.write_text('/**:\n  ros__parameters:\n    publish_twist_stamped: true\n')
    arguments = ['--ros-args', '--params-file', SIM_RIG, '--params-file', str(path)]
    controller = ros_session.add(ControllerNode(context=ros_session.context,
                                                cli_args=arguments))
    with pytest.raises(ValueError) as refused:
        check_node_parameters(controller, None, arguments)
    assert (f'publish_twist_stamped: unknown (renamed to cmd_vel_stamped); in {path}, '
            "section '/**:'") in str(refused.value)


def test_namespaced_frame_has_no_leading_slash():
    assert namespaced_frame('/r1', 'base_link') == 'r1/base_link'
    assert namespaced_frame('/', 'base_link') == 'base_link'
    assert namespaced_frame('', 'base_link') == 'base_link'


@pytest.mark.parametrize('path', sorted((ROOT / 'config').glob('*.yaml')), ids=lambda p: p.name)
def test_no_shipped_file_pins_the_command_type_in_a_nodes_own_section(path):
    # A node's own section beats -p: a pinned value there could not be changed at start.
    for section, names in read_params_file(str(path)):
        if not is_shared_section(section):
            assert not {'cmd_vel_stamped', 'publish_twist_stamped'} & set(names), section


@pytest.mark.parametrize('path', sorted((ROOT / 'launch').glob('*.launch.py')),
                         ids=lambda p: p.name)
def test_no_launch_file_sets_the_command_type(path):
    assert 'twist_stamped' not in path.read_text()
    assert "'cmd_vel_stamped'" not in path.read_text()
