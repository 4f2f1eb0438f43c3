"""
Launch a real team: one camera_node on usb_cam's images, per robot a controller and a reference.

Copy config/real_team_template.yaml, fill in every value marked CHANGE (README, "From the
simulator to your rig") and pass the copy; with the template itself the nodes refuse its
placeholder homography. camera_node runs in the root namespace on ``image_topic`` (usb_cam's
``/image_raw``, or ``<image_topic>/compressed`` with ``image_transport:=compressed``, as
image_transport names it); per robot N of :data:`ROBOTS` a controller_node and a
trajectory_node run in namespace ``/N``. Each controller's ``cmd_vel`` (TwistStamped, frame
``N/base_link``) goes to ``/N/<cmd_vel_topic>``: diff_drive_controller's ``~/cmd_vel`` when
each robot's controller_manager runs in ``/N``. Every trajectory_node's ``start_at`` is
``/team/start_at``: ``vt-start`` starts every reference on one stamp.

    ros2 run usb_cam usb_cam_node_exe --ros-args -p pixel_format:=mjpeg2rgb
    ros2 launch visual_tracking real_team.launch.py params_file:=/path/to/my_team.yaml
    ros2 launch visual_tracking real_team.launch.py params_file:=... image_transport:=compressed
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: CHANGE: your robots, one namespace each, as camera_node's ``robots`` in the params file.
ROBOTS = ('r1', 'r2', 'r3')


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; start the camera and each robot's controller and reference."""
    template = os.path.join(get_package_share_directory('visual_tracking'), 'config',
                            'real_team_template.yaml')
    params_file = LaunchConfiguration('params_file')
    robots = []
    for robot in ROBOTS:
        robots += [
            Node(package='visual_tracking', executable='controller_node',
                 name='controller_node', namespace=f'/{robot}', parameters=[params_file],
                 remappings=[('cmd_vel', LaunchConfiguration('cmd_vel_topic'))],
                 output='screen'),
            # A team starts on one stamp: vt-start publishes it on /team/start_at.
            Node(package='visual_tracking', executable='trajectory_node',
                 name='trajectory_node', namespace=f'/{robot}', parameters=[params_file],
                 remappings=[('start_at', '/team/start_at')], output='screen'),
        ]
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=template,
                              description='your filled-in copy of real_team_template.yaml'),
        DeclareLaunchArgument('image_topic', default_value='/image_raw',
                              description="the camera driver's image topic (usb_cam: "
                                          '/image_raw); compressed input is this + /compressed'),
        DeclareLaunchArgument('image_transport', default_value='raw',
                              choices=['raw', 'compressed'],
                              description='compressed: subscribe <image_topic>/compressed '
                                          '(jpeg from image_transport), e.g. over a network'),
        DeclareLaunchArgument('cmd_vel_topic', default_value='diff_drive_controller/cmd_vel',
                              description="each robot's command topic, in its namespace "
                                          '(TwistStamped)'),
        *robots,
        # A -p rule with the node's name after the file beats its own section, so the
        # argument holds even in a copy that sets image_transport.
        Node(package='visual_tracking', executable='camera_node', name='camera_node',
             ros_arguments=['--params-file', params_file,
                            '-p', ['camera_node:image_transport:=',
                                   LaunchConfiguration('image_transport')]],
             remappings=[('image_raw', LaunchConfiguration('image_topic'))], output='screen'),
    ])
