"""Soak: 40 simulated seconds in lockstep with a fault every 4 s, recorded.

Every 4 s one service is SIGKILLed or SIGSTOPped for 3 s (every service both ways, in
turn), or a rogue client floods a key with garbage. The run must finish, restart every lost
service, reject and count every bad message, record everything with no sequence gap and no
message short of what the services say they published, and keep the long-lived processes'
memory flat.
"""

from __future__ import annotations

import signal
import time

import pytest
from mcap.reader import make_reader

from tests.support.faults import TwinUnderTest, assert_faults, assert_outcome
from twin.recording import parse_header

pytestmark = pytest.mark.timeout(600)

PERIOD_S = 4.0
"""Sim time between faults (200 ticks, 8 checkpoints); the run lasts ten periods. The wall
time goes to the nine restarts, not to the sim time between them."""
DURATION_S = 10 * PERIOD_S
FLOOD = 2000
# (period, fault, service): kills and stops of every service, and one flood.
SCHEDULE = [
    (1, "kill", "winch"),
    (2, "stop", "uav"),
    (3, "kill", "planner"),
    (4, "flood", "winch/command"),
    (5, "kill", "disturbance"),
    (6, "stop", "winch"),
    (7, "kill", "uav"),
    (8, "stop", "planner"),
    (9, "stop", "disturbance"),
]


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        line = next(line for line in f if line.startswith("VmRSS:"))
    return int(line.split()[1]) / 1024


def test_40_s_with_a_fault_every_4_s(router, twin_id, tmp_path) -> None:
    _, endpoint = router
    rec = tmp_path / "soak.mcap"
    twin = TwinUnderTest(
        endpoint, twin_id, tmp_path, "--duration", repr(DURATION_S), "--record", str(rec)
    )
    memory: list[tuple[float, float]] = []  # (launcher, recorder) RSS in MB, once a period
    recovery_s = []
    for period, fault, target in SCHEDULE:
        twin.wait_sim(PERIOD_S * period, timeout_s=240)
        memory.append((_rss_mb(twin.proc.pid), _rss_mb(twin.pid("recorder"))))
        if fault == "flood":
            pub = twin.bus.publisher(target)
            for i in range(FLOOD):
                pub.put(b"\x08" + bytes([i % 256]) * 5)  # a header-less, truncated message
            continue
        if fault == "kill":
            _, at = twin.signal(target, signal.SIGKILL)
        else:
            _, at = twin.stop_for(target, 3.0)
        started = time.monotonic()
        twin.wait_lost_and_back(target, at)
        recovery_s.append(time.monotonic() - started)
    code, out, summary = twin.finish(timeout_s=300)
    assert_outcome(code, out, summary, "complete")
    assert summary["ticks"] == round(DURATION_S * 50)

    losses = [(s, f) for _, f, s in SCHEDULE if f != "flood"]
    assert_faults(summary, [s for s, _ in losses])
    faults = summary["faults"]
    assert all(f["action"] == "restarted" for f in faults)
    for (_, how), f in zip(losses, faults, strict=True):
        assert f["reason"].startswith("killed by" if how == "kill" else "stopped (state T)")
    assert summary["events"]["service-restarted"] == len(losses)
    assert summary["services"]["winch"]["rejected"] == FLOOD

    # Nothing lost: every key and publisher gap-free end to end, nobody short in the file.
    check = summary["recording"]
    assert check["complete"] and check["gaps"] == 0 and check["missing"] == 0
    # Every process of each service is in it, the restarted ones under their new names.
    outputs = {"tether/state": "winch", "uav/state": "uav", "uav/setpoint": "planner"}
    outputs["usv/state"] = "disturbance"
    sources: dict[str, set[str]] = {topic: set() for topic in outputs}
    with open(rec, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(topics=list(outputs)):
            sources[channel.topic].add(parse_header(m.data).source)
    for topic, name in outputs.items():
        assert sources[topic] == {name, f"{name}#1", f"{name}#2"}, (topic, sources[topic])

    # Memory flat: the launcher and the recorder live through it all.
    launcher = [m[0] for m in memory]
    recorder = [m[1] for m in memory]
    assert max(launcher[1:]) - launcher[1] < 30, launcher
    assert max(recorder[1:]) - recorder[1] < 30, recorder
    # The physics rode it out: the tether never went taut or into the sea.
    assert summary["time_fouled_s"] == 0.0 and summary["time_taut_s"] == 0.0
    print(f"soak: recovery {recovery_s}, memory launcher {launcher} recorder {recorder}")
