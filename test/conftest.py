"""
Shared fixtures: the paper-like tilted camera and reference, and the ROS session.

This file loads no ROS itself (test_ros_marker.py checks it): the tests not marked ``ros``
run without rclpy.
"""

import os

from hypothesis import settings
import numpy as np
import pytest

from visual_tracking.core.bezier import BezierSpline, Waypoint
from visual_tracking.core.camera import (
    GroundPlaneCamera,
    homography_from_camera,
    intrinsic_matrix,
)
from visual_tracking.nodes import exit_timer

# The same commit passes or fails the same way every time: Hypothesis draws its examples from a
# seed fixed by each test and keeps no database of past failures (CI and the default). Found
# failures are pinned with @example. `scripts/test --hypothesis-profile=random` explores anew.
settings.register_profile('derandomized', derandomize=True, database=None, print_blob=True)
settings.register_profile('random', derandomize=False, print_blob=True)
settings.load_profile('derandomized')

#: Camera 2.2 m above the floor, 1.2 m behind the origin, looking 45 deg down at (0, 1, 0).
CAMERA_POSITION = (0.0, -1.2, 2.2)
CAMERA_LOOK_AT = (0.0, 1.0, 0.0)

#: The image-frame reference of the closed-loop tests (px, s): 5 segments of 5 s, order 5.
REFERENCE_WAYPOINTS = (
    Waypoint([100, 400], -0.2, 40, -0.02, 0),
    Waypoint([320, 340], -0.35, 45, -0.1, 0),
    Waypoint([520, 260], -1.3, 40, -0.22, 0),
    Waypoint([470, 110], -2.6, 42, -0.2, 0),
    Waypoint([260, 90], -3.3, 42, -0.16, 0),
    Waypoint([120, 200], -4.2, 40, -0.1, 0),
)


@pytest.fixture(autouse=True)
def no_hard_exit(monkeypatch):
    """
    Make ``os._exit`` inside the test process an error, not the silent end of the run.

    A node's ``main`` ends its process with ``os._exit(0)`` once ROS is down; called in
    process by a test that goes wrong, that would end pytest with exit code 0 and a partial
    run that looks like a pass.
    """
    test_process, hard_exit = os.getpid(), os._exit

    def refuse(code):
        if os.getpid() != test_process:
            hard_exit(code)  # a forked worker (multiprocessing, flake8's jobs) ends as usual
        raise RuntimeError(f'os._exit({code}) called in the test process')
    monkeypatch.setattr(os, '_exit', refuse)
    # A stop's last resort ends its process from a thread of the C library (or
    # faulthandler's): nothing here could refuse it. Tests of it run nodes as processes.
    monkeypatch.setattr(exit_timer, 'arm_last_resort', lambda seconds: lambda: None)


@pytest.fixture
def intrinsics():
    """Return the intrinsic matrix S of eq 3: f = 600 px, principal point (320, 240) px."""
    return intrinsic_matrix(600.0, 600.0, 320.0, 240.0)


@pytest.fixture
def homography(intrinsics):
    """Return the floor -> image homography of the tilted camera."""
    return homography_from_camera(intrinsics, list(CAMERA_POSITION), list(CAMERA_LOOK_AT))


@pytest.fixture
def camera(homography):
    """Return the tilted ground-plane camera."""
    return GroundPlaneCamera(homography)


@pytest.fixture
def reference_waypoints():
    """Return the waypoints of the reference (px, rad, px/s, rad/s, px/s^2)."""
    return list(REFERENCE_WAYPOINTS)


@pytest.fixture
def reference(reference_waypoints):
    """Return the image-frame reference spline (px) of the closed-loop experiments."""
    return BezierSpline.from_waypoints(reference_waypoints, [5.0] * 5, order=5)


@pytest.fixture
def rng():
    """Return a seeded generator: every test run draws the same numbers."""
    return np.random.default_rng(20240611)


def _session_of(node):
    """Open the RosSession that ``node``'s closest ``ros`` mark asks for."""
    # Imported here: the harness loads rclpy, which only the ros tests may.
    from ros_harness import open_session
    mark = node.get_closest_marker('ros')
    if mark is None or 'domain_id' not in mark.kwargs:
        pytest.fail(f'{node.nodeid} uses a ROS session: mark it ros(domain_id=N)',
                    pytrace=False)
    return open_session(**mark.kwargs)


@pytest.fixture
def ros_session(request):
    """
    Yield a RosSession for one test; its nodes are destroyed and the context shut down after.

    The test's ``ros`` mark chooses the DDS isolation: ``@pytest.mark.ros(domain_id=61)`` keeps
    discovery inside this process on domain 61; ``discovery='LOCALHOST'`` also finds node
    processes started on this machine (they inherit the environment).
    """
    with _session_of(request.node) as session:
        yield session


@pytest.fixture(scope='module')
def module_ros_session(request):
    """Yield one RosSession for a whole module, isolated as the module's ``pytestmark`` says."""
    with _session_of(request.node) as session:
        yield session
