"""The recorder is never let go: SIGKILLed mid-stream and restarted with --continue-recording,
it writes the next segment and recovers what it missed from the publishers' caches (issue 11).

The publishers here are zenoh.ext advanced publishers with a cache, as the services' are; the
recorder is a real process on a test router.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import pytest
import zenoh
import zenoh.ext

from tests.support.cli import run_twin
from tests.support.recorder import HealthWatch, start_recorder, stop_recorder, uav_state
from twin import recording
from twin.bus.session import Bus
from twin.contract import msgs

pytestmark = [pytest.mark.timeout(400), pytest.mark.usefixtures("busy_machine")]

KEYS = ("uav/state", "winch/state", "events")
PER_KEY = 600
CACHE = 10_000
"""Samples each publisher keeps: more than it publishes, so nothing can fall out."""
RATE_HZ = 150.0


def _message(key: str, seq: int) -> bytes:
    header = msgs.Header(seq=seq, tick=seq, sim_time_s=seq * 0.02, source="svc")
    if key == "uav/state":
        m = uav_state(seq, source="svc")
    elif key == "winch/state":
        m = msgs.WinchState(header=header, length_m=50.0 + seq * 0.001)
    else:
        m = msgs.Event(header=header, kind="tick", text=f"event {seq}")
    return m.SerializeToString()


def advanced_publisher(bus: Bus, suffix: str) -> zenoh.ext.AdvancedPublisher:
    """An advanced publisher with a cache and detection, as the services declare them."""
    return zenoh.ext.declare_advanced_publisher(
        bus.session,
        bus.key(suffix),
        cache=zenoh.ext.CacheConfig(CACHE),
        sample_miss_detection=zenoh.ext.MissDetectionConfig(
            heartbeat=None, sporadic_heartbeat=None
        ),
        publisher_detection=True,
    )


class Publishing(threading.Thread):
    """Publishes PER_KEY samples on each key at RATE_HZ; ``sent`` is how far it got."""

    def __init__(self, bus: Bus) -> None:
        super().__init__(daemon=True)
        self.pubs = {k: advanced_publisher(bus, k) for k in KEYS}
        self.sent = 0

    def run(self) -> None:
        start = time.monotonic()
        for seq in range(PER_KEY):
            for key, pub in self.pubs.items():
                pub.put(_message(key, seq))
            self.sent = seq + 1
            time.sleep(max(0.0, start + (seq + 1) / RATE_HZ - time.monotonic()))


def _missing(first: Path) -> dict:
    rs = recording.scan_recording(first)
    missing = {k: v for k, v in rs.missing().items() if k in KEYS}
    have = {k for (k, _s) in rs.seqs if k in KEYS}
    return missing if have == set(KEYS) else {"not yet": KEYS}


def _wait_complete(first: Path, timeout_s: float = 120.0) -> dict:
    """Poll the segments (the open one is flushed every 0.2 s) until nothing is missing."""
    deadline = time.monotonic() + timeout_s
    while (missing := _missing(first)) and time.monotonic() < deadline:
        time.sleep(0.5)
    return missing


@pytest.mark.parametrize("kill_at", [0.3, 0.7])
def test_sigkilled_recorder_continues_and_misses_nothing(
    kill_at: float, router, client, twin_id, tmp_path
):
    _router, endpoint = router
    bus, pub_bus = client(), client()
    first = tmp_path / "run.mcap"
    for provider in ("uav", "winch"):  # of KEYS, as pinning wants (events: any of them)
        pub_bus.declare_token(f"alive/{provider}")
    publishing = Publishing(pub_bus)
    publishing.start()  # before any recorder: it must get seq 0 from the caches
    while publishing.sent < 30:
        time.sleep(0.01)
    rec_a = start_recorder(bus, endpoint, twin_id, first)
    while publishing.sent < kill_at * PER_KEY:
        time.sleep(0.01)
    os.kill(rec_a.pid, signal.SIGKILL)
    rec_a.wait()
    # Its token goes with its link; a removal Zenoh loses is found by the full token query.
    deadline = time.monotonic() + 60
    while left := bus.alive("alive/recorder", timeout_s=2.0):
        assert time.monotonic() < deadline, (left, bus.trust.alive(), bus.alive("**"))
        time.sleep(0.05)
    killed_at = publishing.sent
    rec_b = start_recorder(bus, endpoint, twin_id, first, "--continue-recording")
    health = HealthWatch(bus)
    publishing.join()
    missing = _wait_complete(first)
    h = health.wait(lambda h: h.stats.get("recovered", 0) > 0)
    rc, log = stop_recorder(rec_b)
    assert rc == 0, log
    assert not missing, missing
    files = recording.recording_files(first)
    assert files == [first, recording.segment_path(first, 1)]
    assert h.stats["segment"] == 1.0
    old, new = (recording.scan(f) for f in files)
    assert not old.finished and new.complete  # the killed one was cut off, the new one ended
    # The same time base: log time = the first segment's epoch + sim time, in both.
    assert (
        new.meta(recording.RUN_METADATA)["start_epoch_ns"]
        == old.meta(recording.RUN_METADATA)["start_epoch_ns"]
    )
    # Something published while no recorder ran is in the new segment only.
    new_seqs = [
        msgs.UavState.FromString(payload).header.seq
        for _topic, _t, payload in recording.iter_payloads([files[1]], topics={"uav/state"})
    ]
    assert min(new_seqs) < killed_at
    check = recording.audit(first)
    assert check["gaps"] == 0
    assert not [loss for loss in check["losses"] if loss.split(" ")[0] in KEYS], check["losses"]
    info = json.loads(run_twin("info", "--json", str(first)).stdout)["recording"]
    assert len(info["segments"]) == 2
    assert not {k: v for k, v in info["missing"].items() if k in KEYS}
    total = sum(recording.scan_recording(first).seqs[(k, "svc")].count for k in KEYS)
    assert total == len(KEYS) * PER_KEY  # every message once, duplicates dropped
