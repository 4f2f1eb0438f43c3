"""
A controller_node restarted mid-run rejoins the latched reference, judged by ground truth.

The trajectory node publishes the reference latched with its start stamp, so a controller
started while it runs picks it up at once; the robot, stopped by its command timeout while no
controller ran, is by then far behind it. The new controller must plan a transition back
(``rejoin``) and track the reference again: the simulated robot's ``ground_truth_image``
(the true image point, px) is compared with the reference at the truth stamps. Once in one
process on stepped simulated time, once with the four nodes as separate processes and the
controller killed with SIGKILL.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, TwistStamped
from nav_msgs.msg import Path as PathMessage
import numpy as np
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import rig_arguments, SIM_RIG
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.file_schema import load_yaml
from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import reference_from_message, stamp_to_seconds
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode
from visual_tracking.paths import config_file

pytestmark = pytest.mark.ros

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
#: Reference time (s) at which the controller goes away, and the last seconds judged. A
#: restarted controller process takes ~4 s to start on this machine (longer under load) and
#: its transition several more, so it goes away early enough to have rejoined before those.
STOP_AT = 5.0
JUDGED = 5.0


def rig_controller_parameters() -> dict:
    """controller_node's section of config/sim_rig.yaml (limits, rejoin.distance)."""
    return load_yaml(SIM_RIG)['controller_node']['ros__parameters']


def make_probe(context):
    """Record ground truth, commands, controller status and rejoin paths (arrival order)."""
    probe = rclpy.create_node('restart_probe', context=context)
    probe.truth, probe.commands, probe.status, probe.rejoins = [], [], [], []
    probe.reference = None
    probe.create_subscription(PointStamped, 'ground_truth_image', lambda m: probe.truth.append(
        (stamp_to_seconds(m.header.stamp), m.point.x, m.point.y)), 50)
    probe.create_subscription(TwistStamped, 'cmd_vel', lambda m: probe.commands.append(
        (time.monotonic(), m.twist.linear.x, m.twist.angular.z)), 50)

    def on_status(message):
        for status in message.status:
            if status.name != '/controller_node: tracking':
                continue
            values = {pair.key: pair.value for pair in status.values}
            probe.status.append((time.monotonic(), int(values.get('event_rejoin', 0))))

    def on_reference(message):
        if message.header.stamp.sec or message.header.stamp.nanosec:
            probe.reference = (reference_from_message(message),
                               stamp_to_seconds(message.header.stamp))

    probe.create_subscription(DiagnosticArray, '/diagnostics', on_status, 50)
    probe.create_subscription(PathMessage, 'rejoin_path',
                              lambda m: probe.rejoins.append(time.monotonic()), LATCHED)
    probe.create_subscription(MultiDOFJointTrajectory, 'reference', on_reference, LATCHED)
    return probe


def errors_to_reference(truth, reference, start):
    """Stamps (reference time, s) and ground-truth distances (px) to the reference."""
    truth = np.array(truth)
    times = truth[:, 0] - start
    wanted, _, _ = reference.evaluate(times)
    return times, np.hypot(*(wanted - truth[:, 1:]).T)


def check_commands(commands):
    """Every command (v, omega) finite and within the rig's limits."""
    rig = rig_controller_parameters()
    commands = np.array(commands)
    assert len(commands) > 0
    assert np.all(np.isfinite(commands))
    linear, angular = np.abs(commands).max(axis=0)
    print(f'largest commands: |v| {linear:.3f} m/s, |omega| {angular:.3f} rad/s')
    assert linear <= rig['max_linear_velocity'] + 1e-9
    assert angular <= rig['max_angular_velocity'] + 1e-9


@pytest.mark.ros(domain_id=64)
def test_restarted_controller_rejoins_in_process(ros_session):
    session, context = ros_session, ros_session.context
    simulator = session.add(SimRobotNode(context=context,
                                         cli_args=rig_arguments('real_time_factor:=0.0')))
    session.add(CameraNode(context=context, cli_args=rig_arguments()))
    trajectory = session.add(TrajectoryNode(context=context, cli_args=rig_arguments()))
    first = session.add(ControllerNode(context=context, cli_args=rig_arguments()))
    probe = session.add(make_probe(context))
    reference, start = trajectory.reference, trajectory.start_time
    session.step_simulation(simulator, start + STOP_AT)
    assert first.supervisor.state == 'tracking'
    session.executor.remove_node(first)
    first.destroy_node()
    session.nodes.remove(first)
    session.step_simulation(simulator, start + STOP_AT + 3.0)
    restart = simulator.sim_time
    commands_before = len(probe.commands)
    second = session.add(ControllerNode(context=context, cli_args=rig_arguments()))
    session.step_simulation(simulator, start + reference.duration + 1.0)

    times, error = errors_to_reference(probe.truth, reference, start)
    before = (times >= STOP_AT - 2.0) & (times <= STOP_AT)
    after = times >= restart - start
    last = (times >= reference.duration - JUDGED) & (times <= reference.duration)
    print(f'in-process restart: error before the stop {error[before].mean():.2f} px mean, '
          f'at the restart {error[after][0]:.1f} px, worst after it {error[after].max():.1f} px; '
          f'last {JUDGED:.0f} s mean {error[last].mean():.2f} px, max {error[last].max():.2f} px; '
          f'rejoins {dict(second.supervisor.counters.events)}, {len(probe.rejoins)} paths')
    # The robot stood still for ~2.5 s while the reference ran on at ~40 px/s: far off it.
    assert error[after][0] > rig_controller_parameters()['rejoin.distance']
    assert second.supervisor.counters.events['rejoin'] >= 1
    assert probe.rejoins
    # One process on simulated time settles to ~0.4 px (test_nodes_in_process); 3 px mean
    # still fails a controller that never catches up (it trails by ~100 px) or drives off.
    assert error[last].mean() <= 3.0
    assert second.supervisor.state == 'finished'
    check_commands([command[1:] for command in probe.commands])
    assert len(probe.commands) > commands_before


# Separate processes ------------------------------------------------------------------------

NODES = ('sim_robot_node', 'camera_node', 'trajectory_node', 'controller_node')


def start_node(name: str, environment: dict, log_directory: Path, tag: str = ''):
    """Start one node as ``ros2 run`` would, stdout and stderr in separate log files."""
    from visual_tracking.demo.processes import node_command
    arguments = node_command(name) + ['--ros-args', '--params-file', SIM_RIG]
    if name == 'trajectory_node':
        arguments += ['-p', 'autostart:=false']  # started by the probe once all are connected
    stdout = open(log_directory / f'{name}{tag}.out', 'w')
    stderr = open(log_directory / f'{name}{tag}.err', 'w')
    try:
        return subprocess.Popen(arguments, env=environment, stdout=stdout, stderr=stderr)
    finally:
        stdout.close()
        stderr.close()


def stop_all(processes):
    """SIGINT every process still running, then SIGKILL those that do not end."""
    for process in processes:
        if process.poll() is None:
            process.send_signal(signal.SIGINT)
    for process in processes:
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def connected(probe) -> bool:
    """Every node is up and matched: camera fed, controller commanding the robot."""
    return (probe.count_publishers('ground_truth_image') >= 1
            and probe.count_subscribers('image_raw') >= 1
            and probe.count_publishers('marker_pose') >= 1
            and probe.count_subscribers('marker_pose') >= 1
            and probe.count_publishers('cmd_vel') >= 1
            and probe.count_subscribers('cmd_vel') >= 2
            and probe.count_publishers('reference') >= 1)


#: Fast DDS's profile for the controller, which the test kills: UDP only. A participant
#: killed while it shares memory with the others can leave that memory broken (Fast DDS
#: issues 1144 and 5737); once the restarted controller logged "Failed init_port ...:
#: open_and_lock_file failed", never heard the latched reference, and did not rejoin.
UDP_ONLY = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor><transport_id>udp_only</transport_id><type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="udp_only" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>udp_only</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
"""


@pytest.mark.ros(domain_id=65, discovery='LOCALHOST')
def test_restarted_controller_process_rejoins(tmp_path, ros_session):
    session = ros_session
    environment = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(
        config_file('fastdds_large_data.xml')))
    (tmp_path / 'udp_only.xml').write_text(UDP_ONLY)
    killed_environment = dict(environment,
                              FASTRTPS_DEFAULT_PROFILES_FILE=str(tmp_path / 'udp_only.xml'))
    began = time.monotonic()
    processes = []
    try:
        nodes = {name: start_node(name, killed_environment if name == 'controller_node'
                                  else environment, tmp_path) for name in NODES}
        processes += nodes.values()
        probe = session.add(make_probe(session.context))
        begin = probe.create_client(Trigger, '/trajectory_node/start')
        assert session.spin_until(lambda: connected(probe) and begin.service_is_ready(),
                                  began + 30.0 - time.monotonic(), processes), \
            'the nodes did not connect'
        session.spin_until(lambda: False, 0.5)  # let matching settle
        future = begin.call_async(Trigger.Request())
        assert session.spin_until(future.done)
        assert future.result().success
        assert session.spin_until(lambda: probe.reference is not None)

        def reference_time():
            return probe.truth[-1][0] - probe.reference[1] if probe.truth else -1e9

        # Real-time factor 1: the 25 s reference takes ~25 s of wall time.
        assert session.spin_until(lambda: reference_time() >= STOP_AT, 30.0, processes), \
            'the reference did not run'
        nodes['controller_node'].send_signal(signal.SIGKILL)
        nodes['controller_node'].wait(timeout=10)
        killed_at = reference_time()
        # 2.5 s of the robot's own time, not of the wall: after a SIGKILL, under load, the
        # ground truth once stopped coming for those 2.5 s of wall time, and the robot had
        # not yet drifted when the controller came back.
        assert session.spin_until(lambda: reference_time() >= killed_at + 2.5, 30.0,
                                  processes[:-1]), 'the simulation stopped after the kill'
        restarted = time.monotonic()
        restarted_at = reference_time()
        second = start_node('controller_node', killed_environment, tmp_path, '_restarted')
        processes.append(second)
        reference, start = probe.reference
        assert session.spin_until(lambda: reference_time() >= reference.duration + 1.0,
                                  45.0, processes[:3] + [second]), \
            'the run did not reach the end of the reference'
    finally:
        stop_all(processes)
    wall = time.monotonic() - began

    times, error = errors_to_reference(probe.truth, reference, start)
    before = (times >= STOP_AT - 2.0) & (times <= killed_at)
    after = times >= restarted_at
    last = (times >= reference.duration - JUDGED) & (times <= reference.duration)
    rejoins = [count for arrival, count in probe.status if arrival > restarted]
    logs = {path.name: path.read_text() for path in sorted(tmp_path.glob('controller_node*'))}
    print(f'separate processes, restart: killed at t = {killed_at:.2f} s, started again at '
          f't = {restarted_at:.2f} s; error before the kill {error[before].mean():.2f} px '
          f'mean, at the restart {error[after][0]:.1f} px, worst after it '
          f'{error[after].max():.1f} px; last {JUDGED:.0f} s mean {error[last].mean():.2f} px, '
          f'max {error[last].max():.2f} px; event_rejoin after the restart '
          f'{max(rejoins, default=0)}; {wall:.1f} s wall')
    # The restart really starts far off the reference.
    assert error[after][0] > rig_controller_parameters()['rejoin.distance']
    assert max(rejoins, default=0) >= 1, logs['controller_node_restarted.err']
    assert 'rejoining the reference' in logs['controller_node_restarted.err']
    assert any(arrival > restarted for arrival in probe.rejoins)
    # In one process the loop settles to ~0.4 px; four processes on two loaded cores add
    # timing jitter (test_nodes_processes allows 3 px mean for the same reason). A controller
    # that does not rejoin trails the reference by ~100 px or more.
    assert error[last].mean() <= 3.0
    check_commands([command[1:] for command in probe.commands])
    assert any(arrival > restarted for arrival, _, _ in probe.commands)
    for name, text in logs.items():
        assert 'Traceback' not in text, f'{name}:\n{text}'
    assert nodes['controller_node'].returncode == -signal.SIGKILL
