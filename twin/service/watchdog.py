"""A service's watchdog: a step stuck past its limit ends the process with every thread's stack
(EXIT_HUNG), so the launcher can restart it."""

from __future__ import annotations

import logging
import os
import threading
import time

log = logging.getLogger(__name__)
EXIT_HUNG = 3
"""Exit code of a service whose watchdog found its main loop stuck."""
HANG_SIGNAL = "SIGUSR1"
"""Rehearsal aid: this signal makes a service's main loop hang at its next step (a model that
never returns), for the watchdog to find: ``twin launch --inject "60 hang uav"``."""


class Watchdog:
    """Ends the process when its main loop is stuck: ``timeout_s`` of CPU without a beat.

    A model stuck in a step leaves the process, its Zenoh session and its liveliness token
    alive, so nobody would see it. Exiting turns the hang into what the supervisor handles:
    a lost service (reported, then restarted per the scenario's policy).

    It judges by the main thread's CPU time, not wall time: on a busy machine a starved loop
    gets no CPU and is not stuck, and neither is one blocked in a put that Zenoh holds back
    (congestion control BLOCK). A loop blocked without CPU counts after ``BLOCKED_MAX_S``
    of wall time, and not while the watchdog itself was starved or the process stopped.
    """

    BLOCKED_MAX_S = 30.0

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._clock = time.pthread_getcpuclockid(threading.get_ident())
        self._last = time.monotonic()
        self._last_cpu = time.clock_gettime(self._clock)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="watchdog", daemon=True)

    def start(self) -> None:
        """Start watching the calling (main) thread; :meth:`beat` from its loop."""
        self.beat()
        self._thread.start()

    def beat(self) -> None:
        """The main loop is alive."""
        self._last = time.monotonic()
        self._last_cpu = time.clock_gettime(self._clock)

    def stop(self) -> None:
        """Stop watching (the loop is done)."""
        self._done.set()

    def _watch(self) -> None:
        period_s = min(0.1, self.timeout_s / 4)
        blocked_s, woke = 0.0, time.monotonic()
        while not self._done.wait(period_s):
            now = time.monotonic()
            late = now - woke > 4 * period_s + 0.5  # this thread got no CPU either
            woke = now
            cpu_s = time.clock_gettime(self._clock) - self._last_cpu
            if now - self._last < period_s:
                blocked_s = 0.0
            elif not late:
                blocked_s += period_s
            why = None
            if cpu_s > self.timeout_s:
                why = f"spent {cpu_s:.2f} s of CPU"
            elif blocked_s > self.BLOCKED_MAX_S:
                why = f"blocked for {blocked_s:.1f} s"
            if why:
                log.error("main loop stuck: %s since its last beat; exiting", why)
                logging.shutdown()
                os._exit(EXIT_HUNG)  # the kernel closes the session's socket: token gone
