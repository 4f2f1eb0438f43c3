"""
A team's shared start: every robot's start_at on /team/start_at, published by vt-start.

Three trajectory nodes of config/soccer_rig_3.yaml made as vt-rig makes them (namespaces
/r1, /r2, /r3, start_at remapped); a probe hears their references. The judge is the stamp
each reference's t = 0 is published with.
"""

import subprocess
import time

from builtin_interfaces.msg import Time
import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_harness import rig_arguments
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.demo.processes import node_command
from visual_tracking.nodes import start as vt_start
from visual_tracking.nodes.composition import team_trajectory_node
from visual_tracking.nodes.messages import stamp_to_seconds
from visual_tracking.nodes.start import publish_start
from visual_tracking.nodes.team_start import TEAM_START_TOPIC
from visual_tracking.nodes.trajectory_node import LATCHED
from visual_tracking.paths import config_file

pytestmark = pytest.mark.ros(domain_id=132)

ROBOTS = ('r1', 'r2', 'r3')
TEAM_RIG = str(config_file('soccer_rig_3.yaml'))


def test_one_start_at_starts_the_three_references_on_the_same_stamp(ros_session):
    session = ros_session
    context = session.context
    # Held back, so only the shared start starts them (the rig file's autostart is on).
    for name in ROBOTS:
        session.add(team_trajectory_node(f'/{name}', rig_arguments(rig=TEAM_RIG),
                                         context=context, parameter_overrides=[
                                             Parameter('autostart', value=False)]))
    probe = session.add(rclpy.create_node('probe', context=context))
    stamps = {name: [] for name in ROBOTS}
    for name in ROBOTS:
        probe.create_subscription(MultiDOFJointTrajectory, f'/{name}/reference',
                                  lambda m, name=name: stamps[name].append(
                                      stamp_to_seconds(m.header.stamp)), LATCHED)
    start, listeners = publish_start(probe, 3.0, spin=lambda: session.executor.spin_once(
        timeout_sec=0.05))
    assert listeners == 3
    assert session.spin_until(lambda: all(s and s[-1] > 0.0 for s in stamps.values()))
    for name in ROBOTS:
        assert stamps[name][-1] == pytest.approx(start, abs=1e-3)


@pytest.mark.ros(domain_id=133, discovery='LOCALHOST')
def test_vt_start_publishes_now_plus_its_delay_on_the_team_topic(ros_session):
    session = ros_session
    probe = session.add(rclpy.create_node('probe', context=session.context))
    heard = []
    probe.create_subscription(Time, TEAM_START_TOPIC, heard.append, 10)
    process = subprocess.Popen(node_command('vt-start') + ['--in', '2.5'],
                               stdout=subprocess.PIPE, text=True)
    session.spin_until(lambda: heard, timeout=15.0, processes=[process])
    output, _ = process.communicate(timeout=15.0)
    assert process.returncode == 0, output
    assert heard, output
    printed = float(output.split('t = ')[1].split(' s')[0])
    assert stamp_to_seconds(heard[0]) == pytest.approx(printed, abs=1e-3)
    assert stamp_to_seconds(heard[0]) == pytest.approx(time.time() + 2.5, abs=3.0)


def test_the_start_waits_for_every_robot_of_the_team(ros_session):
    # A robot discovered after the first one (a loaded machine) still hears the start.
    session = ros_session
    probe = session.add(rclpy.create_node('probe', context=session.context))
    heard = {'r1': [], 'r2': []}
    robots = [session.add(rclpy.create_node(f'{name}_start', context=session.context))
              for name in heard]
    robots[0].create_subscription(Time, TEAM_START_TOPIC, heard['r1'].append, 10)
    spins = []

    def spin():
        spins.append(None)
        if len(spins) == 5:
            robots[1].create_subscription(Time, TEAM_START_TOPIC, heard['r2'].append, 10)
        session.executor.spin_once(timeout_sec=0.05)

    start, listeners = publish_start(probe, 1.0, spin=spin, listeners=2)
    assert listeners == 2
    assert session.spin_until(lambda: all(heard.values()))
    assert [stamp_to_seconds(stamps[0]) for stamps in heard.values()] == [
        pytest.approx(start, abs=1e-3)] * 2


def test_a_team_not_all_found_is_not_started(ros_session, monkeypatch):
    monkeypatch.setattr(vt_start, 'DISCOVERY_WAIT', 0.5)  # the one robot is found at once
    session = ros_session
    probe = session.add(rclpy.create_node('probe', context=session.context))
    robot = session.add(rclpy.create_node('r1_start', context=session.context))
    heard = []
    robot.create_subscription(Time, TEAM_START_TOPIC, heard.append, 10)
    start, listeners = publish_start(probe, 1.0, spin=lambda: session.executor.spin_once(
        timeout_sec=0.05), listeners=3)
    assert (start, listeners) == (None, 1)
    session.spin_until(lambda: heard, timeout=1.0)
    assert heard == []
