"""Across machines: the launcher on one host, the winch and the UAV on another, over TCP.

Two hosts are made on this machine with network namespaces (``tt-a-<id>``, ``tt-b-<id>``) and a
veth pair between them, on 10.x addresses picked here and used only inside those namespaces.
Host A runs ``twin launch`` with its embedded router listening on A's address, the disturbance,
the planner and the recorder; host B runs ``twin.services.winch`` and ``twin.services.uav``
as external services that ``--connect`` to A. No multicast, no other router: one TCP link
per session.

- A clean run gives exactly the figures of the same seed on one host, and a complete recording.
- The link is cut (``ip link set DEV down`` in B) for 3 s mid-run and restored. With a lease
  longer than the outage (``--lease-ms 10000`` on both sides) no session closes: TCP holds what
  is in flight, the lockstep run stalls, the services report the stall as ``input-slow``
  (using their older inputs for the tick that timed out) and the run resumes and completes
  with every message delivered and recorded.
- With the default 0.8 s lease the same cut closes the remote sessions: the supervisor reports
  ``service-lost`` for both and finishes the run without them (their figures stop at the cut).

The test skips only when the kernel refuses network namespaces (``ip netns add`` fails). Every
namespace and process it makes is removed in ``finally``. Figures measured: docs/deployment.md.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.support.bus import new_twin_id
from tests.support.cli import run_twin, twin_cmd
from twin.contract import msgs

pytestmark = pytest.mark.timeout(150)

PORT = 7447  # inside namespace A: nothing else listens there
SEED = "7"
DURATION_S = "20"
TICKS = 1000  # DURATION_S at 50 Hz
CUT_AT_TICK = 250  # 5 s of sim time into the run
CUT_S = 3.0
LONG_LEASE_MS = 10_000
SHORT_LEASE_MS = 1_000  # shorter than the cut (the default, 5 s, is longer)
REMOTE = ("winch", "uav")
#: Summary figures that depend on the physics (the rest are timings and counts).
FIGURES = (
    "ticks",
    "sim_time_s",
    "time_fouled_s",
    "time_taut_s",
    "time_slack_s",
    "tension_b_max_n",
    "tension_b_mean_n",
    "length_error_max_m",
    "length_error_rms_m",
    "heave_max_m",
    "heave_tolerance_mean_m",
    "heave_tolerance_used",
    "uav_energy_wh",
    "uav_power_max_w",
    "winch_energy_wh",
)
#: Keys every tick of a lockstep run publishes once (tick 0 included).
DATA_KEYS = (
    "usv/state",
    "env/wind",
    "winch/state",
    "tether/state",
    "uav/state",
    "uav/setpoint",
    "winch/command",
    "planner/reference",
)

# A client in host A that prints every clock grant it sees ("tick stop"): the test cuts the
# link at a known point of the run and measures the stall. It ends after the stop.
_OBSERVER = """
import sys, time
from twin.contract import msgs
from twin.bus.session import Bus, BusConfig
done = []
def on_clock(_suffix, payload):
    clock = msgs.Clock.FromString(payload)
    print(clock.tick, int(clock.stop), flush=True)
    if clock.stop:
        done.append(1)
with Bus(BusConfig(twin_id=sys.argv[1], connect=[sys.argv[2]])) as bus:
    bus.subscribe("clock", on_clock)
    print("ready", flush=True)
    while not done:
        time.sleep(0.05)
"""

# Run in host B before its services start: a client started before its router fails at once.
_PROBE = """
import socket, sys, time
deadline = time.monotonic() + 30
while True:
    try:
        socket.create_connection((sys.argv[1], int(sys.argv[2])), timeout=0.5).close()
        break
    except OSError:
        if time.monotonic() > deadline:
            sys.exit("router not reachable")
        time.sleep(0.05)
"""


def _ip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["ip", *args], capture_output=True, text=True, timeout=10, check=True)


@dataclass
class Host:
    """One network namespace with one end of the veth pair."""

    ns: str
    dev: str
    ip: str

    def cmd(self, *argv: str) -> list[str]:
        """``argv`` run inside this host (``ip netns exec``; the process keeps its pid)."""
        return ["ip", "netns", "exec", self.ns, *argv]

    def link(self, state: str) -> None:
        """``ip link set DEV up|down`` inside this host."""
        _ip("-n", self.ns, "link", "set", self.dev, state)


def _kill_namespace_processes(ns: str) -> None:
    """SIGKILL whatever still runs in a namespace this test made (only its own processes)."""
    for _ in range(50):
        out = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True)
        pids = [int(p) for p in out.stdout.split()]
        if not pids:
            return
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)


def _netns_add(ns: str) -> None:
    """``ip netns add``; skips the test when the kernel (or the lack of ``ip``) refuses it."""
    try:
        _ip("netns", "add", ns)
    except (OSError, subprocess.SubprocessError) as exc:
        detail = (getattr(exc, "stderr", "") or str(exc)).strip()
        pytest.skip(f"network namespaces unavailable (ip netns add failed: {detail})")


@pytest.fixture(scope="module")
def netns_available() -> None:
    """Skip the module at once (before the reference run) when namespaces cannot be made."""
    probe = f"tt-probe-{uuid.uuid4().hex[:6]}"
    _netns_add(probe)
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)


@pytest.fixture
def hosts(netns_available: None) -> Iterator[tuple[Host, Host]]:
    """Hosts A and B: two fresh namespaces joined by a veth pair on a random 10.x/24."""
    tag = uuid.uuid4().hex[:6]
    net = f"10.{random.randint(200, 254)}.{random.randint(0, 255)}"
    a = Host(f"tt-a-{tag}", f"tta{tag}", f"{net}.1")
    b = Host(f"tt-b-{tag}", f"ttb{tag}", f"{net}.2")
    made: list[str] = []
    try:
        _netns_add(a.ns)
        made.append(a.ns)
        _ip("netns", "add", b.ns)
        made.append(b.ns)
        # Created straight inside the namespaces: the pair never appears on this host.
        peer = ("peer", "name", b.dev, "netns", b.ns)
        _ip("link", "add", a.dev, "netns", a.ns, "type", "veth", *peer)
        for h in (a, b):
            _ip("-n", h.ns, "link", "set", "lo", "up")
            _ip("-n", h.ns, "addr", "add", f"{h.ip}/24", "dev", h.dev)
            _ip("-n", h.ns, "link", "set", h.dev, "up")
        yield a, b
    finally:
        for ns in made:
            _kill_namespace_processes(ns)
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert not any(ns in left for ns in made), f"namespaces left behind: {left}"


@dataclass
class Run:
    """One two-host launch: its processes, logs, clock timeline and summary."""

    tmp: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    #: (wall time, tick) of each clock grant the observer saw.
    ticks: list[tuple[float, int]] = field(default_factory=list)

    def log(self, name: str) -> str:
        path = self.tmp / f"{name}.log"
        return path.read_text() if path.exists() else ""

    def logs(self) -> str:
        return "\n".join(f"--- {n}\n{self.log(n)[-3000:]}" for n in self.procs)

    def start(self, name: str, cmd: list[str]) -> subprocess.Popen:
        out = (self.tmp / f"{name}.log").open("w")
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        out.close()
        self.procs[name] = proc
        return proc

    def observe(self, cmd: list[str]) -> None:
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        self.procs["observer"] = proc

        def read() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                tick = line.split()[0] if line.strip() else ""
                if tick.isdigit():
                    self.ticks.append((time.monotonic(), int(tick)))

        threading.Thread(target=read, daemon=True).start()

    def wait_tick(self, tick: int, timeout_s: float = 90.0) -> None:
        deadline = time.monotonic() + timeout_s
        while not (self.ticks and self.ticks[-1][1] >= tick):
            launcher = self.procs["launch"]
            assert launcher.poll() is None, f"launcher ended before tick {tick}\n{self.logs()}"
            assert time.monotonic() < deadline, f"no tick {tick} after {timeout_s} s\n{self.logs()}"
            time.sleep(0.01)

    def stop_all(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
        for proc in self.procs.values():
            proc.wait(timeout=10)


def _launch_single_host(tmp: Path, twin_id: str) -> dict:
    out = tmp / "single.json"
    args = ["launch", "--twin-id", twin_id, "--no-progress", "--duration", DURATION_S]
    run_twin(*args, "--seed", SEED, "--no-record", "--summary-json", str(out), timeout=120)
    return json.loads(out.read_text())


@pytest.fixture(scope="module")
def single_host(netns_available: None, tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The reference: the same scenario and seed, every service on one host (loopback)."""
    return _launch_single_host(tmp_path_factory.mktemp("single"), new_twin_id("ref"))


def _two_hosts(
    a: Host,
    b: Host,
    tmp: Path,
    lease_ms: int | None,
    cut_s: float = 0.0,
    remote_exit_s: float = 10.0,
    expect_codes: tuple[int, ...] = (0,),
) -> tuple[dict, Run, dict[str, float]]:
    """Launcher, recorder, disturbance, planner in A; winch and uav in B; optionally a cut.

    Returns the summary, the run, and the timings (s): ``stall`` (the longest pause between
    clock grants) and ``resumed_after_up`` (link back up to the next grant).
    """
    twin_id = new_twin_id("nets")
    endpoint = f"tcp/{a.ip}:{PORT}"
    lease = ["--lease-ms", str(lease_ms)] if lease_ms else []
    summary_path = tmp / "summary.json"
    run = Run(tmp)
    timings: dict[str, float] = {}
    try:
        launch = twin_cmd("launch", "--twin-id", twin_id)
        launch += ["--listen", endpoint, "--external", "winch", "--external", "uav"]
        launch += ["--duration", DURATION_S, "--seed", SEED, "--no-progress", *lease]
        launch += ["--record", str(tmp / "run.mcap"), "--summary-json", str(summary_path)]
        run.start("launch", a.cmd(*launch))
        probe = subprocess.run(
            b.cmd(sys.executable, "-c", _PROBE, a.ip, str(PORT)),
            capture_output=True,
            text=True,
            timeout=40,
        )
        assert probe.returncode == 0, probe.stderr + run.logs()
        run.observe(a.cmd(sys.executable, "-c", _OBSERVER, twin_id, endpoint))
        for name in REMOTE:
            service = [sys.executable, "-m", f"twin.services.{name}", "--connect", endpoint]
            run.start(name, b.cmd(*service, "--twin-id", twin_id, "--seed", SEED, *lease))
        if cut_s:
            run.wait_tick(CUT_AT_TICK)
            b.link("down")
            time.sleep(cut_s)
            b.link("up")
            up = time.monotonic()
        code = run.procs["launch"].wait(timeout=90)
        assert code in expect_codes, run.logs()
        if cut_s:
            later = [t for t, _ in run.ticks if t > up]
            timings["resumed_after_up"] = later[0] - up if later else math.inf
        times = [t for t, _ in run.ticks]
        timings["stall"] = max((t1 - t0 for t0, t1 in itertools.pairwise(times)), default=0.0)
        deadline = time.monotonic() + remote_exit_s
        for name in REMOTE:  # external: the clock's stop ends them, if they are still joined
            try:
                run.procs[name].wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                timings[f"{name}_still_running"] = 1.0
        summary = json.loads(summary_path.read_text())
    finally:
        try:
            b.link("up")
        finally:
            run.stop_all()
    print(f"\ntwo hosts, lease {lease_ms or 'default'} ms, cut {cut_s} s: {timings}")
    print({k: summary[k] for k in ("events", "completed", "wall_time_s", "clock_wall_s")})
    return summary, run, timings


def _assert_recording_complete(summary: dict, ticks: int = TICKS) -> None:
    rec = summary["recording"]
    assert rec["complete"] and rec["gaps"] == 0 and rec["missing"] == 0, rec
    keys = {k: v["messages"] for k, v in rec["keys"].items()}
    for key in DATA_KEYS:
        assert keys[key] == ticks + 1, (key, keys)
    grants = keys["clock"]
    assert grants == math.ceil(ticks / 8) + 1  # tick 0, then 8 ticks per grant
    for name in ("disturbance", "winch", "uav", "planner"):
        assert keys[f"ack/{name}"] == grants, (name, keys)
        assert keys[f"health/{name}"] >= 1
    for name, counts in rec["services"].items():
        assert counts["recorded"] == counts["published"], (name, counts)


def _recorded_events(path: Path) -> list[msgs.Event]:
    """The ``events`` messages of a recording."""
    with path.open("rb") as f:
        return [
            msgs.Event.FromString(m.data)
            for _, _, m in make_reader(f).iter_messages(topics=["events"])
        ]


def _provider_lost(events: list[msgs.Event]) -> list[str]:
    """``provider-lost`` events, as text (a provider leaving at the end is not one)."""
    return [
        f"tick {e.header.tick}: {e.service}: {e.text}" for e in events if e.kind == "provider-lost"
    ]


def test_services_on_another_host_give_the_single_host_figures(
    hosts: tuple[Host, Host], single_host: dict, tmp_path: Path
) -> None:
    a, b = hosts
    summary, run, _ = _two_hosts(a, b, tmp_path, lease_ms=None)
    for name in REMOTE:
        assert run.procs[name].returncode == 0, run.logs()
    assert summary["completed"]
    _assert_recording_complete(summary)
    for name in ("disturbance", "winch", "uav", "planner"):
        health = summary["services"][name]
        assert health["dropped"] == 0 and health["rejected"] == 0, (name, health)
    assert _recorded_events(tmp_path / "run.mcap") == []
    assert summary["events"] == {}
    for key in FIGURES:
        assert summary[key] == single_host[key], key
    # The winch and the UAV published from B exactly what they publish on one host.
    for name in ("disturbance", "winch", "uav", "planner"):
        there, here = summary["services"][name], single_host["services"][name]
        assert there["published"] == here["published"], name
        assert there["stale"] == 0, name


def test_link_outage_shorter_than_the_lease_stalls_reports_and_resumes(
    hosts: tuple[Host, Host], single_host: dict, tmp_path: Path
) -> None:
    a, b = hosts
    summary, run, timings = _two_hosts(a, b, tmp_path, LONG_LEASE_MS, cut_s=CUT_S)
    # Nobody was lost: the same sessions carried on, and the remote services saw the stop.
    for name in REMOTE:
        assert run.procs[name].returncode == 0, run.logs()
    events = summary["events"]
    assert summary["completed"] and summary["ticks"] == TICKS
    assert events.get("input-slow", 0) >= 1, events  # the stall is noticed and reported
    assert "service-lost" not in events, events
    assert not _provider_lost(_recorded_events(tmp_path / "run.mcap")), events
    assert "input-slow" in run.log("launch")
    # The providers stayed alive, so lockstep waited for them: no stale input was used.
    stale = sum(summary["services"][n]["stale"] for n in ("winch", "uav", "planner"))
    assert stale == 0
    assert timings["stall"] >= CUT_S - 0.5, timings
    assert timings["resumed_after_up"] < 5.0, timings
    # TCP retransmitted what was in flight: every message of every tick is there.
    _assert_recording_complete(summary)
    for name in ("disturbance", "winch", "uav", "planner"):
        assert summary["services"][name]["dropped"] == 0
    # The physics: the sea (no inputs) is the same; the rest differs only by the older inputs
    # used for the ticks that timed out.
    assert summary["heave_max_m"] == single_host["heave_max_m"]
    assert summary["time_fouled_s"] == 0.0 and summary["time_taut_s"] == 0.0
    for key in ("tension_b_mean_n", "uav_energy_wh"):
        assert summary[key] == pytest.approx(single_host[key], rel=1e-3), key
    assert summary["tension_b_max_n"] == pytest.approx(single_host["tension_b_max_n"], rel=1e-2)
    assert summary["length_error_max_m"] < 0.2


def test_link_outage_longer_than_the_lease_drops_the_remote_services(
    hosts: tuple[Host, Host], tmp_path: Path
) -> None:
    a, b = hosts
    # Degraded (3) if the remote services are not back by the end; if their sessions
    # reconnect in time they rejoin, and what they sent into the cut link is missing from
    # the recording (4). Which one depends on Zenoh's reconnect back-off against the run's
    # wall time, so a busy machine sees the second.
    summary, run, _ = _two_hosts(
        a,
        b,
        tmp_path,
        lease_ms=SHORT_LEASE_MS,
        cut_s=CUT_S,
        remote_exit_s=2.0,
        expect_codes=(3, 4),
    )
    events = summary["events"]
    # The router closed both remote sessions after one lease: reported, and the run went on.
    assert events.get("service-lost", 0) >= 2, events
    assert all(f"{name} lost" in run.log("launch") for name in REMOTE), run.log("launch")
    assert summary["clock_completed"] and summary["ticks"] == TICKS
    keys = {k: v["messages"] for k, v in summary["recording"]["keys"].items()}
    assert keys["usv/state"] == TICKS + 1
    faults = [f for f in summary["faults"] if f["service"] in REMOTE]
    back = {f["service"] for f in faults if f["action"] == "came back"}
    if not back:
        assert summary["outcome"]["status"] == "degraded"
        # What the remote services published stopped at the cut.
        assert keys["tether/state"] < TICKS / 2 and keys["uav/state"] < TICKS / 2, keys
    else:
        assert summary["outcome"]["status"] == "recording-incomplete", summary["outcome"]
        assert all(f["recovered_after_s"] > 0 for f in faults if f["service"] in back), faults
        losses = summary["recording"]["losses"]
        assert all(any(name in loss for loss in losses) for name in back), losses
