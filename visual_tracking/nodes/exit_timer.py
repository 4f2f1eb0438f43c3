"""
The last resort of a stop: the process ends at a time, even if the interpreter is held.

Python's own timers (``threading.Timer``, faulthandler's watchdog with ``exit=True``) either
need the interpreter, which a call into the middleware may hold for good (rclpy's
``destroy_node`` deleting the DDS participant while its peers stop too), or end the process
with exit code 1. ``timer_create`` with ``SIGEV_THREAD`` makes the C library start a thread
of its own at expiry that calls the notify function with the timer's value: with ``_exit``
and 0 that is ``_exit(0)``, which needs nothing of Python. Linux (glibc) only; elsewhere
faulthandler's watchdog ends the process instead, with exit code 1.
"""

from __future__ import annotations

import ctypes
import faulthandler
from typing import Callable, Optional

_CLOCK_MONOTONIC = 1
_SIGEV_THREAD = 2


class _SigEvent(ctypes.Structure):
    """``struct sigevent`` (64 bytes on Linux): value, signal, notify, thread function."""

    _fields_ = [('sigev_value', ctypes.c_void_p), ('sigev_signo', ctypes.c_int),
                ('sigev_notify', ctypes.c_int), ('sigev_notify_function', ctypes.c_void_p),
                ('sigev_notify_attributes', ctypes.c_void_p), ('padding', ctypes.c_int * 8)]


class _TimeSpec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


class _TimerSpec(ctypes.Structure):
    _fields_ = [('it_interval', _TimeSpec), ('it_value', _TimeSpec)]


_LIBC = ctypes.CDLL(None, use_errno=True)


class ExitTimer:
    """A started timer that calls ``_exit(0)`` at expiry unless :meth:`cancel` comes first."""

    def __init__(self, timer: ctypes.c_void_p) -> None:
        self._timer = timer

    def cancel(self) -> None:
        """Delete the timer: it no longer fires."""
        if self._timer is not None:
            _LIBC.timer_delete(self._timer)
            self._timer = None


def start_exit_timer(seconds: float) -> Optional[ExitTimer]:
    """Start a timer that ends the process with ``_exit(0)`` after ``seconds``; None if none."""
    create = getattr(_LIBC, 'timer_create', None)
    if create is None or ctypes.sizeof(_SigEvent) != 64:
        return None
    event = _SigEvent(sigev_value=None, sigev_notify=_SIGEV_THREAD,
                      sigev_notify_function=ctypes.cast(_LIBC['_exit'], ctypes.c_void_p))
    timer = ctypes.c_void_p()
    if create(_CLOCK_MONOTONIC, ctypes.byref(event), ctypes.byref(timer)) != 0:
        return None
    whole = int(seconds)
    expiry = _TimerSpec(it_value=_TimeSpec(whole, int(round((seconds - whole) * 1e9))))
    if _LIBC.timer_settime(timer, 0, ctypes.byref(expiry), None) != 0:
        _LIBC.timer_delete(timer)
        return None
    return ExitTimer(timer)


def arm_last_resort(seconds: float) -> Callable[[], None]:
    """
    End the process ``seconds`` from now, with every thread's stack printed just before.

    Needs no interpreter. Returns what disarms it. Exit code 0 with a POSIX timer, else 1
    (faulthandler's watchdog).
    """
    faulthandler.dump_traceback_later(max(seconds - 0.2, 0.0))
    timer = start_exit_timer(seconds)
    if timer is None:
        faulthandler.dump_traceback_later(seconds, exit=True)
        return faulthandler.cancel_dump_traceback_later

    def disarm() -> None:
        timer.cancel()
        faulthandler.cancel_dump_traceback_later()
    return disarm
