"""
The simulated time now, even inside a long callback.

Under ``use_sim_time`` a node's clock moves only when its executor runs the ``/clock``
callback. Inside a long callback (trajectory_node planning while keeping clear, on a loaded
machine) it stands still, while the simulation, in another process, runs on: a check of
``now`` after the planning then says no time has passed. The probe is a ``/clock``
subscription of its own, keeping only the newest sample, which it takes from the middleware
when asked, without the executor. Where nothing is waiting there (a simulation stepped in the
same thread as the node, which stands still while it plans; or the executor has just taken
it), the node's clock is as new as the simulation's.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock as ClockMessage

from visual_tracking.nodes.messages import stamp_to_seconds


class ClockProbe:
    """The node's clock time (s), or the newest ``/clock`` waiting if it is later."""

    def __init__(self, node: Node) -> None:
        self._node = node
        # The node's time source has the samples the executor takes; this one only keeps
        # the newest in the middleware for now().
        self._subscription = node.create_subscription(
            ClockMessage, '/clock', lambda _: None, QoSProfile(depth=1))

    def now(self) -> float:
        """Return the node's clock (s); under simulated time, the newest ``/clock`` if later."""
        clock = self._node.get_clock()
        now = clock.now().nanoseconds * 1e-9
        if not clock.ros_time_is_active:
            return now
        with self._subscription.handle:
            taken = self._subscription.handle.take_message(ClockMessage, False)
        return now if taken is None else max(now, stamp_to_seconds(taken[0].clock))
