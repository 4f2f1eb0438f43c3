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
    assert main(['--points', str(points), '--scenario', str(rig)]) == 0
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
    assert main(['--points', str(points), '--scenario', str(rig)]) == 0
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
    assert main(['--aruco', str(markers), '--image', str(photo), '--scenario', str(rig)]) == 0
    estimate = np.array(yaml.safe_load(rig.read_text())['camera']['homography'])
    # Tag centres are found to ~0.2 px: compare the mapped points, not the matrices.
    probe = np.array([[0.0, 0.0, 1.0], [0.3, 0.2, 1.0]])
    mapped = probe @ estimate.T
    np.testing.assert_allclose(mapped[:, :2] / mapped[:, 2:], _image_points(probe[:, :2]),
                               atol=1.0)
    assert 'not a check with 4 points' in capsys.readouterr().out


def _homographies(parameters):
    return {node: section['ros__parameters']['homography']
            for node, section in parameters.items()}


def test_output_file_holds_the_row_major_homography_as_floats(tmp_path, capsys):
    points, params = _points_csv(tmp_path), tmp_path / 'homography.yaml'
    scenario = tmp_path / 'scenario.yaml'
    assert main(['--points', str(points), '--output', str(params),
                 '--scenario', str(scenario)]) == 0
    written = _homographies(yaml.safe_load(params.read_text()))
    # In any namespace: a later file's section for the node beats the rig file's.
    assert list(written) == [f'/**/{node}' for node in HOMOGRAPHY_NODES]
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


def test_output_refuses_to_overwrite_a_rig_or_scenario_file(tmp_path, capsys):
    rig = tmp_path / 'rig.yaml'
    shutil.copy(config_file('real_rig_template.yaml'), rig)
    scenario = tmp_path / 'scenario.yaml'
    scenario.write_text('camera: {rate_hz: 30.0}\n')
    for path in (rig, scenario):
        before = path.read_text()
        assert main(['--points', str(_points_csv(tmp_path)), '--output', str(path)]) == 2
        assert 'not overwritten' in capsys.readouterr().err
        assert path.read_text() == before
    # An earlier output (homographies only) is replaced.
    params = tmp_path / 'homography.yaml'
    params.write_text('/**/controller_node:\n  ros__parameters:\n    homography: [1.0]\n')
    assert main(['--points', str(_points_csv(tmp_path)), '--output', str(params)]) == 0
    assert len(_homographies(yaml.safe_load(params.read_text()))) == len(HOMOGRAPHY_NODES)


def _comments(text):
    """Every comment of a YAML text, in order (none of these files has '#' in a value)."""
    return [line[line.index('#'):] for line in text.splitlines() if '#' in line]


def _without_homographies(content):
    return {section: {key: value for key, value in body['ros__parameters'].items()
                      if key != 'homography'} for section, body in content.items()}


def test_ros_params_edit_keeps_every_comment_and_changes_only_the_homographies(
        tmp_path, capsys):
    rig = tmp_path / 'my_rig.yaml'
    shutil.copy(config_file('real_rig_template.yaml'), rig)
    before_text = rig.read_text()
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(rig)]) == 0
    after_text = rig.read_text()
    assert _comments(after_text) == _comments(before_text)
    assert sum('CHANGE' in comment for comment in _comments(after_text)) == 11
    assert len(after_text.splitlines()) == len(before_text.splitlines())
    # Line by line: only the homography lines differ.
    changed = [(old, new) for old, new in zip(before_text.splitlines(), after_text.splitlines())
               if old != new]
    assert [old.split(':')[0].strip() for old, _ in changed] == ['homography'] * 3
    before, after = yaml.safe_load(before_text), yaml.safe_load(after_text)
    assert list(after) == list(before)
    for section in before:
        assert list(after[section]['ros__parameters']) == list(before[section]['ros__parameters'])
        assert _same_up_to_scale(np.reshape(after[section]['ros__parameters']['homography'],
                                            (3, 3)))
    assert _without_homographies(after) == _without_homographies(before)
    output = capsys.readouterr().out
    for section in ('camera_node', 'trajectory_node', 'controller_node'):
        assert f"homography written to {rig}, section '{section}:'" in output


def test_ros_params_write_where_the_file_sets_the_homography(tmp_path, capsys):
    """soccer_rig_3.yaml sets it under '/**:' only: written there, no section added."""
    rig = tmp_path / 'soccer.yaml'
    shutil.copy(config_file('soccer_rig_3.yaml'), rig)
    before = yaml.safe_load(rig.read_text())
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(rig)]) == 0
    after = yaml.safe_load(rig.read_text())
    assert list(after) == list(before)
    assert _same_up_to_scale(np.reshape(after['/**']['ros__parameters']['homography'], (3, 3)))
    assert _without_homographies(after) == _without_homographies(before)
    output = capsys.readouterr().out
    assert [line for line in output.splitlines() if 'section' in line] == [
        f"homography written to {rig}, section '/**:'"]
    # A namespaced node's own value is written too (it beats '/**'); the simulated camera's
    # truth is not a calibration and stays.
    rig.write_text('/**:\n  ros__parameters:\n    homography: [0.0]\n'
                   '/r2/controller_node:\n  ros__parameters:\n    homography: [0.0]  # r2\n'
                   'sim_robot_node:\n  ros__parameters:\n    homography: [2.0]\n')
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(rig)]) == 0
    after = yaml.safe_load(rig.read_text())
    for section in ('/**', '/r2/controller_node'):
        assert _same_up_to_scale(np.reshape(after[section]['ros__parameters']['homography'],
                                            (3, 3)))
    assert after['sim_robot_node']['ros__parameters']['homography'] == [2.0]
    assert '# r2' in rig.read_text()
    output = capsys.readouterr().out
    assert "section '/**:'" in output and "section '/r2/controller_node:'" in output
    assert "left section 'sim_robot_node:' alone" in output


def test_ros_params_without_a_homography_write_it_under_the_wildcard(tmp_path, capsys):
    rig = tmp_path / 'rig.yaml'
    rig.write_text('# my rig\ncontroller_node:\n  ros__parameters:\n    horizon: 5  # keep\n')
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params', str(rig)]) == 0
    after = yaml.safe_load(rig.read_text())
    assert list(after) == ['/**', 'controller_node']
    assert after['controller_node'] == {'ros__parameters': {'horizon': 5}}
    assert _same_up_to_scale(np.reshape(after['/**']['ros__parameters']['homography'], (3, 3)))
    assert _comments(rig.read_text()) == ['# my rig', '# keep']
    assert "section '/**:' (no section set one" in capsys.readouterr().out
    assert main(['--points', str(_points_csv(tmp_path)), '--ros-params',
                 str(tmp_path / 'missing.yaml')]) == 2
    assert 'edits a rig file in place' in capsys.readouterr().err


def _points_file(tmp_path, floor, image):
    points = tmp_path / 'points.yaml'
    points.write_text(yaml.safe_dump([[*map(float, uv), *map(float, xy)]
                                      for uv, xy in zip(image, floor)]))
    return str(points)


def test_four_points_say_the_error_checks_nothing(tmp_path, capsys):
    floor = FLOOR[:4]
    assert main(['--points', _points_file(tmp_path, floor, _image_points(floor) + [
        [0.0, 0.0], [3.0, 0.0], [0.0, -2.0], [1.0, 1.0]])]) == 0
    output = capsys.readouterr().out
    assert 'RMS reprojection error' not in output
    assert 'not a check with 4 points' in output and 'measure 6 or more' in output


def test_leave_one_out_finds_the_displaced_point(tmp_path, capsys):
    """Six exact points, one moved by (3, 4) px: the fit to the other five is the true H."""
    floor = np.vstack([FLOOR, [[0.3, -0.2]]])
    image = _image_points(floor)
    image[2] += [3.0, 4.0]
    assert main(['--points', _points_file(tmp_path, floor, image)]) == 0
    output = capsys.readouterr().out
    header, *rows = output.split('RMS reprojection error')[0].strip().splitlines()
    assert header.split()[-3:] == ['left', 'out', 'px']
    left_out = [float(row.split()[-1]) for row in rows]
    assert left_out[2] == pytest.approx(5.0, abs=1e-6)
    rms = float(output.split('leave-one-out RMS error: ')[1].split()[0])
    assert rms == pytest.approx(np.sqrt(np.mean(np.square(left_out))), abs=1e-3)
    assert 'over 6 points' in output and 'measure 6 or more' not in output


@pytest.mark.ros
def test_homography_parameter_specs_match_the_nodes():
    from visual_tracking.nodes.camera_node import CAMERA_PARAMETERS
    from visual_tracking.nodes.controller_node import CONTROLLER_PARAMETERS
    for specs in (CAMERA_PARAMETERS, CONTROLLER_PARAMETERS):
        spec = {spec.name: spec for spec in specs}['homography']
        assert spec.length == 9 and all(type(value) is float for value in spec.default)


@pytest.mark.ros(domain_id=78)
def test_nodes_started_with_the_file_take_its_homography(tmp_path, ros_session):
    """Loaded after the rig file, the output beats its '/**' and a node's own section."""
    from visual_tracking.nodes.camera_node import CameraNode
    from visual_tracking.nodes.controller_node import ControllerNode
    from visual_tracking.nodes.trajectory_node import TrajectoryNode
    params, own = tmp_path / 'homography.yaml', tmp_path / 'own.yaml'
    assert main(['--points', str(_points_csv(tmp_path)), '--output', str(params)]) == 0
    written = _homographies(yaml.safe_load(params.read_text()))
    own.write_text('/r1/controller_node:\n  ros__parameters:\n    homography: '
                   f'{[float(value) for value in np.eye(3).ravel()]}\n')
    cli_args = ['--ros-args', '--params-file', str(config_file('soccer_rig_3.yaml')),
                '--params-file', str(own), '--params-file', str(params)]
    for node_class, namespace in ((ControllerNode, '/r1'), (TrajectoryNode, '/r1'),
                                  (CameraNode, '/')):
        node = ros_session.add(node_class(context=ros_session.context, cli_args=cli_args,
                                          namespace=namespace))
        check_node_parameters(node, [], cli_args)  # raises on an undeclared name
        assert list(node.get_parameter('homography').value) == written[
            f'/**/{node.get_name()}']
    assert {node.get_name() for node in ros_session.nodes} == set(HOMOGRAPHY_NODES)
