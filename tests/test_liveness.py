"""Liveness under a flood on a busy machine: a recorder busy with a flood is not a hung one.

Issue 25: in the suite's attacked run, at load 6-13, the supervisor judged the recorder
``hung: its main thread used 0.4 s of CPU in 3.2 s without an ack or a health report`` and
restarted it, though it was only working through a flood while it waited for a core.
"""

from __future__ import annotations

import queue
import time

import pytest

from tests.support.burners import burners
from tests.support.bus import free_router, new_twin_id
from tests.support.recorder import start_recorder, stop_recorder
from twin.bus.config import BusConfig
from twin.bus.session import Bus
from twin.coordinator.liveness import ProcessWatch, read_stat

pytestmark = pytest.mark.timeout(300)

BURNERS_PER_CORE = 4
"""The issue's busy machine: 3-4 burners per core, whatever the suite's own burners are."""
FLOOD = 100_000
"""Events from a session that holds no token: the recorder's filter holds, then drops, each
one (7 us of its CPU each). Its inboxes once pulled the whole flood in one take (~0.7 s of
CPU without a report: what the old rule took for a hang); now a take pulls at most a batch,
delivered or not, so its reports go on through the flood."""


def test_a_recorder_busy_with_a_flood_on_a_busy_machine_is_not_hung(tmp_path) -> None:
    """A real recorder, a flood from a stranger, 4 burners per core: it is never taken for
    lost, it reports again after the flood, and it ends cleanly."""
    twin_id = new_twin_id()
    health: queue.SimpleQueue[float] = queue.SimpleQueue()
    with (
        burners(BURNERS_PER_CORE),
        free_router(twin_id) as (_, endpoint),
        Bus(BusConfig(twin_id=twin_id, connect=[endpoint])) as bus,
    ):
        bus.subscribe("health/recorder", lambda _s, _p: health.put(time.monotonic()))
        proc = start_recorder(bus, endpoint, twin_id, tmp_path / "run.mcap")
        watch = ProcessWatch(proc)
        for i in range(FLOOD):
            bus.put("events", b"\x08" + bytes([i % 256]) * 7)
        quiet = _quiet_windows(watch, health, proc.pid, after=time.monotonic())
        code, out = stop_recorder(proc)
    verdict = quiet[-1]  # the longest quiet window and its CPU are in the message
    assert verdict is None, (verdict, quiet)
    assert code == 0, out


def _quiet_windows(
    watch: ProcessWatch, health: queue.SimpleQueue[float], pid: int, after: float
) -> tuple[float, float, str | None]:
    """Watch the recorder until it reported twice after ``after`` (the flood is through):
    the longest wall time without a report, the CPU its main thread used in it, and the
    first verdict (None: never lost)."""
    deadline = time.monotonic() + 120.0
    reports_after = 0
    since, cpu_since = time.monotonic(), read_stat(pid).cpu_s
    longest = (0.0, 0.0)
    while reports_after < 2 and time.monotonic() < deadline:
        while not health.empty():  # reports first, then the verdict: as the supervisor
            at, cpu_s = health.get(), read_stat(pid).cpu_s
            longest = max(longest, (at - since, cpu_s - cpu_since))
            since, cpu_since = at, cpu_s
            reports_after += at > after
            watch.progress()
        verdict = watch.verdict(time.monotonic())
        if verdict is not None:
            return (*longest, verdict)
        time.sleep(0.05)
    assert reports_after >= 2, "the recorder did not report again after the flood"
    return (*longest, None)
