"""Child processes: stop children in order, never outlive the launcher.

- :func:`stop_processes`: a grace period, then SIGTERM, then SIGKILL;
- :func:`die_with_parent`: the kernel sends SIGTERM when the launcher dies.

How a process stops on a signal (``StopFlag``) is :mod:`twin.bus.lifecycle`.

How a child's state is read (exited, stopped, hung or starved) is :mod:`twin.coordinator.liveness`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time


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
