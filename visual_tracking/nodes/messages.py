"""
Packing core values into standard ROS messages and back (no mathematics here).

Pixel-space poses break REP 103's SI rule, as it allows when documented: in ``marker_pose``
``position.x, position.y`` are the image ``u, v`` in px (``z = 0``), the orientation is the
image heading about the optical axis, and the covariance is in px^2 and rad^2.
``floor_pose`` is the same measurement on the floor, in m and rad (REP 103).
"""

from __future__ import annotations

import math
from typing import Optional, TYPE_CHECKING

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import (PoseStamped, PoseWithCovarianceStamped, Quaternion, Transform,
                               Twist)
from nav_msgs.msg import Odometry, Path
import numpy as np
from sensor_msgs.msg import CameraInfo
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from visual_tracking.core.floor_pose import FloorPose
from visual_tracking.core.hermite import HermiteReference
from visual_tracking.vision.camera_info import camera_intrinsics, CameraIntrinsics

if TYPE_CHECKING:  # pragma: no cover - the annotation only: trajectory_node loads no controller
    from visual_tracking.core.supervisor import Estimate

#: Variance (rad^2) reported for a heading the marker does not measure: "unknown".
UNKNOWN_VARIANCE = 1e9
#: ``joint_names`` entry that marks a reference in image coordinates (px).
IMAGE_JOINT = 'image'
#: REP 105's robot body frame; each robot of a team has its own under its namespace.
BASE_FRAME = 'base_link'
#: controller_node's ``tracking_state`` (std_msgs/String, latched) while it turns and creeps
#: the robot onto the end of a reference that came to rest (the supervisor's
#: ``State.FINAL_APPROACH``): a goal is not reached while it lasts, though the robot may
#: stand still between its moves.
SETTLING_STATE = 'final_approach'


def namespaced_frame(namespace: str, frame: str) -> str:
    """
    Return ``frame`` under a node's ``namespace``: ``/r1`` gives ``r1/base_link``.

    tf2 frame ids have no leading slash; the root namespace ``/`` leaves ``frame`` as it is.
    """
    prefix = namespace.strip('/')
    return f'{prefix}/{frame}' if prefix else frame


def heading_from_pose(message: PoseWithCovarianceStamped,
                      max_variance: float) -> tuple[Optional[float], Optional[float]]:
    """
    Return the image heading (rad) of a ``marker_pose`` and its yaw variance (rad^2).

    ``(None, None)`` unless the variance is usable (at most ``max_variance``).
    """
    variance = message.pose.covariance[35]
    if not variance <= max_variance:
        return None, None
    return quaternion_yaw(message.pose.pose.orientation), float(variance)


def position_variance_from_pose(message: PoseWithCovarianceStamped) -> Optional[float]:
    """
    Return the position variance (px^2) a ``marker_pose`` reports: the mean of u's and v's.

    None unless it is a positive finite number (the filter then takes its ``N`` as the
    camera's noise).
    """
    variance = 0.5 * message.pose.covariance[0] + 0.5 * message.pose.covariance[7]
    return float(variance) if math.isfinite(variance) and variance > 0.0 else None


def stamp_to_seconds(stamp: Time) -> float:
    """Convert a ``builtin_interfaces/Time`` to float seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def seconds_to_stamp(seconds: float) -> Time:
    """Float seconds as a ``builtin_interfaces/Time``."""
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def seconds_to_duration(seconds: float) -> Duration:
    """Float seconds as a ``builtin_interfaces/Duration``."""
    nanoseconds = int(round(seconds * 1e9))
    return Duration(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def yaw_quaternion(yaw: float) -> Quaternion:
    """Rotation by ``yaw`` rad about z."""
    return Quaternion(z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def quaternion_yaw(orientation: Quaternion) -> float:
    """Yaw (rad) of a quaternion (rotation about z)."""
    return math.atan2(2.0 * (orientation.w * orientation.z + orientation.x * orientation.y),
                      1.0 - 2.0 * (orientation.y ** 2 + orientation.z ** 2))


def _planar_pose(target, position: tuple[float, float], position_covariance: np.ndarray,
                 heading: Optional[float], heading_variance: float) -> None:
    """
    Fill ``target`` (a geometry_msgs/PoseWithCovariance) with a pose on a plane.

    z, roll and pitch, and a heading that is None, are unknown: yaw 0 with
    ``UNKNOWN_VARIANCE``; ``position_covariance`` is the 2x2 of x, y.
    """
    target.pose.position.x = float(position[0])
    target.pose.position.y = float(position[1])
    target.pose.orientation = yaw_quaternion(heading if heading is not None else 0.0)
    covariance = np.zeros((6, 6))
    covariance[:2, :2] = position_covariance
    covariance[2, 2] = covariance[3, 3] = covariance[4, 4] = UNKNOWN_VARIANCE
    covariance[5, 5] = heading_variance if heading is not None else UNKNOWN_VARIANCE
    target.covariance = covariance.ravel().tolist()


def marker_pose_message(stamp: Time, frame_id: str, image_point: tuple[float, float],
                        position_variance: float, heading: Optional[float],
                        heading_variance: float) -> PoseWithCovarianceStamped:
    """``marker_pose``: image position (px) and, if measured, image heading (rad)."""
    message = PoseWithCovarianceStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    _planar_pose(message.pose, image_point, position_variance * np.eye(2), heading,
                 heading_variance)
    return message


def floor_pose_message(stamp: Time, frame_id: str, pose: FloorPose) -> PoseWithCovarianceStamped:
    """``floor_pose``: floor position (m) and, if measured, floor heading (rad), REP 103."""
    message = PoseWithCovarianceStamped()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    heading_variance = pose.heading_variance
    _planar_pose(message.pose, pose.position, pose.covariance, pose.heading,
                 UNKNOWN_VARIANCE if heading_variance is None else heading_variance)
    return message


def odometry_message(stamp: Time, frame_id: str, child_frame_id: str,
                     estimate: Estimate) -> Odometry:
    """
    ``odometry``: the estimated floor pose (m, rad) with its covariance, and the command applied.

    The heading has no estimated variance: its entry is 0 (not estimated); a heading not
    known at all (a resting robot whose marker gives none) is yaw 0 with ``UNKNOWN_VARIANCE``,
    as in ``marker_pose``. The twist (in the body frame) is the command ``(v, omega)`` the
    robot was told, not a measurement: its covariance is left zero.
    """
    message = Odometry()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    message.child_frame_id = child_frame_id
    pose = estimate.floor
    _planar_pose(message.pose, pose.position, pose.covariance, pose.heading, 0.0)
    message.twist.twist.linear.x = float(estimate.linear_velocity)
    message.twist.twist.angular.z = float(estimate.angular_velocity)
    return message


def reference_message(reference, knots: np.ndarray, start: Optional[Time],
                      frame_id: str) -> MultiDOFJointTrajectory:
    """
    Sample the reference at ``knots`` (s): positions px, velocities px/s, accel px/s^2.

    ``header.stamp`` is the time at which ``t = 0`` of the reference is (zero: not started).
    """
    positions, velocities, accelerations = reference.evaluate(knots)
    message = MultiDOFJointTrajectory()
    message.header.frame_id = frame_id
    if start is not None:
        message.header.stamp = start
    message.joint_names = [IMAGE_JOINT]
    for time, position, velocity, acceleration in zip(knots, positions, velocities,
                                                      accelerations):
        point = MultiDOFJointTrajectoryPoint()
        transform = Transform()
        transform.translation.x, transform.translation.y = float(position[0]), float(position[1])
        transform.rotation.w = 1.0
        point.transforms = [transform]
        twist, accel = Twist(), Twist()
        twist.linear.x, twist.linear.y = float(velocity[0]), float(velocity[1])
        accel.linear.x, accel.linear.y = float(acceleration[0]), float(acceleration[1])
        point.velocities = [twist]
        point.accelerations = [accel]
        point.time_from_start = seconds_to_duration(float(time))
        message.points.append(point)
    return message


def reference_from_message(message: MultiDOFJointTrajectory) -> HermiteReference:
    """Rebuild the reference from :func:`reference_message`; ``ValueError`` if malformed."""
    if list(message.joint_names) != [IMAGE_JOINT]:
        raise ValueError(f'reference joint_names must be [{IMAGE_JOINT!r}], '
                         f'got {list(message.joint_names)}')
    rows = []
    for index, point in enumerate(message.points):
        if not (len(point.transforms) == len(point.velocities) == len(point.accelerations) == 1):
            raise ValueError(f'reference point {index} needs one transform, velocity and '
                             'acceleration')
        rows.append((point.time_from_start.sec + point.time_from_start.nanosec * 1e-9,
                     point.transforms[0].translation.x, point.transforms[0].translation.y,
                     point.velocities[0].linear.x, point.velocities[0].linear.y,
                     point.accelerations[0].linear.x, point.accelerations[0].linear.y))
    if len(rows) < 2:
        raise ValueError('reference needs at least 2 points')
    table = np.array(rows)
    return HermiteReference(table[:, 0], table[:, 1:3], table[:, 3:5], table[:, 5:7])


def reference_start(message: MultiDOFJointTrajectory) -> Optional[float]:
    """Return the clock time (s) of the reference's ``t = 0``; None when it is not running."""
    stamp = message.header.stamp
    return stamp_to_seconds(stamp) if stamp.sec or stamp.nanosec else None


def path_message(reference, times: np.ndarray, stamp: Time, frame_id: str) -> Path:
    """``nav_msgs/Path`` of the reference for viewing (px in ``x, y``, heading in yaw)."""
    positions, velocities, _ = reference.evaluate(times)
    message = Path()
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    for position, velocity in zip(positions, velocities):
        pose = PoseStamped()
        pose.header = message.header
        pose.pose.position.x, pose.pose.position.y = float(position[0]), float(position[1])
        pose.pose.orientation = yaw_quaternion(math.atan2(velocity[1], velocity[0]))
        message.poses.append(pose)
    return message


def intrinsics_from_camera_info(message: CameraInfo) -> CameraIntrinsics:
    """Return the checked intrinsics of a ``camera_info``; CameraInfoError says why not."""
    return camera_intrinsics(message.k, message.d, message.distortion_model, message.width,
                             message.height, message.r, message.p)


def camera_info_message(intrinsics: CameraIntrinsics, stamp: Time, frame_id: str) -> CameraInfo:
    """Return ``intrinsics`` as the ``camera_info`` of the frame captured at ``stamp``."""
    message = CameraInfo(width=intrinsics.width, height=intrinsics.height,
                         distortion_model=intrinsics.distortion_model,
                         d=list(intrinsics.distortion), k=list(intrinsics.camera_matrix),
                         r=list(intrinsics.rectification))
    if intrinsics.projection:
        message.p = list(intrinsics.projection)
    message.header.stamp = stamp
    message.header.frame_id = frame_id
    return message
