"""
Where a team hears its shared start (no ROS here, so the process launcher can use it).

Each robot's trajectory_node subscribes ``start_at`` (builtin_interfaces/Time) in its own
namespace; in a team it is remapped to :data:`TEAM_START_TOPIC` (vt-rig, vt-demo --robots,
the launch files), where ``vt-start`` publishes one stamp for all of them.
"""

TEAM_START_TOPIC = '/team/start_at'
#: The ROS arguments that put a robot's trajectory_node on the team's start.
TEAM_START_REMAP = ['-r', f'start_at:={TEAM_START_TOPIC}']
