"""The example UAV provider passes ``twin check``; broken providers fail it, named.

Real processes on a real Zenoh router on loopback: the example (``examples/provider_uav.py``,
zenoh and the generated protobuf module only) and ``python -m twin.commands.check``.
"""

from __future__ import annotations

import json
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from tests.support.paths import ROOT
from twin.contract import msgs
from twin.contract.validate import decode

EXAMPLE = ROOT / "examples" / "provider_uav.py"


def run_check(endpoint: str, twin_id: str, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "twin.commands.check",
            "uav",
            "--connect",
            endpoint,
            "--twin-id",
            twin_id,
            *extra,
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
        env=dict(os.environ, COLUMNS="200"),
    )


@pytest.fixture
def provider(router, twin_id) -> Iterator[subprocess.Popen]:
    _, endpoint = router
    proc = subprocess.Popen(
        [sys.executable, str(EXAMPLE), "--connect", endpoint, "--twin-id", twin_id, "--free-run"],
        cwd="/",  # it must not need the repository on sys.path
        env={k: v for k, v in os.environ.items() if k != "PYTHONPATH"},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_example_imports_only_zenoh_and_the_generated_module() -> None:
    source = EXAMPLE.read_text()
    imports = {
        line.split()[1].split(".")[0]
        for line in source.splitlines()
        if line.startswith(("import ", "from "))
    }
    assert "twin" not in imports and "services" not in imports
    assert "tethertwin_msgs" in imports  # the kit: zenoh and protobuf only
    kit = (ROOT / "kit" / "src" / "tethertwin_msgs" / "provider.py").read_text()
    assert "import zenoh" in kit and "from twin" not in kit and "import twin" not in kit


def test_example_provider_is_conformant_and_holds_the_setpoint(
    provider, router, client, twin_id, wait_until
) -> None:
    _, endpoint = router
    bus = client()
    assert bus.wait_alive(["alive/uav"], timeout_s=10.0), provider.stderr
    out = run_check(endpoint, twin_id, "--duration", "3", "--json")
    assert out.returncode == 0, out.stdout + out.stderr
    report = json.loads(out.stdout)
    assert report["conformant"] and not report["problems"]
    fig = report["keys"]["uav/state"]
    assert 45.0 <= fig["wall_rate_hz"] <= 55.0
    assert fig["invalid"] == {} and fig["dropped"] == 0
    assert [src.split("#")[0] for src in fig["sources"]] == ["uav-device"]  # NAME#<session>

    # It reads uav/setpoint: a station 10 m further out is approached.
    states: queue.SimpleQueue[msgs.UavState] = queue.SimpleQueue()
    bus.subscribe("uav/state", lambda _s, p: states.put(decode(msgs.UavState, p)))
    pub = bus.publisher("uav/setpoint")
    sp = msgs.UavSetpoint(position=msgs.Vector3(x=33.0, y=0.0, z=50.8))
    latest: list[msgs.UavState] = []

    def approached() -> bool:
        sp.header.seq += 1
        sp.header.source = "planner"
        pub.put(sp)
        while not states.empty():
            latest.append(states.get_nowait())
        return bool(latest) and latest[-1].position.x > 26.0

    assert wait_until(approached, timeout_s=5.0, poll_s=0.02)
    s = latest[-1]
    assert s.velocity.x > 0.0 and s.thrust_n > 0.0 and s.electrical_power_w > 0.0
    assert math.isfinite(s.attitude_rpy.y) and s.attitude_rpy.y > 0.0  # tilted toward +x

    # SIGTERM: it stops, closes its session (the token goes) and exits 0.
    provider.send_signal(signal.SIGTERM)
    assert provider.wait(timeout=5.0) == 0
    assert "stopped after" in provider.stderr.read()
    assert wait_until(lambda: not bus.alive("alive/uav", timeout_s=0.2), timeout_s=3.0)


class BrokenProvider(threading.Thread):
    """A test peer on the bus: declares alive/uav and publishes uav/state badly."""

    def __init__(self, bus, rate_hz: float, nan: bool = False) -> None:
        super().__init__(daemon=True)
        self.pub = bus.publisher("uav/state")
        bus.declare_token("alive/uav")
        self.rate_hz, self.nan, self.running = rate_hz, nan, True

    def run(self) -> None:
        seq = 0
        while self.running:
            x = float("nan") if self.nan else 23.0
            msg = msgs.UavState(position=msgs.Vector3(x=x, y=0.0, z=50.8), thrust_n=60.0)
            msg.header.seq, msg.header.source = seq, "broken"
            self.pub.put(msg)
            seq += 1
            time.sleep(1.0 / self.rate_hz)


@pytest.mark.parametrize(
    ("rate_hz", "nan", "named"),
    [(10.0, False, "rate"), (50.0, True, "non-finite")],
    ids=["10Hz", "NaN"],
)
def test_broken_provider_fails_the_check_naming_the_problem(
    router, client, twin_id, rate_hz, nan, named
) -> None:
    _, endpoint = router
    peer = BrokenProvider(client(), rate_hz, nan)
    peer.start()
    try:
        out = run_check(endpoint, twin_id, "--duration", "1.5")
    finally:
        peer.running = False
        peer.join(timeout=2.0)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "NOT conformant" in out.stdout
    problems = out.stdout.split("NOT conformant", 1)[1]
    assert named in problems, out.stdout
    assert "Traceback" not in out.stderr
