"""
Launch a real rig: camera_node, controller_node and trajectory_node for one robot.

Copy config/real_rig_template.yaml, fill it in (vt-calibrate for the homographies, vt-colour
for the HSV bounds) and pass the copy; with the template itself the nodes refuse its
placeholder homographies. camera_node reads frames itself (``source:`` a device, file or URL
in the params file) or, with ``source: topic``, subscribes a camera driver's images
(``image_topic``; with ``image_transport: compressed`` in the file, ``<image_topic>/compressed``,
as image_transport names it: camera_node adds ``/compressed`` to its remapped image topic). The
robot's base takes ``cmd_vel_topic``.

    ros2 launch visual_tracking real_rig.launch.py params_file:=/path/to/my_rig.yaml

and with a camera driver and ros2_control's diff_drive_controller (``source: topic`` in the
file; the commands are TwistStamped, as diff_drive_controller takes them), add
``image_topic:=/camera/image_raw cmd_vel_topic:=/diff_drive_controller/cmd_vel``.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; start the camera, the controller and the reference."""
    template = os.path.join(get_package_share_directory('visual_tracking'), 'config',
                            'real_rig_template.yaml')
    params_file = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=template,
                              description='your filled-in copy of real_rig_template.yaml'),
        DeclareLaunchArgument('image_topic', default_value='image_raw',
                              description="a camera driver's image topic (source: topic); "
                                          'compressed input is this topic + /compressed'),
        DeclareLaunchArgument('cmd_vel_topic', default_value='cmd_vel',
                              description='velocity command topic of the robot base'),
        Node(package='visual_tracking', executable='camera_node', name='camera_node',
             parameters=[params_file],
             remappings=[('image_raw', LaunchConfiguration('image_topic'))], output='screen'),
        Node(package='visual_tracking', executable='controller_node', name='controller_node',
             parameters=[params_file],
             remappings=[('cmd_vel', LaunchConfiguration('cmd_vel_topic'))], output='screen'),
        Node(package='visual_tracking', executable='trajectory_node', name='trajectory_node',
             parameters=[params_file], output='screen'),
    ])
