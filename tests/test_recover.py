"""Crash safety: a recorder SIGKILLed mid-run loses at most about a second of its file; `twin
info` reads the rest (and, while the recorder lives, says it is still being written), `twin
recover` makes a complete file. SIGTERM finishes the file cleanly.

Both run a real `twin launch` on a busy machine: they wait on what the run does, not on time.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tests.support.bus import connect_when_up
from tests.support.cli import run_twin, twin_cmd
from tests.support.paths import ROOT
from tests.support.procs import ask_for_stacks, pids_matching
from twin import recording
from twin.bus.endpoints import loopback_endpoint
from twin.contract import msgs

pytestmark = [pytest.mark.timeout(400), pytest.mark.usefixtures("busy_machine")]
START_S = 240.0
"""Wall time a launch may take to start on a busy machine."""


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
    pids = pids_matching("twin.services.recorder", twin_id)
    assert len(pids) == 1, pids
    return pids[0]


def _running(pid: int, twin_id: str) -> bool:
    """Whether the recorder ``pid`` still runs (a zombie has no command line)."""
    return pid in pids_matching("twin.services.recorder", twin_id)


def _stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=120)
    return out


def test_sigkilled_recorder_loses_at_most_a_second(tmp_path: Path) -> None:
    twin_id = f"test-kill-{os.getpid()}"
    out = tmp_path / "killed.mcap"
    endpoint = loopback_endpoint()
    proc = _start(twin_id, out, endpoint)
    clocks: queue.SimpleQueue[tuple[float, float]] = queue.SimpleQueue()
    try:
        with connect_when_up(endpoint, twin_id, timeout_s=START_S) as bus:
            bus.subscribe(
                "clock",
                lambda _s, p: clocks.put((time.monotonic(), msgs.Clock.FromString(p).sim_time_s)),
            )
            # Subscribed seconds before the kill: a subscription declared just before it may
            # reach the router after the loss event went out (missed on a loaded CI runner).
            lost: queue.SimpleQueue[str] = queue.SimpleQueue()
            bus.subscribe("events", lambda _s, p: lost.put(msgs.Event.FromString(p).service))
            seen: list[tuple[float, float]] = [clocks.get(timeout=START_S)]
            while seen[-1][0] - seen[0][0] < 3.0:  # ~3 s of wall time after tick 0
                seen.append(clocks.get(timeout=START_S))
            recorder = _recorder_pid(twin_id)
            live = run_twin("info", str(out), check_rc=3)  # 3: being written, nothing missing
            live_text = " ".join(live.stdout.split())
            assert f"still being written (process {recorder} (" in live_text, live_text
            assert "recorder killed?" not in live_text and "missing (" not in live_text
            os.kill(recorder, signal.SIGKILL)
            killed_at = time.monotonic()
            while lost.get(timeout=60) != "recorder":  # reported on the bus
                pass
        launcher_out = _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    # What was published a second before the kill must be in the file.
    sim_1s_before = max(t for w, t in seen if w <= killed_at - 1.0)
    s = recording.scan(out)
    assert not s.complete and not s.has_summary
    clock = s.by_topic["clock"]
    epoch = int(s.meta(recording.RUN_METADATA)["start_epoch_ns"])
    assert (clock.last_ns - epoch) / 1e9 >= sim_1s_before, (s.error, launcher_out[-2000:])
    assert sum(c.gaps for c in s.channels.values()) == 0

    info = json.loads(run_twin("info", "--json", str(out), check_rc=1).stdout)  # 1: incomplete
    assert info["complete"] is False and info["messages"] > 0 and info["gaps"] == 0
    assert info["run"]["scenario"] == "calm"
    assert {c["topic"] for c in info["channels"]} >= {"clock", "tether/state", "uav/state"}

    fixed = tmp_path / "fixed.mcap"
    # 0 if the kill left whole records only, 1 if it cut one off (then named as lost).
    cut = bool(s.lost)
    done = run_twin("recover", str(out), "-o", str(fixed), check_rc=1 if cut else 0)
    assert ("LOST" in done.stdout) == cut, done.stdout
    info2 = json.loads(run_twin("info", "--json", str(fixed), check_rc=None).stdout)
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
        with connect_when_up(endpoint, twin_id, timeout_s=START_S) as bus:
            got: queue.SimpleQueue[float] = queue.SimpleQueue()
            bus.subscribe(
                "tether/state",
                lambda _s, p: got.put(msgs.TetherState.FromString(p).header.sim_time_s),
            )
            while got.get(timeout=START_S) < 1.0:  # a second of sim time recorded
                pass
            recorder = _recorder_pid(twin_id)
            os.kill(recorder, signal.SIGTERM)
            # That one process: the launcher starts a new recorder (the next segment) at once.
            deadline = time.monotonic() + 60
            while _running(recorder, twin_id) and time.monotonic() < deadline:
                time.sleep(0.05)
            if _running(recorder, twin_id):  # where it is, in the launcher's output
                ask_for_stacks(recorder)
        launcher_out = _stop(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
    s = recording.scan(out)
    assert s.complete and s.has_summary and not s.error, launcher_out[-20000:]
    assert s.meta(recording.RECORDER_METADATA)["reason"] == f"signal {int(signal.SIGTERM)}"
    assert s.by_topic["tether/state"].messages > 0
