"""
vt-start: start a team on one stamp, by publishing it on ``/team/start_at``.

Every robot's trajectory_node of a team listens there (its ``start_at`` remapped): the
stamp becomes ``t = 0`` of its loaded reference, or the start of its next goal. The stamp
is the publisher's clock now plus ``--in`` seconds; with ``--ros-args -p
use_sim_time:=true`` it is simulated time, as the simulated rig's nodes read it.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Callable, Optional, Sequence

from builtin_interfaces.msg import Time
import rclpy
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from visual_tracking.nodes.messages import seconds_to_stamp
from visual_tracking.nodes.team_start import TEAM_START_TOPIC

#: How long (s, wall) to wait for a trajectory node to subscribe, and to let it receive.
DISCOVERY_WAIT = 5.0
DELIVERY_WAIT = 0.5


def publish_start(node: Node, delay: float, topic: str = TEAM_START_TOPIC,
                  spin: Optional[Callable[[], None]] = None,
                  listeners: int = 1) -> tuple[Optional[float], int]:
    """
    Publish now + ``delay`` s (the node's clock) on ``topic``; return it and the listeners.

    Waits up to :data:`DISCOVERY_WAIT` s for ``listeners`` subscribers first, so the stamp
    is not lost to discovery (fewer found: nothing is published, and the start is None), and
    spins (``spin``, default: ``node`` alone) :data:`DELIVERY_WAIT` s after, so it is
    delivered.
    """
    spin = spin or (lambda: rclpy.spin_once(node, timeout_sec=0.05))
    publisher = node.create_publisher(Time, topic, 10)
    deadline = time.monotonic() + DISCOVERY_WAIT
    # Every robot's, not the first one's: a robot discovered after the publish never starts,
    # and a team started in part is worse than one not started.
    while publisher.get_subscription_count() < listeners and time.monotonic() < deadline:
        spin()
    found = publisher.get_subscription_count()
    if found < listeners:
        return None, found
    start = node.get_clock().now().nanoseconds * 1e-9 + delay
    publisher.publish(seconds_to_stamp(start))
    deadline = time.monotonic() + DELIVERY_WAIT
    while time.monotonic() < deadline:
        spin()
    return start, publisher.get_subscription_count()


def main(argv: Optional[Sequence[str]] = None) -> None:
    """Entry point of ``vt-start [--in SECONDS] [--listeners N] [--topic T] [--ros-args ...]``."""
    arguments = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog='vt-start', description=__doc__.strip().splitlines()[0])
    parser.add_argument('--in', dest='delay', type=float, default=1.0,
                        help='seconds from now to the start (default 1.0)')
    parser.add_argument('--listeners', type=int, default=1, metavar='N',
                        help='trajectory nodes to wait for before publishing, e.g. 3 for a '
                        'team of three (default 1); fewer found: nothing is published')
    parser.add_argument('--topic', default=TEAM_START_TOPIC,
                        help=f'where to publish the stamp (default {TEAM_START_TOPIC})')
    options = parser.parse_args(remove_ros_args(arguments)[1:])
    if not options.delay >= 0.0:
        parser.error(f'--in must be >= 0 s, got {options.delay}')
    if options.listeners < 1:
        parser.error(f'--listeners must be >= 1, got {options.listeners}')
    rclpy.init(args=arguments)
    node = rclpy.create_node('vt_start')
    try:
        start, listeners = publish_start(node, options.delay, options.topic,
                                         listeners=options.listeners)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if start is None:
        print(f'vt-start: {listeners} of {options.listeners} listeners on {options.topic} '
              f'found in {DISCOVERY_WAIT:g} s: nothing published', file=sys.stderr)
        raise SystemExit(1)
    print(f'start at t = {start:.3f} s published on {options.topic} '
          f'({listeners} subscriber{"s" if listeners != 1 else ""})')
