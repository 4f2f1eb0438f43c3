"""The ``main()`` of every node: spin until Ctrl-C, exit cleanly, report bad configuration."""

from __future__ import annotations

import sys
from typing import Callable, Optional

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions


def spin_node(node_class: Callable[[], Node], args: Optional[list] = None) -> None:
    """Create and spin one node; Ctrl-C stops it after its ``on_shutdown`` (if any) ran.

    rclpy's own SIGINT handler is turned off so that Ctrl-C arrives as KeyboardInterrupt while
    the context is still valid: a node can then still publish (the controller sends a zero
    command) before it is destroyed. Nodes are spun with bounded waits, since Python only
    raises KeyboardInterrupt between calls into rclpy. A configuration error (a parameter file value out of
    range, a bad trajectory file) ends the process with its reason and exit code 2.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        node = node_class()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok():
            # A bounded wait returns to Python regularly, where Ctrl-C is raised.
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        print(f'{getattr(node_class, "__name__", "node")}: {error}', file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if node is not None:
            if rclpy.ok() and hasattr(node, 'on_shutdown'):
                node.on_shutdown()
            node.destroy_node()
        rclpy.try_shutdown()
