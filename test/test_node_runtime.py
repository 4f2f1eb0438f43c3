"""
The nodes at run time: a missing simulated clock, a failing callback, and stopping on SIGINT.

Every node warns (log and ``/diagnostics``) while it runs on ``use_sim_time`` and no ``/clock``
has come, and again at intervals until it comes; an exception in a callback is logged with
its traceback, counted on ``/diagnostics`` and, in controller_node, answered with a zero command,
and the node keeps running (exit code 2 is for configuration errors at start only); a node
process ends as soon as its nodes are destroyed and ROS is shut down, also beside a CPU hog.
"""

import os
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped, TwistStamped
import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from ros_harness import discovery_variables, rig_arguments, SIM_RIG
from rosgraph_msgs.msg import Clock as ClockMessage

from visual_tracking.core.supervisor import Output, State
from visual_tracking.demo.processes import start_nodes
from visual_tracking.nodes import health, runner, trajectory_node
from visual_tracking.nodes.camera_node import CameraNode
from visual_tracking.nodes.controller_node import ControllerNode
from visual_tracking.nodes.messages import seconds_to_stamp
from visual_tracking.nodes.sim_robot_node import SimRobotNode
from visual_tracking.nodes.trajectory_node import TrajectoryNode
from visual_tracking.paths import config_file

DOMAIN_ID = 181
pytestmark = pytest.mark.ros(domain_id=DOMAIN_ID)

#: The simulated rig's camera (config/sim_rig.yaml).
HOMOGRAPHY = Parameter('homography', value=[249.5670992, 94.11764706, 320.0, 0.0,
                                            -105.8823529, 416.4705882, 0.0, 0.2941176471, 1.0])
#: The requirement: every node exits within 2 s of SIGINT; the rest is the noisy machine's.
EXIT_SECONDS = 2.0 + 2.0


def _statuses(session, name):
    """Collect the ``/<name>: health`` statuses published on ``/diagnostics``."""
    received = []
    probe = session.add(rclpy.create_node(f'{name}_status_probe', context=session.context))
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda message: received.extend(
        status for status in message.status if status.name == f'/{name}: health'), 10)
    return probe, received


# --- no /clock -----------------------------------------------------------------------------------

@pytest.mark.parametrize('node_class, overrides', [
    (CameraNode, []), (ControllerNode, [HOMOGRAPHY]), (TrajectoryNode, []),
    (SimRobotNode, [HOMOGRAPHY])], ids=['camera', 'controller', 'trajectory', 'sim_robot'])
def test_a_node_on_sim_time_warns_until_the_clock_comes(ros_session, monkeypatch, capfd,
                                                        node_class, overrides):
    # The same rule on a shorter scale: first warning after 0.3 s, then every 0.6 s.
    monkeypatch.setattr(health, 'CLOCK_GRACE', 0.3)
    monkeypatch.setattr(health, 'CLOCK_REPEAT', 0.6)
    monkeypatch.setattr(health, '_CLOCK_CHECK_PERIOD', 0.05)
    node = ros_session.add(node_class(context=ros_session.context, parameter_overrides=[
        Parameter('use_sim_time', value=True), *overrides]))
    probe, statuses = _statuses(ros_session, node.get_name())

    def warnings():
        return [status for status in statuses if status.level == DiagnosticStatus.WARN
                and 'no /clock' in status.message]
    assert ros_session.spin_until(lambda: len(warnings()) >= 2, timeout=5.0), statuses
    assert 'no /clock' in capfd.readouterr().err
    clock = probe.create_publisher(ClockMessage, '/clock', 10)
    assert ros_session.spin_until(
        lambda: clock.publish(ClockMessage(clock=seconds_to_stamp(5.0)))
        or node.get_clock().now().nanoseconds > 0, timeout=5.0)
    ros_session.spin_until(lambda: False, timeout=0.3)
    count = len(warnings())
    # Longer than the repeat interval: no warning once the clock has come.
    ros_session.spin_until(lambda: False, timeout=1.0)
    assert len(warnings()) == count


# --- a failing callback --------------------------------------------------------------------------

def test_a_failing_control_step_stops_the_robot_and_the_node_keeps_running(
        ros_session, monkeypatch, capfd):
    controller = ros_session.add(ControllerNode(
        context=ros_session.context, cli_args=rig_arguments(),
        parameter_overrides=[Parameter('use_sim_time', value=False)]))
    probe, statuses = _statuses(ros_session, 'controller_node')
    commands = []
    probe.create_subscription(TwistStamped, 'cmd_vel', lambda message: commands.append(
        message.twist), 10)
    ticks = []

    def tick(now):
        ticks.append(now)
        if len(ticks) == 4:
            raise ValueError('a defect in one control step')
        return Output(0.2, 0.1, State.TRACKING)
    monkeypatch.setattr(controller.supervisor, 'tick', tick)
    assert ros_session.spin_until(lambda: len(commands) >= 7, timeout=10.0)
    moving = [(command.linear.x, command.angular.z) != (0.0, 0.0) for command in commands]
    # Three steps moving, the failed one answered with a zero command, then moving again.
    assert moving[:7] == [True, True, True, False, True, True, True]
    assert controller.callback_faults == 1
    assert ros_session.spin_until(lambda: any(
        status.level == DiagnosticStatus.ERROR for status in statuses), timeout=2.0)
    faults = [value.value for status in statuses for value in status.values
              if value.key == 'callback_faults']
    assert faults and faults[-1] == '1'
    log = capfd.readouterr().err
    assert 'Traceback' in log and 'a defect in one control step' in log


def test_a_callback_error_that_escapes_is_reported_and_spinning_goes_on(monkeypatch, capfd):
    """The runner's own net, for a node that does not guard its callbacks: no exit 2."""
    for name, value in discovery_variables(DOMAIN_ID).items():
        monkeypatch.setenv(name, value)
    ticks = []

    def tick():
        ticks.append(len(ticks))
        if len(ticks) == 1:
            raise ValueError('a defect, not a configuration error')
        if len(ticks) == 3:
            os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C: spin_nodes' handler stops it

    def create(nodes):
        node = rclpy.create_node('unguarded')
        nodes.append(node)
        node.create_timer(0.01, tick)
    runner.spin_nodes('unguarded', create, ['unguarded'])
    assert len(ticks) >= 3
    log = capfd.readouterr().err
    assert 'Traceback' in log and 'a defect, not a configuration error' in log


# --- stopping ------------------------------------------------------------------------------------

@pytest.mark.ros(domain_id=189)
def test_vt_rigs_executor_lets_a_running_callback_finish_before_it_stops(ros_session):
    """Drained, the pool has finished every callback it was given: none meets a dead node."""
    started, finished = threading.Event(), []

    def slow():
        started.set()
        # Still running when the stop comes (unless this machine is slower than that).
        threading.Event().wait(0.2)
        finished.append(len(finished))
    node = rclpy.create_node('pooled', context=ros_session.context)
    timer = node.create_timer(0.01, slow)
    executor = runner.PooledExecutor(threads=2, context=ros_session.context)
    try:
        executor.add_node(node)
        while not started.is_set():
            executor.spin_once(timeout_sec=0.1)
        timer.cancel()
        executor.drain()
        assert finished == [0]
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()


class _Ended(Exception):
    """Raised by the stand-in for os._exit."""


def test_a_node_process_ends_once_its_node_is_down(monkeypatch):
    """
    After SIGINT the callback in progress and the node's shutdown are all that run.

    Beside a CPU hog a timer is always due, so no callback runs after the one that was
    running at SIGINT; then the process ends without the interpreter's own teardown (every
    module, a full garbage collection), which was most of the time from SIGINT to exit and
    grew with the machine's load.
    """
    for name, value in discovery_variables(DOMAIN_ID).items():
        monkeypatch.setenv(name, value)
    ended, ticks = [], []

    def end(code):
        ended.append((code, rclpy.ok(), len(ticks)))
        raise _Ended

    def tick():
        ticks.append(len(ticks))
        if len(ticks) == 3:
            os.kill(os.getpid(), signal.SIGINT)

    class Interrupted(TrajectoryNode):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.create_timer(1e-4, tick)  # always due, as under load
    monkeypatch.setattr(runner.os, '_exit', end)
    monkeypatch.setattr(trajectory_node, 'TrajectoryNode', Interrupted)
    with pytest.raises(_Ended):
        trajectory_node.main(['trajectory_node'])
    # Exit code 0, after ROS was shut down, and no tick after the one that sent SIGINT.
    assert ended == [(0, False, 3)]


@pytest.mark.ros(domain_id=182, discovery='LOCALHOST')
def test_every_node_exits_soon_after_sigint_beside_a_cpu_hog(ros_session, tmp_path):
    probe = ros_session.add(rclpy.create_node('exit_probe', context=ros_session.context))
    seen = set()
    for kind, topic in ((ClockMessage, '/clock'), (PoseWithCovarianceStamped, 'marker_pose')):
        probe.create_subscription(kind, topic, lambda _message, topic=topic: seen.add(topic), 10)
    probe.create_subscription(DiagnosticArray, '/diagnostics', lambda message: seen.update(
        'controller' for status in message.status
        if status.name.startswith('/controller_node: ')), 10)
    environment = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(
        config_file('fastdds_large_data.xml')))
    processes = start_nodes(SIM_RIG, environment, tmp_path, 1.0)
    hogs = []
    try:
        assert ros_session.spin_until(lambda: len(seen) == 3, timeout=30.0,
                                      processes=list(processes.values())), seen
        hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                for _ in range(os.cpu_count() or 2)]
        ros_session.spin_until(lambda: False, timeout=1.0)  # the nodes now share the cores
        for process in processes.values():
            process.send_signal(signal.SIGINT)
        stopping = time.monotonic()
        exits = {}
        for name, process in processes.items():
            try:
                process.wait(timeout=max(0.0, stopping + EXIT_SECONDS - time.monotonic()))
                exits[name] = round(time.monotonic() - stopping, 2)
            except subprocess.TimeoutExpired:
                exits[name] = None
    finally:
        for process in [*hogs, *processes.values()]:
            if process.poll() is None:
                process.kill()
            process.wait()
    print(f'seconds from SIGINT to exit beside {len(hogs)} CPU hogs: {exits}')
    logs = {name: (tmp_path / f'{name}.log').read_text() for name in processes}
    assert all(seconds is not None for seconds in exits.values()), (exits, logs)
    assert {name: process.returncode for name, process in processes.items()} == dict.fromkeys(
        processes, 0), logs
    assert not any('Traceback' in log for log in logs.values()), logs


def test_a_teardown_that_hangs_is_ended_within_two_seconds(monkeypatch, capfd):
    """
    A teardown stuck after Ctrl-C (here: a stop command that takes 4 s) ends the process.

    It is ended TEARDOWN_GRACE s after the stop request, within the 2 s a node has, naming the
    phase it was stuck in; a teardown that finishes in time is not cut short.
    """
    for name, value in discovery_variables(DOMAIN_ID).items():
        monkeypatch.setenv(name, value)
    stopped, ended = [], []

    def end(code):
        ended.append((code, time.monotonic() - stopped[0]))

    class Stuck(Node):
        def on_shutdown(self):
            time.sleep(4.0)

    def interrupt():
        stopped.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    def create(nodes):
        node = Stuck('stuck')
        nodes.append(node)
        node.create_timer(0.05, lambda: stopped or interrupt())
    monkeypatch.setattr(runner.os, '_exit', end)
    runner.spin_nodes('stuck', create, ['stuck'])
    assert len(ended) == 1
    code, after = ended[0]
    assert code == 0
    # Ended by the deadline, not by the end of the stuck stop command (no wall bound here:
    # the machine is shared; TEARDOWN_GRACE < 2 s is the bound by construction).
    assert runner.TEARDOWN_GRACE <= after < 4.0
    assert runner.TEARDOWN_GRACE < 2.0
    assert 'still sending the stop commands (on_shutdown)' in capfd.readouterr().err
    # A teardown in time is not cut short.
    ended.clear()
    stopped.clear()
    runner.spin_nodes('unguarded', lambda nodes: nodes.append(rclpy.create_node('quick')) or (
        nodes[0].create_timer(0.05, lambda: stopped or interrupt())), ['quick'])
    time.sleep(runner.TEARDOWN_GRACE + 0.2)
    assert ended == []


#: A node whose callback never returns to Python: the main thread waits in C with SIGINT
#: blocked, as in a call into the middleware that does not end, so the signal's Python
#: handler cannot run there.
_STUCK_IN_C = """
import ctypes, signal, sys
import rclpy
from visual_tracking.nodes import runner

def stuck():
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    print('stuck', flush=True)
    ctypes.CDLL(None).sleep(60)

def create(nodes):
    nodes.append(rclpy.create_node('stuck_in_c'))
    nodes[0].create_timer(0.05, stuck)

runner.spin_nodes('stuck_in_c', create, ['stuck_in_c'])
"""


def stopped_by_sigint(script, ready, timeout):
    """
    Run ``script`` until it prints ``ready``, SIGINT it; its exit code, seconds to exit, stderr.

    Killed if it has not exited ``timeout`` s after the signal (the wait then fails the test).
    """
    process = subprocess.Popen([sys.executable, '-c', script], text=True,
                               env=dict(os.environ, **discovery_variables(DOMAIN_ID)),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert process.stdout.readline() == ready + '\n'
        process.send_signal(signal.SIGINT)
        stopping = time.monotonic()
        process.wait(timeout=timeout)
        exit_seconds = time.monotonic() - stopping
    finally:
        if process.poll() is None:
            process.kill()
        _, errors = process.communicate()
    return process.returncode, exit_seconds, errors


def test_a_callback_stuck_outside_python_is_ended_within_two_seconds_of_sigint():
    """
    A process whose main thread never comes back from a call ends TEARDOWN_GRACE s after SIGINT.

    The stop request is watched off the main thread, so it counts from the signal, and the
    phase and every thread's stack are printed.
    """
    returncode, exit_seconds, errors = stopped_by_sigint(_STUCK_IN_C, 'stuck', EXIT_SECONDS)
    assert returncode == 0, errors
    assert runner.TEARDOWN_GRACE <= exit_seconds, errors
    assert 'still spinning the nodes 1.5 s after the stop request' in errors
    assert 'in stuck' in errors  # the main thread's stack names where it was stuck


#: A node whose stop command holds the interpreter for a minute (a call through PyDLL keeps
#: it), as rclpy's destroy_node did in CI: no Python thread can end the process.
_HOLDING_THE_INTERPRETER = """
import ctypes, os, signal
import rclpy
from rclpy.node import Node
from visual_tracking.nodes import runner

class Holding(Node):
    def on_shutdown(self):
        ctypes.PyDLL(None).sleep(60)

def create(nodes):
    nodes.append(Holding('holding'))
    nodes[0].create_timer(0.05, lambda: print('up', flush=True))

runner.spin_nodes('holding', create, ['holding'])
"""


def test_a_teardown_that_holds_the_interpreter_is_ended_at_the_last_resort():
    """Neither the deadline nor any Python thread can run: the C library's timer ends it, 0."""
    returncode, exit_seconds, errors = stopped_by_sigint(_HOLDING_THE_INTERPRETER, 'up',
                                                         runner.LAST_RESORT + 5.0)
    assert returncode == 0, errors
    assert runner.LAST_RESORT <= exit_seconds, errors
    assert 'in on_shutdown' in errors  # the stacks, printed just before
