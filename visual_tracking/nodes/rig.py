"""
vt-rig: a whole team in one process, as ROS 2 composition would run it.

One ``camera_node`` in the root namespace and, for each name ``N`` of its ``robots``
parameter, a ``controller_node`` and a ``trajectory_node`` in namespace ``/N`` (their
parameters under ``/N/controller_node:`` and ``/N/trajectory_node:`` of the parameter
file); with ``--sim`` also the ``sim_robot_node`` that renders the team. With ``robots``
empty, one controller and one trajectory node in the root namespace: today's single rig.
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

from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.runner import spin_nodes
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
    parser = argparse.ArgumentParser(prog='vt-rig', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--sim', action='store_true',
                        help='also run sim_robot_node (the simulated camera and robots)')
    options = parser.parse_args(remove_ros_args(arguments)[1:])
    spin_nodes('vt-rig', lambda nodes: team_nodes(nodes, options.sim), arguments,
               lambda nodes: MultiThreadedExecutor(num_threads=len(nodes)))
