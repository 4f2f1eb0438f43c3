"""
The ``main()`` of every node: spin until Ctrl-C, exit cleanly, report bad configuration.

``-h``/``--help`` among the program's own arguments (not after ``--ros-args``) prints the
node's description and parameters and exits without starting ROS.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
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
    stop = threading.Event()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except _ARGUMENT_ERRORS as error:
        # rcl parses --ros-args (and the parameter files) here: report, do not trace back.
        unknown = isinstance(error, rclpy_implementation.UnknownROSArgsError)
        print(f'{name}: cannot start: {"unknown ROS arguments " if unknown else ""}{error}',
              file=sys.stderr)
        raise SystemExit(2) from None
    previous = {number: signal.signal(number, lambda *_: stop.set())
                for number in (signal.SIGINT, signal.SIGTERM)}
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
        teardown = _Teardown(name, stop.is_set())
        if spinner is not None:
            teardown.phase = 'stopping the executor'
            _stop_executor(spinner)
        teardown.phase = 'sending the stop commands (on_shutdown)'
        for node in nodes:
            if rclpy.ok() and hasattr(node, 'on_shutdown'):
                node.on_shutdown()
        teardown.phase = 'destroying the nodes'
        for node in nodes:
            node.destroy_node()
        teardown.phase = 'shutting ROS down'
        rclpy.try_shutdown()
        teardown.done()
        for number, handler in previous.items():
            signal.signal(number, handler)


def _spin_until(stop: threading.Event, spinner: Executor, name: str) -> None:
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


#: Seconds from a stop request to the end of the teardown, at most: then the process ends.
TEARDOWN_GRACE = 1.5


class _Teardown:
    """
    Bound the teardown after SIGINT or SIGTERM: past TEARDOWN_GRACE s, end the process.

    Every node must be gone within 2 s of Ctrl-C, also under load. A teardown stuck in the
    middleware (DDS deleting its endpoints while its peers go too) would otherwise keep the
    process until its parent kills it; the phase it was stuck in is printed, so that the
    cause can be found. A robot whose stop command was not sent still stops on its drive's
    command timeout.
    """

    def __init__(self, name: str, asked: bool) -> None:
        self.name = name
        self.phase = 'starting'
        self._deadline = threading.Timer(TEARDOWN_GRACE, self._abandon)
        self._deadline.daemon = True
        if asked:
            self._deadline.start()

    def done(self) -> None:
        self._deadline.cancel()

    def _abandon(self) -> None:
        print(f'{self.name}: still {self.phase} {TEARDOWN_GRACE:g} s after the stop request: '
              'ending the process', file=sys.stderr, flush=True)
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
