"""
vt-rig: a whole team in one process, as ROS 2 composition would run it.

    vt-rig [--sim] --ros-args --params-file RIG.yaml [--params-file MORE.yaml ...]

The nodes it starts, and the sections of the parameter files each reads (every node also
reads the shared ``/**:``; config/soccer_rig_3.yaml is an example of such a file):

    node             namespace              section
    camera_node      /                      camera_node:       its robots: [N, ...] is the team
    sim_robot_node   /  (only with --sim)   sim_robot_node:
    for each name N of camera_node's robots:
    trajectory_node  /N                     /N/trajectory_node:
    controller_node  /N                     /N/controller_node:

With ``robots`` empty (or not given): one trajectory_node and one controller_node in the root
namespace, reading ``trajectory_node:`` and ``controller_node:``, today's single rig. Each
node's parameters: ``camera_node --help`` and so on. A section for a node vt-rig does not
start (``/r4/controller_node:`` with robots [r1, r2, r3]) reaches no node.

Every robot's ``start_at`` is remapped to ``/team/start_at``, so that one ``vt-start`` starts
the whole team on one stamp.

The nodes share one process and one multi-threaded executor with a thread per node. Each
node keeps its default mutually exclusive callback group, so a node's own callbacks never
overlap, while one robot's callbacks (or a camera frame being detected) never wait for
another robot's: each robot's control step is delayed at most by the interpreter lock,
which OpenCV and the DDS layer release while they work.
"""

from __future__ import annotations

import argparse
import sys
from typing import Optional, Sequence

from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.runner import end_process, PooledExecutor, spin_nodes
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.team_start import TEAM_START_REMAP
from visual_tracking.nodes.trajectory_node import TrajectoryNode


def team_nodes(nodes: list[Node], simulate: bool) -> None:
    """Append the camera (and simulated rig), then each robot's controller and trajectory."""
    camera = CameraNode()
    nodes.append(camera)
    if simulate:
        nodes.append(SimRobotNode())
    robots = camera.parameters['robots']
    for namespace in [f'/{name}' for name in robots] or ['/']:
        nodes.append(team_trajectory_node(namespace) if robots else TrajectoryNode())
        nodes.append(ControllerNode(namespace=namespace))


def team_trajectory_node(namespace: str, cli_args: Sequence[str] = ('--ros-args',),
                         **kwargs) -> TrajectoryNode:
    """Return a robot's trajectory_node in ``namespace``, its start_at on the team's start."""
    return TrajectoryNode(namespace=namespace, cli_args=[*cli_args, *TEAM_START_REMAP],
                          **kwargs)


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Entry point of ``vt-rig [--sim] --ros-args --params-file FILE``."""
    arguments = list(sys.argv if argv is None else argv)
    # The docstring is the help: its usage line, the nodes and the sections they read.
    parser = argparse.ArgumentParser(prog='vt-rig', usage=argparse.SUPPRESS,
                                     description=__doc__.strip(),
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--sim', action='store_true',
                        help='also run sim_robot_node (the simulated camera and robots)')
    options = parser.parse_args(remove_ros_args(arguments)[1:])
    spin_nodes('vt-rig', lambda nodes: team_nodes(nodes, options.sim), arguments,
               lambda nodes: PooledExecutor(threads=len(nodes)))
    end_process()
