"""Fault injection for tests: a `twin launch` under test, followed on the bus, and its faults."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from pathlib import Path

from tests.support.cli import twin_cmd
from tests.support.procs import pids_matching
from twin.bus.config import BusConfig
from twin.bus.session import Bus
from twin.contract import msgs


class TwinUnderTest:
    """Runs ``twin launch --connect endpoint`` and follows its clock and events on the bus.

    ``sim_time_s`` is the newest granted sim time; ``clock_walls`` the wall time each clock
    message arrived; ``events`` holds (wall time received, Event) for every event of the twin.
    """

    def __init__(
        self,
        endpoint: str,
        twin_id: str,
        tmp_path: Path,
        *args: str,
        env: dict[str, str] | None = None,
    ) -> None:
        self.twin_id = twin_id
        self.summary_path = tmp_path / "summary.json"
        self.log_path = tmp_path / "launch.log"  # a file, not a pipe nobody reads while it runs
        self.sim_time_s = 0.0
        self.clock_walls: list[float] = []
        self.events: list[tuple[float, msgs.Event]] = []
        self._lock = threading.Lock()
        self.bus = Bus(BusConfig(twin_id=twin_id, connect=[endpoint]))
        self.bus.subscribe("clock", self._on_clock)
        self.bus.subscribe("events", self._on_event)
        cmd = twin_cmd("launch", "--twin-id", twin_id, "--connect", endpoint, "--no-progress")
        cmd += ["--summary-json", str(self.summary_path)]
        # Starting five Python processes on a loaded machine can take minutes.
        cmd += ["--start-timeout", "240", *args]
        with self.log_path.open("w") as log:
            self.proc = subprocess.Popen(
                cmd, stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **(env or {})}
            )

    def _on_clock(self, _suffix: str, payload: bytes) -> None:
        clock = msgs.Clock.FromString(payload)
        self.clock_walls.append(time.monotonic())
        self.sim_time_s = max(self.sim_time_s, clock.sim_time_s)

    def _on_event(self, _suffix: str, payload: bytes) -> None:
        with self._lock:
            self.events.append((time.monotonic(), msgs.Event.FromString(payload)))

    def events_of(self, kind: str, since: float = 0.0) -> list[tuple[float, msgs.Event]]:
        """Events of ``kind`` received at or after wall time ``since``."""
        with self._lock:
            return [(t, ev) for t, ev in self.events if ev.kind == kind and t >= since]

    def wait_sim(self, t_s: float, timeout_s: float = 300.0) -> None:
        """Wait until the clock has granted sim time ``t_s``."""
        deadline = time.monotonic() + timeout_s
        while self.sim_time_s < t_s:
            assert self.proc.poll() is None, "the launcher exited early"
            assert time.monotonic() < deadline, f"sim time {self.sim_time_s} < {t_s}"
            time.sleep(0.01)

    def pid(self, service: str) -> int:
        """The one running process of ``service`` in this twin."""
        pids = pids_matching(f"twin.services.{service}", self.twin_id)
        assert len(pids) == 1, f"{service}: processes {pids}"
        return pids[0]

    def signal(self, service: str, sig: int) -> tuple[int, float]:
        """Send ``sig`` to the service's process; returns its pid and the wall time sent."""
        pid = self.pid(service)
        os.kill(pid, sig)
        return pid, time.monotonic()

    def stop_for(self, service: str, seconds: float) -> tuple[int, float]:
        """SIGSTOP the service for ``seconds`` (the supervisor may kill it meanwhile)."""
        pid, at = self.signal(service, signal.SIGSTOP)
        time.sleep(seconds)
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:
            pass
        return pid, at

    def wait_lost_and_back(self, service: str, since: float, timeout_s: float = 60.0) -> float:
        """Wait for the service's service-lost and service-restarted events after ``since``;
        returns the wall time from ``since`` to the service-lost event."""
        deadline = time.monotonic() + timeout_s
        while True:
            lost, back = (
                [t for t, ev in self.events_of(kind, since) if ev.service == service]
                for kind in ("service-lost", "service-restarted")
            )
            if lost and back:
                return lost[0] - since
            assert time.monotonic() < deadline, f"{service}: lost {lost}, restarted {back}"
            time.sleep(0.02)

    def wait_event(self, kind: str, service: str, since: float, timeout_s: float = 60.0) -> float:
        """Wait for an event of ``kind`` about ``service`` after ``since``; returns its wall
        time after ``since``."""
        deadline = time.monotonic() + timeout_s
        while True:
            times = [t for t, ev in self.events_of(kind, since) if ev.service == service]
            if times:
                return times[0] - since
            assert time.monotonic() < deadline, f"no {kind} of {service}"
            time.sleep(0.02)

    def finish(self, timeout_s: float = 300.0) -> tuple[int, str, dict]:
        """Wait for the launcher; returns its exit code, its output and the summary."""
        try:
            self.proc.wait(timeout=timeout_s)
        finally:
            self.bus.close()
        summary = json.loads(self.summary_path.read_text())
        return self.proc.returncode, self.log_path.read_text(), summary


def assert_outcome(code: int, out: str, summary: dict, status: str) -> None:
    """The launcher's exit code is the summary's outcome, and the outcome is ``status``."""
    result = summary["outcome"]
    assert result["status"] == status, (result, out[-3000:])
    assert code == result["exit_code"], (code, result, out[-3000:])
    assert summary["completed"] == (status == "complete")


def assert_faults(summary: dict, services: list[str]) -> None:
    """Each fault is reported exactly once, in order, and no service is lost without one."""
    assert [f["service"] for f in summary["faults"]] == services, summary["faults"]
    assert summary["events"].get("service-lost", 0) == len(services), summary["events"]
