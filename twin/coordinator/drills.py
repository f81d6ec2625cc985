"""The fault drills a launch does to its own twin (``[faults]``, ``--inject``): a kill, a stop
(continued after its seconds of wall time), a hang of a service's model, a flood of malformed
messages on a key."""

from __future__ import annotations

import signal
import subprocess
import time
from collections.abc import Iterator, Mapping

from twin.bus.session import Bus
from twin.contract import scenario

_SIGNALS = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP, "hang": signal.SIGUSR1}


class Drills:
    """The drills still to come, in time order, and the processes stopped by one."""

    def __init__(self, drills: list[scenario.Drill]) -> None:
        self._due = drills
        self._to_continue: list[tuple[float, subprocess.Popen]] = []  # (when, stopped drill)

    def __bool__(self) -> bool:
        """Drills are still to come."""
        return bool(self._due)

    def inject(
        self, t_s: float, bus: Bus, procs: Mapping[str, subprocess.Popen]
    ) -> Iterator[tuple[scenario.Drill, str]]:
        """Inject each drill due by sim time ``t_s``, yielding it and what was done once it is
        (a target not running here is skipped, and said so)."""
        while self._due and self._due[0].at_s <= t_s + 1e-9:
            d = self._due.pop(0)
            proc = procs.get(d.target)
            if d.kind == "flood":
                pub = bus.publisher(d.target)
                for i in range(int(d.arg)):
                    pub.put(b"\x08" + bytes([i % 256]) * (i % 7))  # no header: malformed
                what = f"{int(d.arg)} malformed messages on {d.target}"
            elif proc is None or proc.poll() is not None:
                what = f"{d.kind} {d.target}: not running here, skipped"
            else:
                proc.send_signal(_SIGNALS[d.kind])
                what = f"{d.kind} {d.target}" + (f" for {d.arg:g} s" if d.kind == "stop" else "")
                if d.kind == "stop":
                    self._to_continue.append((time.monotonic() + d.arg, proc))
            yield d, what

    def continue_stopped(self, now: float) -> None:
        """SIGCONT each process a stop drill stopped whose seconds are over (wall time
        ``now``, monotonic), if it still runs."""
        for due, proc in [c for c in self._to_continue if c[0] <= now]:
            self._to_continue.remove((due, proc))
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
