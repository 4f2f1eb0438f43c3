"""
A team of three in one process, closed loop through the vision path on simulated time.

config/soccer_rig_3.yaml as the demo runs it: one sim_robot_node rendering robots r1, r2 and
r3 into one image_raw and one camera_node finding all three, and per robot ``rN`` a
trajectory_node and a controller_node in namespace ``/rN``. The simulated rig owns the clock
and is stepped by the test; a few simulated seconds of each robot's lap are judged.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, TwistStamped
import numpy as np
import pytest
import rclpy
from ros_harness import rig_arguments, step_team

from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode
from visual_tracking.paths import config_file

pytestmark = pytest.mark.ros(domain_id=111)

TEAM_RIG = str(config_file('soccer_rig_3.yaml'))
TEAM_ARGUMENTS = rig_arguments(rig=TEAM_RIG)
ROBOTS = ('r1', 'r2', 'r3')
#: Seconds of each reference that run (of its 20 s lap); the second half of them is judged.
TRACKED = 6.0


@pytest.fixture
def team(ros_session):
    session = ros_session
    simulator = session.add(SimRobotNode(
        context=session.context, cli_args=rig_arguments('real_time_factor:=0.0', rig=TEAM_RIG)))
    camera = session.add(CameraNode(context=session.context, cli_args=TEAM_ARGUMENTS))
    robots = {}
    for name in ROBOTS:
        namespace = f'/{name}'
        robots[name] = (
            session.add(TrajectoryNode(context=session.context, namespace=namespace,
                                       cli_args=TEAM_ARGUMENTS)),
            session.add(ControllerNode(context=session.context, namespace=namespace,
                                       cli_args=TEAM_ARGUMENTS)))
    probe = session.add(rclpy.create_node('probe', context=session.context))
    probe.truth = {name: [] for name in ROBOTS}
    probe.commands = {name: [] for name in ROBOTS}
    for name in ROBOTS:
        probe.create_subscription(
            PointStamped, f'{name}/ground_truth_image',
            lambda m, name=name: probe.truth[name].append(
                (stamp_to_seconds(m.header.stamp), m.point.x, m.point.y)), 50)
        probe.create_subscription(
            TwistStamped, f'{name}/cmd_vel', lambda m, name=name: probe.commands[name].append(
                (m.twist.linear.x, m.twist.angular.z)), 10)
    return session, simulator, camera, robots, probe


def test_each_robot_of_the_team_tracks_its_own_reference(team):
    session, simulator, camera, robots, probe = team
    assert camera.robots == list(ROBOTS)
    starts = {name: trajectory.start_time for name, (trajectory, _) in robots.items()}
    step_team(session, simulator, max(starts.values()) + TRACKED)
    for name, (trajectory, controller) in robots.items():
        truth = np.array(probe.truth[name])
        start = starts[name]
        judged = (truth[:, 0] >= start + TRACKED / 2) & (truth[:, 0] <= start + TRACKED)
        wanted, _, _ = trajectory.reference.evaluate(truth[judged, 0] - start)
        error = np.hypot(*(wanted - truth[judged, 1:]).T)
        print(f'{name}: second half of {TRACKED:.0f} s: mean {error.mean():.2f} px, '
              f'max {error.max():.2f} px over {len(error)} frames')
        # One robot alone settles to ~0.4 px mean (test_nodes_in_process); the team adds the
        # other markers in the image, never closer than 1.3 m. 1.5 px mean / 4 px max allow
        # for noise several times over, yet fail a robot that follows another's reference,
        # lags its own by a tenth of a second (~4 px) or is lost by the camera.
        assert len(error) > 0.9 * simulator.parameters['camera_rate'] * TRACKED / 2
        assert error.mean() < 1.5
        assert error.max() < 4.0
        # Every limit, from rest: |v|, |omega| and their changes per sample.
        commands = np.array([(0.0, 0.0)] + probe.commands[name])
        assert np.all(np.isfinite(commands))
        limits = controller.parameters
        sample_time = limits['sample_time']
        changes = np.abs(np.diff(commands, axis=0))
        peaks = (np.abs(commands).max(axis=0) / (limits['max_linear_velocity'],
                                                 limits['max_angular_velocity']),
                 changes.max(axis=0) / (limits['max_linear_acceleration'] * sample_time,
                                        limits['max_angular_acceleration'] * sample_time))
        print(f'{name}: peak use of the limits: |v| {peaks[0][0]:.0%}, |omega| '
              f'{peaks[0][1]:.0%}, |dv| {peaks[1][0]:.0%}, |domega| {peaks[1][1]:.0%}')
        assert np.all(np.concatenate(peaks) <= 1.0 + 1e-9), peaks


def test_diagnostics_name_each_part_and_give_the_error_and_the_progress(team, capfd):
    session, simulator, camera, robots, probe = team
    received = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', received.append, 50)
    starts = {name: trajectory.start_time for name, (trajectory, _) in robots.items()}
    step_team(session, simulator, max(starts.values()) + 3.0)
    latest = {}  # status name -> (the array's stamp, the status), the last one published
    for array in received:
        for status in array.status:
            latest[status.name] = (stamp_to_seconds(array.header.stamp), status)
    controllers = [f'/{name}/controller_node' for name in ROBOTS]
    assert {'/camera_node: frames', '/camera_node: health'} | {
        f'{node}: {part}' for node in controllers for part in ('tracking', 'health')} <= set(
        latest)
    _, frames = latest['/camera_node: frames']
    assert frames.hardware_id == '/image_raw'
    keys = {value.key for value in frames.values}
    assert {f'detection_rate_{name}' for name in ROBOTS} <= keys
    assert not [key for key in keys if key.endswith('/')]
    for name, (trajectory, _) in robots.items():
        stamp, status = latest[f'/{name}/controller_node: tracking']
        values = {value.key: value.value for value in status.values}
        assert status.hardware_id == name
        assert (status.level, values['state']) == (DiagnosticStatus.OK, 'tracking')
        # The truth: the reference trajectory_node serves, and the simulated robot's position.
        start, duration = starts[name], trajectory.reference.duration
        assert float(values['progress']) == pytest.approx((stamp - start) / duration,
                                                          abs=1e-3)
        assert float(values['time_to_go_s']) == pytest.approx(start + duration - stamp,
                                                              abs=0.01)
        truth = np.array(probe.truth[name])
        nearest = truth[np.argmin(np.abs(truth[:, 0] - stamp))]
        wanted, _, _ = trajectory.reference.evaluate(np.array([nearest[0] - start]))
        true_error = float(np.hypot(*(wanted[0] - nearest[1:])))
        # The estimate is within ~1 px of the truth (the loop's own tests): so is its error.
        assert float(values['tracking_error_px']) == pytest.approx(true_error, abs=1.0)
    # A normal start and run: transitions are logged as info, a WARN is a fault.
    log = capfd.readouterr().err.splitlines()
    assert [line for line in log if '[INFO]' in line and 'waiting_for_start -> ' in line]
    assert [line for line in log if '[WARN]' in line] == []
