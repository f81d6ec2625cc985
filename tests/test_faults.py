"""Faults: a service killed mid-run is reported, the others carry on, the winch goes safe."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from _net import pids_matching

from twin.bus import Bus, BusConfig

pytestmark = pytest.mark.timeout(180)


def test_killed_planner_is_reported_and_the_winch_holds(router, twin_id, tmp_path) -> None:
    _, endpoint = router
    out = tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "twin.cli", "launch", "--twin-id", twin_id, "--connect"]
    cmd += [endpoint, "--duration", "40", "--no-progress", "--no-record"]
    cmd += ["--summary-json", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with Bus(BusConfig(twin_id=twin_id, connect=[endpoint])) as bus:
        assert bus.wait_alive(["alive/planner", "alive/winch"], timeout_s=60)
        time.sleep(0.5)  # well into the run
        pids = pids_matching("services.planner", twin_id)
        assert len(pids) == 1
        pid = pids[0]
        killed_at = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        text, _ = proc.communicate(timeout=150)
    elapsed = time.monotonic() - killed_at
    assert proc.returncode == 0, text
    summary = json.loads(out.read_text())
    assert summary["completed"]
    events = summary["events"]
    assert events.get("service-lost") == 1
    assert events.get("provider-lost", 0) >= 2  # the winch and the UAV both noticed
    assert events.get("failsafe") == 1  # the winch held its length instead of going stale
    assert "planner went away" in text
    # Nobody waited out input timeouts tick after tick: the rest ran at full speed.
    assert elapsed < 30
    assert summary["services"]["winch"]["stale"] < 5


def test_a_flood_of_bad_messages_is_counted_and_survived(router, twin_id, tmp_path) -> None:
    """A rogue client floods two keys with garbage mid-run: all rejected, none used, no crash."""
    _, endpoint = router
    out = tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "twin.cli", "launch", "--twin-id", twin_id, "--connect"]
    cmd += [endpoint, "--duration", "20", "--no-progress", "--no-record"]
    cmd += ["--summary-json", str(out)]
    flood = 5000
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with Bus(BusConfig(twin_id=twin_id, connect=[endpoint])) as rogue:
        assert rogue.wait_alive(["alive/winch", "alive/uav"], timeout_s=60)
        command, tether = rogue.publisher("winch/command"), rogue.publisher("tether/state")
        for i in range(flood):
            command.put(b"\x08" + bytes([i % 256]) * 7)  # not a WinchCommand with a header
            tether.put(b"\xff" * (i % 64 + 1))  # not protobuf at all
        text, _ = proc.communicate(timeout=150)
    assert proc.returncode == 0, text
    summary = json.loads(out.read_text())
    assert summary["completed"]
    services = summary["services"]
    assert services["winch"]["rejected"] == flood
    assert services["uav"]["rejected"] == flood
    # One event per power of two: the flood is visible without flooding the log.
    assert summary["events"]["rejected-input"] <= 2 * (flood.bit_length() + 1)
    # The physics did not notice.
    assert summary["time_taut_s"] == 0.0 and summary["length_error_max_m"] < 0.5
