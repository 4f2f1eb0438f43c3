"""The nodes that handle no image do not load OpenCV (memory per process in a team)."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('module', ['visual_tracking.nodes.trajectory_node',
                                    'visual_tracking.nodes.controller_node'])
def test_node_without_images_does_not_import_opencv(module):
    probe = f'import sys, {module}; print("cv2" in sys.modules)'
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == 'False'


def test_the_camera_node_does():
    """The probe can fail: the module that handles images loads OpenCV."""
    probe = 'import sys, visual_tracking.nodes.camera_node; print("cv2" in sys.modules)'
    result = subprocess.run([sys.executable, '-c', probe], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == 'True'
