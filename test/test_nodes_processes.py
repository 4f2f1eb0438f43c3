"""The four nodes as separate processes, started as ``ros2 run`` would, through vt-demo."""

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


def test_demo_runs_the_full_loop_in_separate_processes(tmp_path):
    demo = [sys.executable, '-m', 'visual_tracking.demo', '--output', str(tmp_path),
            '--domain-id', '62', '--timeout', '120']
    environment = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run(demo, env=environment, capture_output=True, text=True, timeout=180)
    assert result.returncode == 0, result.stdout + result.stderr
    metrics = json.loads((tmp_path / 'metrics.json').read_text())
    print(f'separate processes: {metrics}')
    # The in-process loop of the same rig gives SAE ~ 550 px over 250 samples, mostly the
    # first second's correction of the 23 px initial offset; 1500 px means a mean error
    # under 6 px, which a loop that loses the robot or runs late cannot reach.
    assert metrics['SAE'] < 1500.0
    assert (tmp_path / 'run.mcap').stat().st_size > 10_000
    assert (tmp_path / 'demo.png').exists()
    for name in ('sim_robot_node', 'camera_node', 'trajectory_node', 'controller_node'):
        assert 'Traceback' not in (tmp_path / f'{name}.log').read_text()
