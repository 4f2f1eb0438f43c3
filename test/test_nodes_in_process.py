"""
The four nodes in one process, closed loop on the simulated rig through the vision path.

The simulated robot owns the clock (``/clock``) and is stepped by the test, so the run is on
simulated time: 27 s of trajectory take a few seconds, whatever the machine's load.
"""

import math

from geometry_msgs.msg import PointStamped, TwistStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_harness import rig_arguments
from std_srvs.srv import Trigger

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode

pytestmark = pytest.mark.ros(domain_id=61)


@pytest.fixture
def rig(ros_session):
    session = ros_session
    simulator = session.add(SimRobotNode(
        context=session.context, cli_args=rig_arguments('real_time_factor:=0.0')))
    camera = session.add(CameraNode(context=session.context, cli_args=rig_arguments()))
    trajectory = session.add(TrajectoryNode(context=session.context, cli_args=rig_arguments()))
    controller = session.add(ControllerNode(context=session.context, cli_args=rig_arguments()))
    probe = session.add(session_probe(session))
    return session, simulator, camera, trajectory, controller, probe


def session_probe(session):
    import rclpy
    probe = rclpy.create_node('probe', context=session.context)
    probe.commands, probe.truth = [], []
    probe.create_subscription(
        TwistStamped, 'cmd_vel',
        lambda m: probe.commands.append((m.twist.linear.x, m.twist.angular.z)), 10)
    probe.create_subscription(PointStamped, 'ground_truth_image', lambda m: probe.truth.append(
        (stamp_to_seconds(m.header.stamp), m.point.x, m.point.y)), 50)
    return probe


def test_closed_loop_through_vision_tracks_the_reference(rig):
    session, simulator, camera, trajectory, controller, probe = rig
    reference, start = trajectory.reference, trajectory.start_time
    session.step_simulation(simulator, start + reference.duration + 1.0)
    truth = np.array(probe.truth)
    during = (truth[:, 0] >= start) & (truth[:, 0] <= start + reference.duration)
    wanted, _, _ = reference.evaluate(truth[during, 0] - start)
    error = np.hypot(*(wanted - truth[during, 1:]).T)
    second_half = error[len(error) // 2:]
    print(f'in-process loop: error at start {error[0]:.1f} px, second half mean '
          f'{second_half.mean():.2f} px, max {second_half.max():.2f} px')
    # Measured: 0.36 px mean, 0.67 px max. With perfect measurements the discrete loop alone
    # leaves 0.16 px mean / 0.8 px max (test_closed_loop); the detector adds ~0.1 px RMS of
    # noise. 1.5 px mean and 4 px max allow for that several times over, yet fail any loop
    # that lags the reference by even a tenth of a second (~4 px at 40 px/s).
    assert second_half.mean() < 1.5
    assert second_half.max() < 4.0
    assert controller.supervisor.state == 'finished'
    rate = simulator.parameters['camera_rate']
    assert camera.frames > 0.9 * rate * (start + reference.duration)
    commands = np.array(probe.commands)
    assert np.all(np.isfinite(commands))
    assert np.all(np.abs(commands[:, 0]) <= controller.parameters['max_linear_velocity'])
    assert commands[-1].tolist() == [0.0, 0.0]


def test_parameter_files_load_into_every_node(rig):
    _, simulator, camera, trajectory, controller, _ = rig
    assert controller.parameters['horizon'] == 5
    assert list(controller.parameters['process_covariance']) == [0.05, 0.5]
    assert simulator.parameters['camera_latency'] == 0.2
    assert list(camera.parameters['hsv_min']) == [170, 120, 60]
    assert trajectory.parameters['start_delay'] == 2.0
    assert controller.get_parameter('use_sim_time').value is True


def test_runtime_change_takes_effect_and_bad_values_are_refused(rig):
    _, _, _, _, controller, _ = rig
    gain_before = controller.supervisor.config.horizon
    result = controller.set_parameters([Parameter('horizon', value=3)])[0]
    assert result.successful
    assert controller.supervisor.config.horizon == 3 != gain_before
    for name, value in (('horizon', 0), ('input_weight', -1.0), ('state_weight', [1.0]),
                        ('state_weight', [0.0, 0.0]),
                        ('reference_model', [0.5, math.nan]), ('sample_time', 0.2)):
        result = controller.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful, (name, value)
        assert result.reason
    assert controller.parameters['horizon'] == 3
    assert controller.supervisor.config.horizon == 3


def test_trajectory_file_change_keeps_the_old_one_when_bad(rig, tmp_path):
    session, _, _, trajectory, controller, _ = rig
    old = trajectory.reference
    broken = tmp_path / 'broken.yaml'
    broken.write_text('trajectory:\n  frame: image\n  segment_durations: [0.0]\n'
                      '  control_points: [[[0, 0], [1, 1]]]\n')
    result = trajectory.set_parameters([Parameter('trajectory_file', value=str(broken))])[0]
    assert not result.successful and 'segment_durations' in result.reason
    assert trajectory.reference is old
    good = tmp_path / 'line.yaml'
    good.write_text('trajectory:\n  frame: image\n  segment_durations: [4.0]\n'
                    '  control_points: [[[100, 400], [200, 380], [300, 360], [400, 340]]]\n')
    result = trajectory.set_parameters([Parameter('trajectory_file', value=str(good))])[0]
    assert result.successful
    assert trajectory.reference.duration == 4.0
    assert session.spin_until(lambda: controller.supervisor.reference is not None
                              and controller.supervisor.reference.duration == 4.0)


def test_start_and_stop_services(rig):
    import rclpy
    session, _, _, trajectory, controller, _ = rig
    client_node = session.add(rclpy.create_node('client', context=session.context))
    stop = client_node.create_client(Trigger, '/trajectory_node/stop')
    start = client_node.create_client(Trigger, '/trajectory_node/start')
    assert session.spin_until(lambda: stop.service_is_ready() and start.service_is_ready())
    future = stop.call_async(Trigger.Request())
    assert session.spin_until(future.done)
    assert future.result().success
    assert session.spin_until(lambda: controller.supervisor.start_time is None)
    future = start.call_async(Trigger.Request())
    assert session.spin_until(future.done)
    assert session.spin_until(lambda: controller.supervisor.start_time is not None)
