"""The ``main()`` of every node: spin until Ctrl-C, exit cleanly, report bad configuration."""

from __future__ import annotations

import signal
import sys
import threading
from typing import Callable, Optional

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from visual_tracking.nodes.unknown_parameters import check_node_parameters


def spin_node(node_class: Callable[[], Node], args: Optional[list] = None) -> None:
    """
    Create and spin one node; SIGINT or SIGTERM stop it after its ``on_shutdown`` (if any).

    rclpy's own signal handler is turned off and SIGINT/SIGTERM only set a flag, checked
    between bounded waits: the context is still valid when the node stops, so it can still
    publish (the controller sends a zero command), and no exception is injected into a call
    into rclpy halfway. A configuration error (a parameter file value out of range, a bad
    trajectory file, a parameter the node does not declare) ends the process with its reason
    and exit code 2.
    """
    stop = threading.Event()
    name = getattr(node_class, '__name__', 'node')
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except rclpy_implementation.RCLError as error:
        # rcl parses --ros-args (and the parameter files) here: report, do not trace back.
        print(f'{name}: cannot start: {error}', file=sys.stderr)
        raise SystemExit(2) from None
    previous = {number: signal.signal(number, lambda *_: stop.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = node_class()
        # rclpy drops parameters the node never declared: a misspelt key would become a
        # default without a word, so refuse it here (rclpy.init read sys.argv when args is None).
        check_node_parameters(node, sys.argv if args is None else args)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    except (ValueError, ParameterException) as error:
        print(f'{name}: {error}', file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            if rclpy.ok() and hasattr(node, 'on_shutdown'):
                node.on_shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
        for number, handler in previous.items():
            signal.signal(number, handler)
