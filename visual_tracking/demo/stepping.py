"""Stepping nodes in one process on simulated time: every ready callback after each step."""

from __future__ import annotations

from rclpy.executors import Executor, TimeoutException


def run_ready_callbacks(executor: Executor) -> None:
    """
    Run every callback that is ready, and those that this makes ready, until none is.

    A team has more callbacks per simulation step than a fixed number of spins would run:
    so no node falls behind the simulated clock (a measurement left waiting looks lost).
    """
    while True:
        try:
            handler, _, _ = executor.wait_for_ready_callbacks(timeout_sec=0.0)
        except TimeoutException:
            return
        handler()
        handler.result()  # raises what the callback raised
