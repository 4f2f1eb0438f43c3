"""
What the nodes say about themselves: log lines, diagnostics that never go stale, warnings.

* A reference latched before its start is logged as received, not as stopped; only one that
  ran is stopped.
* trajectory_node and sim_robot_node publish their part of ``/diagnostics`` every second
  with nothing happening, saying what they do.
* A robot whose commands go nowhere (``cmd_vel`` remapped away): its rejoins make no
  progress, and the controller's ``tracking`` part turns WARN with one warning in the log.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_harness import rig_arguments

from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode

pytestmark = pytest.mark.ros(domain_id=187)


class Log:
    """The nodes' log lines (rcutils writes them to stderr), gathered as the test goes."""

    def __init__(self, capfd) -> None:
        self._capfd, self._text = capfd, ''

    def lines(self, *words: str) -> list[str]:
        """Every line so far that holds all ``words``."""
        self._text += self._capfd.readouterr().err
        return [line for line in self._text.splitlines() if all(word in line for word in words)]


def diagnostics_probe(session):
    """Return a node that keeps every status of ``/diagnostics`` as (array stamp, status)."""
    probe = session.add(rclpy.create_node('diagnostics_probe', context=session.context))
    probe.statuses = []
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda array: probe.statuses.extend(
        (stamp_to_seconds(array.header.stamp), status) for status in array.status), 100)
    return probe


def test_a_reference_latched_before_its_start_is_received_not_stopped(ros_session, capfd):
    session, log = ros_session, Log(capfd)
    # No /clock: every clock reads 0 and no timer fires; the reference messages alone act.
    trajectory = session.add(TrajectoryNode(
        context=session.context, cli_args=rig_arguments(),
        parameter_overrides=[Parameter('autostart', value=False)]))
    session.add(ControllerNode(context=session.context, cli_args=rig_arguments()))
    duration = f'reference of {trajectory.reference.duration:.2f} s'
    assert session.spin_until(lambda: log.lines('controller_node', duration))
    assert log.lines('controller_node', duration, 'received, not started yet')
    trajectory.start()
    assert session.spin_until(lambda: log.lines('controller_node', duration, 'starts at'))
    assert not log.lines('controller_node', 'stopped')
    trajectory.stop()
    assert session.spin_until(lambda: log.lines('controller_node', duration, 'stopped'))


def test_trajectory_and_simulator_diagnostics_come_every_second(ros_session):
    session = ros_session
    probe = diagnostics_probe(session)
    simulator = session.add(SimRobotNode(context=session.context, cli_args=rig_arguments(
        'real_time_factor:=0.0', 'publish_image:=false')))
    trajectory = session.add(TrajectoryNode(context=session.context, cli_args=rig_arguments()))
    # Nothing happens: the reference waits for its start (start_delay 2 s), no goal comes.
    session.step_simulation(simulator, 1.75)

    def part(name):
        return [(stamp, status) for stamp, status in probe.statuses if status.name == name]
    goal = part('/trajectory_node: goal')
    # Every second of simulated time (trajectory_node's clock): at 1.0 s, and not before.
    assert [stamp for stamp, _ in goal] == pytest.approx([1.0], abs=0.02)
    _, status = goal[0]
    assert status.level == DiagnosticStatus.OK
    start = trajectory.start_time
    assert status.message == (f'reference of {trajectory.reference.duration:.2f} s starts in '
                              f'{start - 1.0:.2f} s; no goal yet')
    # sim_robot_node owns simulated time, stopped here, and reports on the wall clock.
    before = len(part('/sim_robot_node: simulation'))
    assert session.spin_until(lambda: len(part('/sim_robot_node: simulation')) >= before + 2,
                              timeout=10.0)
    (first, _), (second, simulation) = part('/sim_robot_node: simulation')[before:before + 2]
    assert second - first == pytest.approx(1.0, abs=0.5)
    assert simulation.level == DiagnosticStatus.OK
    assert simulation.message == (f'1 robot simulated, simulated time {simulator.sim_time:.2f}'
                                  ' s, publishing /clock as advance() is called')
    values = {pair.key: pair.value for pair in simulation.values}
    assert values == {'robots': '1', 'publish_clock': 'true',
                      'sim_time': f'{simulator.sim_time:.3f}'}


def test_a_robot_whose_commands_go_nowhere_warns_of_rejoins_without_progress(
        ros_session, capfd):
    session, log = ros_session, Log(capfd)
    probe = diagnostics_probe(session)
    probe.truth = []
    probe.create_subscription(PoseStamped, 'ground_truth', lambda message: probe.truth.append(
        (message.pose.position.x, message.pose.position.y)), 50)
    simulator = session.add(SimRobotNode(
        context=session.context, cli_args=rig_arguments(), parameter_overrides=[
            Parameter('real_time_factor', value=0.0), Parameter('publish_marker_pose', value=True),
            Parameter('publish_image', value=False)]))
    trajectory = session.add(TrajectoryNode(context=session.context, cli_args=rig_arguments()))
    controller = session.add(ControllerNode(
        context=session.context, cli_args=rig_arguments() + ['-r', 'cmd_vel:=nowhere/cmd_vel']))
    window = controller.parameters['rejoin.stall_window']
    start = trajectory.start_time
    session.step_simulation(simulator, start + window)
    # The truth, not the controller: the robot never moved.
    truth = np.array(probe.truth)
    assert len(truth) > 0 and np.ptp(truth, axis=0).max() < 1e-9
    tracking = [(stamp, status) for stamp, status in probe.statuses
                if status.name == '/controller_node: tracking']
    rejoins = [int({pair.key: pair.value for pair in status.values}.get('event_rejoin', 0))
               for _, status in tracking]
    stalled = [(stamp, status) for stamp, status in tracking
               if status.level == DiagnosticStatus.WARN and 'without progress' in status.message]
    count = controller.parameters['rejoin.stall_count']
    with capfd.disabled():
        print(f'rejoins by status: {rejoins}; first stall warning at '
              f'{stalled[0][0] - start if stalled else None} s into the reference')
    assert stalled, [status.message for _, status in tracking]
    # Not before count rejoins were planned; then as long as they keep coming.
    first = tracking.index(stalled[0])
    assert rejoins[first] >= count
    assert all(status.level == DiagnosticStatus.OK for _, status in tracking[:first]
               if int({pair.key: pair.value for pair in status.values}.get('event_rejoin', 0))
               < count)
    assert tracking[-1] in stalled
    values = {pair.key: pair.value for pair in tracking[-1][1].values}
    assert values['rejoin_stalled'] == 'true'
    # One warning in the log for the whole stall, not one per rejoin.
    assert len(log.lines('[WARN]', 'without progress', 'cmd_vel')) == 1
