"""
The demo's observer node: records the run to MCAP and waits for every reference to run out.

It watches every robot of the rig, each known by its topic prefix (``'r1/'`` ..., or ``''``
for the single robot), records with vt-record's :class:`TopicRecorder` on simulated time, and
starts each robot's reference (``/<prefix>trajectory_node/start``). The metrics are read back
from the file (``demo/report.py``), as ``vt-report`` reads it.
"""

from __future__ import annotations

from pathlib import Path
import subprocess
import time
from typing import Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.logging import LoggingSeverity
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from visual_tracking.demo.record import TopicRecorder
from visual_tracking.nodes.messages import reference_from_message, reference_start

#: (topic, publishers, subscribers incl. this observer) that mean a robot's nodes are
#: connected, under its prefix; and the same for the rig's shared camera images.
_ROBOT_CONNECTED = (('cmd_vel', 1, 2), ('marker_pose', 1, 2), ('ground_truth_image', 1, 1),
                    ('reference', 1, 2))
_SHARED_CONNECTED = (('image_raw', 1, 1),)
#: Topics whose first message must have reached the recorder before the references start:
#: a matched endpoint in the graph is not yet a delivered sample, and under load the first
#: half second of ground truth was once lost, so the run's samples did not cover its start.
_FLOWING = ('marker_pose', 'ground_truth_image')


def _connected(node, prefixes) -> bool:
    wanted = list(_SHARED_CONNECTED) + [(prefix + topic, publishers, subscribers)
                                        for prefix in prefixes
                                        for topic, publishers, subscribers in _ROBOT_CONNECTED]
    return all(node.count_publishers(topic) >= publishers
               and node.count_subscribers(topic) >= subscribers
               for topic, publishers, subscribers in wanted)


def observe(mcap_path: Path, processes: dict[str, subprocess.Popen], timeout: float,
            prefixes: Sequence[str], settle: float = 1.5) -> float | None:
    """
    Record until every robot's reference has run out (plus ``settle`` s).

    Return the wall-clock seconds it took; None when the run did not complete.
    """
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('vt_demo_observer', context=context, parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    references = {f'/{prefix}reference': prefix for prefix in prefixes}
    ends: dict[str, float | None] = dict.fromkeys(prefixes)

    def note_end(topic, message) -> None:
        start = reference_start(message) if topic in references else None
        if start is not None:
            ends[references[topic]] = start + reference_from_message(message).duration

    # The demo's output is its metrics, not the topics it finds.
    node.get_logger().set_level(LoggingSeverity.WARN)
    recorder = TopicRecorder(node, mcap_path, prefixes, note_end)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    began = time.monotonic()
    completed = False
    try:
        if not _start_when_connected(node, executor, processes, prefixes, recorder,
                                     began + timeout):
            return None
        while time.monotonic() - began < timeout:
            executor.spin_once(timeout_sec=0.05)
            if any(process.poll() is not None for process in processes.values()):
                break
            if (None not in ends.values()
                    and node.get_clock().now().nanoseconds * 1e-9 > max(ends.values()) + settle):
                completed = True
                break
    finally:
        recorder.close()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    if not completed:
        print('vt-demo: the run did not complete', flush=True)
        return None
    return time.monotonic() - began


def _start_when_connected(node, executor, processes, prefixes, recorder: TopicRecorder,
                          deadline: float) -> bool:
    """
    Wait until every node is connected, then start every reference (their ~/start).

    Connected: the graph shows every endpoint, and the recorder has received the first message
    of each robot's measured and true positions.
    """
    flowing = [f'/{prefix}{topic}' for prefix in prefixes for topic in _FLOWING]
    clients = [node.create_client(Trigger, f'/{prefix}trajectory_node/start')
               for prefix in prefixes]
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if any(process.poll() is not None for process in processes.values()):
            return False
        if (_connected(node, prefixes) and all(client.service_is_ready() for client in clients)
                and all(recorder.counts[topic] for topic in flowing)):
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
