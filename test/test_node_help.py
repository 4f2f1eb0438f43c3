"""
``--help`` on each node's console script: its parameters, printed without starting ROS.

``ROS_DOMAIN_ID=abc`` makes ``rclpy.init`` fail (checked below, without ``--help``): a node
that answers ``--help`` under it has not initialised rcl, so has not started DDS either.
"""

import os
from pathlib import Path
import re
import subprocess
import sys

import pytest
from ros_harness import discovery_variables, rig_arguments

from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS
from visual_tracking.nodes.controller_node import CONTROLLER_PARAMETERS
from visual_tracking.nodes.runner import wants_help
from visual_tracking.nodes.sim_robot_node import HELP_PARAMETERS
from visual_tracking.nodes.trajectory_node import TRAJECTORY_PARAMETERS

#: Not starting DDS is what --help is checked for; the specs and the nodes still load rclpy.
pytestmark = pytest.mark.ros

#: Where the console scripts are: next to this interpreter (pip install into the venv).
BIN = Path(sys.executable).parent
#: The node console scripts and the parameter specs their ``main`` passes to ``spin_node``.
SPECS = {'camera_node': CAMERA_PARAMETERS, 'controller_node': CONTROLLER_PARAMETERS,
         'sim_robot_node': HELP_PARAMETERS, 'trajectory_node': TRAJECTORY_PARAMETERS}
#: rcl refuses this domain id at init (not an integer).
NO_ROS = dict(os.environ, ROS_DOMAIN_ID='abc')


def run(node, *arguments, environment=NO_ROS):
    """Run a node's console script to its end (60 s at most: a spinning node fails)."""
    return subprocess.run([str(BIN / node), *arguments], env=environment, capture_output=True,
                          text=True, timeout=60)


def listed_parameters(text):
    """Return the parameter names of a ``--help`` table, in order."""
    return re.findall(r'^  ([\w.]+): ', text, flags=re.MULTILINE)


@pytest.mark.parametrize('node', sorted(SPECS))
def test_the_bogus_domain_stops_a_node_in_rclpy_init(node):
    result = run(node)
    assert result.returncode == 2, result.stderr
    assert 'cannot start' in result.stderr and 'ROS_DOMAIN_ID' in result.stderr


@pytest.mark.parametrize('flag', ['--help', '-h'])
@pytest.mark.parametrize('node', sorted(SPECS))
def test_help_lists_every_declared_parameter_without_starting_ros(node, flag):
    result = run(node, flag)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f'usage: {node} ')
    assert listed_parameters(result.stdout) == [spec.name for spec in SPECS[node]]
    assert result.stderr == ''


def test_help_gives_type_default_range_read_only_and_requirement():
    text = run('controller_node', '--help').stdout
    assert '  sample_time: double, default 0.1, in [0.001, 10], read-only\n' in text
    assert '      control sample time Ts (s)\n' in text
    assert '  state_weight: double_array[2], default [1.0, 0.1], each in [0, 1e+09]\n' in text
    assert '  rejoin.policy: string, default "transition"\n' in text
    assert '  homography: double_array[9], required, read-only\n' in text
    camera = run('camera_node', '--help').stdout
    assert ('  homography: double_array[9], required when marker_height > 0, or for floor_pose\n'
            in camera)
    assert '  robots: string_array, default [], read-only\n' in camera


def test_help_before_ros_arguments_still_wins():
    result = run('controller_node', '--help', '--ros-args', '-p', 'x:=1')
    assert result.returncode == 0, result.stderr
    assert 'homography' in result.stdout


def test_help_is_read_only_outside_ros_arguments():
    assert wants_help(['camera_node', '-h'])
    assert wants_help(['camera_node', '--ros-args', '-p', 'horizon:=5', '--', '--help'])
    assert not wants_help(['camera_node'])
    assert not wants_help(['camera_node', '--ros-args', '-p', 'help:=true'])
    assert not wants_help(['camera_node', '--ros-args', '--help'])  # rcl refuses it
    assert not wants_help(['camera_node', '--ros-args', '-p'])  # malformed: rcl reports it


def test_ros_arguments_still_reach_rcl():
    """An unknown ``-p`` reaches the node: it stops naming it (see unknown_parameters)."""
    environment = dict(os.environ, **discovery_variables(80))
    result = run('controller_node', *rig_arguments('x:=1'), environment=environment)
    assert result.returncode == 2, result.stderr
    assert "x: unknown (no declared parameter is close); on the command line ('-p x:=1')" \
        in result.stderr


def test_help_after_ros_arguments_is_refused_by_rcl():
    environment = dict(os.environ, **discovery_variables(80))
    result = run('controller_node', '--ros-args', '--help', environment=environment)
    assert result.returncode == 2
    assert "cannot start: unknown ROS arguments ['--help']" in result.stderr
    assert 'Traceback' not in result.stderr
