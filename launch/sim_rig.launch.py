"""
Launch the simulated rig: one overhead camera, one robot or several.

camera_node and sim_robot_node run in the root namespace; per robot N named in ``robots`` a
controller_node and a trajectory_node run in namespace ``/N`` (topics ``/N/marker_pose``,
``/N/cmd_vel``, ``/N/reference``). With ``robots`` empty (the default) there is one robot and
all four nodes are in the root namespace, as config/sim_rig.yaml has them. camera_node and
sim_robot_node take their own ``robots`` list from the params file; ``robots`` here chooses
which robots get a controller.

    ros2 launch visual_tracking sim_rig.launch.py
    ros2 launch visual_tracking sim_rig.launch.py params_file:=/path/to/rig.yaml robots:=r1,r2

``use_sim_time:=true`` (default): sim_robot_node owns simulated time and publishes /clock, the
other nodes follow it. ``false``: every node, the simulator too, runs on the wall clock. The
other nodes get it as a wildcard value, so a params file that sets use_sim_time in a node's
own section keeps its value for that node (the shipped ones set it under ``/**:``).
Raw frames go from process to process: unless FASTRTPS_DEFAULT_PROFILES_FILE is set, the
nodes get config/fastdds_large_data.xml (as vt-demo does), without which most frames are lost.
"""

import os
import re

from ament_index_python.packages import get_package_share_directory
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, SetEnvironmentVariable
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node

#: Fast DDS reads its profile from this variable.
PROFILES = 'FASTRTPS_DEFAULT_PROFILES_FILE'
#: A robot name becomes a namespace: one ROS name token.
ROBOT_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]*')


def robot_names(text: str) -> list:
    """Return the robot names of a comma-separated list; ValueError for a bad or repeated one."""
    names = [name.strip() for name in text.split(',') if name.strip()]
    for name in names:
        if not ROBOT_NAME.fullmatch(name):
            raise ValueError(f'robots: {name!r} is not a ROS name (letters, digits, _; '
                             'a letter first)')
    if len(set(names)) != len(names):
        raise ValueError(f'robots: a name is repeated in {text!r}')
    return names


def robot_nodes(context: LaunchContext) -> list:
    """Return a controller_node and a trajectory_node per robot (root namespace if none)."""
    parameters = [LaunchConfiguration('params_file'),
                  {'use_sim_time': LaunchConfiguration('use_sim_time')}]
    nodes = []
    # None: the single robot of today, in the root namespace.
    for namespace in robot_names(LaunchConfiguration('robots').perform(context)) or [None]:
        nodes += [
            Node(package='visual_tracking', executable='controller_node',
                 name='controller_node', namespace=namespace, parameters=parameters,
                 output='screen'),
            # A team starts on one stamp: vt-start publishes it on /team/start_at.
            Node(package='visual_tracking', executable='trajectory_node',
                 name='trajectory_node', namespace=namespace, parameters=parameters,
                 remappings=[('start_at', '/team/start_at')] if namespace else [],
                 output='screen'),
        ]
    return nodes


def generate_launch_description() -> LaunchDescription:
    """Declare the arguments; start the camera, the simulator and the robots' nodes."""
    config = os.path.join(get_package_share_directory('visual_tracking'), 'config')
    use_sim_time = LaunchConfiguration('use_sim_time')
    params_file = LaunchConfiguration('params_file')
    return LaunchDescription([
        DeclareLaunchArgument('params_file', default_value=os.path.join(config, 'sim_rig.yaml'),
                              description='ROS parameter file of the rig'),
        DeclareLaunchArgument('use_sim_time', default_value='true', choices=['true', 'false'],
                              description='run on the simulated clock of sim_robot_node'),
        DeclareLaunchArgument('robots', default_value='',
                              description='comma-separated robot names, one namespace each; '
                                          'empty: one robot in the root namespace'),
        SetEnvironmentVariable(PROFILES, EnvironmentVariable(
            PROFILES, default_value=os.path.join(config, 'fastdds_large_data.xml'))),
        # First: a bad robots list stops the launch before any process has started.
        OpaqueFunction(function=robot_nodes),
        # The clock's source keeps use_sim_time false (its section says so). Its section also
        # sets publish_clock, which beats a wildcard value (what parameters={...} gives, or an
        # unprefixed -p): only a -p with its node name, after the file, overrides it.
        Node(package='visual_tracking', executable='sim_robot_node', name='sim_robot_node',
             ros_arguments=['--params-file', params_file,
                            '-p', ['sim_robot_node:publish_clock:=', use_sim_time]],
             output='screen'),
        Node(package='visual_tracking', executable='camera_node', name='camera_node',
             parameters=[params_file, {'use_sim_time': use_sim_time}], output='screen'),
    ])
