"""
``control_trigger: measurement``: the controller steps on each marker_pose as it arrives.

In one process on simulated time: the simulated robot publishes ``marker_pose`` directly at
10 frames/s (the rig's Ts = 0.1 s), 0.05 s after capture, so every command must follow a
measurement; the watchdog timer must still stop the robot when measurements cease. Timer
mode on the same rig is the comparison.
"""

from geometry_msgs.msg import PointStamped, TwistStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_harness import rig_arguments

from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode

pytestmark = pytest.mark.ros(domain_id=66)


@pytest.fixture
def rig(request, ros_session):
    session = ros_session
    # parameter_overrides, because the rig file's own values win over -p for its keys.
    simulator = session.add(SimRobotNode(
        context=session.context, cli_args=rig_arguments(), parameter_overrides=[
            Parameter('real_time_factor', value=0.0), Parameter('publish_marker_pose', value=True),
            Parameter('camera_rate', value=10.0), Parameter('camera_latency', value=0.05)]))
    trajectory = session.add(TrajectoryNode(context=session.context, cli_args=rig_arguments()))
    controller = session.add(ControllerNode(
        context=session.context, cli_args=rig_arguments(),
        parameter_overrides=[Parameter('control_trigger',
                                       value=getattr(request, 'param', 'measurement'))]))
    probe = session.add(rclpy.create_node('probe', context=session.context))
    probe.events = []
    probe.truth = []
    probe.create_subscription(TwistStamped, 'cmd_vel',
                              lambda _: probe.events.append('command'), 10)
    probe.create_subscription(PointStamped, 'ground_truth_image', lambda m: probe.truth.append(
        (stamp_to_seconds(m.header.stamp), m.point.x, m.point.y)), 50)
    return session, simulator, trajectory, controller, probe


@pytest.mark.parametrize('rig', ['measurement', 'timer'], indirect=True)
def test_each_measurement_is_acted_on_and_the_loop_tracks(rig):
    session, simulator, trajectory, controller, probe = rig
    reference, start = trajectory.reference, trajectory._start
    session.step_simulation(simulator, start + 12.0)
    commands = probe.events.count('command')
    age = controller.timing.image_age
    truth = np.array(probe.truth)
    late = (truth[:, 0] >= start + 6.0) & (truth[:, 0] <= start + 12.0)
    wanted, _, _ = reference.evaluate(truth[late, 0] - start)
    error = np.hypot(*(wanted - truth[late, 1:]).T)
    trigger = controller.parameters['control_trigger']
    print(f'{trigger}-triggered loop: {commands} commands, image age at command '
          f'{age * 1e3:.1f} ms, mean |e| {error.mean():.2f} px over 6-12 s')
    assert 0.9 * 120 <= commands <= 1.1 * 120
    assert controller.timing.frame_interval == pytest.approx(0.1, abs=1e-6)
    if trigger == 'measurement':
        # Each command comes from a frame as old as the transport latency (0.05 s, delivered
        # on the 1/60 s simulation step); the 0.1 s timer adds a constant phase on top.
        assert 0.05 - 1e-6 <= age <= 0.05 + 1.0 / 60.0 + 1e-6
    else:
        assert age >= 0.05 + 1.0 / 60.0
    # The grid is aligned to the frames, so stepping on them tracks as well as the timer.
    assert error.mean() < 1.5


def test_the_watchdog_stops_the_robot_without_measurements(rig):
    session, simulator, trajectory, controller, probe = rig
    start = trajectory._start
    session.step_simulation(simulator, start + 5.0)
    simulator.set_parameters([Parameter('drop_probability', value=1.0)])
    session.step_simulation(simulator, start + 7.0)
    assert controller.supervisor.state.value in ('measurement_timeout', 'marker_lost')
    assert controller.last_output is not None
    assert (controller.last_output.linear_velocity, controller.last_output.angular_velocity) == (
        0.0, 0.0)
