"""
camera_node with ``robots``: one node, one frame, one pose per robot on ``N/marker_pose``.

Against the rendered markers' true positions; and the ``robots`` parameter's validation:
invalid or repeated names, and two robots that would take the same marker.
"""

import array

from geometry_msgs.msg import PoseWithCovarianceStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from sensor_msgs.msg import Image

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.parameters import check_robot_names
from visual_tracking.vision.image_conversion import bgr_to_image_fields
from visual_tracking.vision.render import DiscMarker, SceneRenderer

pytestmark = pytest.mark.ros(domain_id=122)

HOMOGRAPHY = [249.5670992, 94.11764706, 320.0, 0.0, -105.8823529, 416.4705882,
              0.0, 0.2941176471, 1.0]
#: name: (BGR disc colour, HSV min, HSV max, floor pose)
TEAM = {
    'r1': ((40, 40, 210), [170, 120, 60], [8, 255, 255], (-0.3, 0.5, 0.0)),
    'r2': ((40, 200, 40), [45, 120, 60], [80, 255, 255], (0.0, 0.8, 0.0)),
    'r3': ((210, 80, 40), [100, 120, 60], [130, 255, 255], (0.3, 0.4, 0.0)),
}


def _team_parameters(team=TEAM):
    parameters = [Parameter('robots', value=list(team))]
    for name, (_, low, high, _) in team.items():
        parameters += [Parameter(f'{name}.hsv_min', value=low),
                       Parameter(f'{name}.hsv_max', value=high)]
    return parameters


def _frame():
    renderer = SceneRenderer(np.reshape(HOMOGRAPHY, (3, 3)), blur_sigma_px=0.7)
    scene = renderer.render_scene([(pose, DiscMarker(colour_bgr=colour))
                                   for colour, _, _, pose in TEAM.values()])
    fields = bgr_to_image_fields(scene.image)
    message = Image(**dict(fields, data=array.array('B', fields['data'])))
    message.header.stamp.sec = 7
    return message, {name: truth.patch_centroid_px for name, truth in zip(TEAM, scene.truths)}


def _run(session, parameters):
    camera = session.add(CameraNode(context=session.context, parameter_overrides=parameters))
    probe = session.add(rclpy.create_node('probe', context=session.context))
    images = probe.create_publisher(Image, 'image_raw', 10)
    poses = {}
    for name in TEAM:
        probe.create_subscription(PoseWithCovarianceStamped, f'{name}/marker_pose',
                                  lambda message, name=name: poses.setdefault(name, message),
                                  10)
    message, truths = _frame()
    for _ in range(20):
        images.publish(message)
        if session.spin_until(lambda: camera.frames > 0, timeout=0.5):
            break
    session.spin_until(lambda: False, timeout=0.3)
    return camera, poses, truths


def test_each_robot_is_published_on_its_own_topic(ros_session):
    camera, poses, truths = _run(ros_session, _team_parameters())
    assert sorted(poses) == sorted(TEAM)
    for name, pose in poses.items():
        found = np.array([pose.pose.pose.position.x, pose.pose.pose.position.y])
        assert np.linalg.norm(found - truths[name]) < 0.3, name
        assert pose.header.stamp.sec == 7


def test_a_robot_override_applies_to_that_robot_only(ros_session):
    parameters = _team_parameters() + [Parameter('r2.min_area_px', value=1e6),
                                       Parameter('r2.max_area_px', value=1e7)]
    camera, poses, _ = _run(ros_session, parameters)
    assert sorted(poses) == ['r1', 'r3']
    assert any(reason.startswith('r2/') for reason in camera.misses)
    assert camera.parameters['r1.min_area_px'] is None  # unset: min_area_px applies


@pytest.mark.parametrize('names, reason', [
    (['r1', 'r1'], 'r1 given more than once'), (['1robot'], "'1robot' is not a valid ROS name"),
    (['r/1'], 'not a valid ROS name'), ([''], 'not a valid ROS name')])
def test_bad_robot_names_are_refused(ros_session, names, reason):
    assert reason in check_robot_names(names)
    with pytest.raises(ValueError, match=reason):
        CameraNode(context=ros_session.context,
                   parameter_overrides=[Parameter('robots', value=names)])


def test_two_robots_with_one_marker_are_refused_with_both_names(ros_session):
    team = dict(TEAM, r3=TEAM['r1'])
    with pytest.raises(ValueError, match="'r1' and 'r3'"):
        CameraNode(context=ros_session.context, parameter_overrides=_team_parameters(team))


def test_without_robots_the_topic_is_marker_pose(ros_session):
    camera = ros_session.add(CameraNode(context=ros_session.context))
    topics = {publisher.topic_name for publisher in camera.publishers}
    assert '/marker_pose' in topics and not any(name.startswith('/r1') for name in topics)
    assert camera.robots == []
