"""
config/real_team_template.yaml: a real team's parameters, as its nodes load them.

Every section is read by the nodes themselves: camera_node in the root namespace and per
robot ``rN`` a controller_node and a trajectory_node in ``/rN``, from the template with a
file loaded after it that stands for the user's measurements (a homography, the references),
as ``vt-calibrate --output`` writes one. Undeclared names stop a node
(:func:`check_node_parameters`), so every key of the template is one its node declares, and
every value is one it accepts. The placeholder homography alone is refused; every value a
user must measure is marked CHANGE.
"""

import re

from geometry_msgs.msg import TwistStamped
import pytest

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.parameters import ParameterRefusal
from visual_tracking.nodes.trajectory_node import TrajectoryNode
from visual_tracking.nodes.unknown_parameters import check_node_parameters
from visual_tracking.parameter_files import PARAMETERS_KEY
from visual_tracking.paths import config_file
import yaml

pytestmark = pytest.mark.ros(domain_id=214)
TEMPLATE = config_file('real_team_template.yaml')
ROBOTS = ['r1', 'r2', 'r3']
#: The simulated rig's homography, standing for one vt-calibrate measured.
MEASURED = [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
            0.0, 0.2941176471, 1.0]


@pytest.fixture(scope='module')
def sections() -> dict:
    """Return the template as loaded: section key -> ``ros__parameters`` mapping."""
    document = yaml.safe_load(TEMPLATE.read_text(encoding='utf-8'))
    return {section: content[PARAMETERS_KEY] for section, content in document.items()}


@pytest.fixture
def team_arguments(tmp_path) -> list:
    """Return ``cli_args``: the template, then the user's measurements and references."""
    measured = {'/**': {PARAMETERS_KEY: {'homography': MEASURED}}}
    for robot in ROBOTS:
        measured[f'/{robot}/trajectory_node'] = {PARAMETERS_KEY: {
            'trajectory_file': str(config_file(f'soccer_{robot}.yaml'))}}
    path = tmp_path / 'measured.yaml'
    path.write_text(yaml.safe_dump(measured))
    return ['--ros-args', '--params-file', str(TEMPLATE), '--params-file', str(path)]


def test_every_section_loads_into_its_node_and_every_key_is_declared(ros_session,
                                                                     team_arguments):
    context = ros_session.context
    camera = ros_session.add(CameraNode(context=context, cli_args=team_arguments))
    check_node_parameters(camera, [], team_arguments)  # raises on an undeclared name
    assert camera.robots == ROBOTS
    assert camera.parameters['source'] == 'topic'
    assert list(camera.parameters['r2.hsv_min']) == [45, 120, 60]
    for robot in ROBOTS:
        controller = ros_session.add(ControllerNode(context=context, namespace=robot,
                                                    cli_args=team_arguments))
        trajectory = ros_session.add(TrajectoryNode(context=context, namespace=robot,
                                                    cli_args=team_arguments))
        for node in (controller, trajectory):
            check_node_parameters(node, [], team_arguments)
        assert controller.parameters['control_trigger'] == 'measurement'
        assert list(controller.parameters['homography']) == MEASURED
        assert controller.command_publisher.msg_type is TwistStamped
        assert controller.parameters['base_frame_id'] == f'{robot}/base_link'
        assert trajectory.reference.duration == pytest.approx(20.0)


@pytest.mark.parametrize('node_class, namespace', [(CameraNode, None), (ControllerNode, 'r1'),
                                                   (TrajectoryNode, 'r2')])
def test_the_placeholder_homography_is_refused_saying_how_to_measure_it(ros_session,
                                                                        node_class, namespace):
    with pytest.raises(ParameterRefusal) as refused:
        node_class(context=ros_session.context, namespace=namespace,
                   cli_args=['--ros-args', '--params-file', str(TEMPLATE)])
    assert 'homography' in str(refused.value) and 'vt-calibrate' in str(refused.value)


def test_each_robot_has_its_nodes_and_the_same_controller_tuning(sections):
    assert sections['camera_node']['robots'] == ROBOTS
    tunings = [sections[f'/{robot}/controller_node'] for robot in ROBOTS]
    assert tunings[1:] == tunings[:1] * (len(ROBOTS) - 1)
    assert {f'/{robot}/trajectory_node' for robot in ROBOTS} <= set(sections)


def test_what_depends_on_the_rig_is_marked_change():
    must_change = re.compile(r'\s+(homography|robots|frame_id|r\d\.hsv_min|trajectory_file|'
                             r'sample_time|max_linear_velocity|min_area_px|undistort):')
    lines = [line for line in TEMPLATE.read_text(encoding='utf-8').splitlines()
             if must_change.match(line)]
    assert len(lines) == 1 + 1 + 1 + 3 + 3 + 3 + 3 + 1 + 1
    # The homography's CHANGE is on the comment above it.
    assert [line for line in lines if 'CHANGE' not in line and 'homography' not in line] == []
