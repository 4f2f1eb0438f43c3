"""
What controller_node reads from a ``marker_pose``'s covariance (ROS messages, no DDS).

The position variance scales the camera's variances against the filter's ``N`` (see
:meth:`~visual_tracking.core.controller.VisualServoController.observe_heading`): camera_node
and sim_robot_node write it on u and v (``marker_pose_message``), and anything else that
publishes a ``marker_pose`` may write nonsense there.
"""

import math

import pytest
from visual_tracking.nodes.messages import (heading_from_pose, marker_pose_message,
                                            position_variance_from_pose, seconds_to_stamp)

pytestmark = pytest.mark.ros


def test_the_position_variance_is_the_one_camera_node_writes():
    message = marker_pose_message(seconds_to_stamp(1.0), 'camera', (100.0, 200.0), 0.25,
                                  0.3, 0.05 ** 2)
    assert position_variance_from_pose(message) == 0.25
    assert heading_from_pose(message, 0.1) == pytest.approx((0.3, 0.05 ** 2), abs=1e-12)


def test_u_and_v_variances_are_averaged():
    message = marker_pose_message(seconds_to_stamp(1.0), 'camera', (100.0, 200.0), 0.25,
                                  None, 1e9)
    message.pose.covariance[7] = 0.75
    assert position_variance_from_pose(message) == 0.5


@pytest.mark.parametrize('variance', [0.0, -0.25, math.nan, math.inf, 1e308])
def test_a_position_variance_that_is_no_positive_number_is_unknown(variance):
    message = marker_pose_message(seconds_to_stamp(1.0), 'camera', (100.0, 200.0), 0.25,
                                  None, 1e9)
    message.pose.covariance[0] = message.pose.covariance[7] = variance
    expected = None if variance != 1e308 else 1e308
    assert position_variance_from_pose(message) == expected
