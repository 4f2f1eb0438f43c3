"""
Launch the simulated soccer rig: three robots r1, r2, r3 under one overhead camera.

The simulated rig of sim_rig.launch.py with config/soccer_rig_3.yaml: camera_node and
sim_robot_node in the root namespace, a controller_node and a trajectory_node in ``/r1``,
``/r2`` and ``/r3``. The same arguments, ``params_file`` and ``robots`` with defaults for
this rig (``use_sim_time`` is sim_rig.launch.py's own):

    ros2 launch visual_tracking soccer_rig.launch.py
    ros2 launch visual_tracking soccer_rig.launch.py robots:=r1,r2   # r3 stands still
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration


def generate_launch_description() -> LaunchDescription:
    """Declare this rig's defaults and include the simulated rig with them."""
    share = get_package_share_directory('visual_tracking')
    arguments = [
        DeclareLaunchArgument('params_file',
                              default_value=os.path.join(share, 'config', 'soccer_rig_3.yaml'),
                              description='ROS parameter file of the rig'),
        DeclareLaunchArgument('robots', default_value='r1,r2,r3',
                              description='comma-separated names of the robots to control, '
                                          'one namespace each'),
    ]
    rig = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(share, 'launch', 'sim_rig.launch.py')),
        launch_arguments=[(argument.name, LaunchConfiguration(argument.name))
                          for argument in arguments])
    return LaunchDescription([*arguments, rig])
