"""
``control_trigger: measurement``: the controller steps on each marker_pose as it arrives.

In one process on simulated time: the simulated robot publishes ``marker_pose`` directly at
10 frames/s (the rig's Ts = 0.1 s), 0.05 s after capture, so every command must follow a
measurement, on the simulation step that delivers it; the watchdog timer must still stop the
robot when measurements cease. Timer mode on the same rig is the comparison.
"""

import math

from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped, TwistStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_harness import rig_arguments

from visual_tracking.core.control_trigger import WATCHDOG_SAMPLES
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode

pytestmark = pytest.mark.ros(domain_id=66)

#: The simulated camera's transport latency (s) and the test's simulation step (s).
LATENCY = 0.05
STEP = 1.0 / 60.0


@pytest.fixture
def rig(request, ros_session):
    session = ros_session
    # parameter_overrides, because the rig file's own values win over -p for its keys.
    simulator = session.add(SimRobotNode(
        context=session.context, cli_args=rig_arguments(), parameter_overrides=[
            Parameter('real_time_factor', value=0.0), Parameter('publish_marker_pose', value=True),
            Parameter('camera_rate', value=10.0), Parameter('camera_latency', value=LATENCY)]))
    trajectory = session.add(TrajectoryNode(context=session.context, cli_args=rig_arguments()))
    controller = session.add(ControllerNode(
        context=session.context, cli_args=rig_arguments(),
        parameter_overrides=[Parameter('control_trigger',
                                       value=getattr(request, 'param', 'measurement'))]))
    probe = session.add(rclpy.create_node('probe', context=session.context))
    # The simulated clock when each measurement is delivered, and each command as published.
    probe.arrivals, probe.commands = [], []
    probe.truth = []
    probe.create_subscription(PoseWithCovarianceStamped, 'marker_pose', lambda m: (
        probe.arrivals.append(simulator.sim_time)), 10)
    probe.create_subscription(TwistStamped, 'cmd_vel', lambda m: probe.commands.append(
        (stamp_to_seconds(m.header.stamp), m.twist)), 10)
    probe.create_subscription(PointStamped, 'ground_truth_image', lambda m: probe.truth.append(
        (stamp_to_seconds(m.header.stamp), m.point.x, m.point.y)), 50)
    return session, simulator, trajectory, controller, probe


def delays_after_arrival(arrivals, commands, lag=0.0):
    """
    Per command: seconds since the newest measurement delivered by then (None: none yet).

    A measurement the probe heard up to ``lag`` s after a command counts as delivered.
    """
    delays = []
    for stamp, _ in commands:
        delivered = [arrival for arrival in arrivals if arrival <= stamp + lag + 1e-9]
        delays.append(stamp - delivered[-1] if delivered else None)
    return delays


@pytest.mark.parametrize('rig', ['measurement', 'timer'], indirect=True)
def test_each_measurement_is_acted_on_and_the_loop_tracks(rig):
    session, simulator, trajectory, controller, probe = rig
    reference, start = trajectory.reference, trajectory.start_time
    session.step_simulation(simulator, start + 12.0)
    commands = len(probe.commands)
    age = controller.timing.image_age
    truth = np.array(probe.truth)
    late = (truth[:, 0] >= start + 6.0) & (truth[:, 0] <= start + 12.0)
    wanted, _, _ = reference.evaluate(truth[late, 0] - start)
    error = np.hypot(*(wanted - truth[late, 1:]).T)
    trigger = controller.parameters['control_trigger']
    print(f'{trigger}-triggered loop: {commands} commands, image age at command '
          f'{age * 1e3:.1f} ms, mean |e| {error.mean():.2f} px over 6-12 s')
    assert 0.9 * 120 <= commands <= 1.1 * 120
    delays = delays_after_arrival(probe.arrivals, probe.commands)
    steps = [stamp for stamp, _ in probe.commands]
    assert controller.timing.frame_interval == pytest.approx(0.1, abs=1e-6)
    if trigger == 'measurement':
        # Each command comes from a frame as old as the transport latency (0.05 s, delivered
        # on the 1/60 s simulation step); the 0.1 s timer adds a constant phase on top.
        assert 0.05 - 1e-6 <= age <= 0.05 + 1.0 / 60.0 + 1e-6
        # Every command follows a measurement, at once (on the step that delivered it), and
        # no measurement makes two: between two commands a new one arrived.
        # The probe hears a measurement on the step the controller acts on it or on the next
        # (the executor's order): heard up to one STEP after the command, it counts.
        delays = delays_after_arrival(probe.arrivals, probe.commands, lag=STEP)
        assert all(delay is not None and abs(delay) <= STEP + 1e-6 for delay in delays), delays
        for earlier, later in zip(steps, steps[1:]):
            assert any(earlier + STEP < arrival <= later + STEP + 1e-9
                       for arrival in probe.arrivals)
    else:
        assert age >= 0.05 + 1.0 / 60.0
        # On its own timer: commands come a sample after the last, not when frames arrive.
        assert all(delay is None or delay > STEP / 2 for delay in delays), delays
        np.testing.assert_allclose(np.diff(steps), 0.1, atol=1e-6)
    # The grid is aligned to the frames, so stepping on them tracks as well as the timer.
    assert error.mean() < 1.5


def test_the_watchdog_stops_the_robot_without_measurements(rig):
    session, simulator, trajectory, controller, probe = rig
    start = trajectory.start_time
    session.step_simulation(simulator, start + 5.0)
    simulator.set_parameters([Parameter('drop_probability', value=1.0)])
    session.step_simulation(simulator, start + 7.0)
    assert controller.supervisor.state.value in ('measurement_timeout', 'marker_lost')
    assert controller.last_output is not None
    assert (controller.last_output.linear_velocity, controller.last_output.angular_velocity) == (
        0.0, 0.0)
    parameters = controller.parameters
    sample_time = parameters['sample_time']
    last = probe.arrivals[-1]
    after = [(stamp, twist) for stamp, twist in probe.commands if stamp >= last - 1e-9]
    stamps = [last] + [stamp for stamp, _ in after]
    # The watchdog steps within its 1.5 Ts of the last step (checked twice a sample: 2 Ts).
    assert np.diff(stamps).max() <= (WATCHDOG_SAMPLES + 0.5) * sample_time + 1e-6
    moving = [(twist.linear.x, twist.angular.z) for _, twist in after
              if (twist.linear.x, twist.angular.z) != (0.0, 0.0)]
    stopped = after[len(moving):]
    # The robot stops once, for good, and by zero Twists: nothing but zero after the first.
    assert moving == [(twist.linear.x, twist.angular.z) for _, twist in after[:len(moving)]]
    assert stopped and all((twist.linear.x, twist.linear.y, twist.linear.z, twist.angular.x,
                            twist.angular.y, twist.angular.z) == (0.0,) * 6
                           for _, twist in stopped)
    # When: the first step past measurement_timeout without a measurement starts braking
    # within the acceleration limits, and braking from the last speed takes this many steps.
    speed = max((abs(v) for v, _ in moving), default=0.0)
    turn = max((abs(omega) for _, omega in moving), default=0.0)
    braking = max(math.ceil(speed / (parameters['max_linear_acceleration'] * sample_time)
                            - 1e-9),
                  math.ceil(turn / (parameters['max_angular_acceleration'] * sample_time)
                            - 1e-9))
    watchdog = (WATCHDOG_SAMPLES + 0.5) * sample_time
    assert stopped[0][0] <= last + parameters['measurement_timeout'] + braking * watchdog + 1e-6
    for (_, earlier), (_, later) in zip(after, after[1:]):
        assert abs(later.linear.x - earlier.linear.x) <= (
            parameters['max_linear_acceleration'] * sample_time + 1e-9)
        assert abs(later.angular.z - earlier.angular.z) <= (
            parameters['max_angular_acceleration'] * sample_time + 1e-9)
    # And the robot stands still from the step after.
    truth = np.array([sample for sample in probe.truth if sample[0] > stopped[0][0] + STEP])
    assert len(truth) > 10 and np.ptp(truth[:, 1:], axis=0).max() < 1e-9
