"""
The ``main()`` of every node: spin until Ctrl-C, exit cleanly, report bad configuration.

``-h``/``--help`` among the program's own arguments (not after ``--ros-args``) prints the
node's description and parameters and exits without starting ROS.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
import faulthandler
import inspect
import os
import signal
import sys
import textwrap
import threading
import traceback
from typing import Callable, NoReturn, Optional, Sequence

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import (Executor, ExternalShutdownException, ShutdownException,
                             SingleThreadedExecutor, TimeoutException)
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from visual_tracking.nodes import exit_timer
from visual_tracking.nodes.parameters import (describe_parameters, ParameterRefusal,
                                              ParameterSpec)
from visual_tracking.nodes.unknown_parameters import check_node_parameters, refusal_message

HELP_FLAGS = ('-h', '--help')
#: What rcl refuses in an argument list: malformed and unknown ROS arguments.
_ARGUMENT_ERRORS = (rclpy_implementation.RCLError, rclpy_implementation.UnknownROSArgsError)


def wants_help(arguments: Sequence[str]) -> bool:
    """Return whether ``-h``/``--help`` is among the program's own (non-ROS) ``arguments``."""
    try:
        own = remove_ros_args(list(arguments))[1:]
    except _ARGUMENT_ERRORS:
        return False  # rclpy.init reports them
    return any(argument in HELP_FLAGS for argument in own)


def help_text(program: str, node_class: type,
              specs: Optional[Sequence[ParameterSpec]]) -> str:
    """Return the usage, the node module's docstring and the table of ``specs`` (if any)."""
    lines = [f'usage: {program} [-h] [--ros-args [-p NAME:=VALUE] [--params-file FILE] ...]',
             '', inspect.getdoc(sys.modules[node_class.__module__]) or '']
    if specs is not None:
        lines += ['', textwrap.fill('parameters, set with -p NAME:=VALUE after --ros-args or in '
                                    "a parameter file's section for this node (every node "
                                    'also has use_sim_time):', 95),
                  describe_parameters(specs)]
    return '\n'.join(lines)


def spin_node(node_class: Callable[[], Node], args: Optional[list] = None,
              specs: Optional[Sequence[ParameterSpec]] = None) -> None:
    """
    Create and spin one node; SIGINT or SIGTERM stop it after its ``on_shutdown`` (if any).

    Then the process ends at once (:func:`end_process`). ``args`` is an argv (program name
    first; None: ``sys.argv``); with ``-h`` or ``--help`` in it, the node's help and
    ``specs`` (the parameters it declares) are printed instead and ROS is never initialised.
    Everything else is :func:`spin_nodes`'.
    """
    arguments = sys.argv if args is None else args
    if wants_help(arguments):
        name = getattr(node_class, '__name__', 'node')
        print(help_text(os.path.basename(arguments[0]) if arguments else name, node_class,
                        specs))
        return
    spin_nodes(getattr(node_class, '__name__', 'node'),
               lambda nodes: nodes.append(node_class()), args)
    end_process()


def spin_nodes(name: str, create: Callable[[list[Node]], None], args: Optional[list] = None,
               executor: Callable[[list[Node]], Executor] = lambda nodes: (
                   SingleThreadedExecutor())) -> None:
    """
    Create nodes in one process and spin them until SIGINT or SIGTERM.

    rclpy's own signal handler is turned off and SIGINT/SIGTERM only set a flag, checked
    between bounded waits: the context is still valid when the nodes stop, so each can still
    publish in its ``on_shutdown`` (the controller sends a zero command), and no exception
    is injected into a call into rclpy halfway. A configuration error (a parameter file
    value out of range, a bad trajectory file, a parameter a node does not declare, a
    required one not given) ends the process with its reason and exit code 2; a node that
    refuses its values has the names it does not declare reported first, in the same
    message. Once ROS is initialised with ``args`` (an argv; None: ``sys.argv``),
    ``create(nodes)`` builds the nodes and appends each to ``nodes`` as soon as it exists, so
    that all made before one fails are destroyed too. ``executor(nodes)`` makes what spins
    them (default: one thread).
    """
    arguments = sys.argv if args is None else args
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _ARGUMENT_ERRORS as error:
        # rcl parses --ros-args (and the parameter files) here: report, do not trace back.
        unknown = isinstance(error, rclpy_implementation.UnknownROSArgsError)
        print(f'{name}: cannot start: {"unknown ROS arguments " if unknown else ""}{error}',
              file=sys.stderr)
        raise SystemExit(2) from None
    stop = _StopRequest(name)
    nodes: list[Node] = []
    spinner: Optional[Executor] = None
    try:
        try:
            create(nodes)
        except ParameterRefusal as refusal:
            # Report the names the refusing node was given but does not declare with its
            # own reasons: a misspelt required parameter is both.
            try:
                if refusal.complete:  # then it raises: the refusal has its reasons
                    check_node_parameters(refusal.node, arguments, refused=refusal.reasons,
                                          missing=refusal.missing)
                raise ValueError(refusal_message(refusal.node.get_fully_qualified_name(),
                                                 refusal.reasons)) from None
            finally:
                # Node's own: the subclass's would meet what its constructor never built.
                Node.destroy_node(refusal.node)
        spinner = executor(nodes)
        for node in nodes:
            # rclpy drops parameters a node never declared: a misspelt key would become a
            # default without a word, so refuse it here.
            check_node_parameters(node, arguments)
            spinner.add_node(node)
        _spin_until(stop, spinner, name)
    except ExternalShutdownException:
        pass
    except (ValueError, ParameterException) as error:
        print(f'{name}: {error}', file=sys.stderr)
        raise SystemExit(2) from None
    finally:
        if spinner is not None:
            stop.phase = 'stopping the executor'
            _stop_executor(spinner)
        stop.phase = 'sending the stop commands (on_shutdown)'
        for node in nodes:
            if rclpy.ok() and hasattr(node, 'on_shutdown'):
                node.on_shutdown()
        stop.phase = 'destroying the nodes'
        for node in nodes:
            node.destroy_node()
        stop.phase = 'shutting ROS down'
        rclpy.try_shutdown()
        stop.close()


def _spin_until(stop: '_StopRequest', spinner: Executor, name: str) -> None:
    """
    Spin ``spinner`` until ``stop`` is set, in waits of at most 0.1 s.

    The nodes guard their own callbacks (nodes/health.py); an error that still escapes one
    (a callback of a node that is not a HealthyNode) is reported with its traceback and the
    nodes keep running: it is no configuration error, and stopping would leave the robot on
    its last command.
    """
    while rclpy.ok() and not stop.is_set():
        try:
            spinner.spin_once(timeout_sec=0.1)
        except ExternalShutdownException:
            raise
        except Exception:  # noqa: B902 - one failed callback is not the end of the nodes
            print(f'{name}: a callback failed, still running:\n{traceback.format_exc()}',
                  file=sys.stderr, flush=True)


#: Seconds from a stop request (the signal) to the end of the process, at most.
TEARDOWN_GRACE = 1.5
#: Seconds from a stop request after which the process is ended even inside a call that
#: holds the interpreter, with every thread's stack printed (nodes/exit_timer.py).
LAST_RESORT = 4.5


class _StopRequest:
    """
    SIGINT or SIGTERM: a flag the spin loop checks, and a deadline that runs from the signal.

    Every node must be gone within 2 s of Ctrl-C, also under load. The deadline is kept off
    the main thread, because a signal's Python handler runs only when the main thread next
    runs Python: a main thread blocked in a call into the middleware (DDS deleting its
    endpoints while its peers go too, a write that waits) would never see it. Python's
    C-level handler writes each signal to a wakeup pipe at once; a watcher thread that reads
    it sets the flag and starts the deadline. Past TEARDOWN_GRACE s the phase the process
    was in and every thread's stack are printed, so that the cause can be found, and the
    process ends; a robot whose stop command was not sent still stops on its drive's
    command timeout. A call that holds the interpreter cannot be cut short from Python: in
    CI, rclpy's ``destroy_node`` (the last node's takes its DDS participant with it) was
    still running 1.9 s after the request in a ``camera_node``, and 10 s after it in a
    ``trajectory_node``, and 4.5 s in a ``sim_robot_node`` on a quiet machine. The deadline
    then ends the process as soon as the call returns; should it never return, a POSIX
    timer's own thread, which needs no interpreter, ends it at LAST_RESORT s with exit code
    0, as the deadline would, after faulthandler has printed every stack
    (:func:`~visual_tracking.nodes.exit_timer.arm_last_resort`). The stop command was sent
    before the teardown began. The Python handler sets the flag too: a main thread that runs
    Python sees it before its next callback, where the watcher may wait for the
    interpreter.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self.phase = 'spinning the nodes'
        self._event = threading.Event()
        self._deadline = threading.Timer(TEARDOWN_GRACE, self._abandon)
        self._deadline.daemon = True
        self._closed = False
        self._disarm: Callable[[], None] = lambda: None
        # Re-entrant: the handler runs on the main thread, which a second signal interrupts.
        self._requesting = threading.RLock()
        self._read, self._write = os.pipe()
        os.set_blocking(self._write, False)
        self._previous_wakeup = signal.set_wakeup_fd(self._write, warn_on_full_buffer=False)
        self._previous = {number: signal.signal(number, lambda *_: self._request())
                          for number in (signal.SIGINT, signal.SIGTERM)}
        threading.Thread(target=self._watch, name=f'{name} stop request', daemon=True).start()

    def is_set(self) -> bool:
        """Return whether a stop was requested."""
        return self._event.is_set()

    def close(self) -> None:
        """End the request once the teardown is done: no deadline, the previous handlers."""
        with self._requesting:
            self._closed = True
            self._deadline.cancel()
            self._disarm()
        signal.set_wakeup_fd(self._previous_wakeup)
        for number, handler in self._previous.items():
            signal.signal(number, handler)
        os.close(self._write)  # the watcher reads the end of the pipe and stops

    def _watch(self) -> None:
        while received := os.read(self._read, 1):
            if received[0] in (signal.SIGINT, signal.SIGTERM):
                self._request()
        os.close(self._read)

    def _request(self) -> None:
        with self._requesting:
            if self._event.is_set() or self._closed:
                return
            self._event.set()
            self._deadline.start()
            self._disarm = exit_timer.arm_last_resort(LAST_RESORT)

    def _abandon(self) -> None:
        print(f'{self.name}: still {self.phase} {TEARDOWN_GRACE:g} s after the stop request: '
              'ending the process', file=sys.stderr, flush=True)
        faulthandler.dump_traceback(all_threads=True)
        sys.stdout.flush()
        os._exit(0)


def end_process() -> NoReturn:
    """
    End the process at once, after :func:`spin_nodes` has destroyed the nodes and shut ROS down.

    What is left is the interpreter's own finalisation (every module torn down, a full
    garbage collection, OpenCV's pool threads still spinning): CPU work with nothing left to
    save that was most of the time from SIGINT to exit and the only part of it that grew
    with the machine's load (README, "At run time"). Output is flushed first; rcl's log
    files are closed by the ROS shutdown.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


class PooledExecutor(Executor):
    """
    Callbacks run in a pool of ``threads`` threads, as rclpy's MultiThreadedExecutor runs them.

    Jazzy's ``Executor.shutdown`` tests the flag it has just set and so never waits for the
    callbacks still running, and it destroys the guard condition that their pool threads
    still trigger; MultiThreadedExecutor keeps its pool private. This executor owns its pool
    and dispatches to it through the public ``wait_for_ready_callbacks``, so :meth:`drain`
    can let the running callbacks finish before the executor is shut down.
    """

    def __init__(self, threads: int, **kwargs) -> None:
        super().__init__(**kwargs)
        self._pool = ThreadPoolExecutor(threads)
        self._dispatched: list = []

    def spin_once(self, timeout_sec: Optional[float] = None) -> None:
        """Hand one ready callback to the pool; raise what an earlier one raised."""
        try:
            task, _, _ = self.wait_for_ready_callbacks(timeout_sec=timeout_sec)
        except (ShutdownException, TimeoutException):
            return
        self._pool.submit(task)
        self._dispatched.append(task)
        finished = [task for task in self._dispatched if task.done()]
        self._dispatched = [task for task in self._dispatched if not task.done()]
        for task in finished:
            task.result()

    def drain(self) -> None:
        """Wait for every dispatched callback to finish; nothing is dispatched after."""
        self._pool.shutdown(wait=True)


def _stop_executor(spinner: Executor) -> None:
    """Wait for the callbacks still running, then stop ``spinner``: none meets a dead node."""
    if isinstance(spinner, PooledExecutor):
        # Nothing is dispatched any more (the loop has stopped): let the pool finish first.
        spinner.drain()
    spinner.shutdown(timeout_sec=1.0)
