"""Real devices in the loop: each template in ``examples/`` against a launched twin.

Real processes on real Zenoh (loopback, a free port, a unique twin id, the endpoint file in
the test's own directory). For each template: ``twin launch --external SERVICE`` finds the
provider through the endpoint file (the disturbance starts before the launcher), the
provider is SIGKILLed mid-run and started again by hand; the run must complete (exit 0) with
the loss and the return in the summary, a complete recording (both processes' sources from
seq 0, nothing missing) and consistent figures.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.bus import connect_when_up
from tests.support.cli import twin_cmd
from tests.support.paths import ROOT
from twin.bus.endpoints import loopback_endpoint
from twin.contract import msgs
from twin.contract.validate import decode
from twin.recording import scan_recording

TEMPLATES = {s: ROOT / "examples" / f"provider_{s}.py" for s in ("disturbance", "winch", "uav")}
TEMPLATES["planner"] = ROOT / "examples" / "provider_planner.py"
KILL_AT_TICK = 150
"""The provider is killed once the clock has granted this tick (3 s of sim time)."""


def _env(runtime_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return env | {"TETHERTWIN_RUNTIME_DIR": str(runtime_dir), "PYTHONUNBUFFERED": "1"}


def _provider(service: str, twin_id: str, env: dict[str, str], log: Path) -> subprocess.Popen:
    """A template as a device project runs it: outside the repository, no --connect."""
    cmd = [sys.executable, str(TEMPLATES[service]), "--twin-id", twin_id]
    with log.open("a") as out:
        return subprocess.Popen(cmd, cwd="/", env=env, stdout=out, stderr=out)


def _wait_event(events: queue.SimpleQueue, kind: str, service: str, timeout_s: float) -> None:
    while True:
        ev = events.get(timeout=timeout_s)
        if ev.kind == kind and ev.service == service:
            return


def _run(service: str, mode: str, tmp_path: Path, provider_first: bool) -> dict:
    """One launch with the template as ``service``, killed and restarted; its summary."""
    twin_id = f"dev-{service}-{os.getpid()}-{mode}"
    endpoint = loopback_endpoint()
    env = _env(tmp_path)
    log = tmp_path / f"{service}.log"
    duration = "20" if mode == "lockstep" else "12"
    launch = twin_cmd("launch", f"--{mode}", "--twin-id", twin_id)
    launch += ["--listen", endpoint, "--external", service, "--duration", duration]
    launch += ["--no-progress", "--record", str(tmp_path / "run.mcap")]
    launch += ["--summary-json", str(tmp_path / "summary.json")]
    procs = [_provider(service, twin_id, env, log)] if provider_first else []
    with (tmp_path / "launch.log").open("w") as out:
        twin = subprocess.Popen(launch, cwd=ROOT, env=env | {"COLUMNS": "200"}, stdout=out)
    bus = None
    try:
        bus = connect_when_up(endpoint, twin_id, timeout_s=60.0)
        if not provider_first:
            procs.append(_provider(service, twin_id, env, log))
        ticks: queue.SimpleQueue[int] = queue.SimpleQueue()
        events: queue.SimpleQueue[msgs.Event] = queue.SimpleQueue()
        bus.subscribe("clock", lambda _s, p: ticks.put(decode(msgs.Clock, p).tick))
        bus.subscribe("events", lambda _s, p: events.put(decode(msgs.Event, p)))
        while ticks.get(timeout=90.0) < KILL_AT_TICK:
            pass
        procs[0].send_signal(signal.SIGKILL)
        procs[0].wait()
        _wait_event(events, "service-lost", service, timeout_s=30.0)
        procs.append(_provider(service, twin_id, env, log))  # restarted by hand
        _wait_event(events, "service-back", service, timeout_s=60.0)
        assert twin.wait(timeout=120) == 0, (tmp_path / "launch.log").read_text()
        assert procs[-1].wait(timeout=15) == 0, log.read_text()  # the clock's stop ends it
    finally:
        if bus is not None:
            bus.close()
        for p in [*procs, twin]:
            if p.poll() is None:
                p.kill()
            p.wait()
    return json.loads((tmp_path / "summary.json").read_text())


CASES = [
    ("disturbance", "lockstep", True),
    ("winch", "lockstep", False),
    ("uav", "lockstep", False),
    ("planner", "lockstep", False),
    ("uav", "realtime", False),
]


@pytest.mark.parametrize(("service", "mode", "provider_first"), CASES)
def test_template_killed_and_restarted_by_hand_rejoins(
    service: str, mode: str, provider_first: bool, tmp_path: Path
) -> None:
    s = _run(service, mode, tmp_path, provider_first)
    assert s["outcome"]["status"] == "complete", s["outcome"]
    (fault,) = s["faults"]
    assert fault["service"] == service and fault["action"] == "came back"
    assert fault["recovered_after_s"] > 0 and fault["resumed_tick"] >= KILL_AT_TICK
    assert s["events"]["service-back"] >= 1 and s["events"]["service-lost"] == 1
    # The recording: every key of the service from two processes (two sources), each from
    # seq 0 without a gap; the counters over both processes are all there.
    rec = s["recording"]
    assert rec["missing"] == 0 and rec["gaps"] == 0 and rec["complete"]
    published = s["services"][service]["published"]
    assert rec["services"][service]["recorded"] >= published > 0
    scan = scan_recording(rec["path"])
    for key in {"disturbance": ["usv/state"], "winch": ["tether/state"]}.get(service, []):
        sources = sorted(src for topic, src in scan.seqs if topic == key)
        assert len(sources) == 2 and all("#" in src for src in sources), sources
    if service == "disturbance":  # the summary's max heave is the provider's own
        heave = _recorded_max(rec["path"], "usv/state", lambda m: abs(m.heave_m))
        assert s["heave_max_m"] == pytest.approx(heave, abs=1e-9)
    if service == "winch":
        assert s["tension_b_max_n"] > 0 and s["time_fouled_s"] == 0


def _recorded_max(path: str, topic: str, value) -> float:
    from mcap.reader import make_reader

    best = 0.0
    with open(path, "rb") as f:
        for _schema, _channel, message in make_reader(f).iter_messages(topics=[topic]):
            best = max(best, value(decode(msgs.UsvState, message.data)))
    return best
