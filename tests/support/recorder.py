"""Helpers for tests of the recorder process itself: start it on a test router, feed it, stop it.

The recorder runs as a real process (``python -m twin.services.recorder``) on the ``router``
fixture's endpoint; tests publish through their own client sessions (the twin's publishers, or
an attacker) and read the file back.
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

from tests.support.paths import ROOT
from tests.support.procs import ask_for_stacks
from twin.bus.session import Bus
from twin.contract import msgs
from twin.service.command import service_command

START_TIMEOUT_S = 120.0
"""Wall time for a recorder to come up (a busy machine imports slowly)."""


def recorder_cmd(endpoint: str, twin_id: str, out: Path, *extra: str) -> list[str]:
    """The recorder's command line, as the launcher builds it."""
    cmd = service_command(
        "recorder", "calm", connect=endpoint, twin_id=twin_id, parent_pid=os.getpid()
    )
    return [*cmd, "--record", str(out), *extra]


def start_recorder(
    bus: Bus, endpoint: str, twin_id: str, out: Path, *extra: str
) -> subprocess.Popen:
    """Start a recorder and wait until its subscription is up (its liveliness token)."""
    proc = subprocess.Popen(
        recorder_cmd(endpoint, twin_id, out, *extra),
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + START_TIMEOUT_S
    while not bus.alive("alive/recorder", timeout_s=1.0):
        if proc.poll() is not None:
            raise AssertionError(f"recorder exited {proc.returncode}: {proc.stdout.read()}")
        assert time.monotonic() < deadline, "recorder not up"
    return proc


STOP_TIMEOUT_S = 60.0
"""Wall time for a recorder to finish its file after SIGTERM."""


def stop_recorder(proc: subprocess.Popen) -> tuple[int, str]:
    """SIGTERM (the file is finished cleanly); returns the exit code and its output.

    A recorder still running after STOP_TIMEOUT_S is asked for its threads' stacks
    (:data:`twin.bus.lifecycle.STACKS_SIGNAL`), killed, and the test fails with them.
    """
    proc.send_signal(signal.SIGTERM)
    try:
        out, _ = proc.communicate(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        ask_for_stacks(proc.pid)
        proc.kill()
        out, _ = proc.communicate()
        raise AssertionError(
            f"recorder still running {STOP_TIMEOUT_S} s after SIGTERM:\n{out}"
        ) from None
    return proc.returncode, out


class HealthWatch:
    """The recorder's ``health/recorder`` reports, as they come."""

    def __init__(self, bus: Bus) -> None:
        self._q: queue.SimpleQueue[msgs.Health] = queue.SimpleQueue()
        self.last: msgs.Health | None = None
        bus.subscribe("health/recorder", lambda _s, p: self._q.put(msgs.Health.FromString(p)))

    def wait(self, cond: Callable[[msgs.Health], bool], timeout_s: float = 120.0) -> msgs.Health:
        """The first report (from now on, or the last one seen) that satisfies ``cond``."""
        deadline = time.monotonic() + timeout_s
        if self.last is not None and cond(self.last):
            return self.last
        while time.monotonic() < deadline:
            try:
                self.last = self._q.get(timeout=0.2)
            except queue.Empty:
                continue
            if cond(self.last):
                return self.last
        raise AssertionError(f"no such health/recorder in {timeout_s} s; last: {self.last}")


def uav_state(seq: int, *, source: str = "uav", t_s: float | None = None) -> msgs.UavState:
    """A plausible ``uav/state`` stamped tick ``seq`` (50 Hz)."""
    t = seq * 0.02 if t_s is None else t_s
    return msgs.UavState(
        header=msgs.Header(seq=seq, tick=seq, sim_time_s=t, source=source),
        position=msgs.Vector3(x=23.0, y=0.0, z=50.0 + 0.01 * seq),
        attitude_rpy=msgs.Vector3(x=0.01, y=0.02, z=0.0),
        thrust_n=60.0,
    )
