"""
Scenario files for the closed-loop simulation: YAML in, a validated ``Experiment`` out.

The shared schema helpers, the trajectory and the camera homography are read by
:mod:`visual_tracking.file_schema` (free of the simulator, for ``trajectory_node``); this
module adds the keys only a simulation has (camera noise and delay, the robot, the controller
and Kalman tuning, repeats). The keys are documented in ``config/paper_scenario.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from visual_tracking.core.camera import GroundPlaneCamera, HomographyError
from visual_tracking.core.controller import ControllerConfig
from visual_tracking.core.limits import CommandLimits, UNLIMITED
from visual_tracking.core.rejoin import RejoinConfig
from visual_tracking.file_schema import (load_yaml, parse_homography, parse_trajectory,
                                         parse_yaml, ScenarioError, Section, setting_keys,
                                         TRAJECTORY_KEYS)
from visual_tracking.sim.simulator import Experiment
import yaml

CAMERA_KEYS = ('homography', 'intrinsics', 'pose', 'noise_variance', 'delay_steps',
               'heading_noise_variance')


#: Names this format had before each quantity got one name (code, node parameter, key).
RENAMED = {'controller.Q': 'controller.state_weight', 'controller.R': 'controller.input_weight',
           'controller.A_r': 'controller.reference_model',
           'kalman.N': 'controller.measurement_variance',
           'kalman.V': 'controller.process_covariance',
           'kalman.P0': 'controller.initial_covariance'}


def parse_controller(root: Section, sample_time: float) -> ControllerConfig:
    """Read the controller tuning (``controller`` section: ControllerConfig's fields)."""
    controller = root.section('controller', setting_keys(ControllerConfig, ('sample_time',)))
    return controller.settings(ControllerConfig(sample_time=sample_time))


def _refuse_old_names(document: Any) -> None:
    """Name the new key for a key of the old format, rather than just "unknown"."""
    if not isinstance(document, dict):
        return
    for old, new in RENAMED.items():
        section, key = old.split('.')
        if isinstance(document.get(section), dict) and key in document[section]:
            raise ScenarioError(f'{old}: renamed to {new} (one name per quantity)')


def parse_heading_noise_variance(section: Section) -> float | None:
    """
    Read the optional ``camera.heading_noise_variance`` (rad^2, >= 0).

    When given, the camera also measures the marker heading (two-colour or ArUco marker)
    with this noise variance; ``None`` when the key is absent (the camera measures the
    position only).
    """
    if not section.has('heading_noise_variance'):
        return None
    return section.number('heading_noise_variance', minimum=0.0)


@dataclass(frozen=True)
class Scenario:
    """A scenario file: one experiment and how often to repeat it."""

    experiment: Experiment
    repeats: int
    seed: int


SCENARIO_KEYS = ('sample_time', 'duration', 'camera', 'controller_homography', 'robot',
                 'trajectory', 'controller', 'rejoin', 'repeats', 'seed')
ROBOT_KEYS = ('initial_pose',) + setting_keys(CommandLimits)


def parse_scenario(document: Any) -> Scenario:
    """Validate a loaded scenario document (see ``config/paper_scenario.yaml``)."""
    _refuse_old_names(document)
    root = Section(document, '', SCENARIO_KEYS)
    sample_time = root.number('sample_time', positive=True, required=True)
    camera_section = root.section('camera', CAMERA_KEYS, required=True)
    true_homography = parse_homography(camera_section)
    controller_homography = true_homography
    if root.has('controller_homography'):
        try:
            controller_homography = GroundPlaneCamera(
                root.array('controller_homography', (3, 3))).homography
        except HomographyError as error:
            raise ScenarioError(f'controller_homography: {error}') from None
    robot = root.section('robot', ROBOT_KEYS, required=True)
    initial_pose = robot.array('initial_pose', (3,), required=True)
    # The simulated robot is unlimited unless the file says otherwise.
    limits = robot.settings(UNLIMITED)
    reference = parse_trajectory(root.section('trajectory', TRAJECTORY_KEYS, required=True),
                                 controller_homography)
    duration = root.number('duration', reference.duration, positive=True)
    experiment = Experiment(
        reference=reference,
        true_camera=GroundPlaneCamera(true_homography),
        initial_pose=tuple(initial_pose),
        controller=parse_controller(root, sample_time),
        controller_camera=GroundPlaneCamera(controller_homography),
        noise_variance=camera_section.number('noise_variance', 0.0, minimum=0.0),
        delay_steps=camera_section.integer('delay_steps', 0, 0),
        duration=duration,
        limits=limits,
        heading_noise_variance=parse_heading_noise_variance(camera_section),
        rejoin=root.section('rejoin', setting_keys(RejoinConfig)).settings(RejoinConfig()))
    return Scenario(experiment, root.integer('repeats', 1, 1), root.integer('seed', 0, 0))


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> Scenario:
    """
    Load and validate a scenario file, with ``overrides`` ``KEY=VALUE`` applied first.

    ``KEY`` is dotted (``camera.heading_noise_variance``), ``VALUE`` is YAML (``0.01``,
    ``[0.0, -1.2, 2.2]``); the result is validated as the file would be.
    """
    document = load_yaml(path)
    for override in overrides:
        key, separator, text = override.partition('=')
        if not separator or not key:
            raise ScenarioError(f'override {override!r}: expected KEY=VALUE')
        try:
            value = parse_yaml(text)
        except yaml.YAMLError as error:
            raise ScenarioError(f'override {override!r}: not valid YAML ({error})') from None
        section = document
        *parents, name = key.split('.')
        for parent in parents:
            if not isinstance(section, dict):
                break
            section = section.setdefault(parent, {})
        if not isinstance(section, dict):
            raise ScenarioError(f'override {override!r}: {key.rsplit(".", 1)[0]} is not a '
                                'section')
        section[name] = value
    return parse_scenario(document)
