"""
Trajectory and camera files: YAML in, validated core objects out (no ROS, no simulator).

The format is a user interface: keys are documented in ``config/paper_scenario.yaml`` and in
the README. Every error names the offending key, e.g. ``camera.noise_variance: must be a
number >= 0, got 'abc'``. Unknown keys are errors, not ignored, so a typo never silently
falls back to a default. This module holds what a trajectory file needs (``trajectory_node``
reads one with :func:`load_trajectory`); the whole scenario, which builds a simulator
``Experiment``, is read by :mod:`visual_tracking.sim.scenario`.
"""

from __future__ import annotations

import math
from pathlib import Path
import re
from typing import Any, Iterable, Mapping, TypeVar

import numpy as np
from visual_tracking.core.bezier import BezierSpline, ProjectedReference, Reference, Waypoint
from visual_tracking.core.camera import (GroundPlaneCamera, homography_from_camera,
                                         HomographyError, intrinsic_matrix,
                                         validate_homography)
from visual_tracking.core.settings import one_of, settings_of, with_settings
import yaml

Config = TypeVar('Config')


def setting_keys(config_class: type, exclude: Iterable[str] = ()) -> tuple[str, ...]:
    """Keys of a section that holds the settings of ``config_class`` (its field names)."""
    return tuple(item.name for item, _ in settings_of(config_class) if item.name not in exclude)


class ScenarioError(ValueError):
    """A scenario or trajectory file is malformed; the message names the key."""


class Section:
    """A YAML mapping read key by key, with the key's dotted path in every error."""

    def __init__(self, mapping: Any, path: str, allowed: Iterable[str]) -> None:
        if not isinstance(mapping, Mapping):
            raise ScenarioError(f'{path or "file"}: must be a mapping of keys, '
                                f'got {type(mapping).__name__}')
        unknown = sorted(set(map(str, mapping)) - set(allowed))
        if unknown:
            raise ScenarioError(f'{self._join(path, unknown[0])}: unknown key '
                                f'(allowed: {", ".join(sorted(allowed))})')
        self.mapping = mapping
        self.path = path

    @staticmethod
    def _join(path: str, key: str) -> str:
        return f'{path}.{key}' if path else key

    def key(self, key: str) -> str:
        """Dotted path of ``key`` for messages."""
        return self._join(self.path, key)

    def has(self, key: str) -> bool:
        """Whether ``key`` is present."""
        return key in self.mapping

    def raw(self, key: str, default: Any = None, required: bool = False) -> Any:
        """Return the value of ``key`` as loaded, or ``default``."""
        if key not in self.mapping:
            if required:
                raise ScenarioError(f'{self.key(key)}: required key is missing')
            return default
        return self.mapping[key]

    def section(self, key: str, allowed: Iterable[str], required: bool = False) -> 'Section':
        """Return a nested mapping (empty if absent and not required)."""
        return Section(self.raw(key, {}, required), self.key(key), allowed)

    def number(self, key: str, default: float | None = None, minimum: float | None = None,
               positive: bool = False, required: bool = False) -> float:
        """Return a finite number, optionally ``>= minimum`` or ``> 0``."""
        value = self.raw(key, default, required or default is None)
        return _number(value, self.key(key), minimum, positive)

    def integer(self, key: str, default: int | None = None, minimum: int = 0) -> int:
        """Return an integer ``>= minimum``."""
        value = self.raw(key, default, default is None)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ScenarioError(f'{self.key(key)}: must be an integer >= {minimum}, got {value!r}')
        return value

    def array(self, key: str, shape: tuple[int, ...] | None = None, default: Any = None,
              required: bool = False) -> np.ndarray:
        """Return a finite numeric array of the given shape (``None`` entries are free)."""
        value = self.raw(key, default, required or default is None)
        return _array(value, self.key(key), shape)

    def settings(self, defaults: Config) -> Config:
        """
        Return ``defaults`` with the settings this section gives (keys: the field names).

        Each value is checked against its field's :class:`~visual_tracking.core.settings.
        Setting` (type, length, bounds, choices), the same rules a node parameter obeys.
        """
        values = {}
        for item, setting in settings_of(type(defaults)):
            if item.name in self.mapping:
                value = self.mapping[item.name]
                reason = setting.reason_to_refuse(value, getattr(defaults, item.name))
                if reason is not None:
                    raise ScenarioError(f'{self.key(item.name)}: {reason}')
                values[item.name] = value
        return with_settings(defaults, values)

    def choice(self, key: str, options: tuple[str, ...], default: str) -> str:
        """One of ``options``."""
        value = self.raw(key, default)
        reason = one_of(value, options)
        if reason is not None:
            raise ScenarioError(f'{self.key(key)}: {reason}')
        return value


def _number(value: Any, path: str, minimum: float | None = None, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f'{path}: must be a finite number, got {value!r}')
    if positive and value <= 0:
        raise ScenarioError(f'{path}: must be a number > 0, got {value!r}')
    if minimum is not None and value < minimum:
        raise ScenarioError(f'{path}: must be a number >= {minimum}, got {value!r}')
    return float(value)


def _array(value: Any, path: str, shape: tuple[int | None, ...] | None) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f'{path}: must be numbers (a nested list of equal lengths), '
                            f'got {value!r}') from None
    if shape is not None and (array.ndim != len(shape) or any(
            expected is not None and size != expected
            for size, expected in zip(array.shape, shape))):
        wanted = ' x '.join('N' if size is None else str(size) for size in shape)
        raise ScenarioError(f'{path}: must have shape {wanted}, got {list(array.shape)}')
    if not np.all(np.isfinite(array)):
        raise ScenarioError(f'{path}: must be finite numbers, got {value!r}')
    return array


TRAJECTORY_KEYS = ('frame', 'control_points', 'segment_durations', 'continuity', 'waypoints',
                   'order')
WAYPOINT_KEYS = ('position', 'heading', 'speed', 'angular_speed', 'acceleration')


def parse_trajectory(section: Section, homography: np.ndarray | None) -> Reference:
    """
    Build the image-frame reference described by a ``trajectory`` section.

    ``frame: image`` curves are in px; ``frame: world`` curves are in m on the floor and are
    seen through ``homography`` (eq 61), which is then required.
    """
    frame = section.choice('frame', ('image', 'world'), 'image')
    durations = section.array('segment_durations', (None,), required=True)
    if np.any(durations <= 0):
        raise ScenarioError(f'{section.key("segment_durations")}: every duration must be > 0 s, '
                            f'got {durations.tolist()}')
    has_points, has_waypoints = section.has('control_points'), section.has('waypoints')
    if has_points == has_waypoints:
        raise ScenarioError(f'{section.path}: give exactly one of control_points or waypoints')
    try:
        if has_points:
            spline = _spline_from_control_points(section, durations)
        else:
            spline = _spline_from_waypoints(section, durations)
    except ScenarioError:
        raise
    except (ValueError, ArithmeticError) as error:
        raise ScenarioError(f'{section.path}: {error}') from None
    if frame == 'image':
        return spline
    if homography is None:
        raise ScenarioError(f'{section.key("frame")}: a world-frame trajectory needs a '
                            'homography to be seen in the image')
    return ProjectedReference(spline, homography)


def _spline_from_control_points(section: Section, durations: np.ndarray) -> BezierSpline:
    raw_segments = section.raw('control_points')
    if not isinstance(raw_segments, list) or not raw_segments:
        raise ScenarioError(f'{section.key("control_points")}: must be a list of segments, '
                            'each a list of [x, y] points')
    segments = [_array(points, f'{section.key("control_points")}[{index}]', (None, 2))
                for index, points in enumerate(raw_segments)]
    if len(segments) != len(durations):
        raise ScenarioError(f'{section.key("segment_durations")}: {len(durations)} durations '
                            f'for {len(segments)} segments')
    continuity = section.raw('continuity')
    if continuity is not None and continuity not in (0, 1, 2):
        raise ScenarioError(f'{section.key("continuity")}: must be 0, 1 or 2, got {continuity!r}')
    return BezierSpline.from_control_points(segments, durations.tolist(), continuity)


def _spline_from_waypoints(section: Section, durations: np.ndarray) -> BezierSpline:
    raw_waypoints = section.raw('waypoints')
    if not isinstance(raw_waypoints, list) or len(raw_waypoints) < 2:
        raise ScenarioError(f'{section.key("waypoints")}: must be a list of at least 2 waypoints')
    waypoints = []
    for index, raw in enumerate(raw_waypoints):
        point = Section(raw, f'{section.key("waypoints")}[{index}]', WAYPOINT_KEYS)
        waypoints.append(Waypoint(
            position=point.array('position', (2,), required=True).tolist(),
            heading=point.number('heading', required=True),
            speed=point.number('speed', required=True),
            angular_speed=point.number('angular_speed', 0.0),
            acceleration=point.number('acceleration', 0.0)))
    if len(durations) != len(waypoints) - 1:
        raise ScenarioError(f'{section.key("segment_durations")}: {len(waypoints)} waypoints '
                            f'need {len(waypoints) - 1} durations, got {len(durations)}')
    order = section.integer('order', 5, 5)
    return BezierSpline.from_waypoints(waypoints, durations.tolist(), order)


def parse_homography(section: Section) -> np.ndarray:
    """
    Floor (m) -> image (px) homography from ``homography`` or ``intrinsics`` + ``pose``.

    ``pose`` has ``position`` and ``look_at`` (m) and an optional ``roll`` (degrees, default
    0: a level camera), as :func:`~visual_tracking.core.camera.homography_from_camera`
    defines them.
    """
    if section.has('homography') == section.has('intrinsics'):
        raise ScenarioError(f'{section.path}: give exactly one of homography or '
                            'intrinsics + pose')
    try:
        if section.has('homography'):
            return GroundPlaneCamera(section.array('homography', (3, 3))).homography
        intrinsics = section.section('intrinsics', ('fx', 'fy', 'cx', 'cy', 'skew'), True)
        pose = section.section('pose', ('position', 'look_at', 'roll'), True)
        matrix = intrinsic_matrix(intrinsics.number('fx', positive=True),
                                  intrinsics.number('fy', positive=True),
                                  intrinsics.number('cx'), intrinsics.number('cy'),
                                  intrinsics.number('skew', 0.0))
        return homography_from_camera(matrix, pose.array('position', (3,), required=True),
                                      pose.array('look_at', (3,), required=True),
                                      pose.number('roll', 0.0))
    except ScenarioError:
        raise
    except (HomographyError, ValueError) as error:
        raise ScenarioError(f'{section.path}: {error}') from None


class _ScenarioLoader(yaml.SafeLoader):
    """
    PyYAML's safe loader, with ``1e-12`` a number.

    PyYAML follows YAML 1.1, where a float needs a dot, so ``1e-12`` would be the string
    ``'1e-12'`` and then refused as not a number. YAML 1.2 and a ROS params file read it
    as 1e-12; so do these files.
    """


_ScenarioLoader.add_implicit_resolver(
    'tag:yaml.org,2002:float', re.compile(r'^[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)[eE][-+]?[0-9]+$'),
    list('-+0123456789.'))


def parse_yaml(text: str | Any) -> Any:
    """Parse YAML text (or a stream) as the project's files are read: ``1e-12`` is a number."""
    return yaml.load(text, Loader=_ScenarioLoader)


def load_yaml(path: str | Path) -> Any:
    """Parse a YAML file, turning I/O and syntax errors into :class:`ScenarioError`."""
    try:
        with open(path, encoding='utf-8') as stream:
            return parse_yaml(stream)
    except OSError as error:
        raise ScenarioError(f'{path}: cannot read ({error.strerror})') from None
    except yaml.YAMLError as error:
        raise ScenarioError(f'{path}: not valid YAML ({error})') from None


def load_trajectory(path: str | Path, homography: np.ndarray | None = None) -> Reference:
    """
    Load the image-frame reference of a trajectory file.

    The file is a scenario, whose ``trajectory`` section is read, or that section alone.
    ``homography`` (3x3, floor m -> image px) is required by a ``frame: world`` trajectory
    (eq 61); a singular or non-finite one is refused even when the trajectory is in px.
    """
    matrix = None
    if homography is not None:
        try:
            matrix = validate_homography(homography)
        except HomographyError as error:
            raise ScenarioError(f'homography: {error}') from None
    document = load_yaml(path)
    if isinstance(document, Mapping) and 'trajectory' in document:
        document = document['trajectory']
    return parse_trajectory(Section(document, f'{Path(path).name}: trajectory', TRAJECTORY_KEYS),
                            matrix)
