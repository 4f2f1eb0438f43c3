"""
trajectory_node: serves a Bernstein-Bezier reference (eqs 41-61) to the controller.

Publishes (latched, TRANSIENT_LOCAL depth 1, as nav2 does for maps and plans):
  ``reference``       trajectory_msgs/MultiDOFJointTrajectory, the reference sampled at knots
                      (px, px/s, px/s^2 in ``translation``/``velocities``/``accelerations``);
                      ``header.stamp`` is when its ``t = 0`` is, zero while stopped.
  ``reference_path``  nav_msgs/Path of the same curve, for viewing (px).
and ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, ``<node>: health``) on a failed
callback or while ``use_sim_time`` has no ``/clock`` (nodes/health.py).
Services: ``~/start`` (re)starts the reference ``start_delay`` s from now; ``~/stop`` stops it.
Setting ``trajectory_file`` at runtime loads that file; a bad file is refused with the
reason and the current reference is kept.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Optional

from nav_msgs.msg import Path as PathMessage
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.core.bezier import Reference
from visual_tracking.core.hermite import knot_times
from visual_tracking.nodes.health import HealthyNode
from visual_tracking.nodes.messages import path_message, reference_message, seconds_to_stamp
from visual_tracking.nodes.parameters import (check_homography, declare, homography_spec,
                                              ParameterRefusal, ParameterSpec)
from visual_tracking.nodes.runner import spin_node
from visual_tracking.paths import config_file
from visual_tracking.scenario import load_trajectory, ScenarioError

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)


def resolve_trajectory_file(name: str) -> Path:
    """
    Find the file ``trajectory_file`` names: a bare name in ``config/``, a path as given.

    A bare name (no directory part) is always the shipped one, whatever the working
    directory holds, so the same setting loads the same file wherever the node is started
    (``./NAME`` is the file in the working directory). A path that does not exist is refused:
    falling back to a shipped file of the same name would run another trajectory.
    """
    if not os.path.dirname(name):
        try:
            return config_file(name)
        except FileNotFoundError as error:
            raise ScenarioError(f'trajectory file {name!r} (a bare name, looked up in the '
                                f"package's config/): {error}") from None
    path = Path(name).expanduser()
    if not path.is_file():
        raise ScenarioError(f'trajectory file {name!r}: no such file ({path.absolute()}); a '
                            "bare name is looked up in the package's config/")
    return path


TRAJECTORY_PARAMETERS = [
    ParameterSpec('trajectory_file', 'paper_scenario.yaml',
                  'YAML with a `trajectory` section (scenario format); a bare name (no '
                  "directory part) is the package's config/NAME, ./NAME the one in the working "
                  'directory; a path that does not exist stops the node'),
    homography_spec('used to see a world-frame trajectory in the image (eq 61)',
                    required='when the trajectory is in the world frame', read_only=True,
                    check=check_homography),
    ParameterSpec('knot_spacing', 0.05, 'spacing (s) of the published reference samples; '
                  'segment breaks are always knots', 1e-3, 10.0, read_only=True),
    ParameterSpec('path_resolution', 0.1, 'spacing (s) of reference_path poses', 1e-3, 10.0,
                  read_only=True),
    ParameterSpec('frame_id', 'camera', 'frame of the image the reference is in',
                  read_only=True),
    ParameterSpec('autostart', True, 'start the reference as soon as it is loaded'),
    ParameterSpec('start_delay', 1.0, 'time (s) from a start request to t = 0 of the '
                  'reference, so subscribers see it before it runs', 0.0, 60.0),
]


class TrajectoryNode(HealthyNode):
    """Loads a trajectory file and publishes it as a latched, restartable reference."""

    def __init__(self, **kwargs) -> None:
        super().__init__('trajectory_node', **kwargs)
        self._candidates: dict[str, Reference] = {}
        #: The file each trajectory_file value was found as, for the log.
        self._loaded: dict[str, Path] = {}
        self.parameters = declare(self, TRAJECTORY_PARAMETERS, self._apply)
        homography = self.parameters['homography']
        self._homography = None if homography is None else np.reshape(homography, (3, 3))
        try:
            self.reference = self._load(self.parameters['trajectory_file'])
        except ScenarioError as error:
            raise ParameterRefusal(self, [f'parameter trajectory_file: {error}']) from None
        # Registered after the first load: a file set at runtime is loaded (and refused with
        # the reason) before it is accepted.
        self.add_on_set_parameters_callback(self._check_file)
        self._log_loaded(self.parameters['trajectory_file'])
        self._start: Optional[float] = None
        self.reference_publisher = self.create_publisher(MultiDOFJointTrajectory, 'reference',
                                                         LATCHED)
        self.path_publisher = self.create_publisher(PathMessage, 'reference_path', LATCHED)
        self.create_service(Trigger, '~/start', self._on_start)
        self.create_service(Trigger, '~/stop', self._on_stop)
        if self.parameters['autostart']:
            self.start()
        else:
            self.publish()

    def _load(self, name: str) -> Reference:
        path = resolve_trajectory_file(name)
        reference = load_trajectory(path, self._homography)
        self._loaded[name] = path
        return reference

    def _check_file(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'trajectory_file':
                try:
                    self._candidates[parameter.value] = self._load(parameter.value)
                except ScenarioError as error:
                    return SetParametersResult(successful=False, reason=str(error))
        return SetParametersResult(successful=True)

    def _apply(self, changed: dict) -> None:
        if 'trajectory_file' in changed:
            name = changed['trajectory_file']
            self.reference = self._candidates.pop(name)
            self._log_loaded(name)
            if self.parameters['autostart']:
                self.start()
            else:
                self.stop()

    def _log_loaded(self, name: str) -> None:
        self.get_logger().info(f'trajectory_file {name}: loaded {self._loaded[name].resolve()} '
                               f'({self.reference.duration:.2f} s)')

    def start(self) -> None:
        """Run the reference from ``start_delay`` s after now."""
        now = self.get_clock().now().nanoseconds * 1e-9
        self._start = now + self.parameters['start_delay']
        self.publish()
        self.get_logger().info(f'reference starts at t = {self._start:.3f} s')

    def stop(self) -> None:
        """Publish the reference as not running."""
        self._start = None
        self.publish()

    def publish(self) -> None:
        """Publish the reference and its path (latched)."""
        knots = knot_times(self.reference.duration, self.parameters['knot_spacing'],
                           getattr(self.reference, 'breaks', ()))
        start = None if self._start is None else seconds_to_stamp(self._start)
        frame = self.parameters['frame_id']
        self.reference_publisher.publish(reference_message(self.reference, knots, start, frame))
        path_times = knot_times(self.reference.duration, self.parameters['path_resolution'])
        self.path_publisher.publish(path_message(self.reference, path_times,
                                                 self.get_clock().now().to_msg(), frame))

    def _on_start(self, _request: Trigger.Request, response: Trigger.Response):
        self.start()
        response.success = True
        response.message = f'reference starts at t = {self._start:.3f} s'
        return response

    def _on_stop(self, _request: Trigger.Request, response: Trigger.Response):
        self.stop()
        response.success = True
        response.message = 'reference stopped'
        return response


def main(args=None) -> None:
    """Entry point of ``ros2 run visual_tracking trajectory_node``."""
    spin_node(TrajectoryNode, args, TRAJECTORY_PARAMETERS)
