"""The demo's observer node: records the run to MCAP and collects what the metrics need."""

from __future__ import annotations

from pathlib import Path
import subprocess
import time

from geometry_msgs.msg import (PointStamped, PoseStamped, PoseWithCovarianceStamped, Twist,
                               Vector3Stamped)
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
_TOPICS = {'cmd_vel': Twist, 'marker_pose': PoseWithCovarianceStamped,
           'ground_truth': PoseStamped, 'ground_truth_image': PointStamped,
           'tracking_error': Vector3Stamped}
_LATCHED_TOPICS = {'reference': MultiDOFJointTrajectory, 'reference_path': PathMessage}
#: (topic, publishers, subscribers incl. this observer) that mean every node is connected.
_CONNECTED = (('cmd_vel', 1, 2), ('marker_pose', 1, 2), ('image_raw', 1, 1),
              ('ground_truth_image', 1, 1), ('reference', 1, 2))


def _connected(node) -> bool:
    return all(node.count_publishers(topic) >= publishers
               and node.count_subscribers(topic) >= subscribers
               for topic, publishers, subscribers in _CONNECTED)


def observe(mcap_path: Path, processes: dict[str, subprocess.Popen], timeout: float,
            sample_time: float, settle: float = 1.5) -> RecordedRun | None:
    """
    Record until the reference has run out (plus ``settle`` s); None if the loop failed.

    ``sample_time`` is the controller's Ts (s): the metrics are taken at ``t_k = start + k Ts``.
    """
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('vt_demo_observer', context=context, parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    recorder = McapRecorder(mcap_path)
    truth, commands = [], []
    state = {'reference': None, 'start': None}

    def now_ns() -> int:
        return node.get_clock().now().nanoseconds

    def recording(topic):
        def callback(message):
            recorder.record(f'/{topic}', message, now_ns())
            if topic == 'ground_truth_image':
                truth.append((stamp_to_seconds(message.header.stamp), message.point.x,
                              message.point.y))
            elif topic == 'cmd_vel':
                commands.append((now_ns() * 1e-9, message.linear.x, message.angular.z))
            elif topic == 'reference' and message.header.stamp.sec + message.header.stamp.nanosec:
                state['reference'] = reference_from_message(message)
                state['start'] = stamp_to_seconds(message.header.stamp)
        return callback

    for topic, kind in _TOPICS.items():
        node.create_subscription(kind, topic, recording(topic), 50)
    for topic, kind in _LATCHED_TOPICS.items():
        node.create_subscription(kind, topic, recording(topic), _LATCHED)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    began = time.monotonic()
    completed = False
    try:
        if not _start_when_connected(node, executor, processes, began + timeout):
            return None
        while time.monotonic() - began < timeout:
            executor.spin_once(timeout_sec=0.05)
            if any(process.poll() is not None for process in processes.values()):
                break
            reference, start = state['reference'], state['start']
            if reference is not None and now_ns() * 1e-9 > start + reference.duration + settle:
                completed = True
                break
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    if not completed or len(truth) < 2 or not commands:
        print('vt-demo: the run did not complete', flush=True)
        return None
    truth_table, command_table = np.array(truth), np.array(commands)
    return RecordedRun(state['reference'], state['start'], sample_time, truth_table[:, 0],
                       truth_table[:, 1:], command_table[:, 0], command_table[:, 1:],
                       time.monotonic() - began)


def _start_when_connected(node, executor, processes, deadline: float) -> bool:
    """Wait until every node is connected, then start the reference (its ~/start service)."""
    client = node.create_client(Trigger, '/trajectory_node/start')
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if any(process.poll() is not None for process in processes.values()):
            return False
        if _connected(node) and client.service_is_ready():
            break
    else:
        return False
    settled = time.monotonic() + 0.5  # let DDS match the endpoints it has discovered
    while time.monotonic() < settled:
        executor.spin_once(timeout_sec=0.05)
    future = client.call_async(Trigger.Request())
    executor.spin_until_future_complete(future, timeout_sec=max(deadline - time.monotonic(), 1))
    return future.done() and future.result() is not None and future.result().success
