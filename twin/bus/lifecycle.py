"""What every process of the twin and every device provider share: finding the twin's router
(the endpoint file a launcher writes) and stopping on a signal.

- :func:`default_connect`: with no ``--connect``, the endpoint in :func:`endpoint_file`
  (``<twin-id>.endpoint`` in :func:`endpoint_dir`), else :data:`DEFAULT_ENDPOINT`;
- :class:`StopFlag`: SIGINT/SIGTERM set a flag that a main loop polls; SIGUSR2 prints every
  thread's stack to stderr (:data:`STACKS_SIGNAL`), for a process that seems hung;
- :func:`signals_blocked`: SIGINT/SIGTERM kept from the threads Zenoh spawns.

Standard library only: the provider kit, which must not import the twin, carries this very
file (``kit/src/tethertwin_msgs/lifecycle.py``, copied from ``twin/bus/lifecycle.py`` by
``scripts/gen_msgs.py``; a test keeps them equal).
"""

from __future__ import annotations

import faulthandler
import os
import signal
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType

# -- finding the twin: the default endpoint and the endpoint file ---------------------------

DEFAULT_PORT = 7447
"""Zenoh's usual port: the launcher's router listens on it when it is free."""
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
ENDPOINT_DIR_ENV = "TETHERTWIN_RUNTIME_DIR"
"""Overrides where endpoint files live (tests, several users sharing a directory)."""


def endpoint_dir() -> Path:
    """Where a launcher writes the endpoint of each twin it hosts.

    ``$TETHERTWIN_RUNTIME_DIR``, else ``$XDG_RUNTIME_DIR/tethertwin``, else
    ``<tmp>/tethertwin-<uid>`` (per user).
    """
    if os.environ.get(ENDPOINT_DIR_ENV):
        return Path(os.environ[ENDPOINT_DIR_ENV])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / "tethertwin"
    return Path(tempfile.gettempdir()) / f"tethertwin-{os.getuid()}"


def endpoint_file(twin_id: str) -> Path:
    """The file holding the router endpoint of twin ``twin_id`` (one line). The id is not
    checked here: the launcher that writes the file checks it first."""
    return endpoint_dir() / f"{twin_id}.endpoint"


def read_endpoint(twin_id: str) -> str | None:
    """The endpoint a launcher wrote for ``twin_id``, or None when there is no file."""
    try:
        text = endpoint_file(twin_id).read_text().strip()
    except OSError:
        return None
    return text or None


def default_connect(twin_id: str) -> list[str]:
    """Where to find twin ``twin_id`` when no ``--connect`` is given: its endpoint file,
    else :data:`DEFAULT_ENDPOINT`."""
    return [read_endpoint(twin_id) or DEFAULT_ENDPOINT]


# -- stopping on a signal -------------------------------------------------------------------

STACKS_SIGNAL = signal.SIGUSR2
"""Prints the Python stack of every thread to stderr, at once, even with the main thread stuck
in native code (``kill -USR2 <pid>``; :mod:`faulthandler`, so no Python handler has to run)."""


class StopFlag:
    """Set by SIGINT/SIGTERM (or :meth:`set`); the main loop polls it.

    The handler only sets a flag: waiting on a ``threading.Event`` set from a handler
    deadlocked in trials with Zenoh threads around, and no Zenoh call belongs in a handler.
    Install it from the main thread. It also arms :data:`STACKS_SIGNAL`: a process that does
    not stop can say where it is.
    """

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self._set = False
        #: The signal that set the flag, or None.
        self.signum: int | None = None
        for sig in signals:
            signal.signal(sig, self._handler)
        # A process started from a thread that blocks them (a Zenoh thread, see
        # signals_blocked) inherits that mask through exec: its handlers would never run.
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


@contextmanager
def signals_blocked() -> Iterator[None]:
    """Block SIGINT/SIGTERM in this thread while Zenoh spawns its runtime threads.

    Threads inherit the signal mask, so Zenoh's threads never take these signals and the
    kernel delivers them to a Python thread, where handlers run and blocking calls wake up.
    """
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)
