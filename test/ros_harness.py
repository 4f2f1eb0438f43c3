"""Shared pieces of the tests that start DDS: isolation, contexts, node stepping, sim time."""

from contextlib import contextmanager
from pathlib import Path
import subprocess
import time
from typing import Iterator, Sequence

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from visual_tracking.demo.stepping import run_ready_callbacks
from visual_tracking.parameter_files import PARAMETERS_KEY
from visual_tracking.paths import config_file
import yaml

#: The simulated rig's parameter file.
SIM_RIG = str(config_file('sim_rig.yaml'))


#: How far (ns) a node's clock may read below a step's time: the stamp's rounding.
CLOCK_SLACK = 1000


def await_clock(executor, nodes, now: float, timeout: float = 1.0) -> None:
    """
    Spin ``executor`` until every node of ``nodes`` on simulated time reads ``now`` (s).

    ``/clock`` goes through DDS, which hands it over a moment after it is published: a fixed
    number of spins after a step could run out before it came, and the step's callbacks saw
    the step before (in CI a timer-triggered controller's command came 1/60 s late,
    test_control_trigger). At most ``timeout`` s of wall time.
    """
    target = round(now * 1e9) - CLOCK_SLACK
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and any(
            node.get_clock().ros_time_is_active and node.get_clock().now().nanoseconds < target
            for node in nodes):
        executor.spin_once(timeout_sec=0.001)


def discovery_variables(domain_id: int, discovery: str = 'OFF') -> dict:
    """
    Return the environment that confines DDS discovery (read by rclpy.init).

    ``OFF`` keeps the nodes of one process to themselves (in-process tests); ``LOCALHOST``
    lets processes on this machine find each other (node processes and a probe).
    """
    return {'ROS_AUTOMATIC_DISCOVERY_RANGE': discovery, 'ROS_DOMAIN_ID': str(domain_id)}


def refusal_runner(monkeypatch, capfd, domain_id: int):
    """
    Return ``run(main, *ros_arguments)``: a node's ``main`` that must refuse to start.

    It runs in this process on its own DDS domain, and returns the stderr after checking
    exit code 2 and that the refusal is a message, not a traceback.
    """
    for name, value in discovery_variables(domain_id).items():
        monkeypatch.setenv(name, value)

    def run(main, *ros_arguments) -> str:
        with pytest.raises(SystemExit) as stopped:
            main(['node', '--ros-args', *ros_arguments])
        stderr = capfd.readouterr().err
        assert stopped.value.code == 2, stderr
        assert 'Traceback' not in stderr
        return stderr
    return run


def rig_arguments(*overrides: str, rig: str = SIM_RIG) -> list:
    """``cli_args`` loading the parameter file ``rig``, plus ``name:=value`` overrides."""
    arguments = ['--ros-args', '--params-file', rig]
    for override in overrides:
        arguments += ['-p', override]
    return arguments


def short_rig(rig_name: str, sections: Sequence[str], segments: int, folder: Path) -> Path:
    """
    Write the shipped rig ``rig_name`` with each reference cut to its first ``segments``.

    ``sections`` are the rig file's trajectory_node sections (``/r1/trajectory_node``); each
    one's scenario file is copied to ``folder`` with the shorter trajectory.
    """
    rig = yaml.safe_load(config_file(rig_name).read_text())
    for section in sections:
        parameters = rig[section][PARAMETERS_KEY]
        scenario = yaml.safe_load(config_file(parameters['trajectory_file']).read_text())
        trajectory = scenario['trajectory']
        trajectory['waypoints'] = trajectory['waypoints'][:segments + 1]
        trajectory['segment_durations'] = trajectory['segment_durations'][:segments]
        short = folder / f'short_{section.strip("/").replace("/", "_")}.yaml'
        short.write_text(yaml.safe_dump(scenario))
        parameters['trajectory_file'] = str(short)
    path = folder / f'short_{rig_name}'
    path.write_text(yaml.safe_dump(rig))
    return path


class RosSession:
    """One rclpy context and executor for a test; nodes are destroyed with it."""

    def __init__(self) -> None:
        self.context = Context()
        # No ROS arguments from the process's command line: it is pytest's.
        rclpy.init(args=[], context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = []

    def add(self, node):
        """Spin ``node`` in this session's executor."""
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def spin_until(self, predicate, timeout: float = 10.0,
                   processes: Sequence[subprocess.Popen] = ()) -> bool:
        """
        Spin until ``predicate()`` holds or ``timeout`` s (monotonic) pass.

        False at once when one of ``processes`` (nodes run as processes) has ended.
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            if any(process.poll() is not None for process in processes):
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return predicate()

    def step_simulation(self, simulator, until: float, step: float = 1.0 / 60.0) -> None:
        """Advance the simulated robot's clock to ``until`` s, letting every node react."""
        while simulator.sim_time < until:
            simulator.advance(step)
            if simulator.owns_clock:
                await_clock(self.executor, self.nodes, simulator.sim_time)
            for _ in range(4):
                self.executor.spin_once(timeout_sec=0.002)

    def close(self) -> None:
        """Destroy the nodes and shut the context down."""
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


def step_team(session, simulator, until: float, step: float = 1.0 / 60.0) -> None:
    """
    Advance the simulated rig to ``until`` s, letting every node react after each step.

    Eight nodes have more callbacks per step than a fixed number of spins would run: each
    step runs all that are ready, so no node falls behind the simulated clock.
    """
    while simulator.sim_time < until:
        simulator.advance(step)
        run_ready_callbacks(session.executor)


@contextmanager
def open_session(domain_id: int, discovery: str = 'OFF') -> Iterator[RosSession]:
    """Open a RosSession on ``domain_id`` with ``discovery``; restore the environment after."""
    with pytest.MonkeyPatch.context() as environment:
        for name, value in discovery_variables(domain_id, discovery).items():
            environment.setenv(name, value)
        session = RosSession()
        try:
            yield session
        finally:
            session.close()
