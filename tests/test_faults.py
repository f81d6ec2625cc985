"""Faults: services killed or stopped mid-run are reported, restarted or not per policy, the
others carry on, the winch goes safe, and the recording stays whole."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time

import pytest
from _faults import TwinUnderTest
from _net import pids_matching
from mcap.reader import make_reader

from twin import msgs
from twin.bus import Bus, BusConfig

pytestmark = pytest.mark.timeout(180)


def test_killed_planner_is_reported_and_the_winch_holds(router, twin_id, tmp_path) -> None:
    _, endpoint = router
    out = tmp_path / "summary.json"
    cmd = [sys.executable, "-m", "twin.cli", "launch", "--twin-id", twin_id, "--connect"]
    cmd += [endpoint, "--duration", "40", "--no-progress", "--no-record", "--on-loss", "continue"]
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


def _recorded(path, topic: str, cls):
    """(source, message) of every recorded message on ``topic``, in log order."""
    with open(path, "rb") as f:
        return [
            (m.header.source, m)
            for m in (
                cls.FromString(rec.data)
                for _, _, rec in make_reader(f).iter_messages(topics=[topic])
            )
        ]


def test_each_service_killed_is_restarted_from_its_checkpoint(router, twin_id, tmp_path):
    """SIGKILL every service in turn: each is reported, restarted where it was, nothing lost."""
    _, endpoint = router
    rec = tmp_path / "run.mcap"
    twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "50", "--record", str(rec))
    victims = ("winch", "uav", "planner", "disturbance")
    for i, name in enumerate(victims):
        twin.wait_sim(8.0 + 9.0 * i)
        pid, at = twin.signal(name, signal.SIGKILL)
        twin.wait_lost_and_back(name, at)
        assert twin.pid(name) != pid
    code, out, summary = twin.finish()
    assert code == 0, out
    assert summary["completed"] and summary["ticks"] == 2500
    faults = summary["faults"]
    assert [f["service"] for f in faults] == list(victims)
    every = 25  # checkpoint_s 0.5 s at 50 Hz
    for f in faults:
        assert f["action"] == "restarted" and f["restarts"] == 1
        # It resumed just after the granted ticks, from a checkpoint at most one period older
        # than what the others had done (plus the lockstep window it may have lagged).
        assert f["checkpoint_tick"] >= 0 and f["checkpoint_tick"] % every == 0
        assert 0 < f["resumed_tick"] - f["checkpoint_tick"] <= every + 16 + 1
    assert summary["events"]["service-lost"] == 4 == summary["events"]["service-restarted"]
    # The recording is whole, shows each fault, and the restarted processes under new names.
    check = summary["recording"]
    assert check["complete"] and check["gaps"] == 0 and check["missing"] == 0
    kinds = [(m.kind, m.service) for _, m in _recorded(rec, "events", msgs.Event)]
    for name in victims:
        assert ("service-lost", name) in kinds and ("service-restarted", name) in kinds
    uav = _recorded(rec, "uav/state", msgs.UavState)
    assert {s for s, _ in uav} == {"uav", "uav#1"}
    # Restored, not restarted from scratch: the UAV carries on from where it was.
    last_old = next(m for s, m in reversed(uav) if s == "uav")
    first_new = next(m for s, m in uav if s == "uav#1")
    jump = [getattr(first_new.position, c) - getattr(last_old.position, c) for c in "xyz"]
    assert max(abs(j) for j in jump) < 0.5, jump
    winch = _recorded(rec, "winch/state", msgs.WinchState)
    old_len = next(m.length_m for s, m in reversed(winch) if s == "winch")
    new_len = next(m.length_m for s, m in winch if s == "winch#1")
    assert abs(new_len - old_len) < 0.5
    # Physics went on: no taut or fouled tether from the faults.
    assert summary["time_fouled_s"] == 0.0 and summary["time_taut_s"] == 0.0
    assert not pids_matching("services.", twin_id)


def test_a_stopped_service_is_reported_within_a_second_and_replaced(router, twin_id, tmp_path):
    """SIGSTOP (a hang of the whole process): lost after the 0.8 s lease, killed, replaced."""
    _, endpoint = router
    twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "30", "--no-record")
    twin.wait_sim(5.0)
    pid, at = twin.stop_for("uav", 3.0)
    reported_after = twin.wait_lost_and_back("uav", at)
    code, out, summary = twin.finish()
    assert code == 0, out
    # The lease is 0.8 s: the router drops the silent link after it, and the supervisor
    # reports at once (the bound leaves room for a loaded machine).
    assert reported_after < 2.0, reported_after
    assert not os.path.exists(f"/proc/{pid}")  # killed, not let back in stale
    assert summary["completed"]
    assert [(f["service"], f["action"]) for f in summary["faults"]] == [("uav", "restarted")]


def test_drills_kill_hang_and_flood_from_the_command_line(router, twin_id, tmp_path):
    """--inject drills: a kill, a hung model (its step stops returning; process and token
    live on, so the watchdog ends it after 0.9 s) and a flood. Each is an event, each loss is
    reported and restarted like a crash, the flood is rejected and counted."""
    _, endpoint = router
    drills = ("3 kill winch", "6 hang uav", "9 flood tether/state 500")
    args = [a for d in drills for a in ("--inject", d)]
    twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "20", "--no-record", *args)
    twin.wait_sim(6.0)
    hung_at = time.monotonic()
    reported_after = twin.wait_lost_and_back("uav", hung_at)
    code, out, summary = twin.finish()
    assert code == 0, out
    assert "main loop stuck" in out and "hanging at t=" in out
    # The watchdog waits 0.9 s of it; the bound leaves room for a loaded machine.
    assert 0.5 < reported_after < 2.5, reported_after
    assert summary["completed"]
    assert [(f["service"], f["action"]) for f in summary["faults"]] == [
        ("winch", "restarted"),
        ("uav", "restarted"),
    ]
    assert [(d["at_s"], d["kind"], d["target"]) for d in summary["injected"]] == [
        (3.0, "kill", "winch"),
        (6.0, "hang", "uav"),
        (9.0, "flood", "tether/state"),
    ]
    assert summary["events"]["fault-injected"] == 3
    assert summary["services"]["uav"]["rejected"] == 500


def test_in_real_time_the_clock_does_not_wait_for_a_restart(router, twin_id, tmp_path):
    """Devices in the loop cannot wait: the winch is restarted while the clock runs on."""
    _, endpoint = router
    twin = TwinUnderTest(
        endpoint, twin_id, tmp_path, "--realtime", "--duration", "12", "--no-record"
    )
    twin.wait_sim(4.0)
    _, at = twin.signal("winch", signal.SIGKILL)
    twin.wait_lost_and_back("winch", at)
    code, out, summary = twin.finish()
    assert code == 0, out
    assert summary["completed"]
    [fault] = summary["faults"]
    assert fault["action"] == "restarted" and fault["recovered_after_s"] > 0.5  # the back-off
    # Clocks kept coming every tick (20 ms) through the back-off and the start-up.
    during = [t for t in twin.clock_walls if at <= t <= at + fault["recovered_after_s"]]
    gaps = [b - a for a, b in itertools.pairwise(during)]
    assert len(during) > 20 and max(gaps) < 0.5, max(gaps)
    assert abs(summary["clock_wall_s"] - 12.0) < 1.0


def test_the_stop_policy_ends_the_run(router, twin_id, tmp_path):
    _, endpoint = router
    twin = TwinUnderTest(
        endpoint, twin_id, tmp_path, "--duration", "60", "--no-record", "--on-loss", "stop"
    )
    twin.wait_sim(5.0)
    twin.signal("winch", signal.SIGKILL)
    code, out, summary = twin.finish()
    assert code == 1, out
    assert not summary["completed"] and summary["stopped_by"] == "winch lost"
    assert summary["ticks"] < 3000
    assert [(f["service"], f["action"]) for f in summary["faults"]] == [
        ("winch", "stopped the run")
    ]
    assert "run stopped early: winch lost" in out
    assert not pids_matching("services.", twin_id)
