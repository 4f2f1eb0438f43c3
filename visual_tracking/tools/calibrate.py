"""
vt-calibrate: floor -> image homography from point pairs or ArUco tags, into the rig's files.

Point pairs: ``--points FILE``, a CSV with the header ``u,v,x,y`` (px, px, m, m) or a YAML
list of ``{u, v, x, y}`` mappings (or ``[u, v, x, y]`` rows). ArUco: ``--aruco FILE`` maps
tag id -> floor ``[x, y]`` (m) of the tag centre, ``--image`` is the photo with the tags::

    dictionary: DICT_4X4_50   # optional
    markers: {3: [0.0, 0.0], 7: [1.0, 0.0], 11: [1.0, 0.8], 19: [0.0, 0.8]}

The homography (floor m -> image px, scaled so that ``H[2][2] = 1``) is printed as a ROS 2
parameter snippet: the row-major 9-element ``homography`` of every node that declares one
(:data:`HOMOGRAPHY_NODES`), as floats (rclpy refuses ``1`` for a float array)::

    controller_node:
      ros__parameters:
        homography: [h11, h12, h13, h21, h22, h23, h31, h32, 1.0]

``--ros-params OUT.yaml`` writes that snippet; load it after the rig's own file (``--ros-args
--params-file rig.yaml --params-file OUT.yaml``: the later file wins). ``--output`` writes
``camera: {homography: [[...], [...], [...]]}`` into a scenario file. An existing file keeps
its other keys (YAML comments are not preserved).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import csv
import os
import sys

import cv2
import numpy as np

from visual_tracking.core.camera import estimate_homography
from visual_tracking.vision.aruco import ArucoMarkerDetector
import yaml

#: The nodes that declare a ``homography`` parameter for the real camera. sim_robot_node
#: declares one too, but it is the simulated camera's TRUE homography, not a calibration.
HOMOGRAPHY_NODES = ('controller_node', 'trajectory_node', 'camera_node')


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
    dictionary = spec.get('dictionary', 'DICT_4X4_50')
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


def ros_parameters(homography: np.ndarray) -> dict:
    """Return ``{node: {'ros__parameters': {'homography': [9 floats, row-major]}}}``."""
    row_major = [float(value) for value in normalised(homography).ravel()]
    # A list per node: one shared list would be dumped as a YAML anchor and aliases.
    return {node: {'ros__parameters': {'homography': list(row_major)}}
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
    """Set ``camera.homography`` in the YAML file at ``path``, keeping its other keys."""
    content = _load_mapping(path)
    if not isinstance(content.get('camera', {}), dict):
        raise CalibrationInputError(f'{path}: expected a mapping with a camera mapping')
    content.setdefault('camera', {})['homography'] = [[float(value) for value in row]
                                                      for row in normalised(homography)]
    _write_text(path, yaml.safe_dump(content, sort_keys=False))


def write_ros_parameters(path: str, homography: np.ndarray) -> None:
    """Set each node's ``homography`` in the ROS 2 parameter file at ``path``, keeping the rest."""
    content = _load_mapping(path)
    for node, section in ros_parameters(homography).items():
        node_section = content.setdefault(node, {})
        parameters = node_section.setdefault('ros__parameters', {}) if isinstance(
            node_section, dict) else None
        if not isinstance(parameters, dict):
            raise CalibrationInputError(f'{path}: {node} must map ros__parameters to a mapping')
        parameters.update(section['ros__parameters'])
    _write_text(path, _dump(content))


def main(argv: Sequence[str] | None = None) -> int:
    """Fit, report and optionally save the homography; 0 on success, 2 on bad input."""
    parser = argparse.ArgumentParser(prog='vt-calibrate', description=__doc__.split('\n')[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--points', metavar='FILE', help='CSV or YAML of u,v,x,y pairs')
    source.add_argument('--aruco', metavar='FILE', help='YAML: tag id -> floor [x, y] (m)')
    parser.add_argument('--image', help='photo of the ArUco tags (with --aruco)')
    parser.add_argument('--output', metavar='SCENARIO_YAML',
                        help='scenario YAML to write camera.homography into')
    parser.add_argument('--ros-params', metavar='OUT.yaml',
                        help='ROS 2 parameter file to write the homography of each node into')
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
    print(f'{"u px":>10}{"v px":>10}{"x m":>9}{"y m":>9}{"error px":>10}')
    for (u, v), (x, y), error in zip(image_points, floor_points, estimate.reprojection_errors):
        print(f'{u:>10.2f}{v:>10.2f}{x:>9.3f}{y:>9.3f}{error:>10.3f}')
    print(f'RMS reprojection error: {estimate.rms_error:.4f} px over {len(image_points)} points')
    print('# ROS 2 parameters (floor m -> image px, row-major):')
    print(_dump(ros_parameters(estimate.homography)), end='')
    try:
        if args.output:
            write_homography(args.output, estimate.homography)
            print(f'homography written to {args.output} (camera.homography)')
        if args.ros_params:
            write_ros_parameters(args.ros_params, estimate.homography)
            print(f'homography written to {args.ros_params} ({", ".join(HOMOGRAPHY_NODES)})')
    except CalibrationInputError as error:
        print(f'vt-calibrate: error: {error}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
