"""
vt-calibrate on temporary files: exact synthetic points, degenerate sets, tags.

The tool needs no ROS; the two tests that check its output against the nodes import them
(and so rclpy) inside, marked ``ros``.
"""

import shutil

import numpy as np
import pytest

from visual_tracking.core.camera import (estimate_homography, homography_from_camera,
                                         intrinsic_matrix)
from visual_tracking.nodes.unknown_parameters import check_node_parameters
from visual_tracking.paths import config_file
from visual_tracking.tools.calibrate import HOMOGRAPHY_NODES, main
from visual_tracking.vision.render import ArucoMarker, SceneRenderer
import yaml

INTRINSICS = intrinsic_matrix(600.0, 600.0, 320.0, 240.0)
TRUE_H = homography_from_camera(INTRINSICS, [0.2, -1.3, 2.3], [0.0, 0.0, 0.0])
FLOOR = np.array([[-0.6, -0.4], [0.6, -0.4], [0.6, 0.5], [-0.6, 0.5], [0.1, 0.05]])


def _image_points(floor):
    homogeneous = np.column_stack([floor, np.ones(len(floor))]) @ TRUE_H.T
    return homogeneous[:, :2] / homogeneous[:, 2:]


def _same_up_to_scale(estimate):
    estimate = np.asarray(estimate) / np.linalg.norm(estimate)
    return np.allclose(estimate, TRUE_H / np.linalg.norm(TRUE_H), atol=1e-7)


def _points_csv(tmp_path):
    points = tmp_path / 'points.csv'
    rows = ['u,v,x,y'] + [','.join(repr(float(value)) for value in (*uv, *xy))
                          for uv, xy in zip(_image_points(FLOOR), FLOOR)]
    points.write_text('\n'.join(rows) + '\n')
    return points


def test_csv_points_recover_h_and_keep_other_keys(tmp_path, capsys):
    points = _points_csv(tmp_path)
    rig = tmp_path / 'rig.yaml'
    rig.write_text(yaml.safe_dump({'camera': {'rate_hz': 30.0}, 'robot': {'wheel_m': 0.3}}))
    assert main(['--points', str(points), '--output', str(rig)]) == 0
    output = capsys.readouterr().out
    assert 'RMS reprojection error: 0.0000 px over 5 points' in output
    content = yaml.safe_load(rig.read_text())
    assert content['robot'] == {'wheel_m': 0.3} and content['camera']['rate_hz'] == 30.0
    assert content['camera']['homography'][2][2] == pytest.approx(1.0)
    assert _same_up_to_scale(content['camera']['homography'])


def test_yaml_points_to_new_file(tmp_path):
    points = tmp_path / 'points.yaml'
    pairs = [{'u': float(u), 'v': float(v), 'x': float(x), 'y': float(y)}
             for (u, v), (x, y) in zip(_image_points(FLOOR), FLOOR)]
    points.write_text(yaml.safe_dump(pairs))
    rig = tmp_path / 'new_rig.yaml'
    assert main(['--points', str(points), '--output', str(rig)]) == 0
    assert _same_up_to_scale(yaml.safe_load(rig.read_text())['camera']['homography'])


@pytest.mark.parametrize('floor, reason', [
    (np.array([[0.0, 0.0], [0.2, 0.0], [0.4, 0.0], [0.6, 0.0], [0.0, 0.3]]), 'degenerate'),
    (np.array([[0.0, 0.0], [0.2, 0.0], [0.2, 0.3], [0.2, 0.3]]), 'duplicated'),
    (FLOOR[:3], 'at least 4'),
])
def test_degenerate_sets_exit_nonzero_with_reason(tmp_path, capsys, floor, reason):
    points = tmp_path / 'points.yaml'
    points.write_text(yaml.safe_dump([[*map(float, uv), *map(float, xy)]
                                      for uv, xy in zip(_image_points(floor), floor)]))
    assert main(['--points', str(points)]) == 2
    assert reason in capsys.readouterr().err


def test_user_mistakes_exit_nonzero_without_traceback(tmp_path, capsys):
    assert main(['--points', str(tmp_path / 'missing.csv')]) == 2
    bad = tmp_path / 'bad.csv'
    bad.write_text('a,b\n1,2\n')
    assert main(['--points', str(bad)]) == 2
    assert 'u,v,x,y' in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        main(['--aruco', str(bad)])
    assert stop.value.code != 0


def test_aruco_tags_at_known_floor_positions(tmp_path, capsys):
    import cv2
    renderer = SceneRenderer(TRUE_H, texture_amplitude=0.0, seed=1)
    positions = {3: (-0.5, -0.3), 7: (0.5, -0.3), 11: (0.5, 0.4), 19: (-0.5, 0.4)}
    composite = renderer.background.copy()
    for marker_id, (x, y) in positions.items():
        image = renderer.render((x, y, 0.3), ArucoMarker(0.12, marker_id)).image
        changed = np.any(image != renderer.background, axis=2)
        composite[changed] = image[changed]
    photo = tmp_path / 'tags.png'
    cv2.imwrite(str(photo), composite)
    markers = tmp_path / 'markers.yaml'
    markers.write_text(yaml.safe_dump({'dictionary': 'DICT_4X4_50',
                                       'markers': {k: list(v) for k, v in positions.items()}}))
    rig = tmp_path / 'rig.yaml'
    assert main(['--aruco', str(markers), '--image', str(photo), '--output', str(rig)]) == 0
    estimate = np.array(yaml.safe_load(rig.read_text())['camera']['homography'])
    # Tag centres are found to ~0.2 px: compare the mapped points, not the matrices.
    probe = np.array([[0.0, 0.0, 1.0], [0.3, 0.2, 1.0]])
    mapped = probe @ estimate.T
    np.testing.assert_allclose(mapped[:, :2] / mapped[:, 2:], _image_points(probe[:, :2]),
                               atol=1.0)
    assert 'RMS reprojection error' in capsys.readouterr().out


def _homographies(parameters):
    return {node: section['ros__parameters']['homography']
            for node, section in parameters.items()}


def test_ros_params_file_holds_the_row_major_homography_as_floats(tmp_path, capsys):
    points, params = _points_csv(tmp_path), tmp_path / 'homography.yaml'
    scenario = tmp_path / 'scenario.yaml'
    assert main(['--points', str(points), '--ros-params', str(params),
                 '--output', str(scenario)]) == 0
    written = _homographies(yaml.safe_load(params.read_text()))
    assert list(written) == list(HOMOGRAPHY_NODES)
    estimate = estimate_homography(_image_points(FLOOR), FLOOR).homography
    row_major = (estimate / estimate[2, 2]).ravel()
    matrix = np.ravel(yaml.safe_load(scenario.read_text())['camera']['homography'])
    for values in written.values():
        # rclpy's typing is strict: a 1 (int) in a float array is refused.
        assert len(values) == 9 and all(type(value) is float for value in values)
        np.testing.assert_allclose(values, row_major, rtol=1e-12)
        assert values == matrix.tolist()
    # The printed snippet is the file's content, ready to paste.
    output = capsys.readouterr().out
    snippet = output.split('# ROS 2 parameters')[1].split('homography written')[0]
    assert _homographies(yaml.safe_load(snippet.split('\n', 1)[1])) == written


def test_ros_params_replace_only_the_homographies_of_an_existing_file(tmp_path, capsys):
    rig = tmp_path / 'rig.yaml'
    shutil.copy(config_file('real_rig_template.yaml'), rig)
    before = yaml.safe_load(rig.read_text())
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(rig)]) == 0
    after = yaml.safe_load(rig.read_text())
    assert list(after) == list(before)
    for node in before:
        old, new = before[node]['ros__parameters'], after[node]['ros__parameters']
        assert list(new) == list(old)
        assert {k: v for k, v in new.items() if k != 'homography'} == {
            k: v for k, v in old.items() if k != 'homography'}
        assert _same_up_to_scale(np.reshape(new['homography'], (3, 3)))
    rig.write_text('controller_node: [1, 2]\n')
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(rig)]) == 2
    assert 'controller_node must map ros__parameters' in capsys.readouterr().err


@pytest.mark.ros
def test_homography_parameter_specs_match_the_nodes():
    from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS
    from visual_tracking.nodes.controller_node import CONTROLLER_PARAMETERS
    for specs in (CAMERA_PARAMETERS, CONTROLLER_PARAMETERS):
        spec = {spec.name: spec for spec in specs}['homography']
        assert spec.length == 9 and all(type(value) is float for value in spec.default)


@pytest.mark.ros(domain_id=78)
def test_nodes_started_with_the_file_take_its_homography(tmp_path, ros_session):
    from visual_tracking.nodes.camera_node import CameraNode
    from visual_tracking.nodes.controller_node import ControllerNode
    from visual_tracking.nodes.trajectory_node import TrajectoryNode
    params = tmp_path / 'homography.yaml'
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(params)]) == 0
    written = _homographies(yaml.safe_load(params.read_text()))
    cli_args = ['--ros-args', '--params-file', str(params)]
    for node_class in (ControllerNode, TrajectoryNode, CameraNode):
        node = ros_session.add(node_class(context=ros_session.context, cli_args=cli_args))
        check_node_parameters(node, [], cli_args)  # raises on an undeclared name
        assert list(node.get_parameter('homography').value) == written[node.get_name()]
    assert {node.get_name() for node in ros_session.nodes} == set(HOMOGRAPHY_NODES)
