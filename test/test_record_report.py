"""
vt-record and vt-report: a run recorded on either clock, and its metrics from measured poses.

* a recording written by hand, whose measured poses are a known offset from the reference and
  arrive late: the report aligns them by their capture stamps and finds the offset;
* a node on the wall clock publishing a few messages, recorded and read back;
* vt-record as a process, busy, given Ctrl-C twice: exit 0, no traceback, every message it
  counted in the file;
* a short simulated run through vt-demo, recorded beside it by vt-record on ``/clock``: vt-report
  on that file agrees with the demo's measured metrics.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time

from action_msgs.msg import GoalStatus
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from ros_harness import short_rig
from std_msgs.msg import String

from visual_tracking.demo.processes import node_command
from visual_tracking.demo.record import main as record_main, TopicRecorder
from visual_tracking.demo.recorded import GROUND_TRUTH, MEASURED
from visual_tracking.demo.recording import McapRecorder, read_messages
from visual_tracking.demo.report import read_runs
from visual_tracking.nodes.messages import (marker_pose_message, reference_message,
                                            seconds_to_stamp)

pytestmark = pytest.mark.ros

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                     reliability=ReliabilityPolicy.RELIABLE)
#: The reference's start on the recording's clock (s), and the offset of the measured poses.
START = 100.0
OFFSET = np.array([3.0, 4.0])


def _diagnostics(name: str, values: dict) -> DiagnosticArray:
    status = DiagnosticStatus(name=name, hardware_id='visual_tracking')
    status.values = [KeyValue(key=key, value=value) for key, value in values.items()]
    return DiagnosticArray(status=[status])


def _stamped_point(seconds: float, point) -> PointStamped:
    message = PointStamped()
    message.header.stamp = seconds_to_stamp(seconds)
    message.point.x, message.point.y = float(point[0]), float(point[1])
    return message


def test_the_report_aligns_measured_poses_by_their_capture_stamps(tmp_path, reference):
    path = tmp_path / 'run.mcap'
    recorder = McapRecorder(path)
    knots = np.linspace(0.0, reference.duration, 501)
    recorder.record('/r1/reference', reference_message(reference, knots, None, 'image'), 0)
    recorder.record('/r1/reference', reference_message(
        reference, knots, seconds_to_stamp(START), 'image'), int(START * 1e9))
    recorder.record('/r1/controller_node/status',
                    _diagnostics('/r1/controller_node', {'sample_time': '0.1'}), int(START * 1e9))
    latency, frame_period = 0.2, 1.0 / 30.0
    # The recording stops 5 s before the reference ends: the metrics cover what was recorded.
    captures = START + frame_period * np.arange(int(20.0 / frame_period) + 1)
    truth, _, _ = reference.evaluate(captures - START)
    for capture, point in zip(captures, truth):
        arrival = int((capture + latency) * 1e9)
        recorder.record('/r1/marker_pose', marker_pose_message(
            seconds_to_stamp(capture), 'image', tuple(point + OFFSET), 1.0, None, 0.0), arrival)
        recorder.record('/r1/ground_truth_image', _stamped_point(capture, point), arrival)
    # Commands each Ts, v = 0.01 k: their increments sum to 0.01 per sample.
    for k in range(1, 202):
        command = Twist()
        command.linear.x = 0.01 * k
        recorder.record('/r1/cmd_vel', command, int((START + 0.1 * k) * 1e9) + 3_000_000)
    recorder.close()

    runs = read_runs(path)
    assert set(runs) == {'r1/'} and set(runs['r1/']) == {MEASURED, GROUND_TRUTH}
    measured = runs['r1/'][MEASURED]
    assert measured.sample_time == 0.1
    samples = len(measured.sample_instants())
    assert samples == 200  # t_k = 0.1 k up to the last capture, 20 s
    metrics = measured.metrics()
    # Every sample 5 px off: by arrival instead of capture the robot would look 0.2 s behind.
    assert metrics['SAE'] == pytest.approx(5.0 * samples, rel=1e-3)
    assert metrics['SSE'] == pytest.approx(5.0 * np.sqrt(samples), rel=1e-3)
    assert metrics['SAdU_v'] == pytest.approx(0.01 * (samples - 1), rel=1e-6)
    assert runs['r1/'][GROUND_TRUTH].metrics()['SAE'] < 0.01 * samples


def recording_of(reference, path):
    """Start an MCAP at ``path`` with ``reference`` (px) published, started at START."""
    recorder = McapRecorder(path)
    recorder.record('/reference', reference_message(
        reference, np.linspace(0.0, reference.duration, 251), seconds_to_stamp(START),
        'image'), 0)
    return recorder


def test_reading_a_recording_overrides_the_sample_time(tmp_path, reference):
    path = tmp_path / 'run.mcap'
    recorder = recording_of(reference, path)
    for seconds in START + np.arange(0.0, 10.0, 0.05):
        point, _, _ = reference.evaluate(np.array([seconds - START]))
        stamp = seconds_to_stamp(seconds)
        recorder.record('/marker_pose', marker_pose_message(stamp, 'image', tuple(point[0]), 1.0,
                                                            None, 0.0), int(seconds * 1e9))
        recorder.record('/cmd_vel', Twist(), int(seconds * 1e9))
    recorder.close()
    # Without a controller status, Ts is the commands' interval; a given Ts wins.
    assert read_runs(path)[''][MEASURED].sample_time == pytest.approx(0.05)
    assert len(read_runs(path, 0.2)[''][MEASURED].sample_instants()) == 49


@pytest.mark.ros(domain_id=48)
def test_a_run_on_the_wall_clock_is_recorded(ros_session, tmp_path):
    session = ros_session
    source = session.add(rclpy.create_node('wall_clock_robot', context=session.context))
    publishers = {
        '/r1/marker_pose': source.create_publisher(PoseWithCovarianceStamped, 'r1/marker_pose',
                                                   10),
        '/r1/cmd_vel': source.create_publisher(TwistStamped, 'r1/cmd_vel', 10),
        '/r1/odometry': source.create_publisher(Odometry, 'r1/odometry', 10),
        '/r1/goal_status': source.create_publisher(GoalStatus, 'r1/goal_status', 10),
        '/diagnostics': source.create_publisher(DiagnosticArray, '/diagnostics', 10),
        '/r1/reference': source.create_publisher(String, 'r1/reference', LATCHED)}
    unrecorded = source.create_publisher(String, 'chatter', 10)
    # Published before the recorder exists: a latched topic is still recorded.
    publishers['/r1/reference'].publish(String(data='latched'))
    recorder_node = session.add(rclpy.create_node('vt_record', context=session.context))
    began = time.time_ns()
    recorder = TopicRecorder(recorder_node, tmp_path / 'run.mcap', ['r1/'])
    assert session.spin_until(lambda: all(publisher.get_subscription_count() == 1
                                          for publisher in publishers.values()))
    for index in range(3):
        stamp = source.get_clock().now().to_msg()
        odometry = Odometry()
        odometry.header.stamp = stamp
        odometry.pose.pose.position.x = float(index)
        command = TwistStamped()
        command.header.stamp = stamp
        command.twist.linear.x = 0.1 * index
        publishers['/r1/odometry'].publish(odometry)
        publishers['/r1/cmd_vel'].publish(command)
        publishers['/r1/marker_pose'].publish(marker_pose_message(stamp, 'image',
                                                                  (index, 2.0 * index), 1.0,
                                                                  None, 0.0))
        publishers['/r1/goal_status'].publish(GoalStatus(status=GoalStatus.STATUS_EXECUTING))
        publishers['/diagnostics'].publish(_diagnostics('controller_node: control',
                                                        {'state': 'tracking'}))
        unrecorded.publish(String(data='not wanted'))
    assert session.spin_until(lambda: all(recorder.counts[topic] == (1 if 'reference' in topic
                                                                     else 3)
                                          for topic in publishers))
    recorder.close()
    ended = time.time_ns()

    recorded = list(read_messages(tmp_path / 'run.mcap'))
    assert {topic for topic, _, _ in recorded} == set(publishers)
    assert all(began <= log_time <= ended for _, _, log_time in recorded)
    by_topic = {topic: [message for name, message, _ in recorded if name == topic]
                for topic in publishers}
    assert [message.pose.pose.position.x for message in by_topic['/r1/odometry']] == [0, 1, 2]
    assert [message.twist.linear.x for message in by_topic['/r1/cmd_vel']] == [0.0, 0.1, 0.2]
    assert [message.pose.pose.position.y
            for message in by_topic['/r1/marker_pose']] == [0.0, 2.0, 4.0]
    assert by_topic['/r1/goal_status'][0].status == GoalStatus.STATUS_EXECUTING
    assert by_topic['/diagnostics'][0].status[0].name == 'controller_node: control'
    assert by_topic['/r1/reference'][0].data == 'latched'


@pytest.mark.ros(domain_id=186, discovery='LOCALHOST')
def test_ctrl_c_twice_while_vt_record_is_busy_ends_it_cleanly(ros_session, tmp_path):
    # A second Ctrl-C lands in the teardown of a recorder that was still taking messages: with
    # rclpy's own signal handler it raised there (a traceback, exit 1), and a context shut
    # down under a running callback made rclpy's calls fail.
    session = ros_session
    source = session.add(rclpy.create_node('busy_robot', context=session.context))
    publishers = [source.create_publisher(DiagnosticArray, f'/busy{index}/status', 10)
                  for index in range(5)]
    record = subprocess.Popen(node_command('vt-record') + ['--output', str(tmp_path)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert session.spin_until(lambda: all(publisher.get_subscription_count()
                                              for publisher in publishers), timeout=60,
                                  processes=[record])
        message = _diagnostics('busy_robot: load', {f'key{index}': 'x' * 100
                                                    for index in range(20)})

        def flood(messages: int) -> None:
            for _ in range(messages):
                for publisher in publishers:
                    publisher.publish(message)
        flood(200)
        record.send_signal(signal.SIGINT)
        flood(20)
        record.send_signal(signal.SIGINT)
        while record.poll() is None:
            flood(1)
            try:
                record.wait(timeout=0.01)
            except subprocess.TimeoutExpired:
                pass
        output, errors = record.communicate(timeout=30)
    finally:
        if record.poll() is None:
            record.kill()
            record.communicate()
    assert record.returncode == 0, errors
    assert 'Traceback' not in errors, errors
    recorded = [(topic, message) for topic, message, _ in read_messages(tmp_path / 'run.mcap')]
    # Every message that the summary line counts is in the file, closed and readable.
    summary = output.split('vt-record: wrote ')[-1]
    counted = {topic: int(count) for topic, count in re.findall(r'(/\S+) (\d+)', summary)}
    assert counted == {topic: sum(1 for name, _ in recorded if name == topic)
                       for topic in counted}
    assert set(counted) == {f'/busy{index}/status' for index in range(5)}
    assert all(message.status[0].name == 'busy_robot: load' for _, message in recorded)


def test_vt_report_of_a_vt_record_recording_agrees_with_vt_demo(tmp_path):
    rig = short_rig('sim_rig.yaml', ['trajectory_node'], 2, tmp_path)
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID='47')
    record = subprocess.Popen(node_command('vt-record') + [
        '--output', str(tmp_path / 'recorded'), '--ros-args', '-p', 'use_sim_time:=true'],
        env=environment, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        demo = subprocess.run([sys.executable, '-m', 'visual_tracking.demo', '--rig', str(rig),
                               '--output', str(tmp_path / 'demo'), '--domain-id', '47',
                               '--timeout', '100'],
                              env=environment, capture_output=True, text=True, timeout=150)
    finally:
        record.send_signal(signal.SIGINT)
        recorded_output, _ = record.communicate(timeout=30)
    assert demo.returncode == 0, demo.stdout + demo.stderr
    assert record.returncode == 0, recorded_output
    assert 'simulated time' in recorded_output
    report = subprocess.run(node_command('vt-report') + [
        str(tmp_path / 'recorded' / 'run.mcap'), '--output', str(tmp_path / 'report')],
        capture_output=True, text=True, timeout=60)
    assert report.returncode == 0, report.stdout + report.stderr
    print(report.stdout)
    assert 'measured marker_pose (not ground truth)' in report.stdout
    assert (tmp_path / 'report' / 'report.png').exists()
    reported = json.loads((tmp_path / 'report' / 'metrics.json').read_text())
    demo_measured = json.loads((tmp_path / 'demo' / 'metrics_measured.json').read_text())
    assert reported.keys() == demo_measured.keys()
    # The same poses at the same stamps: the same tracking error.
    for name in ('SSE', 'SAE'):
        assert reported[name] == pytest.approx(demo_measured[name], rel=1e-9), name
    # A Twist has no stamp: each recorder places a command where it received it, so now and
    # then the two disagree on which command was in force at a sample (a few per mille here).
    for name in ('SSdU_v', 'SAdU_v', 'SSdU_w', 'SAdU_w'):
        assert reported[name] == pytest.approx(demo_measured[name], rel=0.05), name
    # Independent of both: the measured poses, aligned by their stamps, lie on the true robot.
    # The simulated camera is 0.2 s late; aligned by arrival they would be ~8 px behind.
    measured = np.loadtxt(tmp_path / 'report' / 'samples.csv', delimiter=',', skiprows=1)
    truth = np.loadtxt(tmp_path / 'demo' / 'samples.csv', delimiter=',', skiprows=1)
    assert len(measured) == len(truth) == 100
    assert np.hypot(*(measured[:, 3:5] - truth[:, 3:5]).T).mean() < 1.0


def test_a_stamped_command_is_placed_at_its_stamp(tmp_path, reference):
    path = tmp_path / 'run.mcap'
    recorder = recording_of(reference, path)
    for k in range(101):
        seconds = START + 0.1 * k
        point, _, _ = reference.evaluate(np.array([0.1 * k]))
        recorder.record('/marker_pose', marker_pose_message(
            seconds_to_stamp(seconds), 'image', tuple(point[0]), 1.0, None, 0.0),
            int(seconds * 1e9))
        command = TwistStamped()
        command.header.stamp = seconds_to_stamp(seconds)
        command.twist.angular.z = float(k % 2)
        # Received most of a sample late: by arrival it would be the previous sample's.
        recorder.record('/cmd_vel', command, int((seconds + 0.08) * 1e9))
    recorder.close()
    run = read_runs(path, 0.1)[''][MEASURED]
    _, _, commands = run.at_samples()
    assert commands[:, 1].tolist() == [float(k % 2) for k in range(1, 101)]


def test_a_team_s_commands_to_its_bases_are_each_robot_s(tmp_path, reference):
    # As real_team.launch.py runs it: each controller publishes on
    # /rN/diff_drive_controller/cmd_vel, beside the camera's /rN/marker_pose.
    path = tmp_path / 'run.mcap'
    recorder = McapRecorder(path)
    knots = np.linspace(0.0, reference.duration, 251)
    steps = {'r1': 0.01, 'r2': 0.03}
    for robot in steps:
        recorder.record(f'/{robot}/reference', reference_message(
            reference, knots, seconds_to_stamp(START), 'image'), int(START * 1e9))
    for k in range(101):
        seconds = START + 0.1 * k
        point, _, _ = reference.evaluate(np.array([0.1 * k]))
        for robot, step in steps.items():
            recorder.record(f'/{robot}/marker_pose', marker_pose_message(
                seconds_to_stamp(seconds), 'image', tuple(point[0]), 1.0, None, 0.0),
                int(seconds * 1e9))
            command = TwistStamped()
            command.header.stamp = seconds_to_stamp(seconds)
            command.twist.linear.x = step * k
            recorder.record(f'/{robot}/diff_drive_controller/cmd_vel', command,
                            int(seconds * 1e9))
    recorder.close()
    runs = read_runs(path, 0.1)
    assert set(runs) == {'r1/', 'r2/'}
    # Each robot's own commands: v grows by its own step each sample.
    for robot, step in steps.items():
        run = runs[f'{robot}/'][MEASURED]
        assert run.metrics()['SAdU_v'] == pytest.approx(step * 99, rel=1e-6), robot


@pytest.mark.ros(domain_id=171)
def test_vt_record_records_the_command_topic_it_is_given(ros_session, tmp_path):
    session = ros_session
    source = session.add(rclpy.create_node('team_base', context=session.context))
    to_base = source.create_publisher(TwistStamped, 'r1/diff_drive_controller/cmd_vel', 10)
    recorder_node = session.add(rclpy.create_node('vt_record', context=session.context))
    recorder = TopicRecorder(recorder_node, tmp_path / 'run.mcap', ['r1/'],
                             cmd_vel_topic='diff_drive_controller/cmd_vel')
    assert session.spin_until(lambda: to_base.get_subscription_count() == 1)
    to_base.publish(TwistStamped())
    assert session.spin_until(
        lambda: recorder.counts['/r1/diff_drive_controller/cmd_vel'] == 1)
    recorder.close()
    assert [topic for topic, _, _ in read_messages(tmp_path / 'run.mcap')] == [
        '/r1/diff_drive_controller/cmd_vel']


@pytest.mark.parametrize('topic', ['/r1/diff_drive_controller/cmd_vel', '~/cmd_vel',
                                   'diff drive/cmd_vel'])
def test_vt_record_refuses_a_command_topic_it_cannot_find_per_robot(tmp_path, capsys, topic):
    assert record_main(['--output', str(tmp_path / 'run1'), '--robots', 'r1',
                        '--cmd-vel-topic', topic]) == 2
    assert '--cmd-vel-topic' in capsys.readouterr().err
    assert not (tmp_path / 'run1').exists()
