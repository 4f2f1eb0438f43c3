"""
The demo's observer node: records the run to MCAP and collects what the metrics need.

It watches every robot of the rig, each known by its topic prefix (``'r1/'`` ..., or ``''``
for the single robot): ``<prefix>cmd_vel``, ``<prefix>ground_truth_image``,
``<prefix>reference`` ... and starts each robot's reference (``/<prefix>trajectory_node/start``).
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import time
from typing import Mapping

from geometry_msgs.msg import (PointStamped, PoseStamped, PoseWithCovarianceStamped,
                               TwistStamped, Vector3Stamped)
from nav_msgs.msg import Path as PathMessage
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

from visual_tracking.demo.recorded import RecordedRun
from visual_tracking.demo.recording import McapRecorder
from visual_tracking.nodes.messages import reference_from_message, stamp_to_seconds

_LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      reliability=ReliabilityPolicy.RELIABLE)
#: Each robot's topics, under its prefix.
_TOPICS = {'cmd_vel': TwistStamped, 'marker_pose': PoseWithCovarianceStamped,
           'ground_truth': PoseStamped, 'ground_truth_image': PointStamped,
           'tracking_error': Vector3Stamped}
_LATCHED_TOPICS = {'reference': MultiDOFJointTrajectory, 'reference_path': PathMessage}
#: (topic, publishers, subscribers incl. this observer) that mean a robot's nodes are
#: connected, under its prefix; and the same for the rig's shared camera images.
_ROBOT_CONNECTED = (('cmd_vel', 1, 2), ('marker_pose', 1, 2), ('ground_truth_image', 1, 1),
                    ('reference', 1, 2))
_SHARED_CONNECTED = (('image_raw', 1, 1),)


def _connected(node, prefixes) -> bool:
    wanted = list(_SHARED_CONNECTED) + [(prefix + topic, publishers, subscribers)
                                        for prefix in prefixes
                                        for topic, publishers, subscribers in _ROBOT_CONNECTED]
    return all(node.count_publishers(topic) >= publishers
               and node.count_subscribers(topic) >= subscribers
               for topic, publishers, subscribers in wanted)


class _RobotLog:
    """One robot's truth (clock s, px), commands (clock s, v, omega) and running reference."""

    def __init__(self) -> None:
        self.truth: list[tuple[float, float, float]] = []
        self.commands: list[tuple[float, float, float]] = []
        self.reference = None
        self.start: float | None = None

    def add(self, topic: str, message, now: float) -> None:
        """Keep what the metrics need of ``message``, received on ``topic`` at ``now`` (s)."""
        if topic == 'ground_truth_image':
            self.truth.append((stamp_to_seconds(message.header.stamp), message.point.x,
                               message.point.y))
        elif topic == 'cmd_vel':
            self.commands.append((now, message.twist.linear.x, message.twist.angular.z))
        elif topic == 'reference' and message.header.stamp.sec + message.header.stamp.nanosec:
            # A zero stamp is a reference that is not running.
            self.reference = reference_from_message(message)
            self.start = stamp_to_seconds(message.header.stamp)

    def end(self) -> float | None:
        """Clock time (s) at which the running reference ends; None before it runs."""
        return None if self.reference is None else self.start + self.reference.duration

    def run(self, sample_time: float, wall_seconds: float) -> RecordedRun | None:
        """Return the recorded run; None when too little was recorded for the metrics."""
        if self.reference is None or len(self.truth) < 2 or not self.commands:
            return None
        truth, commands = np.array(self.truth), np.array(self.commands)
        return RecordedRun(self.reference, self.start, sample_time, truth[:, 0], truth[:, 1:],
                           commands[:, 0], commands[:, 1:], wall_seconds)


def observe(mcap_path: Path, processes: dict[str, subprocess.Popen], timeout: float,
            sample_times: Mapping[str, float], settle: float = 1.5
            ) -> dict[str, RecordedRun] | None:
    """
    Record until every robot's reference has run out (plus ``settle`` s); None on failure.

    ``sample_times`` maps each robot's prefix to its controller's Ts (s): its metrics are
    taken at ``t_k = start + k Ts``. The runs come back by prefix.
    """
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('vt_demo_observer', context=context, parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    recorder = McapRecorder(mcap_path)
    logs = {prefix: _RobotLog() for prefix in sample_times}

    def now_ns() -> int:
        return node.get_clock().now().nanoseconds

    def recording(prefix, topic):
        def callback(message):
            recorder.record(f'/{prefix}{topic}', message, now_ns())
            logs[prefix].add(topic, message, now_ns() * 1e-9)
        return callback

    for prefix in logs:
        for topic, kind in _TOPICS.items():
            node.create_subscription(kind, prefix + topic, recording(prefix, topic), 50)
        for topic, kind in _LATCHED_TOPICS.items():
            node.create_subscription(kind, prefix + topic, recording(prefix, topic), _LATCHED)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    began = time.monotonic()
    completed = False
    try:
        if not _start_when_connected(node, executor, processes, list(logs),
                                     began + timeout):
            return None
        while time.monotonic() - began < timeout:
            executor.spin_once(timeout_sec=0.05)
            if any(process.poll() is not None for process in processes.values()):
                break
            ends = [log.end() for log in logs.values()]
            if None not in ends and now_ns() * 1e-9 > max(ends) + settle:
                completed = True
                break
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    wall_seconds = time.monotonic() - began
    runs = {prefix: log.run(sample_times[prefix], wall_seconds) for prefix, log in logs.items()}
    if not completed or None in runs.values():
        print('vt-demo: the run did not complete', flush=True)
        return None
    return runs


def _start_when_connected(node, executor, processes, prefixes, deadline: float) -> bool:
    """Wait until every node is connected, then start every reference (their ~/start)."""
    clients = [node.create_client(Trigger, f'/{prefix}trajectory_node/start')
               for prefix in prefixes]
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if any(process.poll() is not None for process in processes.values()):
            return False
        if _connected(node, prefixes) and all(client.service_is_ready() for client in clients):
            break
    else:
        return False
    settled = time.monotonic() + 0.5  # let DDS match the endpoints it has discovered
    while time.monotonic() < settled:
        executor.spin_once(timeout_sec=0.05)
    # All requests go out before any answer is awaited: the references start together.
    futures = [client.call_async(Trigger.Request()) for client in clients]
    answered_by = max(deadline, time.monotonic() + 1.0)
    while time.monotonic() < answered_by and not all(future.done() for future in futures):
        executor.spin_once(timeout_sec=0.05)
    return all(future.done() and future.result() is not None and future.result().success
               for future in futures)
