"""Crash safety: a recorder SIGKILLed mid-run loses at most about a second; `twin info` reads
the rest, `twin recover` makes a complete file. SIGTERM finishes the file cleanly."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import time
from pathlib import Path

import pytest
from _net import connect_when_up, pids_matching
from _recording import ROOT, run_twin, twin_cmd
from mcap.reader import make_reader

from twin import msgs, record
from twin.bus import loopback_endpoint

pytestmark = pytest.mark.timeout(120)


def _start(twin_id: str, out: Path, endpoint: str, duration: float = 60.0) -> subprocess.Popen:
    cmd = twin_cmd(
        "launch",
        "--scenario",
        "calm",
        "--duration",
        str(duration),
        "--twin-id",
        twin_id,
        "--no-progress",
        "--listen",
        endpoint,
        "--record",
        str(out),
    )
    return subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )


def _recorder_pid(twin_id: str) -> int:
    pids = pids_matching("services.recorder", twin_id)
    assert len(pids) == 1, pids
    return pids[0]


def _stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    return out


def test_sigkilled_recorder_loses_at_most_a_second(tmp_path: Path) -> None:
    twin_id = f"test-kill-{os.getpid()}"
    out = tmp_path / "killed.mcap"
    endpoint = loopback_endpoint()
    proc = _start(twin_id, out, endpoint)
    clocks: queue.SimpleQueue[tuple[float, float]] = queue.SimpleQueue()
    try:
        with connect_when_up(endpoint, twin_id) as bus:
            bus.subscribe(
                "clock",
                lambda _s, p: clocks.put((time.monotonic(), msgs.Clock.FromString(p).sim_time_s)),
            )
            seen: list[tuple[float, float]] = []
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline:  # run for ~3 s of wall time after tick 0
                try:
                    seen.append(clocks.get(timeout=0.1))
                except queue.Empty:
                    pass
                if seen and seen[-1][0] - seen[0][0] > 3.0:
                    break
            assert seen, "the run did not start"
            lost: queue.SimpleQueue[str] = queue.SimpleQueue()
            bus.subscribe("events", lambda _s, p: lost.put(msgs.Event.FromString(p).service))
            os.kill(_recorder_pid(twin_id), signal.SIGKILL)
            killed_at = time.monotonic()
            assert lost.get(timeout=10) == "recorder"  # reported on the bus (not recorded)
        launcher_out = _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    # The loss is reported; the run went on unrecorded rather than in a second file.
    flat = " ".join(launcher_out.split())  # the console wraps long lines
    assert "recorder went away (liveliness lost); continued unrecorded" in flat
    # What was published a second before the kill must be in the file.
    sim_1s_before = max(t for w, t in seen if w <= killed_at - 1.0)
    s = record.scan(out)
    assert not s.complete and not s.has_summary
    clock = s.by_topic["clock"]
    epoch = int(s.meta(record.RUN_METADATA)["start_epoch_ns"])
    assert (clock.last_ns - epoch) / 1e9 >= sim_1s_before, (s.error, launcher_out[-2000:])
    assert sum(c.gaps for c in s.channels.values()) == 0

    info = json.loads(run_twin("info", "--json", str(out)).stdout)
    assert info["complete"] is False and info["messages"] > 0 and info["gaps"] == 0
    assert info["run"]["scenario"] == "calm"
    assert {c["topic"] for c in info["channels"]} >= {"clock", "tether/state", "uav/state"}

    fixed = tmp_path / "fixed.mcap"
    run_twin("recover", str(out), "-o", str(fixed))
    info2 = json.loads(run_twin("info", "--json", str(fixed)).stdout)
    assert info2["complete"] is True
    assert info2["messages"] == info["messages"]
    assert info2["derived_messages"] == info["derived_messages"]
    assert info2["recovered"]["source"] == str(out)
    assert [a["name"] for a in info2["attachments"]] == ["calm.toml"]
    with open(fixed, "rb") as f:  # the plain mcap reader takes it, index and all
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        n = sum(1 for _ in reader.iter_messages())
    assert n == info["messages"] + info["derived_messages"]
    assert summary.statistics.message_count == n


def test_sigterm_finishes_the_file(tmp_path: Path) -> None:
    twin_id = f"test-term-{os.getpid()}"
    out = tmp_path / "termed.mcap"
    endpoint = loopback_endpoint()
    proc = _start(twin_id, out, endpoint)
    try:
        with connect_when_up(endpoint, twin_id) as bus:
            got: queue.SimpleQueue[bytes] = queue.SimpleQueue()
            bus.subscribe("tether/state", lambda _s, p: got.put(p))
            got.get(timeout=60)  # running
            time.sleep(1.0)
            os.kill(_recorder_pid(twin_id), signal.SIGTERM)
            deadline = time.monotonic() + 10
            while pids_matching("services.recorder", twin_id) and time.monotonic() < deadline:
                time.sleep(0.05)
        _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    s = record.scan(out)
    assert s.complete and s.has_summary and not s.error
    assert s.meta(record.RECORDER_METADATA)["reason"] == f"signal {int(signal.SIGTERM)}"
    assert s.by_topic["tether/state"].messages > 0
