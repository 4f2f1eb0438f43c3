"""
A team of three as separate processes, started as ``ros2 run`` would, through vt-demo.

The rig is config/soccer_rig_3.yaml with each robot's reference cut to its first half lap
(10 s), given to ``vt-demo --rig``: one sim_robot_node and one camera_node, and per robot
``rN`` a controller_node and a trajectory_node in namespace ``/rN``, eight processes.
"""

import json
import os
import subprocess
import sys

from mcap.reader import make_reader
import numpy as np
import pytest
from ros_harness import short_rig

pytestmark = pytest.mark.ros

ROBOTS = ('r1', 'r2', 'r3')
#: Segments of each shipped lap (5 s each) that the short run keeps.
SEGMENTS = 2


def test_demo_runs_the_team_loop_in_separate_processes(tmp_path):
    rig = short_rig('soccer_rig_3.yaml', [f'/{robot}/trajectory_node' for robot in ROBOTS],
                    SEGMENTS, tmp_path)
    demo = [sys.executable, '-m', 'visual_tracking.demo', '--rig', str(rig),
            '--output', str(tmp_path / 'out'), '--domain-id', '112', '--timeout', '150']
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(demo, env=environment, capture_output=True, text=True, timeout=200)
    assert result.returncode == 0, result.stdout + result.stderr
    output = tmp_path / 'out'
    for robot in ROBOTS:
        metrics = json.loads((output / robot / 'metrics.json').read_text())
        samples = np.loadtxt(output / robot / 'samples.csv', delimiter=',', skiprows=1)
        error = np.hypot(samples[:, 1] - samples[:, 3], samples[:, 2] - samples[:, 4])
        second_half = error[len(error) // 2:]
        print(f'{robot} in separate processes: SSE {metrics["SSE"]:.1f}; second half mean '
              f'{second_half.mean():.2f} px, max {second_half.max():.2f} px')
        # As for one robot (test_nodes_processes): eight processes on shared cores add
        # timing jitter that costs a few px at times; 3 px mean over the second half still
        # fails a robot that lags, follows another's reference or is lost by the camera.
        assert len(samples) == 5 * SEGMENTS * 10
        assert np.all(np.isfinite(samples))
        assert second_half.mean() < 3.0
        for node in ('controller_node', 'trajectory_node'):
            assert 'Traceback' not in (output / robot / f'{node}.log').read_text()
    for node in ('sim_robot_node', 'camera_node'):
        assert 'Traceback' not in (output / f'{node}.log').read_text()
    assert (output / 'demo.png').exists()
    with open(output / 'run.mcap', 'rb') as stream:
        topics = {channel.topic for channel in make_reader(stream).get_summary().channels.values()}
    assert {f'/{robot}/{topic}' for robot in ROBOTS
            for topic in ('cmd_vel', 'marker_pose', 'ground_truth_image', 'reference')} <= topics
