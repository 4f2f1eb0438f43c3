"""
vt-calibrate: floor -> image homography from point pairs or ArUco tags, into the rig's files.

Point pairs: ``--points FILE``, a CSV with the header ``u,v,x,y`` (px, px, m, m) or a YAML
list of ``{u, v, x, y}`` mappings (or ``[u, v, x, y]`` rows). ArUco: ``--aruco FILE`` maps
tag id -> floor ``[x, y]`` (m) of the tag centre, ``--image`` is the photo with the tags::

    dictionary: DICT_4X4_50   # optional
    markers: {3: [0.0, 0.0], 7: [1.0, 0.0], 11: [1.0, 0.8], 19: [0.0, 0.8]}

The homography (floor m -> image px, scaled so that ``H[2][2] = 1``) goes to the rig's
ROS 2 parameter file, the row-major 9-element ``homography`` parameter, as floats::

    homography: [h11, h12, h13, h21, h22, h23, h31, h32, 1.0]

``--ros-params RIG.yaml`` edits the rig file in place (a round trip: its comments, order and
other keys stay): the homography is written in every section that already sets one
(``/**:``, ``controller_node:``, ``/r1/controller_node:`` ...; each is reported), or under
``/**:`` when none does. A ``sim_robot_node`` section is left alone: its homography is the
simulated camera's truth, not a calibration.

``--output HOMOGRAPHY.yaml`` writes a new file instead, to load after the rig file
(``--params-file RIG.yaml --params-file HOMOGRAPHY.yaml``): its sections
``/**/camera_node:``, ``/**/controller_node:``, ``/**/trajectory_node:`` name the nodes in
any namespace, and a later file's section for a node wins over an earlier one's. It is the
snippet printed. ``--scenario FILE`` writes ``camera: {homography: [[...], [...], [...]]}``
into a scenario file, keeping its other keys (PyYAML: comments are not kept there).

The error of the fit at its own points checks nothing with 4 points (the homography passes
through any 4 exactly) and little with few more: from 5 points on, each point is also
predicted by the fit to the others (leave-one-out), which tests the calibration. Measure 6
or more.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import csv
import io
import os
import sys

import cv2
import numpy as np
from ruamel.yaml import YAML, YAMLError
from ruamel.yaml.comments import CommentedMap, CommentedSeq
from ruamel.yaml.representer import RoundTripRepresenter

from visual_tracking.core.camera import (estimate_homography, HomographyEstimate,
                                         leave_one_out_errors)
from visual_tracking.parameter_files import PARAMETERS_KEY
from visual_tracking.vision.aruco import ArucoMarkerDetector, DEFAULT_DICTIONARY
import yaml

#: The nodes that declare a ``homography`` parameter for the real camera. sim_robot_node
#: declares one too, but it is the simulated camera's TRUE homography, not a calibration.
HOMOGRAPHY_NODES = ('controller_node', 'trajectory_node', 'camera_node')
#: The section every node reads.
WILDCARD_SECTION = '/**'


class CalibrationInputError(ValueError):
    """A calibration input file is missing, unreadable or malformed."""


def _read_text(path: str) -> str:
    try:
        with open(path, encoding='utf-8') as stream:
            return stream.read()
    except OSError as error:
        raise CalibrationInputError(f'cannot read {path}: {error.strerror}') from None


def read_point_pairs(path: str) -> tuple:
    """``(image_points N x 2 px, floor_points N x 2 m)`` from a CSV or YAML file."""
    text = _read_text(path)
    try:
        if path.lower().endswith('.csv'):
            rows = list(csv.DictReader(text.splitlines()))
            if rows and not {'u', 'v', 'x', 'y'} <= set(rows[0]):
                raise CalibrationInputError(f'{path}: CSV header must name u,v,x,y')
            table = [[float(row[key]) for key in 'uvxy'] for row in rows]
        else:
            entries = yaml.safe_load(text)
            if isinstance(entries, dict) and 'points' in entries:
                entries = entries['points']
            if not isinstance(entries, list):
                raise CalibrationInputError(f'{path}: expected a list of point pairs')
            table = [[float(entry[key]) for key in 'uvxy'] if isinstance(entry, dict)
                     else [float(value) for value in entry] for entry in entries]
    except (KeyError, TypeError, ValueError, yaml.YAMLError) as error:
        if isinstance(error, CalibrationInputError):
            raise
        raise CalibrationInputError(f'{path}: malformed point pairs ({error})') from None
    points = np.array(table, dtype=float)
    if points.ndim != 2 or points.shape[1] != 4 or not np.all(np.isfinite(points)):
        raise CalibrationInputError(f'{path}: every point pair needs 4 finite numbers u,v,x,y')
    return points[:, :2], points[:, 2:]


def aruco_point_pairs(markers_path: str, image_path: str) -> tuple:
    """Image centres of the tags in the photo paired with their floor positions."""
    try:
        spec = yaml.safe_load(_read_text(markers_path))
    except yaml.YAMLError as error:
        raise CalibrationInputError(f'{markers_path}: not valid YAML ({error})') from None
    if not isinstance(spec, dict):
        raise CalibrationInputError(f'{markers_path}: expected a mapping')
    markers = spec.get('markers', spec)
    dictionary = spec.get('dictionary', DEFAULT_DICTIONARY)
    try:
        floor = {int(key): [float(value) for value in position]
                 for key, position in markers.items() if key != 'dictionary'}
    except (AttributeError, TypeError, ValueError):
        raise CalibrationInputError(f'{markers_path}: markers must map id -> [x, y]') from None
    if any(len(position) != 2 for position in floor.values()):
        raise CalibrationInputError(f'{markers_path}: marker positions must be [x, y]')
    image = cv2.imread(image_path, cv2.IMREAD_COLOR)
    if image is None:
        raise CalibrationInputError(f'cannot read image {image_path}')
    image_points, floor_points, missing = [], [], []
    for marker_id, position in sorted(floor.items()):
        detection = ArucoMarkerDetector(dictionary, marker_id).detect(image)
        if detection.found:
            image_points.append(detection.position)
            floor_points.append(position)
        else:
            missing.append(marker_id)
    if missing:
        print(f'vt-calibrate: tags not found in the image: {missing}', file=sys.stderr)
    return np.array(image_points).reshape(-1, 2), np.array(floor_points).reshape(-1, 2)


def normalised(homography: np.ndarray) -> np.ndarray:
    """Scale ``H`` to ``H[2][2] = 1`` unless that flips its sign (floor origin behind camera)."""
    return homography / homography[2, 2] if homography[2, 2] > 0 else homography


def _row_major(homography: np.ndarray) -> list[float]:
    return [float(value) for value in normalised(homography).ravel()]


def ros_parameters(homography: np.ndarray) -> dict:
    """
    Return the file ``--output`` writes: ``{'/**/NODE': {'ros__parameters': {'homography'}}}``.

    One section per node of :data:`HOMOGRAPHY_NODES`, in any namespace: loaded after the rig
    file, it replaces the homography wherever the rig file sets it for these nodes.
    """
    # A list per node: one shared list would be dumped as a YAML anchor and aliases.
    return {f'/**/{node}': {PARAMETERS_KEY: {'homography': _row_major(homography)}}
            for node in HOMOGRAPHY_NODES}


def _dump(content: dict) -> str:
    # Flow style for lists only: ``homography: [...]`` as in the shipped rig files.
    return yaml.safe_dump(content, sort_keys=False, default_flow_style=None)


def _load_mapping(path: str) -> dict:
    """Read the mapping in the YAML file at ``path``; ``{}`` if there is no such file."""
    if not os.path.exists(path):
        return {}
    try:
        content = yaml.safe_load(_read_text(path)) or {}
    except yaml.YAMLError as error:
        raise CalibrationInputError(f'{path}: not valid YAML ({error})') from None
    if not isinstance(content, dict):
        raise CalibrationInputError(f'{path}: expected a mapping')
    return content


def _write_text(path: str, text: str) -> None:
    try:
        with open(path, 'w', encoding='utf-8') as stream:
            stream.write(text)
    except OSError as error:
        raise CalibrationInputError(f'cannot write {path}: {error.strerror}') from None


def write_homography(path: str, homography: np.ndarray) -> None:
    """Set ``camera.homography`` in the scenario file at ``path``, keeping its other keys."""
    content = _load_mapping(path)
    if not isinstance(content.get('camera', {}), dict):
        raise CalibrationInputError(f'{path}: expected a mapping with a camera mapping')
    content.setdefault('camera', {})['homography'] = [[float(value) for value in row]
                                                      for row in normalised(homography)]
    _write_text(path, yaml.safe_dump(content, sort_keys=False))


def write_homography_file(path: str, homography: np.ndarray) -> None:
    """
    Write the file to load after the rig file (:func:`ros_parameters`) at ``path``.

    An existing file is replaced only when it holds homographies and nothing else (an
    earlier output): anything more, a rig file given by mistake, is refused.
    """
    content = _load_mapping(path)
    others = [f"'{section}:'" for section, parameters in content.items()
              if not (isinstance(parameters, dict) and list(parameters) == [PARAMETERS_KEY]
                      and isinstance(parameters[PARAMETERS_KEY], dict)
                      and set(parameters[PARAMETERS_KEY]) <= {'homography'})]
    if others:
        raise CalibrationInputError(
            f'{path} holds more than homographies ({", ".join(others)}): not overwritten. '
            'To edit a rig file in place use --ros-params; a scenario file takes --scenario')
    _write_text(path, _dump(ros_parameters(homography)))


def _round_trip() -> YAML:
    """Return a ruamel.yaml round trip that keeps comments, order and quotes of the file."""
    round_trip = YAML()
    round_trip.preserve_quotes = True
    round_trip.width = 4096  # a wrapped flow list would leave trailing spaces

    def represent_float(representer: RoundTripRepresenter, value: float):
        # repr is exact; 1e-05 would be a string to YAML 1.1 readers (PyYAML): write 1.0e-05.
        text = repr(value)
        if 'e' in text and '.' not in text:
            text = text.replace('e', '.0e')
        return representer.represent_scalar('tag:yaml.org,2002:float', text)

    round_trip.representer.add_representer(float, represent_float)
    return round_trip


def _parameter_sections(node: object, prefix: str = '') -> list[tuple[str, CommentedMap]]:
    """
    Every ``(section key, ros__parameters mapping)`` of a ROS 2 parameter file, in order.

    As rcl reads it: the namespace may also be written as enclosing mappings (``r1:
    controller_node: ros__parameters:``), whose keys are joined with ``/``.
    """
    if not isinstance(node, CommentedMap):
        return []
    found = []
    for key, value in node.items():
        if key == PARAMETERS_KEY:
            if prefix and isinstance(value, CommentedMap):
                found.append((prefix, value))
        else:
            found += _parameter_sections(value, f'{prefix}/{key}' if prefix else str(key))
    return found


def _set_homography(parameters: CommentedMap, row_major: list[float]) -> None:
    """Replace the ``homography`` value in place: its comments and flow style stay."""
    current = parameters.get('homography')
    if isinstance(current, CommentedSeq):
        current[:] = row_major
    else:
        values = CommentedSeq(row_major)
        values.fa.set_flow_style()
        parameters['homography'] = values


def write_ros_parameters(path: str, homography: np.ndarray) -> list[str]:
    """
    Write the homography into the ROS 2 parameter file at ``path``, in place.

    Every section that sets ``homography`` gets the new value (but ``sim_robot_node``'s,
    the simulated camera's truth); when none does, it goes under ``/**:`` (for every node).
    The rest of the file, comments included, is kept. Returns one line per section written.
    """
    if not os.path.exists(path):
        raise CalibrationInputError(
            f'{path} does not exist: --ros-params edits a rig file in place (copy '
            'config/real_rig_template.yaml first), --output writes a new file')
    round_trip = _round_trip()
    try:
        content = round_trip.load(_read_text(path))
    except YAMLError as error:
        raise CalibrationInputError(f'{path}: not valid YAML ({error})') from None
    if content is None:
        content = CommentedMap()
    if not isinstance(content, CommentedMap):
        raise CalibrationInputError(f'{path}: expected a mapping of sections')
    row_major = _row_major(homography)
    calibrated, report = [], []
    for section, parameters in _parameter_sections(content):
        if 'homography' not in parameters:
            continue
        if section.rstrip('/').rsplit('/', 1)[-1] == 'sim_robot_node':
            report.append(f"left section '{section}:' alone: sim_robot_node's homography is "
                          'the simulated camera, not a calibration')
        else:
            calibrated.append((section, parameters))
    if calibrated:
        for section, parameters in calibrated:
            _set_homography(parameters, row_major)
            report.append(f"homography written to {path}, section '{section}:'")
    else:
        shared = content.get(WILDCARD_SECTION)
        if shared is None:
            shared = CommentedMap({PARAMETERS_KEY: CommentedMap()})
            content.insert(0, WILDCARD_SECTION, shared)
        parameters = shared.get(PARAMETERS_KEY) if isinstance(shared, CommentedMap) else None
        if parameters is None and isinstance(shared, CommentedMap):
            parameters = shared[PARAMETERS_KEY] = CommentedMap()
        if not isinstance(parameters, CommentedMap):
            raise CalibrationInputError(
                f"{path}: section '{WILDCARD_SECTION}:' must map {PARAMETERS_KEY} to a mapping")
        _set_homography(parameters, row_major)
        report.append(f"homography written to {path}, section '{WILDCARD_SECTION}:' (no "
                      'section set one: this one is read by every node)')
    stream = io.StringIO()
    round_trip.dump(content, stream)
    _write_text(path, stream.getvalue())
    return report


def print_fit(image_points: np.ndarray, floor_points: np.ndarray,
              estimate: HomographyEstimate) -> None:
    """Print each point's error, the RMS, and from 5 points on the leave-one-out errors."""
    count = len(image_points)
    left_out = leave_one_out_errors(image_points, floor_points) if count >= 5 else None
    header = f'{"u px":>10}{"v px":>10}{"x m":>9}{"y m":>9}{"error px":>10}'
    print(header + (f'{"left out px":>13}' if left_out is not None else ''))
    for index, ((u, v), (x, y), error) in enumerate(zip(image_points, floor_points,
                                                        estimate.reprojection_errors)):
        row = f'{u:>10.2f}{v:>10.2f}{x:>9.3f}{y:>9.3f}{error:>10.3f}'
        print(row + (f'{left_out[index]:>13.3f}' if left_out is not None else ''))
    if count == 4:
        print('reprojection error: not a check with 4 points (a homography passes through any '
              '4 exactly, so it is always 0); measure 6 or more points')
        return
    print(f'RMS reprojection error: {estimate.rms_error:.4f} px over {count} points')
    finite = left_out[np.isfinite(left_out)]
    if len(finite):
        print(f'leave-one-out RMS error: {np.sqrt(np.mean(finite ** 2)):.4f} px over '
              f'{len(finite)} points (each point predicted by the fit to the others)')
    if len(finite) < count:
        print(f'leave-one-out: {count - len(finite)} points (nan) not predicted: the others '
              'alone determine no homography')
    if count < 6:
        print(f'{count} points check little: measure 6 or more')


def main(argv: Sequence[str] | None = None) -> int:
    """Fit, report and optionally save the homography; 0 on success, 2 on bad input."""
    parser = argparse.ArgumentParser(prog='vt-calibrate',
                                     description=__doc__.strip().splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--points', metavar='FILE', help='CSV or YAML of u,v,x,y pairs')
    source.add_argument('--aruco', metavar='FILE', help='YAML: tag id -> floor [x, y] (m)')
    parser.add_argument('--image', help='photo of the ArUco tags (with --aruco)')
    parser.add_argument('--ros-params', metavar='RIG.yaml',
                        help='ROS 2 parameter file to write the homography into, in place')
    parser.add_argument('--output', metavar='HOMOGRAPHY.yaml',
                        help='new ROS 2 parameter file with the homography, to load after '
                             'the rig file')
    parser.add_argument('--scenario', metavar='SCENARIO.yaml',
                        help='scenario file to write camera.homography into')
    args = parser.parse_args(argv)
    if args.aruco and not args.image:
        parser.error('--aruco needs --image')
    try:
        if args.points:
            image_points, floor_points = read_point_pairs(args.points)
        else:
            image_points, floor_points = aruco_point_pairs(args.aruco, args.image)
        estimate = estimate_homography(image_points, floor_points)
    except ValueError as error:
        print(f'vt-calibrate: error: {error}', file=sys.stderr)
        return 2
    print_fit(image_points, floor_points, estimate)
    print('# ROS 2 parameters (floor m -> image px, row-major), to load after the rig file:')
    print(_dump(ros_parameters(estimate.homography)), end='')
    try:
        if args.scenario:
            write_homography(args.scenario, estimate.homography)
            print(f'homography written to {args.scenario} (camera.homography)')
        if args.output:
            write_homography_file(args.output, estimate.homography)
            print(f'homography written to {args.output}: load it after the rig file '
                  f'(--params-file RIG.yaml --params-file {args.output})')
        if args.ros_params:
            for line in write_ros_parameters(args.ros_params, estimate.homography):
                print(line)
    except CalibrationInputError as error:
        print(f'vt-calibrate: error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
