"""Is a child process dead, stopped, hung, or only slow? Read from the kernel, not guessed.

A liveliness token that vanishes says only that a link went quiet for a lease, which a busy
machine can cause on its own. For a process it started, the launcher has better evidence:

- exited: ``waitpid`` (``Popen.poll``) tells at once, with the exit code or the signal;
- stopped: ``/proc/<pid>/stat`` state ``T`` (SIGSTOP, Ctrl-Z) or ``t`` (a debugger);
- hung: its main thread spins (runnable all along: a stuck loop never sleeps) and uses more
  CPU than a step may while it sends neither an ack nor a health report, and the clock
  waits for it or it had the cores it wanted: a model stuck in a loop;
- starved: it spins but waits for a core longer than it runs (run-queue wait from
  ``/proc/<pid>/task/<pid>/schedstat``), and nothing waits for it. From outside, a loop
  working through a backlog that grew while it waited (the recorder through a flood: 0.4 s
  of CPU in 3.2 s without a report, issue 25) looks like a stuck one; only its own watchdog
  can tell them apart. It is hung only after HUNG_STARVED_CPU_S;
- waiting: asleep (blocked) most of the time, whatever its CPU: not stuck in a loop. That is
  never a loss here (a loop blocked for good is its watchdog's to find).

The main thread is measured, not the whole process: Zenoh's threads go on receiving and
keeping the link alive while the main loop is stuck.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass

from twin.service.watchdog import EXIT_HUNG

STOPPED_AFTER_S = 2.0
"""A child seen stopped (state T) this long (wall) is lost."""
HUNG_AFTER_S = 3.0
"""Wall time without an ack or a health report before a child's CPU use is judged."""
HUNG_CPU_S = 0.3
"""CPU time its spinning main thread must have used meanwhile to be hung, when it had the
cores it wanted or the clock waits for it. The supervisor raises it to the services' own
watchdog's (``supervision.hang_timeout_s``): a step that watchdog allows is no hang."""
HUNG_STARVED_CPU_S = 3.0
"""The same for a starved one nothing waits for: about four times the recorder's longest
loop through a flood (100,000 messages, 0.7 s; tests/test_liveness.py)."""
SPINNING = 0.8
"""Share of the quiet wall time a spinning main thread was runnable (on a core or waiting
for one); measured for a model stuck in its step beside 1 and 4 burners per core: 0.99."""
SAMPLE_S = 0.25
"""How often (wall) each child's /proc entry is read."""

_CLK_TCK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


@dataclass(frozen=True)
class ProcSample:
    """One reading of a process's main thread: state letter, CPU time it used and time it
    waited runnable for a core (s; 0 where the kernel keeps no schedstat)."""

    state: str
    cpu_s: float
    wait_s: float = 0.0

    @property
    def stopped(self) -> bool:
        """Stopped by a signal (T) or by a debugger (t)."""
        return self.state in "Tt"


@dataclass(frozen=True)
class Quiet:
    """What a main thread did since its process last reported: wall, CPU and run-queue
    wait (s)."""

    wall_s: float
    cpu_s: float
    wait_s: float

    @property
    def spinning(self) -> bool:
        """Runnable nearly all along: it never blocked, as a stuck loop never does."""
        return self.cpu_s + self.wait_s >= SPINNING * self.wall_s

    @property
    def starved(self) -> bool:
        """It waited for a core longer than it ran: the machine set its pace."""
        return self.wait_s > self.cpu_s


def read_stat(pid: int) -> ProcSample | None:
    """The main thread's state, CPU time and run-queue wait from /proc; None if the process
    is gone."""
    task = f"/proc/{pid}/task/{pid}"
    try:
        with open(f"{task}/stat", "rb") as f:
            text = f.read().decode("ascii", "replace")
    except OSError:
        return None
    # The command name (field 2) is in parentheses and may hold spaces or ')': split after it.
    fields = text[text.rindex(")") + 2 :].split()
    try:
        with open(f"{task}/schedstat", "rb") as f:
            run_ns, wait_ns = (int(v) for v in f.read().split()[:2])
    except (OSError, ValueError):  # no schedstat (CONFIG_SCHED_INFO off), or gone meanwhile
        utime, stime = int(fields[11]), int(fields[12])
        return ProcSample(state=fields[0], cpu_s=(utime + stime) / _CLK_TCK)
    return ProcSample(state=fields[0], cpu_s=run_ns / 1e9, wait_s=wait_ns / 1e9)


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

    def __init__(
        self,
        proc: subprocess.Popen,
        hung_after_s: float = HUNG_AFTER_S,
        hung_cpu_s: float = HUNG_CPU_S,
    ) -> None:
        self.proc = proc
        self.hung_after_s = hung_after_s
        self.hung_cpu_s = hung_cpu_s
        self.sample: ProcSample | None = None
        self._sampled_at = 0.0
        self._next_sample = 0.0
        self._stopped_since: float | None = None
        self._progressed = True  # the first sample opens the quiet window
        self._quiet_since = time.monotonic()
        self._at_quiet = ProcSample(state="R", cpu_s=0.0)

    def progress(self) -> None:
        """It sent an ack or a health report."""
        self._progressed = True

    def verdict(self, now: float, holds_clock: bool = False) -> str | None:
        """None while it lives; else why it is lost (exited, stopped for X s, hung).
        ``holds_clock``: the clock waits for its ack, so a starved spin is a hang too."""
        code = self.proc.poll()
        if code is not None:
            return exit_reason(code)
        if now < self._next_sample:
            return None
        self._next_sample = now + SAMPLE_S
        s = read_stat(self.proc.pid)
        if s is None:
            return None  # exiting between poll and read: the next poll says how
        self.sample, self._sampled_at = s, now
        if s.stopped:
            return self._stopped(now, s.state)
        self._stopped_since = None
        if self._progressed:
            self._progressed = False
            self._quiet_since, self._at_quiet = now, s
            return None
        return self._hung(self._quiet(), holds_clock)

    def _stopped(self, now: float, state: str) -> str | None:
        self._stopped_since = self._stopped_since or now
        stopped_s = now - self._stopped_since
        if stopped_s >= STOPPED_AFTER_S:
            return f"stopped (state {state}) for {stopped_s:.1f} s"
        return None

    def _quiet(self) -> Quiet:
        """The main thread from the quiet window's start to the newest sample."""
        s, at = self.sample, self._at_quiet
        return Quiet(self._sampled_at - self._quiet_since, s.cpu_s - at.cpu_s, s.wait_s - at.wait_s)

    def _hung(self, q: Quiet, holds_clock: bool) -> str | None:
        """Why a quiet main thread is hung (the module's rules), or None."""
        if q.wall_s < self.hung_after_s or not q.spinning:
            return None
        if holds_clock:
            limit, how = self.hung_cpu_s, "while the clock waited for it"
        elif q.starved:
            limit = max(HUNG_STARVED_CPU_S, self.hung_cpu_s)
            how = f"though it waited {q.wait_s:.1f} s for a core"
        else:
            limit, how = self.hung_cpu_s, f"waiting only {q.wait_s:.1f} s for a core"
        if q.cpu_s < limit:
            return None
        return (
            f"hung: its main thread used {q.cpu_s:.1f} s of CPU in {q.wall_s:.1f} s "
            f"without an ack or a health report, {how}"
        )

    def describe(self, now: float) -> str:
        """What it is doing, for a message about a late ack or a lost link."""
        s = self.sample
        if s is None:
            return "not sampled yet"
        if s.stopped:
            return "stopped"
        if self._progressed or now - self._quiet_since < self.hung_after_s:
            return "running"
        q = self._quiet()
        if not q.spinning:
            return f"waiting (asleep): its main thread ran {q.cpu_s:.2f} s in {q.wall_s:.1f} s"
        return (
            f"{'starved' if q.starved else 'spinning'}: its main thread ran {q.cpu_s:.2f} s and "
            f"waited {q.wait_s:.2f} s for a core in {q.wall_s:.1f} s "
            f"(load {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)"
        )
