"""
``homography`` has no default: a node that needs one refuses to start without it.

The controller and the simulated robot always need it; the camera only for ``marker_height``
> 0. Each refusal names the parameter and how to get one (``vt-calibrate``).
"""

import os
from pathlib import Path
import subprocess
import sys

import pytest
from rclpy.parameter import Parameter
from ros_harness import discovery_variables, rig_arguments

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.paths import config_file
import yaml

#: Where the console scripts are: next to this interpreter (pip install into the venv).
BIN = Path(sys.executable).parent
DOMAIN = 81
pytestmark = pytest.mark.ros(domain_id=DOMAIN)
RIG_HOMOGRAPHY = yaml.safe_load(config_file('sim_rig.yaml').read_text())['/**'][
    'ros__parameters']['homography']


def start(node, *arguments):
    """Run a node's console script on a private domain until it ends (60 s at most)."""
    environment = dict(os.environ, **discovery_variables(DOMAIN))
    return subprocess.run([str(BIN / node), *arguments], env=environment, capture_output=True,
                          text=True, timeout=60)


def assert_refused_for_homography(result):
    """Exit code 2, a message naming the parameter and vt-calibrate, no traceback."""
    assert result.returncode == 2, result.stderr
    assert 'homography' in result.stderr and 'vt-calibrate' in result.stderr
    assert 'Traceback' not in result.stderr


@pytest.mark.parametrize('node, arguments, reason', [
    ('controller_node', (), 'parameter homography is required'),
    ('sim_robot_node', (), 'parameter homography is required'),
    ('camera_node', ('--ros-args', '-p', 'marker_height:=0.05'),
     'marker_height > 0 needs the floor homography'),
], ids=['controller_node', 'sim_robot_node', 'camera_node_with_marker_height'])
def test_a_node_without_homography_exits_2_saying_how_to_get_one(node, arguments, reason):
    result = start(node, *arguments)
    assert_refused_for_homography(result)
    assert reason in result.stderr


def test_the_real_rig_template_placeholder_is_refused():
    result = start('controller_node', '--ros-args', '--params-file',
                   str(config_file('real_rig_template.yaml')))
    assert_refused_for_homography(result)


def test_every_problem_is_reported_at_once_unknown_names_first():
    result = start('controller_node', '--ros-args', '-p', 'rejoin.policy:=wander',
                   '-p', 'horizn:=7')
    assert result.returncode == 2, result.stderr
    assert 'Traceback' not in result.stderr
    unknown = result.stderr.index('horizn: unknown (did you mean horizon?)')
    assert unknown < result.stderr.index('parameter homography is required')
    assert unknown < result.stderr.index('rejoin.policy must be one of')


@pytest.mark.parametrize('node_class', [ControllerNode, SimRobotNode, CameraNode])
def test_with_the_rig_file_each_node_starts_with_its_homography(ros_session, node_class):
    node = ros_session.add(node_class(context=ros_session.context, cli_args=rig_arguments()))
    assert list(node.get_parameter('homography').value) == RIG_HOMOGRAPHY


def test_camera_without_homography_starts_and_refuses_marker_height_until_given(ros_session):
    camera = ros_session.add(CameraNode(context=ros_session.context))
    assert camera.parameters['homography'] is None
    result = camera.set_parameters([Parameter('marker_height', value=0.05)])[0]
    assert not result.successful
    assert 'homography' in result.reason and 'vt-calibrate' in result.reason
    assert camera.set_parameters([Parameter('homography', value=RIG_HOMOGRAPHY)])[0].successful
    assert camera.set_parameters([Parameter('marker_height', value=0.05)])[0].successful
    assert camera.pipeline.correction is not None
