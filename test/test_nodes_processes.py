"""The four nodes as separate processes, started as ``ros2 run`` would, through vt-demo."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def test_demo_runs_the_full_loop_in_separate_processes(tmp_path):
    demo = [sys.executable, '-m', 'visual_tracking.demo', '--output', str(tmp_path),
            '--domain-id', '62', '--timeout', '120']
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(demo, env=environment, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    samples = np.loadtxt(tmp_path / 'samples.csv', delimiter=',', skiprows=1)
    error = np.hypot(samples[:, 1] - samples[:, 3], samples[:, 2] - samples[:, 4])
    second_half = error[len(error) // 2:]
    print(f'separate processes: {metrics}; second half mean {second_half.mean():.2f} px, '
          f'max {second_half.max():.2f} px')
    # The same rig in one process settles to 0.4 px mean; four processes on two shared cores
    # add timing jitter (late frames, a tick or a command late), which costs a few px at times.
    # 3 px mean over the second half still fails a loop that lags or loses the robot.
    assert len(samples) == 250
    assert second_half.mean() < 3.0
    assert np.all(np.isfinite(samples))
    assert (tmp_path / 'run.mcap').stat().st_size > 10_000
    assert (tmp_path / 'demo.png').exists()
    for name in ('sim_robot_node', 'camera_node', 'trajectory_node', 'controller_node'):
        assert 'Traceback' not in (tmp_path / f'{name}.log').read_text()


@pytest.mark.parametrize('content, reason', [
    ('controller_node:\n  ros__parameters:\n    horizon: [1, 2\n', "Couldn't parse params file"),
    ('controller_node:\n  ros__parameters:\n    horizon: 0\n', 'horizon'),
    # With the other problems: the homography is not given either.
    ('controller_node:\n  ros__parameters:\n    horizon: 2.5\n',
     "simulated rig's\n  parameter horizon must be of type integer, got 2.5 (double)\n"),
    ('controller_node:\n  ros__parameters:\n    homography: [1.0, 0.0]\n', 'homography'),
], ids=['malformed_yaml', 'out_of_range', 'wrong_type', 'wrong_length'])
def test_a_bad_parameter_file_stops_the_node_with_the_reason(tmp_path, content, reason):
    from visual_tracking.demo.processes import node_command
    parameters = tmp_path / 'bad.yaml'
    parameters.write_text(content)
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='OFF', ROS_DOMAIN_ID='63')
    result = subprocess.run(node_command('controller_node') + [
        '--ros-args', '--params-file', str(parameters)], env=environment,
        capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert reason in result.stderr
    assert 'Traceback' not in result.stderr
