"""Child processes: stop on a signal, stop children in order, never outlive the launcher.

- :class:`StopFlag`: SIGINT/SIGTERM set a flag that a main loop polls; SIGUSR2 prints every
  thread's stack to stderr (:data:`STACKS_SIGNAL`), for a process that seems hung;
- :func:`stop_processes`: a grace period, then SIGTERM, then SIGKILL;
- :func:`die_with_parent`: the kernel sends SIGTERM when the launcher dies.

How a child's state is read (exited, stopped, hung or starved) is :mod:`twin.coordinator.liveness`.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import subprocess
import time
from types import FrameType

STACKS_SIGNAL = signal.SIGUSR2
"""Prints the Python stack of every thread to stderr, at once, even with the main thread stuck
in native code (``kill -USR2 <pid>``; :mod:`faulthandler`, so no Python handler has to run)."""


class StopFlag:
    """Set by SIGINT/SIGTERM (or :meth:`set`); the main loop polls it.

    The handler only sets a flag: waiting on a ``threading.Event`` set from a handler
    deadlocked in trials with Zenoh threads around. Install it from the main thread. It also
    arms :data:`STACKS_SIGNAL`: a process that does not stop can say where it is.
    """

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self._set = False
        #: The signal that set the flag, or None.
        self.signum: int | None = None
        for sig in signals:
            signal.signal(sig, self._handler)
        # A process started from a thread that blocks them (a Zenoh thread, see
        # bus._signals_blocked) inherits that mask through exec: its handlers would never run.
        signal.pthread_sigmask(signal.SIG_UNBLOCK, signals)
        # fd 2 itself: sys.stderr may be a stream without one (pytest's capture, a log).
        faulthandler.register(STACKS_SIGNAL, file=2, all_threads=True)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        self._set = True

    def set(self) -> None:
        """Ask the loop to stop."""
        self._set = True

    def is_set(self) -> bool:
        """True once a stop was asked for."""
        return self._set

    def __bool__(self) -> bool:
        return self._set

    def wait(self, timeout_s: float | None = None, poll_s: float = 0.05) -> bool:
        """Sleep in ``poll_s`` steps until set or ``timeout_s`` elapsed; return is_set()."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self._set:
            remaining = poll_s if deadline is None else deadline - time.monotonic()
            if remaining <= 0:
                break
            time.sleep(min(poll_s, remaining))
        return self._set


def stop_processes(procs: dict[str, subprocess.Popen], grace_s: float) -> dict[str, int | None]:
    """Wait up to ``grace_s`` for the processes to exit, then SIGTERM, then SIGKILL."""
    deadline = time.monotonic() + grace_s
    for proc in procs.values():
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.terminate()
    for proc in procs.values():
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return {name: proc.returncode for name, proc in procs.items()}


def die_with_parent(parent_pid: int) -> None:
    """Ask the kernel for SIGTERM when the launcher dies, so a SIGKILLed one leaves no orphan."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return  # not Linux: the launcher's own shutdown still stops us
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os.kill(os.getpid(), signal.SIGTERM)
