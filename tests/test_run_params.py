"""Run parameters travel one way: the launcher resolves the scenario once, every child loads
that file, the recording stores it, and a service refuses a clock of another rate."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from tests.support.recorder import start_recorder, stop_recorder
from twin import recording
from twin.commands import play
from twin.contract import msgs, scenario, topology
from twin.contract.topology import SUPERVISOR
from twin.coordinator.children import Children
from twin.coordinator.options import LaunchOptions
from twin.service.command import service_command
from twin.service.options import parser

pytestmark = pytest.mark.timeout(300)


@pytest.mark.parametrize("name", scenario.packaged())
def test_the_resolved_scenario_is_the_same_mission(name: str) -> None:
    sc = (
        scenario.load(name)
        .with_overrides(["sea.hs_m=1.5"])
        .with_external(["uav"])
        .with_run(rate_hz=25.0, seed=7, clock="realtime", duration_s=3.0)
    )
    again = scenario.loads(sc.resolved_text(), "resolved.toml")
    assert again.resolved_digest == sc.resolved_digest and again.name == sc.name


def test_children_load_the_resolved_file_and_take_no_run_flags(tmp_path: Path) -> None:
    sc = scenario.load("calm").with_run(rate_hz=25.0, seed=7, duration_s=3.0)
    kids = Children(sc, LaunchOptions(record=None), console=None)
    kids.write_scenario_files(str(tmp_path))
    for name in (*topology.SERVICES, "recorder"):
        cmd = kids.command(name)
        assert not {"--rate", "--rate-hz", "--seed", "--clock"} & set(cmd), cmd
        args = parser(name).parse_args(cmd[3:])
        assert scenario.load(args.scenario).resolved_digest == sc.resolved_digest
    assert kids.recorder_args(continued=False)[2:4] == ["--attach", sc.path]  # as written


def test_play_resolves_an_older_recording_from_its_metadata() -> None:
    """Recordings made before the recorder stored the resolved scenario: the attached file
    with the metadata's seed, mode and rate (what twin play passed as flags before)."""
    calm = scenario.load("calm")
    run = {"scenario": "calm", "seed": "3", "mode": "realtime", "rate_hz": "25.0"}
    played = scenario.loads(play.played_scenario(run, calm.text))
    assert (played.run.seed, played.run.clock, played.run.rate_hz) == (3, "realtime", 25.0)
    assert played.sea == calm.sea and played.name == "calm"
    stored = calm.with_run(seed=9).resolved_text()
    assert play.played_scenario({**run, "scenario_resolved": stored}, calm.text) == stored


def test_the_recording_stores_the_resolved_scenario(router, twin_id: str, tmp_path: Path) -> None:
    """The recorder as the launcher starts it: the file as written stays attached, the
    metadata holds every key as run."""
    bus, endpoint = router
    sc = scenario.load("calm").with_run(rate_hz=25.0, duration_s=1.0)
    kids = Children(sc, LaunchOptions(record=None), console=None)
    kids.write_scenario_files(str(tmp_path))
    out = tmp_path / "run.mcap"
    extra = ("--scenario", kids.scenario_file, "--attach", kids.as_written_file)
    assert stop_recorder(start_recorder(bus, endpoint, twin_id, out, *extra))[0] == 0
    run, attached = recording.run_info(out)
    assert attached == scenario.load("calm").text
    resolved = scenario.loads(run["scenario_resolved"])
    assert (resolved.run.rate_hz, resolved.run.duration_s, resolved.name) == (25.0, 1.0, "calm")
    assert (run["rate_hz"], run["scenario"]) == ("25.0", "calm")


def test_a_service_at_another_rate_refuses_the_clock_and_says_why(
    router, twin_id: str, tmp_path: Path
) -> None:
    """`twin service winch` on a 25-Hz scenario, clocked at 50 Hz: the clock is refused,
    counted in its health and said on its console; it keeps running."""
    bus, endpoint = router
    bus.declare_token(f"alive/{SUPERVISOR}")
    health: list[msgs.Health] = []
    bus.subscribe("health/winch", lambda _s, p: health.append(msgs.Health.FromString(p)))
    slow = scenario.write_resolved(
        scenario.load("calm").with_run(rate_hz=25.0), tmp_path / "s.toml"
    )
    cmd = service_command("winch", slow, connect=endpoint, twin_id=twin_id)
    log = tmp_path / "winch.log"
    with log.open("w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))
    try:
        assert bus.wait_alive(["alive/winch"], timeout_s=240)
        clock = msgs.Clock(tick=1, sim_time_s=0.02, dt_s=0.02, mode=msgs.CLOCK_MODE_LOCKSTEP)
        clock.header.source = SUPERVISOR
        bus.put("clock", clock)
        deadline = time.monotonic() + 60
        while not any(h.rejected for h in health):
            assert time.monotonic() < deadline, health[-1:]
            time.sleep(0.05)
        assert proc.poll() is None  # refused, not ended
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    said = "clock dt_s 0.02 is not this scenario's 0.04 (25.0 Hz): refused"
    assert said in health[-1].last_error and "wrong-dt" in health[-1].last_error
    assert said in log.read_text()
    assert health[-1].published == 0  # it stepped nothing
