"""Issue 10, defect 4: an unsecured twin under attack by a stranger on its network.

Each test runs a real ``twin launch`` (whose launcher holds ``alive/supervisor``, the token
the services take clocks from) listening on a free loopback port, and attacks it from its own
session: a Bus (which stamps its own zid as source) or a raw zenoh session (no source info).
The physics figures of the run summary must equal a clean run with the same seed.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import pytest
import zenoh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.support.bus import free_router, new_twin_id
from tests.support.cli import twin_cmd
from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import Bus
from twin.contract import msgs
from twin.contract.topology import SUPERVISOR

DURATION_S = "6"
SEED = "7"
#: Figures of the summary that only the physics decides.
PHYSICS = (
    "tension_b_max_n",
    "tension_b_mean_n",
    "length_error_max_m",
    "length_error_rms_m",
    "uav_energy_wh",
    "time_taut_s",
)


@dataclass
class Run:
    """A launched twin: its endpoint, twin id, process and where its summary goes."""

    endpoint: str
    twin_id: str
    proc: subprocess.Popen
    summary_path: Path
    log_path: Path

    def finish(self, timeout_s: float = 400.0) -> dict:
        """Wait for the end; the summary (the log is in the assertion message)."""
        self.proc.wait(timeout=timeout_s)
        log = self.log_path.read_text()
        assert self.summary_path.exists(), log[-4000:]
        summary = json.loads(self.summary_path.read_text())
        assert summary["completed"], log[-4000:]
        assert "Traceback" not in log, log[-4000:]
        return summary


def patient_scenario(tmp_path: Path) -> Path:
    """sea-state-4 whose lockstep waits up to 120 s for an input: on a busy machine an input
    timeout would change the physics, and the comparison is about the attack."""
    path = tmp_path / "patient.toml"
    text = resources.files("twin.scenarios").joinpath("sea-state-4.toml").read_text()
    path.write_text(text.replace("[run]\n", "[run]\ninput_timeout_s = 120.0\n", 1))
    return path


def launch(tmp_path: Path, *args: str) -> Run:
    """``twin launch`` (lockstep, seed 7, 6 s, no recording) on a free port."""
    endpoint, twin_id = loopback_endpoint(), new_twin_id("hostile")
    out = tmp_path / f"summary-{twin_id}.json"
    log = tmp_path / f"launch-{twin_id}.log"
    cmd = twin_cmd("launch", "--twin-id", twin_id)
    cmd += ["--scenario", str(patient_scenario(tmp_path))]
    cmd += ["--listen", endpoint, "--duration", DURATION_S, "--seed", SEED, "--no-record"]
    cmd += ["--no-progress", "--start-timeout", "240", "--summary-json", str(out), *args]
    with log.open("w") as f:
        proc = subprocess.Popen(cmd, stdout=f, stderr=subprocess.STDOUT)
    return Run(endpoint, twin_id, proc, out, log)


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The clean run's summary: what every attacked run must reproduce."""
    return launch(tmp_path_factory.mktemp("clean")).finish()


def physics(summary: dict) -> dict[str, float]:
    return {k: summary[k] for k in PHYSICS}


def attacker(run: Run) -> Bus:
    """A Bus of its own (its own zid) on the twin's router, once the twin's clock runs."""
    deadline = time.monotonic() + 300
    while True:
        try:
            bus = Bus(BusConfig(twin_id=run.twin_id, connect=[run.endpoint]))
            break
        except zenoh.ZError:
            assert time.monotonic() < deadline and run.proc.poll() is None, "no router"
            time.sleep(0.2)
    ticks: list[int] = []
    bus.subscribe("clock", lambda _s, p: ticks.append(msgs.Clock.FromString(p).tick))
    while not ticks or ticks[-1] < 25:  # half a second in: every service is up and pinned
        assert time.monotonic() < deadline and run.proc.poll() is None, "no clock"
        time.sleep(0.02)
    return bus


def raw_put(bus: Bus, suffix: str, payload: bytes) -> None:
    """A put without source info, from a plain zenoh publisher of the attacker's session."""
    bus.session.put(bus.key(suffix), payload)


def header(msg, *, seq: int, tick: int, source: str, t_s: float | None = None):
    h = msg.header
    h.seq, h.tick, h.source = seq, tick, source
    h.sim_time_s = tick * 0.02 if t_s is None else t_s
    return msg


def forged_command() -> bytes:
    cmd = msgs.WinchCommand(mode=msgs.WINCH_MODE_TRACK, length_ref_m=70.0, rate_ff_mps=0.0)
    return header(cmd, seq=2**62, tick=100, source="planner").SerializeToString()


def forged_clock(tick: int, *, stop: bool = False, dt_s: float = 0.02, seq: int = 10**6) -> bytes:
    clock = msgs.Clock(tick=tick, sim_time_s=tick * dt_s, dt_s=dt_s, stop=stop)
    return header(clock, seq=seq, tick=tick, source="supervisor").SerializeToString()


def tether_from(source: str) -> bytes:
    tether = msgs.TetherState(length_m=60.0, tension_a_n=10.0, tension_b_n=10.0)
    return header(tether, seq=10**9, tick=10**6, source=source).SerializeToString()


def forged_event(i: int) -> bytes:
    ev = msgs.Event(severity=msgs.SEVERITY_ERROR, kind="forged", service="winch", text=f"#{i}")
    return header(ev, seq=i, tick=i, source="winch").SerializeToString()


def _command(bus: Bus) -> None:
    for put in (bus.put, lambda s, p: raw_put(bus, s, p)):
        put("winch/command", forged_command())


def _clock_ahead(bus: Bus) -> None:
    bus.put("clock", forged_clock(10**6))
    raw_put(bus, "clock", forged_clock(10**6))


def _stop_clock(bus: Bus) -> None:
    bus.put("clock", forged_clock(40, stop=True))
    raw_put(bus, "clock", forged_clock(40, stop=True))


def _dt_10(bus: Bus) -> None:
    bus.put("clock", forged_clock(60, dt_s=10.0))
    raw_put(bus, "clock", forged_clock(60, dt_s=10.0))


def _fake_sources(bus: Bus) -> None:
    for i in range(300):
        bus.put("tether/state", tether_from(f"winch#{i}"))


def _events(bus: Bus) -> None:
    for i in range(3000):
        bus.put("events", forged_event(i))


#: attack, service that must count it as rejected, at least how many.
ATTACKS: dict[str, tuple[Callable[[Bus], None], str, int]] = {
    "winch-command-seq-2**62": (_command, "winch", 2),
    "clock-tick-1e6": (_clock_ahead, "winch", 2),
    "stop-clock": (_stop_clock, "uav", 2),
    "clock-dt-10": (_dt_10, "planner", 2),
    "300-fake-sources": (_fake_sources, "uav", 300),
    "3000-forged-events": (_events, "", 0),
}


#: Attacks that share one launched twin: no two of them are counted by the same service (a
#: clock is read by every service, so each clock attack has a twin of its own).
SHARED_RUNS = (("winch-command-seq-2**62", "300-fake-sources", "3000-forged-events"),)


def _run_of(name: str) -> tuple[str, ...]:
    """The attacks launched together with ``name`` (itself alone unless in SHARED_RUNS)."""
    return next((group for group in SHARED_RUNS if name in group), (name,))


@pytest.fixture(scope="module")
def attacked(tmp_path_factory: pytest.TempPathFactory) -> Callable[[str], tuple[dict, Run]]:
    """``attacked(name)``: (summary, run) of a twin under attack ``name`` and the attacks
    it shares a run with, launched on first use."""
    done: dict[tuple[str, ...], tuple[dict, Run]] = {}

    def get(name: str) -> tuple[dict, Run]:
        group = _run_of(name)
        if group not in done:
            run = launch(tmp_path_factory.mktemp("attacked"))
            with attacker(run) as bus:
                for attack in group:
                    ATTACKS[attack][0](bus)
                done[group] = (run.finish(), run)
        return done[group]

    return get


@pytest.mark.parametrize("name", list(ATTACKS))
def test_a_stranger_changes_nothing(name: str, clean: dict, attacked) -> None:
    _, victim, at_least = ATTACKS[name]
    summary, run = attacked(name)
    assert physics(summary) == physics(clean), (summary["services"], summary["events"])
    assert summary["ticks"] == clean["ticks"]
    if victim:
        assert summary["services"][victim]["rejected"] >= at_least, summary["services"]
    assert summary["events"].get("forged", 0) == 0
    # The forged events never reach the console: it stays about as long as a clean run's.
    assert len(run.log_path.read_text().splitlines()) < 200


def test_a_stranger_holding_a_token_cannot_hide_a_kill(clean: dict, tmp_path: Path) -> None:
    """alive/winch held by a stranger: an impostor for everyone; the real kill is still seen."""
    run = launch(tmp_path, "--inject", "3 kill winch")
    with attacker(run) as bus:
        bus.declare_token("alive/winch")
        bus.put("tether/state", tether_from("winch"))
        summary = run.finish()
    (fault,) = summary["faults"]
    assert fault["service"] == "winch" and fault["action"] == "restarted", fault
    assert summary["events"].get("impostor", 0) >= 1
    assert summary["services"]["uav"]["rejected"] >= 1
    assert summary["tension_b_max_n"] > 1.0


def test_a_clock_with_another_dt_is_refused(tmp_path: Path) -> None:
    """Even from the supervisor's own session, dt_s = 10 is refused, counted, said."""
    twin_id = new_twin_id("hostile")
    with free_router(twin_id) as (router, endpoint):
        router.declare_token(f"alive/{SUPERVISOR}")
        acks: list[int] = []
        health: list[msgs.Health] = []
        router.subscribe("ack/disturbance", lambda _s, p: acks.append(msgs.Ack.FromString(p).tick))
        router.subscribe(
            "health/disturbance", lambda _s, p: health.append(msgs.Health.FromString(p))
        )
        cmd = [sys.executable, "-m", "twin.services.disturbance", "--twin-id", twin_id]
        proc = subprocess.Popen([*cmd, "--connect", endpoint], stdout=subprocess.DEVNULL)
        try:
            assert router.wait_alive(["alive/disturbance"], timeout_s=240)
            router.put("clock", forged_clock(5, dt_s=10.0, seq=0))
            time.sleep(1.5)
            assert acks == []
            router.put("clock", forged_clock(5, seq=1))
            deadline = time.monotonic() + 60
            while 5 not in acks or not any(h.rejected for h in health):
                assert time.monotonic() < deadline, (acks, health[-1:])
                time.sleep(0.05)
        finally:
            proc.terminate()
            proc.wait(timeout=30)
    assert "dt_s 10.0 is not this scenario's 0.02" in health[-1].last_error


# -- a random attacker (hypothesis) ----------------------------------------------------------

_NAMES = ("winch", "uav", "planner", "disturbance", SUPERVISOR)
_SOURCES = st.sampled_from([*_NAMES, "winch#1", "x"])
_FINITE = st.floats(-1e6, 1e6, allow_nan=False)


@st.composite
def forged(draw: st.DrawFn) -> tuple[str, bytes, bool]:
    """(key, payload, stamped): a valid message of the key's type with a forged header."""
    pattern = draw(st.sampled_from(sorted(msgs.KEYS)))
    suffix = pattern.replace("*", draw(st.sampled_from(_NAMES)))  # ack/*: ack/<a service>
    msg = msgs.KEYS[pattern]()
    for field in msg.DESCRIPTOR.fields:
        if field.type == field.TYPE_DOUBLE and not field.is_repeated:
            setattr(msg, field.name, draw(_FINITE))
    if isinstance(msg, msgs.Clock):
        msg.dt_s = draw(st.sampled_from([0.02, 10.0, 1e-6]))
        msg.tick, msg.stop = draw(st.integers(0, 10**7)), draw(st.booleans())
    header(
        msg,
        seq=draw(st.integers(0, 2**63 - 1)),
        tick=draw(st.integers(0, 10**7)),
        source=draw(_SOURCES),
        t_s=draw(st.floats(0, 1e9)),
    )
    return suffix, msg.SerializeToString(), draw(st.booleans())


@settings(
    max_examples=2,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(
    attack=st.lists(forged(), min_size=20, max_size=60),
    tokens=st.lists(st.sampled_from(_NAMES), max_size=3, unique=True),
)
def test_a_random_attacker_changes_nothing(
    attack: list[tuple[str, bytes, bool]], tokens: list[str], clean: dict, tmp_path: Path
) -> None:
    run = launch(tmp_path)
    with attacker(run) as bus:
        for name in tokens:
            bus.declare_token(f"alive/{name}")
        for suffix, payload, stamped in attack:
            (bus.put if stamped else lambda s, p: raw_put(bus, s, p))(suffix, payload)
        summary = run.finish()
    assert physics(summary) == physics(clean)
    assert summary["ticks"] == clean["ticks"] and all(
        math.isfinite(v) for v in physics(summary).values()
    )
