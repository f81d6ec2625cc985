"""The whole twin: real processes on real Zenoh (loopback), started by ``twin launch``."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.support.burners import busy_machine
from tests.support.bus import connect_when_up, free_router, new_twin_id
from tests.support.cli import run_twin, twin_cmd
from tests.support.faults import assert_faults, assert_outcome
from tests.support.procs import pids_matching
from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint
from twin.bus.lifecycle import STACKS_SIGNAL
from twin.bus.session import Bus
from twin.contract import msgs, topology
from twin.service.command import service_command

pytestmark = pytest.mark.timeout(600)
#: The tests that start a twin run with every core busy (issue 11): they must hold there.
busy = pytest.mark.usefixtures("busy_machine")


def _launch_cmd(twin_id: str, *args: str, record_to: Path | None = None) -> list[str]:
    """``twin launch`` for this twin; not recorded unless ``record_to`` (or --no-record given)."""
    cmd = twin_cmd("launch", "--twin-id", twin_id, "--no-progress")
    cmd += ["--start-timeout", "240"]  # five Python processes starting on a loaded machine
    if "--no-record" not in args:
        cmd += ["--record", str(record_to)] if record_to else ["--no-record"]
    return [*cmd, *args]


def _run(twin_id: str, tmp_path: Path, *args: str, timeout: float = 400) -> dict:
    """A whole launch that must be complete (exit code 0); returns its summary."""
    out = tmp_path / f"summary-{time.monotonic_ns()}.json"
    proc = subprocess.run(
        [*_launch_cmd(twin_id, *args, record_to=tmp_path / "rec"), "--summary-json", str(out)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    summary = json.loads(out.read_text())
    assert_outcome(proc.returncode, proc.stdout + proc.stderr, summary, "complete")
    assert_faults(summary, [])
    return summary


@pytest.fixture(scope="module")
def secure_calm(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The summary of one 8 s calm run behind mutual TLS and the ACL (twin secure init), every
    core busy: read by the calm-physics and the secure-twin tests (one launch for both)."""
    tmp_path = tmp_path_factory.mktemp("secure-calm")
    certs = tmp_path / "certs"
    run_twin("secure", "init", str(certs), timeout=60)
    args = ("--secure", str(certs), "--scenario", "calm", "--duration", "8", "--no-record")
    with busy_machine():
        return _run(new_twin_id(), tmp_path, *args)


def test_calm_run_stays_semi_slack(secure_calm: dict) -> None:
    summary = secure_calm
    assert summary["ticks"] == 400
    # Calm water with the heave-robust reference: never taut, never in the water, no dip.
    assert summary["time_taut_s"] == 0.0 and summary["time_fouled_s"] == 0.0
    assert summary["time_slack_s"] == 0.0
    assert summary["length_error_max_m"] < 0.05
    # Tension near the static prediction for dy = 50 m at r = 0.46 (about 24.6 N).
    assert 20.0 < summary["tension_b_mean_n"] < 30.0
    assert summary["uav_energy_wh"] > 0
    for name in ("disturbance", "winch", "uav", "planner"):
        health = summary["services"][name]
        assert health["dropped"] == 0 and health["rejected"] == 0 and health["stale"] == 0
        assert health["published"] > 0
    assert summary["events"] == {}


def test_slow_winch_fouls(twin_id: str, tmp_path: Path) -> None:
    # Seed 1 (the scenario's) first fouls at t = 40.1 s and is fouled 0.5 s by 45 s.
    summary = _run(twin_id, tmp_path, "--scenario", "slow-winch", "--duration", "45")
    assert summary["events"].get("fouled", 0) + summary["events"].get("taut", 0) >= 1
    assert summary["time_fouled_s"] + summary["time_taut_s"] > 0
    assert summary["length_error_max_m"] > 1.0  # the winch cannot follow the heave


def _capture(endpoint: str, twin_id: str, into: list[tuple[str, bytes]]) -> Bus:
    bus = Bus(BusConfig(twin_id=twin_id, connect=[endpoint]))
    keys = ("usv/state", "env/wind", "winch/state", "tether/state", "uav/state")
    keys += ("planner/reference", "winch/command", "uav/setpoint", "events")
    for key in keys:
        bus.subscribe(key, lambda s, p: into.append((s, p)))
    return bus


def _captured_run(endpoint: str, twin_id: str, tmp_path: Path, *args: str) -> SeededRun:
    """A complete launch on ``endpoint``, every data payload captured; see ``seeded``."""
    got: list[tuple[str, bytes]] = []
    with _capture(endpoint, twin_id, got):
        time.sleep(0.3)  # subscriptions reach the router before the launch starts
        summary = _run(twin_id, tmp_path, "--connect", endpoint, "--duration", "4", *args)
        time.sleep(0.3)
    by_key: dict[str, list[bytes]] = {}
    for suffix, payload in got:
        by_key.setdefault(suffix, []).append(payload)
    return SeededRun(summary, by_key)


@dataclass
class SeededRun:
    """A launch's summary and its payloads per key, in arrival order."""

    summary: dict
    payloads: dict[str, list[bytes]]


@pytest.fixture(scope="module")
def seeded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, SeededRun | int]:
    """Four 4 s lockstep launches on one router, every core busy: ``"7"`` and ``"7-again"``
    (seed 7), ``"8"`` (seed 8), ``"7-external"`` (seed 7 with the uav started by hand, as on
    another machine, and ``--external uav``); ``"device-exit"``: that uav's exit code. Shared
    by the reproducibility and the external-provider tests (one launch fewer: each costs
    several seconds of process starts)."""
    tmp_path = tmp_path_factory.mktemp("seeded")
    twin_id = new_twin_id()
    runs: dict[str, SeededRun | int] = {}
    with busy_machine(), free_router(twin_id) as (_, endpoint):
        for name, seed in (("7", "7"), ("7-again", "7"), ("8", "8")):
            runs[name] = _captured_run(endpoint, twin_id, tmp_path, "--seed", seed, "--no-record")
        uav = service_command("uav", "sea-state-4", connect=endpoint, twin_id=twin_id)
        device = subprocess.Popen(
            [*uav, "--seed", "7"],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        try:
            runs["7-external"] = _captured_run(
                endpoint, twin_id, tmp_path, "--seed", "7", "--no-record", "--external", "uav"
            )
            device.wait(timeout=30)  # the clock's stop ends it too
        finally:
            if device.poll() is None:
                device.kill()
        runs["device-exit"] = device.returncode
    return runs


def test_lockstep_runs_are_reproducible(seeded) -> None:
    first, second = seeded["7"].payloads, seeded["7-again"].payloads
    assert set(first) >= {"usv/state", "tether/state", "winch/command"}
    for key in first:
        assert len(first[key]) == len(second[key]), key
        assert first[key] == second[key], f"{key} differs between seeded runs"
    assert len(first["tether/state"]) == 201
    # A different seed gives a different sea.
    assert seeded["8"].payloads["usv/state"] != first["usv/state"]


@busy
def test_sigint_stops_everything(twin_id: str) -> None:
    endpoint = loopback_endpoint()
    proc = subprocess.Popen(
        _launch_cmd(twin_id, "--listen", endpoint, "--duration", "3600"),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        with connect_when_up(endpoint, twin_id, timeout_s=120) as bus:
            names = [f"alive/{s}" for s in ("disturbance", "winch", "uav", "planner")]
            assert bus.wait_alive(names, timeout_s=240), "services did not come up"
            # A service asked for its stacks prints them and runs on.
            (winch,) = pids_matching("twin.services.winch", twin_id)
            os.kill(winch, STACKS_SIGNAL)
            time.sleep(1.0)
            assert bus.alive("alive/winch", timeout_s=5.0)
            proc.send_signal(signal.SIGINT)
            out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, out  # stopped before the end: not completed
    assert "run summary" in out
    assert "(most recent call first)" in out and "twin/service/runner.py" in out, out
    deadline = time.monotonic() + 5
    while pids_matching(twin_id) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert pids_matching(twin_id) == []


@busy
def test_sigkilled_launcher_leaves_no_orphans(twin_id: str) -> None:
    endpoint = loopback_endpoint()
    proc = subprocess.Popen(
        _launch_cmd(twin_id, "--listen", endpoint, "--duration", "3600"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with connect_when_up(endpoint, twin_id, timeout_s=120) as bus:
            assert bus.wait_alive(["alive/winch", "alive/uav"], timeout_s=240)
        assert len(pids_matching(twin_id)) >= 5
        proc.kill()
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    deadline = time.monotonic() + 10
    while pids_matching(twin_id) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert pids_matching(twin_id) == []


def _bad_commands() -> list[bytes]:
    """Invalid winch commands, one of each kind the winch must reject."""

    def command(seq: int, length: float, source: str = "rogue") -> bytes:
        m = msgs.WinchCommand(mode=msgs.WINCH_MODE_TRACK, length_ref_m=length)
        m.header.seq, m.header.source, m.header.sim_time_s = seq, source, 1e6
        return m.SerializeToString()

    no_header = msgs.WinchCommand(length_ref_m=10.0).SerializeToString()
    return [
        b"\xff\xff\xff\xff not protobuf",  # malformed
        no_header,  # no header
        command(1, math.nan),  # NaN
        command(2, math.inf),  # infinity
        command(3, -5.0),  # out of physical range
        command(4, 1e9),  # out of physical range
        msgs.TetherState(length_m=1.0).SerializeToString(),  # wrong type on the key
    ]


@busy
def test_invalid_inputs_are_rejected_and_counted(router, twin_id: str, tmp_path: Path) -> None:
    _, endpoint = router
    with Bus(BusConfig(twin_id=twin_id, connect=[endpoint])) as rogue:
        out = tmp_path / "summary.json"
        proc = subprocess.Popen(
            [
                *_launch_cmd(twin_id, "--connect", endpoint, "--duration", "6"),
                "--summary-json",
                str(out),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        assert rogue.wait_alive(["alive/winch"], timeout_s=240)
        bad = _bad_commands()
        for payload in bad:
            rogue.put("winch/command", payload)
        out_text, _ = proc.communicate(timeout=400)
    summary = json.loads(out.read_text())
    assert_outcome(proc.returncode, out_text, summary, "complete")
    # Every bad message was rejected, none crashed the winch, and the physics is unharmed.
    assert summary["services"]["winch"]["rejected"] == len(bad)
    assert summary["events"].get("rejected-input", 0) >= 1
    assert summary["time_taut_s"] == 0.0 and summary["length_error_max_m"] < 0.5


@pytest.mark.parametrize("name", ["calm", "sea-state-4", "slow-winch"])
def test_packaged_scenarios_load(name: str) -> None:
    from twin.contract import scenario

    sc = scenario.load(name)
    assert sc.run.rate_hz > 0 and sc.name == name


def test_bad_scenario_is_a_clear_error(tmp_path: Path, twin_id: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[sea]\nhs_mm = 2.0\n")
    proc = subprocess.run(
        _launch_cmd(twin_id, "--scenario", str(bad)), capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 2
    assert "sea.hs_mm" in proc.stdout + proc.stderr
    assert "Traceback" not in proc.stdout + proc.stderr


def test_service_help_explains_itself() -> None:
    out = run_twin("service", "winch", "--help", timeout=60)
    assert "--connect" in out.stdout and "winch" in out.stdout
    # Without a service name, --help names the services (it was an error, exit 2).
    which = run_twin("service", "--help", timeout=60)
    assert which.returncode == 0 and all(name in which.stdout for name in topology.SERVICES)


def test_external_service_joins_the_lockstep_clock(seeded) -> None:
    """A uav started by hand (as on another machine) replaces the launched one, bit for bit."""
    normal, external = seeded["7"].summary, seeded["7-external"].summary
    assert seeded["device-exit"] == 0
    for key in ("tension_b_max_n", "tension_b_mean_n", "length_error_max_m", "uav_energy_wh"):
        assert external[key] == normal[key], key


@busy
def test_missing_external_provider_is_named(twin_id: str, tmp_path: Path) -> None:
    """A start that gives up names what is missing, and stops the services it started with
    a stop clock at tick 0: they step their initial tick and exit, instead of stepping on to
    the last tick on input timeouts."""
    out = tmp_path / "summary.json"
    args = ("--duration", "5", "--external", "uav", "--start-timeout", "30")
    proc = subprocess.run(
        [*_launch_cmd(twin_id, *args), "--summary-json", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "alive/uav" in proc.stdout and "uav/state" in proc.stdout
    summary = json.loads(out.read_text())
    assert_outcome(proc.returncode, proc.stdout, summary, "failed")
    assert summary["outcome"]["reasons"][0].startswith("failed to start: not up after 30")
    assert not summary["clock_completed"] and summary["ticks"] == 0
    assert summary["exit_codes"] == {"disturbance": 0, "winch": 0, "planner": 0}
    assert summary["services"]["winch"]["published"] > 0  # it stepped tick 0, the stop
    assert "input-timeout" not in summary["events"], summary["events"]


def test_secure_twin_runs_normally(secure_calm: dict) -> None:
    """Mutual TLS and the ACL around a whole run: nothing is refused."""
    summary = secure_calm
    assert summary["events"] == {}
    for name in ("disturbance", "winch", "uav", "planner"):
        assert summary["services"][name]["rejected"] == 0
        assert summary["services"][name]["dropped"] == 0


def test_the_most_severe_outcome_wins() -> None:
    """1 (failed) over 3 (degraded) over 4 (recording incomplete) over 0; every reason kept."""
    from twin.coordinator.summary import Fault, outcome

    lost = Fault("winch", 10, 0.2, 1.0, "continued without it", reason="killed by SIGKILL")
    back = Fault("uav", 20, 0.4, 2.0, "restarted", reason="stopped", recovered_after_s=1.5)
    # As the audit says them: its reason names what is missing.
    short = {"complete": True, "missing": 3, "gaps": 0, "path": "r.mcap"}
    short["reason"] = "uav: published 10, recorded 7"
    whole = {"complete": True, "missing": 0, "gaps": 0, "path": "r.mcap", "reason": ""}
    assert outcome(failure=None, faults=[back], recording=whole)["exit_code"] == 0
    assert outcome(failure=None, faults=[back], recording=short)["status"] == (
        "recording-incomplete"
    )
    degraded = outcome(failure=None, faults=[lost, back], recording=short)
    assert degraded["exit_code"] == 3
    assert degraded["reasons"] == [
        "winch lost (killed by SIGKILL): continued without it",
        "recording r.mcap incomplete: uav: published 10, recorded 7",
    ]
    failed = outcome(failure="ended early: winch lost", faults=[lost], recording=None)
    assert (failed["status"], failed["exit_code"]) == ("failed", 1)
    assert failed["reasons"][0] == "ended early: winch lost"
