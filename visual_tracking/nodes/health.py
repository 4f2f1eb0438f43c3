"""
What every node of this package reports about itself: failed callbacks and a missing clock.

:class:`HealthyNode` is the base class of the nodes. Every callback it is given (timers,
subscriptions, services, guard conditions, and rclpy's own parameter services and ``/clock``
subscription, which are made through the same methods) runs guarded: an unexpected exception
is logged with its traceback, counted (``callback_faults`` on the node's ``health`` part of
``/diagnostics``) and handed to :meth:`HealthyNode.on_callback_fault` (the controller
commands zero there), and the node keeps running. An error in one message or one timer tick
is not a reason to stop a robot's whole control loop, nor a configuration error.

With ``use_sim_time`` true, a node whose clock has not moved from zero (no ``/clock``
received: rclpy's "uninitialised" time) for :data:`CLOCK_GRACE` s warns in its log and on
``/diagnostics``, and again every :data:`CLOCK_REPEAT` s until the clock comes. Its ROS
timers do not fire without a clock, so the check runs on a steady-clock timer.

Diagnostics follow the ROS convention (REP 107, diagnostic_updater): a
``diagnostic_msgs/DiagnosticArray`` on the absolute topic :data:`DIAGNOSTICS_TOPIC`, one
``DiagnosticStatus`` per part of the node, named ``<node>: <part>`` with the fully qualified
node name, so diagnostic_aggregator and rqt_robot_monitor see them without a remap. Every
array a node publishes carries its ``health`` part beside its own. The same arrays go to
:data:`LEGACY_STATUS_TOPIC` for one release, for the tools written against it.
"""

from __future__ import annotations

import functools
import traceback
from typing import Any, Callable, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.guard_condition import GuardCondition
from rclpy.node import Node
from rclpy.service import Service
from rclpy.subscription import Subscription
from rclpy.timer import Timer

#: Seconds without ``/clock`` before the first warning.
CLOCK_GRACE = 2.0
#: Seconds between two warnings while the clock is still missing.
CLOCK_REPEAT = 10.0
#: How often (steady s) the clock is looked at while it is missing.
_CLOCK_CHECK_PERIOD = 0.5
#: Where diagnostic_aggregator and rqt_robot_monitor read diagnostics (absolute).
DIAGNOSTICS_TOPIC = '/diagnostics'
#: The nodes' own diagnostics topic before :data:`DIAGNOSTICS_TOPIC`: the same arrays, until
#: the next release removes it.
LEGACY_STATUS_TOPIC = '~/status'
#: The part of every node's diagnostics that this module fills.
HEALTH_PART = 'health'
#: How often (s, node clock) a node publishes its diagnostics unasked, as diagnostic_updater
#: does: a monitor marks a part stale that it has not heard of for a few seconds.
DIAGNOSTICS_PERIOD = 1.0


class HealthyNode(Node):
    """A node whose callbacks cannot stop it, and that says when its simulated clock is missing."""

    def __init__(self, node_name: str, **kwargs: Any) -> None:
        # Node.__init__ already creates guarded callbacks (parameter services): count from 0.
        self.callback_faults = 0
        self._last_fault: Optional[str] = None
        super().__init__(node_name, **kwargs)
        self._diagnostics_publishers = [self.create_publisher(DiagnosticArray, topic, 10)
                                        for topic in (DIAGNOSTICS_TOPIC, LEGACY_STATUS_TOPIC)]
        #: What diagnostics name as the device: the robot of the node's namespace, else
        #: the node; a node with a device of its own (the camera's source) sets it.
        self.hardware_id = self.get_namespace().strip('/') or node_name
        self._clock_missing: Optional[str] = None
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._clock_watch = None
        if self.get_parameter('use_sim_time').value:
            self._watch_started = self._steady_seconds()
            self._next_clock_warning = self._watch_started + CLOCK_GRACE
            self._clock_watch = self.create_timer(_CLOCK_CHECK_PERIOD, self._check_clock,
                                                  clock=self._steady)

    # --- guarded callbacks ---------------------------------------------------------------------

    def create_subscription(self, msg_type: type, topic: str, callback: Callable,
                            *args: Any, **kwargs: Any) -> Subscription:
        """Create a subscription whose ``callback`` runs guarded (see the module)."""
        return super().create_subscription(msg_type, topic, self._guarded(callback), *args,
                                           **kwargs)

    def create_timer(self, timer_period_sec: float, callback: Callable, *args: Any,
                     **kwargs: Any) -> Timer:
        """Create a timer whose ``callback`` runs guarded (see the module)."""
        return super().create_timer(timer_period_sec, self._guarded(callback), *args, **kwargs)

    def create_service(self, srv_type: type, srv_name: str, callback: Callable, *args: Any,
                       **kwargs: Any) -> Service:
        """Create a service whose ``callback`` runs guarded; a failed call gets an empty reply."""
        return super().create_service(srv_type, srv_name, self._guarded(
            callback, lambda _request, response: response), *args, **kwargs)

    def create_guard_condition(self, callback: Callable, *args: Any,
                               **kwargs: Any) -> GuardCondition:
        """Create a guard condition whose ``callback`` runs guarded (see the module)."""
        return super().create_guard_condition(self._guarded(callback), *args, **kwargs)

    def _guarded(self, callback: Callable,
                 fallback: Optional[Callable] = None) -> Callable:
        # wraps: rclpy reads the callback's signature (a subscription's message info).
        @functools.wraps(callback)
        def guarded(*args):
            try:
                return callback(*args)
            except Exception:  # noqa: B902 - any error of one callback, not of the node
                self._callback_failed(callback)
                return None if fallback is None else fallback(*args)
        return guarded

    def _callback_failed(self, callback: Callable) -> None:
        self.callback_faults += 1
        name = getattr(callback, '__qualname__', repr(callback))
        self._last_fault = name
        self.get_logger().error(f'callback {name} failed (fault {self.callback_faults}); the '
                                f'node keeps running:\n{traceback.format_exc().rstrip()}')
        try:
            self.on_callback_fault()
        except Exception:  # noqa: B902 - the safe action itself failed: say so, keep going
            self.get_logger().error('on_callback_fault failed:\n'
                                    f'{traceback.format_exc().rstrip()}')
        self.publish_diagnostics([], self.diagnostic_status(
            HEALTH_PART, DiagnosticStatus.ERROR, f'callback {name} failed',
            self._health_values()))

    def on_callback_fault(self) -> None:
        """Take the safe action after a failed callback (nothing by default)."""

    # --- /diagnostics --------------------------------------------------------------------------

    def diagnostic_status(self, part: str, level: bytes, message: str,
                          values: Sequence[KeyValue] = ()) -> DiagnosticStatus:
        """Return the status of ``part`` of this node, named ``<node>: <part>``."""
        return DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: {part}',
                                hardware_id=self.hardware_id, level=level, message=message,
                                values=list(values))

    def health_status(self) -> DiagnosticStatus:
        """
        Return the ``health`` part: failed callbacks and a missing clock.

        WARN while the clock is missing or once a callback has failed (the node kept running,
        but something is wrong with it); OK otherwise.
        """
        # The clock may have come since the last check: a timer it made fire reports here.
        if self._clock_missing is not None and self.get_clock().now().nanoseconds == 0:
            level, message = DiagnosticStatus.WARN, self._clock_missing
        elif self.callback_faults:
            level = DiagnosticStatus.WARN
            message = (f'{self.callback_faults} failed callback(s), the last {self._last_fault}; '
                       'the node kept running')
        else:
            level, message = DiagnosticStatus.OK, 'callbacks and clock fine'
        return self.diagnostic_status(HEALTH_PART, level, message, self._health_values())

    def _health_values(self) -> list[KeyValue]:
        return [KeyValue(key='callback_faults', value=str(self.callback_faults))]

    def publish_diagnostics_periodically(
            self, statuses: Callable[[], Sequence[DiagnosticStatus]]) -> Timer:
        """Publish ``statuses()`` and the ``health`` part every :data:`DIAGNOSTICS_PERIOD` s."""
        return self.create_timer(DIAGNOSTICS_PERIOD,
                                 lambda: self.publish_diagnostics(statuses()))

    def publish_diagnostics(self, statuses: Sequence[DiagnosticStatus],
                            health: Optional[DiagnosticStatus] = None) -> None:
        """Publish ``statuses`` and the ``health`` part (:meth:`health_status` if None)."""
        array = DiagnosticArray(status=[*statuses, health or self.health_status()])
        array.header.stamp = self.get_clock().now().to_msg()
        for publisher in self._diagnostics_publishers:
            publisher.publish(array)

    # --- the simulated clock -------------------------------------------------------------------

    def _steady_seconds(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    def _check_clock(self) -> None:
        now = self._steady_seconds()
        if self.get_clock().now().nanoseconds != 0:
            self.destroy_timer(self._clock_watch)
            self._clock_watch = None
            self._clock_missing = None
            if now >= self._watch_started + CLOCK_GRACE:
                self.get_logger().info(f'/clock received after {now - self._watch_started:.1f} s')
                self.publish_diagnostics([])
            return
        if now < self._next_clock_warning:
            return
        self._next_clock_warning = now + CLOCK_REPEAT
        message = (f'no /clock for {now - self._watch_started:.0f} s: use_sim_time is true, '
                   'so this node waits for simulated time (is the simulator or a bag with '
                   '/clock running?)')
        self._clock_missing = message
        self.get_logger().warning(message)
        self.publish_diagnostics([])
