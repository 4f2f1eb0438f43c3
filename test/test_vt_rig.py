"""
vt-rig: the soccer team of config/soccer_rig_3.yaml in one process, run as its console script.

A probe in this process watches every robot's ``/rN/cmd_vel`` and ``/rN/tracking_error``
(Vector3Stamped, z = |e| px) until all three robots move and track; Ctrl-C (SIGINT) then
stops the process cleanly, each controller's last command a zero one. A bad parameter file
stops it at once with the reason.
"""

import os
import signal
import subprocess
import time

from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
import pytest
import rclpy
from ros_harness import discovery_variables

from visual_tracking.demo.processes import node_command
from visual_tracking.paths import config_file

DOMAIN_ID = 143
pytestmark = pytest.mark.ros(domain_id=DOMAIN_ID, discovery='LOCALHOST')

RIG = config_file('soccer_rig_3.yaml')
ROBOTS = ('r1', 'r2', 'r3')
#: A robot tracks when its last TRACKED_SAMPLES errors (1 s at Ts = 0.1 s) are below this.
TRACKED_PX = 5.0
TRACKED_SAMPLES = 10
#: Wall seconds from SIGINT to the process's exit: the nodes stop within one bounded wait.
EXIT_SECONDS = 5.0


def _environment(discovery: str) -> dict:
    """Return this test's environment for a vt-rig process (it inherits no session)."""
    return dict(os.environ, **discovery_variables(DOMAIN_ID, discovery),
                FASTRTPS_DEFAULT_PROFILES_FILE=str(config_file('fastdds_large_data.xml')))


def _is_zero(command: Twist) -> bool:
    return command.linear.x == 0.0 and command.angular.z == 0.0


def test_the_team_tracks_and_stops_cleanly_on_ctrl_c(ros_session, tmp_path):
    commands = {robot: [] for robot in ROBOTS}
    errors = {robot: [] for robot in ROBOTS}
    probe = ros_session.add(rclpy.create_node('vt_rig_probe', context=ros_session.context))
    for robot in ROBOTS:
        probe.create_subscription(TwistStamped, f'/{robot}/cmd_vel',
                                  lambda message, robot=robot: commands[robot].append(
                                      message.twist), 10)
        probe.create_subscription(Vector3Stamped, f'/{robot}/tracking_error',
                                  lambda message, robot=robot: errors[robot].append(
                                      message.vector.z), 10)

    def tracking(robot):
        recent = errors[robot][-TRACKED_SAMPLES:]
        return (any(not _is_zero(command) for command in commands[robot])
                and len(recent) == TRACKED_SAMPLES and max(recent) < TRACKED_PX)

    log_path = tmp_path / 'vt-rig.log'
    with open(log_path, 'w') as log:
        rig = subprocess.Popen(node_command('vt-rig') + [
            '--sim', '--ros-args', '--params-file', str(RIG)], env=_environment('LOCALHOST'),
            stdout=log, stderr=subprocess.STDOUT)
    try:
        tracked = ros_session.spin_until(lambda: all(map(tracking, ROBOTS)), timeout=30.0,
                                         processes=[rig])
        rig.send_signal(signal.SIGINT)
        stopping = time.monotonic()
        exited = ros_session.spin_until(lambda: rig.poll() is not None, timeout=10.0)
        exit_seconds = time.monotonic() - stopping
        # The zero commands sent on shutdown may still be on their way to the probe.
        ros_session.spin_until(lambda: all(commands[robot] and _is_zero(commands[robot][-1])
                                           for robot in ROBOTS), timeout=1.0)
    finally:
        if rig.poll() is None:
            rig.kill()
            rig.wait()
    output = log_path.read_text()
    summary = {robot: (len(commands[robot]), [round(error, 1) for error in errors[robot][-5:]])
               for robot in ROBOTS}
    print(f'vt-rig: (commands, last errors px) {summary}; exit {rig.returncode} '
          f'{exit_seconds:.2f} s after SIGINT')
    assert tracked, f'{summary}\n{output}'
    assert exited and exit_seconds < EXIT_SECONDS, output
    assert rig.returncode == 0, output
    assert 'Traceback' not in output
    assert 'never retrieved' not in output  # no callback ran on a destroyed node
    for robot in ROBOTS:
        assert _is_zero(commands[robot][-1]), (robot, commands[robot][-1])


def test_a_bad_parameter_file_stops_vt_rig_with_the_reason(tmp_path):
    twice = tmp_path / 'twice.yaml'
    twice.write_text('camera_node:\n  ros__parameters:\n    robots: [r1, r1]\n')
    result = subprocess.run(node_command('vt-rig') + [
        '--sim', '--ros-args', '--params-file', str(RIG), '--params-file', str(twice)],
        env=_environment('OFF'), capture_output=True, text=True, timeout=60)
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'robots: r1 given more than once' in result.stderr
    assert 'Traceback' not in result.stderr
