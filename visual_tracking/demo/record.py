"""
``vt-record``: record a run of the rig to MCAP, simulated or real, until Ctrl-C.

It records each robot's poses, reference, commands, goal state and odometry, and every
diagnostics topic, subscribing to each topic as it appears with the type and QoS its
publishers offer (``cmd_vel`` may be Twist or TwistStamped; ``--cmd-vel-topic`` names a base's
own, e.g. ``diff_drive_controller/cmd_vel``, in each robot's namespace). Messages are logged on the
node's clock: the wall clock, or ``/clock`` when run with ``-p use_sim_time:=true``. The
demo's observer records with the same :class:`TopicRecorder`; ``vt-report`` reads the file.
"""

from __future__ import annotations

import argparse
from collections import Counter
from pathlib import Path
import sys
from typing import Callable, Optional, Sequence

from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidTopicNameException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rclpy.validate_topic_name import validate_topic_name

from visual_tracking.demo.recording import McapRecorder, message_class
from visual_tracking.nodes.parameters import check_robot_names
from visual_tracking.nodes.runner import end_process, spin_nodes
from visual_tracking.nodes.unknown_parameters import check_node_parameters

#: Each robot's topics, under its prefix (``r1/``, or none for the single robot).
ROBOT_TOPICS = ('marker_pose', 'floor_pose', 'reference', 'reference_path', 'rejoin_path',
                'cmd_vel', 'tracking_error', 'odometry', 'goal_status', 'ground_truth',
                'ground_truth_image')
#: Recorded on any topic: ``/diagnostics`` and every node's ``~/status``.
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: How often (s, steady clock) the graph is looked at for topics that appeared.
DISCOVERY_PERIOD = 0.2
#: Messages a subscription may queue before the recorder takes them.
DEPTH = 100

#: Called with (topic, message) after each recorded message.
Listener = Callable[[str, object], None]


def _qos(node: Node, topic: str) -> QoSProfile:
    """
    Return a QoS that matches every publisher of ``topic``, as rosbag2 chooses it.

    Transient local only when every publisher offers it (a latched reference is then
    received from before the recorder started), best effort when any publisher is.
    """
    offered = [info.qos_profile for info in node.get_publishers_info_by_topic(topic)]
    latched = bool(offered) and all(profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                    for profile in offered)
    best_effort = any(profile.reliability == ReliabilityPolicy.BEST_EFFORT for profile in offered)
    return QoSProfile(
        depth=DEPTH,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE)


class TopicRecorder:
    """Records the rig's topics to an MCAP file on ``node``'s clock; :meth:`close` ends it."""

    def __init__(self, node: Node, path: str | Path, prefixes: Sequence[str] = ('',),
                 listener: Optional[Listener] = None, cmd_vel_topic: str = 'cmd_vel') -> None:
        self._node = node
        self._mcap = McapRecorder(path)
        # A real base takes its commands further down the robot's namespace
        # (diff_drive_controller/cmd_vel); they are recorded under that name.
        topics = [cmd_vel_topic if topic == 'cmd_vel' else topic for topic in ROBOT_TOPICS]
        self._wanted = {f'/{prefix}{topic}' for prefix in prefixes for topic in topics}
        self._listener = listener
        self._subscriptions = {}
        self.counts: Counter[str] = Counter()
        # On the steady clock: under use_sim_time a timer waits for /clock, which may come late.
        node.create_timer(DISCOVERY_PERIOD, self.discover,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.discover()

    def discover(self) -> None:
        """Subscribe to the wanted topics that have appeared since the last look."""
        for topic, types in self._node.get_topic_names_and_types():
            # Only once published: the QoS to match is the publishers'.
            if (topic in self._subscriptions
                    or not (topic in self._wanted or DIAGNOSTICS_TYPE in types)
                    or not self._node.count_publishers(topic)):
                continue
            try:
                kind = message_class(DIAGNOSTICS_TYPE if DIAGNOSTICS_TYPE in types else types[0])
            except ValueError as error:
                self._node.get_logger().warning(f'{topic} not recorded: {error}')
                self._subscriptions[topic] = None
                continue
            self._subscriptions[topic] = self._node.create_subscription(
                kind, topic, self._recording(topic), _qos(self._node, topic))
            self._node.get_logger().info(f'recording {topic} ({types[0]})')

    def _recording(self, topic: str) -> Callable[[object], None]:
        def callback(message) -> None:
            self._mcap.record(topic, message, self._node.get_clock().now().nanoseconds)
            self.counts[topic] += 1
            if self._listener is not None:
                self._listener(topic, message)
        return callback

    def close(self) -> None:
        """Write the file's summary and close it."""
        self._mcap.close()


class RecorderNode(Node):
    """The ``vt_record`` node: its file is closed first thing when the runner stops it."""

    def __init__(self) -> None:
        super().__init__('vt_record')
        self._recording: Optional[tuple[Path, TopicRecorder]] = None

    def start(self, path: Path, prefixes: Sequence[str], cmd_vel_topic: str) -> None:
        """Record to ``path``; say on which clock."""
        self._recording = path, TopicRecorder(self, path, prefixes, cmd_vel_topic=cmd_vel_topic)
        clock = ('simulated time (/clock)' if self.get_parameter('use_sim_time').value
                 else 'wall clock')
        print(f'vt-record: recording to {path} on the {clock}; Ctrl-C stops', flush=True)

    def on_shutdown(self) -> None:
        """
        Close the file and say what it holds, once.

        Before the nodes are destroyed: the runner ends a teardown stuck in the middleware
        after a bounded time, and the file must be complete by then.
        """
        if self._recording is None:
            return
        (path, recorder), self._recording = self._recording, None
        recorder.close()
        print(f'vt-record: wrote {path}: '
              + (', '.join(f'{topic} {count}' for topic, count in sorted(recorder.counts.items()))
                 or 'no messages'), flush=True)


def _arguments(argv: Sequence[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        prog='vt-record', description=__doc__.strip().splitlines()[0],
        epilog='ROS arguments follow --ros-args, e.g. --ros-args -p use_sim_time:=true')
    parser.add_argument('--output', required=True, help='folder for run.mcap (created)')
    parser.add_argument('--robots', nargs='*', default=[],
                        help='robot names (their topics under N/); none: one robot, root '
                        'namespace')
    parser.add_argument('--cmd-vel-topic', default='cmd_vel',
                        help="each robot's command topic, in its namespace, as the controllers "
                        'publish it (real_team.launch.py: diff_drive_controller/cmd_vel); '
                        'default cmd_vel')
    return parser.parse_args(argv)


def _refuse_cmd_vel_topic(topic: str) -> Optional[str]:
    """Return why ``topic`` cannot be each robot's command topic, or None."""
    try:
        validate_topic_name(topic)
    except InvalidTopicNameException as error:
        return f'--cmd-vel-topic {topic!r}: {str(error).splitlines()[0]}'
    if topic.startswith(('/', '~')):
        return (f"--cmd-vel-topic {topic!r} is not relative: it is looked up in each robot's "
                'namespace (e.g. diff_drive_controller/cmd_vel)')
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Record until Ctrl-C (SIGINT) or SIGTERM, then end the process (exit 0); bad arguments: 2."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _arguments(remove_ros_args(argv))
    refusal = check_robot_names(args.robots)
    if refusal is None:
        refusal = _refuse_cmd_vel_topic(args.cmd_vel_topic)
    path = Path(args.output) / 'run.mcap'
    if refusal is None and path.exists():
        refusal = f'{path} exists; give another --output'
    if refusal is not None:
        print(f'vt-record: {refusal}', file=sys.stderr)
        return 2
    arguments = ['vt-record', *argv]
    nodes: list[RecorderNode] = []

    def create(created: list[Node]) -> None:
        node = RecorderNode()
        created.append(node)
        nodes.append(node)
        # Before the file exists: a refused start must not leave one that blocks the retry.
        check_node_parameters(node, arguments)
        path.parent.mkdir(parents=True, exist_ok=True)
        node.start(path, [f'{name}/' for name in args.robots] or [''], args.cmd_vel_topic)

    # The nodes' own runner: Ctrl-C only sets a flag checked between waits, so it never
    # lands inside a call into rclpy (rclpy.spin's handler did: an RCLError under load).
    spin_nodes('vt-record', create, arguments)
    # The runner calls on_shutdown only while ROS is up: after an external shutdown, here.
    nodes[0].on_shutdown()
    # As the nodes end: the interpreter's finalisation has nothing left to save, and a
    # second Ctrl-C during it would end the process by the signal.
    end_process()
