"""Is a child process dead, stopped, hung, or only slow? Read from the kernel, not guessed.

A liveliness token that vanishes says only that a link went quiet for a lease, which a busy
machine can cause on its own. For a process it started, the launcher has better evidence:

- exited: ``waitpid`` (``Popen.poll``) tells at once, with the exit code or the signal;
- stopped: ``/proc/<pid>/stat`` state ``T`` (SIGSTOP, Ctrl-Z) or ``t`` (a debugger);
- hung: its main thread uses CPU (utime + stime in ``/proc/<pid>/task/<pid>/stat``) while
  it sends neither an ack nor a health report: a model stuck in a loop;
- starved: no ack, no report, and next to no CPU either: the machine is busy, the process
  waits for a core. That is never a loss.

The main thread is measured, not the whole process: Zenoh's threads go on receiving and
keeping the link alive while the main loop is stuck.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass

from twin.runtime.service import EXIT_HUNG

STOPPED_AFTER_S = 2.0
"""A child seen stopped (state T) this long (wall) is lost."""
HUNG_AFTER_S = 3.0
"""Wall time without an ack or a health report before a child's CPU use is judged."""
HUNG_CPU_S = 0.3
"""CPU time its main thread must have used meanwhile to be hung rather than starved."""
SAMPLE_S = 0.25
"""How often (wall) each child's /proc entry is read."""

_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


@dataclass(frozen=True)
class ProcSample:
    """One reading of a process's main thread: state letter and CPU time used (s)."""

    state: str
    cpu_s: float

    @property
    def stopped(self) -> bool:
        """Stopped by a signal (T) or by a debugger (t)."""
        return self.state in "Tt"


def read_stat(pid: int) -> ProcSample | None:
    """The main thread's state and CPU time from /proc; None if the process is gone."""
    try:
        with open(f"/proc/{pid}/task/{pid}/stat", "rb") as f:
            text = f.read().decode("ascii", "replace")
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may hold spaces or ')': split after it.
    fields = text[text.rindex(")") + 2 :].split()
    utime, stime = int(fields[11]), int(fields[12])
    return ProcSample(state=fields[0], cpu_s=(utime + stime) / _CLK_TCK)


def exit_reason(returncode: int) -> str:
    """Why a child ended, from its return code (negative: the signal that killed it)."""
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    if returncode == EXIT_HUNG:
        return f"exited with code {EXIT_HUNG} (its watchdog found the main loop stuck)"
    return f"exited with code {returncode}"


class ProcessWatch:
    """Watches one child from its first liveliness token on: :meth:`verdict` says when it is
    lost and why; :meth:`progress` is called for each ack or health report it sends."""

    def __init__(self, proc: subprocess.Popen, hung_after_s: float = HUNG_AFTER_S) -> None:
        self.proc = proc
        self.hung_after_s = hung_after_s
        self.sample: ProcSample | None = None
        self._next_sample = 0.0
        self._stopped_since: float | None = None
        self._progressed = True
        self._quiet_since = time.monotonic()
        self._cpu_at_quiet = 0.0

    def progress(self) -> None:
        """It sent an ack or a health report."""
        self._progressed = True

    def verdict(self, now: float) -> str | None:
        """None while it lives; else why it is lost (exited, stopped for X s, hung)."""
        code = self.proc.poll()
        if code is not None:
            return exit_reason(code)
        if now < self._next_sample:
            return None
        self._next_sample = now + SAMPLE_S
        s = read_stat(self.proc.pid)
        if s is None:
            return None  # exiting between poll and read: the next poll says how
        self.sample = s
        if s.stopped:
            self._stopped_since = self._stopped_since or now
            stopped_s = now - self._stopped_since
            if stopped_s >= STOPPED_AFTER_S:
                return f"stopped (state {s.state}) for {stopped_s:.1f} s"
            return None
        self._stopped_since = None
        if self._progressed:
            self._progressed = False
            self._quiet_since, self._cpu_at_quiet = now, s.cpu_s
            return None
        quiet_s, used_s = now - self._quiet_since, s.cpu_s - self._cpu_at_quiet
        if quiet_s >= self.hung_after_s and used_s >= HUNG_CPU_S:
            return (
                f"hung: its main thread used {used_s:.1f} s of CPU in {quiet_s:.1f} s "
                "without an ack or a health report"
            )
        return None

    def describe(self, now: float) -> str:
        """What it is doing, for a message about a late ack."""
        s = self.sample
        if s is None:
            return "not sampled yet"
        if s.stopped:
            return "stopped"
        quiet_s = now - self._quiet_since
        used_s = s.cpu_s - self._cpu_at_quiet
        if quiet_s < self.hung_after_s or self._progressed:
            return "running"
        return f"starved (busy machine): {used_s:.2f} s of CPU in {quiet_s:.1f} s"
