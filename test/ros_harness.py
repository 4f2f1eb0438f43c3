"""Shared pieces of the tests that start DDS: contexts, node stepping, a simulated-time loop."""

import os
import time

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from visual_tracking.paths import config_file

#: The simulated rig's parameter file.
SIM_RIG = str(config_file('sim_rig.yaml'))


def isolate_dds(domain_id: int) -> None:
    """Keep DDS traffic of this test process to itself (set before rclpy.init)."""
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'OFF'
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)


def rig_arguments(*overrides: str) -> list:
    """``cli_args`` loading the simulated rig, plus ``name:=value`` overrides."""
    arguments = ['--ros-args', '--params-file', SIM_RIG]
    for override in overrides:
        arguments += ['-p', override]
    return arguments


class RosSession:
    """One rclpy context and executor for a test; nodes are destroyed with it."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        """Spin ``node`` in this session's executor."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, timeout: float = 10.0) -> bool:
        """Spin until ``predicate()`` holds or ``timeout`` s (monotonic) pass."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def step_simulation(self, simulator, until: float, step: float = 1.0 / 60.0) -> None:
        """Advance the simulated robot's clock to ``until`` s, letting every node react."""
        while simulator.sim_time < until:
            simulator.advance(step)
            for _ in range(4):
                self.executor.spin_once(timeout_sec=0.002)

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()
