"""
``vt-demo --robots 3 --goals --processes``: runtime goals as an outsider sends them.

Eight node processes on the shipped soccer rig, the markers seen by camera_node's vision, and
the demo a client of ``goal_pose``/``goal_status``; one round (a goal per robot). What it
prints is checked against what its recording says the true robots did.
"""

import math
import os
import re
import subprocess
import sys

from action_msgs.msg import GoalStatus
import numpy as np
import pytest

from visual_tracking.core.goal_planner import straight_line_time
from visual_tracking.demo.recording import read_messages
from visual_tracking.nodes.messages import quaternion_yaw, stamp_to_seconds

pytestmark = pytest.mark.ros

ROBOTS = ('r1', 'r2', 'r3')
NAMES = {GoalStatus.STATUS_SUCCEEDED: 'SUCCEEDED', GoalStatus.STATUS_ABORTED: 'ABORTED',
         GoalStatus.STATUS_CANCELED: 'CANCELED'}


def _field(name: str, unit: str = '') -> str:
    return rf'(?P<{name}>-?[0-9.]+)' + (f' {unit}' if unit else '')


#: A row of the demo's table, of round 0.
ROW = re.compile(r'\s*(?P<robot>r\d)\s+0\s+' + r'\s+'.join([
    _field('x'), _field('y'), _field('phi'), _field('answer', 's'), '(?P<outcome>[A-Z]+)',
    _field('time', 's'), _field('bound', 's'), _field('ratio'), _field('position', 'mm'),
    _field('heading', 'rad')]) + '$')
#: The soccer rig's trajectory_nodes keep the defaults: limit_fraction 0.5 of 0.5 m/s, 3 m/s^2.
SPEED, ACCELERATION = 0.5 * 0.5, 0.5 * 3.0


def _recorded(path):
    """Per robot: true samples (t, x, y, phi) and goal_status (log time s, status)."""
    truth = {robot: [] for robot in ROBOTS}
    status = {robot: [] for robot in ROBOTS}
    for topic, message, log_time in read_messages(path):
        robot, _, name = topic.strip('/').partition('/')
        if name == 'ground_truth':
            pose = message.pose
            truth[robot].append((stamp_to_seconds(message.header.stamp), pose.position.x,
                                 pose.position.y, quaternion_yaw(pose.orientation)))
        elif name == 'goal_status':
            status[robot].append((log_time * 1e-9, message.status))
    return {robot: np.array(samples) for robot, samples in truth.items()}, status


def _at(samples, time):
    return samples[max(int(np.searchsorted(samples[:, 0], time, side='right')) - 1, 0)]


def test_the_goals_demo_in_processes_prints_what_the_true_robots_did(tmp_path):
    output = tmp_path / 'out'
    demo = [sys.executable, '-m', 'visual_tracking.demo', '--robots', '3', '--goals',
            '--processes', '--rounds', '1', '--output', str(output), '--domain-id', '183',
            '--timeout', '150']
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(demo, env=environment, capture_output=True, text=True, timeout=200)
    print(result.stdout)
    assert result.returncode == 0, result.stdout + result.stderr
    rows = {}
    for line in result.stdout.splitlines():
        match = ROW.match(line)
        if match:
            rows[match['robot']] = match
    assert set(rows) == set(ROBOTS)
    truth, status = _recorded(output / 'run.mcap')
    for robot, row in rows.items():
        goal = (float(row['x']), float(row['y']))
        # One goal per robot: every status recorded is this goal's, the last one its end.
        accepted, (ended, final) = status[robot][0][0], status[robot][-1]
        assert row['outcome'] == NAMES[final]
        assert float(row['time']) == pytest.approx(ended - accepted, abs=0.1)
        start, end = _at(truth[robot], accepted), _at(truth[robot], ended)
        bound = straight_line_time(math.dist(start[1:3], goal), SPEED, ACCELERATION)
        assert float(row['bound']) == pytest.approx(bound, abs=0.02)
        assert float(row['ratio']) == pytest.approx(float(row['time']) / bound, abs=0.02)
        error = math.dist(end[1:3], goal)
        assert float(row['position']) == pytest.approx(1e3 * error, abs=1.0)
        assert float(row['heading']) == pytest.approx(
            abs(math.remainder(end[3] - float(row['phi']), 2.0 * math.pi)), abs=0.01)
        assert 0.0 <= float(row['answer']) < 2.0
        # Through vision and eight processes the robot drives there (the 1 cm is
        # reported, not tested: the final approach is the controller's, and from a colour
        # disc at rest the heading it starts with is a guess).
        log = (output / robot / 'trajectory_node.log').read_text()
        assert error < 0.5 * math.dist(start[1:3], goal), log
    closest = min(float(np.hypot(*(truth[first][:, 1:3] - np.column_stack(
        [np.interp(truth[first][:, 0], truth[second][:, 0], truth[second][:, k])
         for k in (1, 2)])).T).min())
        for index, first in enumerate(ROBOTS) for second in ROBOTS[index + 1:])
    printed = next(line for line in result.stdout.splitlines()
                   if line.startswith('closest approach of any two robots:'))
    # The demo's own subscription and its recorder's may differ by a sample or so.
    assert float(printed.split()[-2]) == pytest.approx(closest, abs=0.003)
    for log in [output / 'camera_node.log', output / 'sim_robot_node.log'] + [
            output / robot / f'{node}.log' for robot in ROBOTS
            for node in ('controller_node', 'trajectory_node')]:
        assert 'Traceback' not in log.read_text()
    # The goals went to idle nodes: the rig's lap files were not loaded.
    assert 'idle, waiting for goals' in (output / 'r1' / 'trajectory_node.log').read_text()
    assert (output / 'goals.png').exists()
