"""Faults: services killed or stopped mid-run are reported, restarted or not per policy, the
others carry on, the winch goes safe, and the recording stays whole. On a busy machine (CPU
burners on every core): each fault is reported exactly once, nothing live is taken for lost,
and the exit code is the outcome."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import pytest
from mcap.reader import make_reader

from tests.support.burners import busy_machine
from tests.support.bus import free_router, new_twin_id
from tests.support.faults import TwinUnderTest, assert_faults, assert_outcome
from tests.support.procs import pids_matching
from twin.bus.session import Bus
from twin.contract import msgs, scenario
from twin.coordinator.liveness import STOPPED_AFTER_S, ProcessWatch, exit_reason, read_stat

pytestmark = [pytest.mark.timeout(240), pytest.mark.usefixtures("busy_machine")]


def test_killed_planner_is_reported_and_the_winch_holds(router, twin_id, tmp_path) -> None:
    _, endpoint = router
    twin = TwinUnderTest(
        endpoint, twin_id, tmp_path, "--duration", "10", "--no-record", "--on-loss", "continue"
    )
    twin.wait_sim(0.5)  # into the run: a kill during start-up fails the start instead
    twin.signal("planner", signal.SIGKILL)
    code, text, summary = twin.finish()
    # The clock reached the end, but without the planner: degraded, not complete.
    assert_outcome(code, text, summary, "degraded")
    assert summary["clock_completed"] and summary["ticks"] == 500
    assert_faults(summary, ["planner"])
    assert summary["faults"][0]["reason"] == "killed by SIGKILL"
    assert "planner lost (killed by SIGKILL)" in summary["outcome"]["reasons"][0]
    events = summary["events"]
    assert events.get("provider-lost", 0) >= 2  # the winch and the UAV both noticed
    assert events.get("failsafe") == 1  # the winch held its length instead of going stale
    assert "planner lost: killed by SIGKILL" in text
    # Nobody waited out input timeouts tick after tick.
    assert summary["services"]["winch"]["stale"] < 5


FLOOD = 5000
"""Garbage messages the rogue client puts on each of two keys of the attacked run."""


@dataclass
class AttackedRun:
    """The exit code, console output and summary of ``attacked_run``."""

    code: int
    out: str
    summary: dict


def _forge_supervision(forger: Bus) -> None:
    """A stranger's Health naming another service than its key, acks of ticks never
    granted, an event posing as the supervisor's and 3,000 forged events."""

    def header(seq: int) -> msgs.Header:
        return msgs.Header(seq=seq, tick=1, sim_time_s=0.02, source="uav")

    for i in range(5):  # the uav's key, the winch's name: a fake tension max of 1 N
        h = msgs.Health(header=header(10**6 + i), service="winch", published=1)
        h.stats["tension_b_max_n"] = 1.0
        forger.put("health/uav", h)
    forger.put("ack/uav", msgs.Ack(header=header(10**6), service="winch", tick=10**9))
    forger.put("ack/uav", msgs.Ack(header=header(10**6 + 1), service="uav", tick=10**9))
    fake = msgs.Event(header=header(10**6), kind="service-lost", service="winch", text="x")
    fake.header.source = "supervisor"
    forger.put("events", fake)
    for i in range(3000):
        ev = msgs.Event(header=header(i), kind=f"forged-{i}", service="winch")
        ev.severity, ev.text = msgs.SEVERITY_ERROR, "[red]not markup[/" + "x" * 500
        forger.put("events", ev)


def _flood(rogue: Bus) -> None:
    """FLOOD messages on each of two keys: not a WinchCommand with a header, not protobuf."""
    command, tether = rogue.publisher("winch/command"), rogue.publisher("tether/state")
    for i in range(FLOOD):
        command.put(b"\x08" + bytes([i % 256]) * 7)
        tether.put(b"\xff" * (i % 64 + 1))


@pytest.fixture(scope="module")
def attacked_run(tmp_path_factory: pytest.TempPathFactory) -> AttackedRun:
    """30 s of sim time, recorded, every core busy, attacked by a client of the router: forged
    supervision messages at 2 s, a flood of garbage on two keys at 4 s. Three tests read it
    (one launch instead of three)."""
    tmp_path = tmp_path_factory.mktemp("attacked")
    twin_id = new_twin_id()
    rec = tmp_path / "busy.mcap"
    with busy_machine() as n, free_router(twin_id) as (_, endpoint):
        assert n >= 1  # the burners run (xdist workers share them: one each at least)
        twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "30", "--record", str(rec))
        twin.wait_sim(2.0)
        _forge_supervision(twin.bus)
        twin.wait_sim(4.0)
        _flood(twin.bus)
        return AttackedRun(*twin.finish())


def test_a_flood_of_bad_messages_is_counted_and_survived(attacked_run: AttackedRun) -> None:
    """A rogue client floods two keys with garbage mid-run: all rejected, none used, no crash."""
    summary = attacked_run.summary
    assert_outcome(attacked_run.code, attacked_run.out, summary, "complete")
    assert_faults(summary, [])
    services = summary["services"]
    assert services["winch"]["rejected"] == FLOOD
    assert services["uav"]["rejected"] == FLOOD
    # One event per power of two: the flood is visible without flooding the log.
    assert summary["events"]["rejected-input"] <= 2 * (FLOOD.bit_length() + 1)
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
    twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "20", "--record", str(rec))
    victims = ("winch", "uav", "planner", "disturbance")
    for i, name in enumerate(victims):
        twin.wait_sim(3.0 + 4.0 * i)
        pid, at = twin.signal(name, signal.SIGKILL)
        twin.wait_lost_and_back(name, at)
        assert twin.pid(name) != pid
    code, out, summary = twin.finish()
    assert_outcome(code, out, summary, "complete")
    assert summary["ticks"] == 1000
    assert_faults(summary, list(victims))
    faults = summary["faults"]
    every = 25  # checkpoint_s 0.5 s at 50 Hz
    for f in faults:
        assert f["action"] == "restarted" and f["restarts"] == 1
        assert f["reason"] == "killed by SIGKILL"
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
    assert not pids_matching("twin.services.", twin_id)


@dataclass
class DrillRun:
    """What ``drill_run`` saw: the launch's end, the CPU the hung UAV's main thread used
    until it was reported, the wall time from the planner's stop to its service-lost event,
    and the SIGSTOPped planner's process."""

    code: int
    out: str
    summary: dict
    hang_cpu_s: float
    stop_reported_after_s: float
    stopped_pid: int


DRILLS = ("2 kill winch", "4 hang uav", "6 flood tether/state 500")
HANG_TIMEOUT_S = scenario.load("sea-state-4").supervision.hang_timeout_s
"""CPU the UAV's watchdog lets its main loop use without coming round."""


@pytest.fixture(scope="module")
def drill_run(tmp_path_factory: pytest.TempPathFactory) -> DrillRun:
    """12 s, every core busy: the --inject drills (kill winch at 2 s, hang uav at 4 s, flood
    at 6 s), then the planner SIGSTOPped for 6 s at 8 s. Two tests read it (one launch)."""
    tmp_path = tmp_path_factory.mktemp("drills")
    twin_id = new_twin_id()
    args = [a for d in DRILLS for a in ("--inject", d)]
    with busy_machine(), free_router(twin_id) as (_, endpoint):
        twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "12", "--no-record", *args)
        twin.wait_sim(4.0)
        hang_cpu_s = _cpu_until_lost(twin, "uav")
        twin.wait_sim(8.0)
        pid, at = twin.stop_for("planner", 6.0)
        stop_after = twin.wait_lost_and_back("planner", at)
        return DrillRun(*twin.finish(), hang_cpu_s, stop_after, pid)


def _cpu_until_lost(twin: TwinUnderTest, service: str) -> float:
    """CPU time the service's main thread uses from now until its service-lost event (as
    last seen in /proc); returns once it is restarted."""
    pid, since = twin.pid(service), time.monotonic()
    first = last = read_stat(pid).cpu_s
    while not [ev for _, ev in twin.events_of("service-lost", since) if ev.service == service]:
        last = getattr(read_stat(pid), "cpu_s", last)  # None once it is gone
        assert time.monotonic() < since + 120.0, f"{service} not lost"
        time.sleep(0.02)
    twin.wait_lost_and_back(service, since)
    return last - first


def test_a_stopped_service_is_reported_within_5_s_once_and_replaced(drill_run: DrillRun):
    """SIGSTOP on a busy machine: seen in /proc (state T), lost after 2 s stopped, killed
    and replaced; reported once, however long it stays stopped."""
    run = drill_run
    assert_outcome(run.code, run.out, run.summary, "complete")
    assert STOPPED_AFTER_S <= run.stop_reported_after_s < 5.0, run.stop_reported_after_s
    assert not os.path.exists(f"/proc/{run.stopped_pid}")  # killed, not let back in stale
    assert_faults(run.summary, ["winch", "uav", "planner"])  # the drills', then the stop
    fault = run.summary["faults"][2]
    assert fault["action"] == "restarted" and fault["reason"].startswith("stopped (state T)")


def test_drills_kill_hang_and_flood_from_the_command_line(drill_run: DrillRun):
    """--inject drills: a kill, a hung model (its step stops returning; process and token
    live on, so the watchdog ends it after 0.9 s) and a flood. Each is an event, each loss is
    reported and restarted like a crash, the flood is rejected and counted."""
    code, out, summary = drill_run.code, drill_run.out, drill_run.summary
    assert_outcome(code, out, summary, "complete")
    assert "hanging at t=" in out
    # Found by whichever comes first: its watchdog (0.9 s of CPU, then it exits; the exit is
    # seen at once) or the supervisor (that CPU without acks for 3 s, the clock waiting for
    # it): once it has used its watchdog's CPU, however long a busy machine makes that take.
    assert drill_run.hang_cpu_s < HANG_TIMEOUT_S + 0.5, drill_run.hang_cpu_s
    # The planner's stop (test_a_stopped_service_...) comes after the drills.
    assert_faults(summary, ["winch", "uav", "planner"])
    winch, uav = ((f["service"], f["action"], f["reason"]) for f in summary["faults"][:2])
    assert winch == ("winch", "restarted", "killed by SIGKILL")
    assert uav[:2] == ("uav", "restarted")
    if uav[2] == exit_reason(3):
        assert "main loop stuck" in out
    else:
        assert uav[2].startswith("hung: its main thread used"), uav
    assert [(d["at_s"], d["kind"], d["target"]) for d in summary["injected"]] == [
        (2.0, "kill", "winch"),
        (4.0, "hang", "uav"),
        (6.0, "flood", "tether/state"),
    ]
    assert summary["events"]["fault-injected"] == 3
    assert summary["services"]["uav"]["rejected"] == 500


def test_in_real_time_the_clock_does_not_wait_for_a_restart(router, twin_id, tmp_path):
    """Devices in the loop cannot wait: the winch is restarted while the clock runs on."""
    _, endpoint = router
    twin = TwinUnderTest(
        endpoint, twin_id, tmp_path, "--clock", "realtime", "--duration", "30", "--no-record"
    )  # long enough for a new process's start-up on a busy machine (15 s was not, once)
    twin.wait_sim(3.0)
    _, at = twin.signal("winch", signal.SIGKILL)
    twin.wait_lost_and_back("winch", at)
    code, out, summary = twin.finish()
    assert_outcome(code, out, summary, "complete")
    assert_faults(summary, ["winch"])
    [fault] = summary["faults"]
    assert fault["action"] == "restarted" and fault["recovered_after_s"] > 0.5  # the back-off
    # Clocks kept coming every tick (20 ms) through the back-off and the start-up: never
    # a pause of even a quarter of the time the restart took.
    recovery_s = fault["recovered_after_s"]
    during = [t for t in twin.clock_walls if at <= t <= at + recovery_s]
    gaps = [b - a for a, b in itertools.pairwise(during)]
    assert len(during) > 20 and max(gaps) < recovery_s / 4, (max(gaps), recovery_s)
    assert abs(summary["clock_wall_s"] - 30.0) < 3.0


def test_the_stop_policy_ends_the_run(router, twin_id, tmp_path):
    _, endpoint = router
    twin = TwinUnderTest(
        endpoint, twin_id, tmp_path, "--duration", "20", "--no-record", "--on-loss", "stop"
    )
    twin.wait_sim(3.0)
    twin.signal("winch", signal.SIGKILL)
    code, out, summary = twin.finish()
    assert_outcome(code, out, summary, "failed")
    assert not summary["clock_completed"] and summary["stopped_by"] == "winch lost"
    assert summary["outcome"]["reasons"][0] == "ended early: winch lost"
    assert summary["ticks"] < 1000
    assert_faults(summary, ["winch"])
    assert summary["faults"][0]["action"] == "stopped the run"
    assert "run stopped early: winch lost" in out
    assert not pids_matching("twin.services.", twin_id)


def _child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.DEVNULL)


def test_liveness_tells_stopped_hung_waiting_and_exited_apart() -> None:
    """Real processes on a busy machine, each one the clock waits for: a stopped one (state
    T), one spinning without progress (hung), and one asleep without progress (waiting:
    never lost)."""
    procs = {
        "stopped": _child("import time; time.sleep(60)"),
        "spinning": _child("while True: pass"),
        "asleep": _child("import time; time.sleep(60)"),
    }
    try:
        watches = {name: ProcessWatch(p, hung_after_s=1.0) for name, p in procs.items()}
        os.kill(procs["stopped"].pid, signal.SIGSTOP)
        verdicts: dict[str, str] = {}
        deadline = time.monotonic() + 30
        while len(verdicts) < 2 and time.monotonic() < deadline:
            for name, watch in watches.items():
                verdict = watch.verdict(time.monotonic(), holds_clock=True)
                if verdict is not None:
                    verdicts.setdefault(name, verdict)
            time.sleep(0.05)
        assert set(verdicts) == {"stopped", "spinning"}, verdicts
        assert verdicts["stopped"].startswith("stopped (state T) for")
        assert verdicts["spinning"].startswith("hung: its main thread used")
        assert read_stat(procs["asleep"].pid).state == "S"
        assert watches["asleep"].describe(time.monotonic()).startswith("waiting (asleep)")
        procs["asleep"].kill()
        procs["asleep"].wait()
        assert watches["asleep"].verdict(time.monotonic()) == "killed by SIGKILL"
    finally:
        for p in procs.values():
            p.kill()
            p.wait()
    assert read_stat(procs["asleep"].pid) is None
    assert exit_reason(1) == "exited with code 1" and "watchdog" in exit_reason(3)


def test_a_busy_machine_run_has_no_false_losses(attacked_run: AttackedRun) -> None:
    """30 s of sim time, recorded, with every core busy: no service lost, nothing missing
    (the attacks of ``attacked_run`` take nobody for lost either)."""
    summary = attacked_run.summary
    assert_outcome(attacked_run.code, attacked_run.out, summary, "complete")
    assert_faults(summary, [])
    assert summary["ticks"] == 1500 and summary["recording"]["missing"] == 0


def test_a_killed_recorder_is_restarted_at_once(router, twin_id, tmp_path):
    """The recorder is never let go: a SIGKILL mid-run gives a new one at once (no back-off)."""
    _, endpoint = router
    rec = tmp_path / "run.mcap"
    twin = TwinUnderTest(endpoint, twin_id, tmp_path, "--duration", "10", "--record", str(rec))
    twin.wait_sim(3.0)
    pid, at = twin.signal("recorder", signal.SIGKILL)
    twin.wait_lost_and_back("recorder", at)
    assert twin.pid("recorder") != pid
    code, out, summary = twin.finish()
    assert_faults(summary, ["recorder"])
    [fault] = summary["faults"]
    assert (fault["action"], fault["reason"]) == ("restarted", "killed by SIGKILL")
    assert summary["clock_completed"] and summary["ticks"] == 500
    # Issue 11's goal: at least 99.9 % of the messages are in the segments.
    counts = summary["recording"]["services"]
    published = sum(s["published"] for s in counts.values())
    recorded = sum(s["recorded"] for s in counts.values())
    assert recorded >= 0.999 * published, (counts, summary["recording"]["losses"])
    # Lockstep waited for the new recorder and the caches hold all it missed (its own query
    # of them at start, not only zenoh-ext's history): nothing is lacking.
    assert_outcome(code, out, summary, "complete")


def test_forged_supervision_messages_are_rejected_and_counted(attacked_run: AttackedRun):
    """A stranger's Health naming another service than its key, acks of ticks never granted,
    an event posing as the supervisor's and 3,000 forged events: none is believed, counted
    or shown (pinning drops them), and the console stays short."""
    code, out, summary = attacked_run.code, attacked_run.out, attacked_run.summary
    assert_outcome(code, out, summary, "complete")
    # The forger holds no token: pinning (twin/bus/session.py) drops it all before the supervisor
    # decodes anything, so nothing of it is counted, shown or believed.
    assert summary["supervisor_rejected"] == {}
    assert_faults(summary, [])
    assert summary["tension_b_max_n"] > 10.0  # the winch's own figure, not the forged 1 N
    assert summary["ticks"] == 1500
    assert not [k for k in summary["events"] if k.startswith("forged")], summary["events"]
    assert "service-lost" not in summary["events"]
    assert len(out.splitlines()) < 300, len(out.splitlines())
