"""``twin viewer`` and ``twin launch --viewer``: a live run in Rerun.

A real lockstep run shown live into a file sink, read back with rerun.chunk and compared,
entity by entity and timeline by timeline, with ``twin replay`` of the same run's recording;
the bounded queue on a real Zenoh session (full: dropped and counted, the publisher never
held back); and headless Chromium looking at the live web viewer while a run goes on.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from tests.support.bus import new_twin_id
from tests.support.chromium import (
    chromium,
    needs_chromium,
    plotted_pixels,
    screenshot_until,
    sea_fraction,
)
from tests.support.cli import run_twin, twin_cmd
from tests.support.paths import ROOT
from tests.support.procs import pids_matching
from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import Bus, start_router
from twin.contract import msgs
from twin.viewers import live as viewer
from twin.viewers import rrd as replay

pytestmark = pytest.mark.timeout(300)


def _rows(path: Path) -> tuple[dict[str, int], dict[str, set[str]]]:
    rows: dict[str, int] = {}
    timelines: dict[str, set[str]] = {}
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
            timelines.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
    return rows, timelines


def _shown_line(out: str) -> re.Match:
    line = re.search(
        r"viewer: (\d+) messages shown as (\d+) rows in \d+ batches; "
        r"dropped (\d+) \(queue full\), (\d+) undecodable",
        out,
    )
    assert line, out
    return line


@pytest.mark.usefixtures("busy_machine")
def test_live_run_shows_what_the_recording_holds(tmp_path: Path) -> None:
    """Every sample of a run, on every entity: many batches, whose boundaries cut through
    ticks (one key's tick k in one batch, another's in the next), lose no row."""
    src, live = tmp_path / "run.mcap", tmp_path / "live.rrd"
    proc = run_twin(
        *("launch", "--scenario", "calm", "--duration", "20", "--twin-id", new_twin_id("live")),
        *("--no-progress", "--record", str(src), "--viewer", str(live)),
        check_rc=None,
    )
    out = proc.stdout + proc.stderr
    # 4: the recording incomplete (a recorder matter, seen on an overloaded machine): the
    # comparison below still holds against what the recording has.
    assert proc.returncode in (0, 4), out
    assert "viewer: not up" not in out, out
    shown = _shown_line(proc.stdout)
    replayed = tmp_path / "replay.rrd"
    replay.convert(src, save=replayed)
    live_rows, live_tl = _rows(live)
    replay_rows, replay_tl = _rows(replayed)
    assert (int(shown[3]), int(shown[4])) == (0, 0), out  # nothing dropped, so no row missing
    assert int(shown[2]) == sum(live_rows.values())  # the rows it says it sent are in the file
    # Every entity of the replay, with every sample of the run (1,001 ticks), on both timelines.
    assert live_rows == replay_rows and len(live_rows) >= 25, out
    for entity in ("/world/uav", "/world/wind", "/world/tether/reference", "/world/winch_point"):
        assert live_rows[entity] == 1001, (entity, live_rows[entity])
    assert all(tl == {replay.TIMELINE, "tick"} for tl in live_tl.values())
    assert live_tl == replay_tl
    reader = RrdReader(live)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1


def _usv(tick: int) -> bytes:
    m = msgs.UsvState(heave_m=0.1)
    m.header.seq, m.header.tick, m.header.sim_time_s = tick, tick, tick * 0.02
    m.header.source = "disturbance"
    return m.SerializeToString()


def _stamped(cls: type, tick: int, source: str, **fields) -> bytes:
    m = cls(**fields)
    m.header.seq, m.header.tick, m.header.sim_time_s = tick, tick, tick * 0.02
    m.header.source = source
    return m.SerializeToString()


def test_the_stop_waits_for_every_keys_last_tick(tmp_path: Path) -> None:
    """A provider late with the stop's tick (descheduled on a busy machine for longer than
    QUIET_S) still gets it shown: the viewer waits up to LINGER_S of quiet for it."""
    live = viewer.LiveViewer(viewer.ViewerOptions(twin_id="t", save=str(tmp_path / "s.rrd")))
    for tick in range(6):
        live.on_sample("usv/state", _usv(tick))
        live.on_sample("planner/reference", _stamped(msgs.PlannerReference, tick, "planner"))
    live.on_sample("usv/state", _usv(6))  # the planner's tick 6 is late
    stop = msgs.Clock(header=msgs.Header(seq=6, tick=6, sim_time_s=0.12), tick=6, stop=True)
    live.on_sample("clock", stop.SerializeToString())
    assert live.step()
    live._last_arrival -= 2 * viewer.QUIET_S  # quiet for longer than QUIET_S
    assert not live.finished()
    live._last_arrival -= viewer.LINGER_S  # and longer than LINGER_S: it gives up
    assert live.finished()
    live.on_sample("planner/reference", _stamped(msgs.PlannerReference, 6, "planner"))
    assert live.step() and not live.finished()  # it just came
    live._last_arrival -= 2 * viewer.QUIET_S
    assert live.finished()  # every key has shown tick 6
    live.close()


def test_full_queue_drops_and_counts(tmp_path: Path) -> None:
    ep, twin_id = loopback_endpoint(), "test-live-queue"
    save = tmp_path / "q.rrd"
    with (
        start_router([ep], twin_id=twin_id),
        Bus(BusConfig(twin_id=twin_id, connect=[ep])) as pub,
        Bus(BusConfig(twin_id=twin_id, connect=[ep])) as sub,
    ):
        live = viewer.LiveViewer(
            viewer.ViewerOptions(twin_id=twin_id, connect=[ep], save=str(save), queue_messages=20)
        )
        sub.subscribe("usv/state", live.on_sample)
        sub.declare_token(viewer.TOKEN)
        pub.declare_token("alive/disturbance")  # the provider of usv/state
        assert pub.wait_alive([viewer.TOKEN], timeout_s=10)
        publisher = pub.publisher("usv/state")
        started = time.monotonic()
        for k in range(500):  # nobody takes the queue meanwhile
            publisher.put(_usv(k))
        put_s = time.monotonic() - started
        deadline = time.monotonic() + 20
        while live.result.dropped + live._queue.qsize() < 500 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert live._queue.qsize() == 20 and live.result.dropped == 480
        assert put_s < 15  # the publisher was never held back by the full queue
        assert live.step() and live.result.received == 20
        live.close()
    rows, _ = _rows(save)
    assert rows["/world/winch_point"] == 20 and rows["/plots/heave/heave"] == 20


@needs_chromium
def test_live_web_viewer_shows_the_run(tmp_path: Path) -> None:
    cmd = twin_cmd(
        *("launch", "--scenario", "calm", "--clock", "realtime", "--duration", "600"),
        *("--twin-id", "test-live-web", "--no-progress", "--no-record", "--viewer", "web"),
    )
    run = subprocess.Popen(
        cmd,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
        env=dict(os.environ, COLUMNS="200"),
    )
    try:
        url, deadline = "", time.monotonic() + 120
        while "live web viewer" not in url and time.monotonic() < deadline:
            url = run.stdout.readline()
            assert url or run.poll() is None, "twin launch ended before the viewer served"
        url = url.split(": ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:")
        with chromium(url, tmp_path / "chrome") as dt:

            def shown(png: bytes) -> bool:
                sea, colours = sea_fraction(png)
                return sea > 0.05 and colours > 200 and plotted_pixels(png) > 500

            png = screenshot_until(dt, shown, timeout_s=150)
        (tmp_path / "live.png").write_bytes(png)
        sea, colours = sea_fraction(png)
        assert sea > 0.05 and colours > 200 and plotted_pixels(png) > 500, (sea, colours)
        assert run.poll() is None  # still running: it was live (stopped here, long before 600 s)
        os.kill(run.pid, signal.SIGINT)
        out, _ = run.communicate(timeout=90)
        assert "Traceback" not in out
        assert "viewer:" in out and "dropped" in out  # the viewer said what it showed
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
        run.wait()
    # The viewer stopped its Rerun server: nothing serves that port any more.
    web_port = url.split("//", 1)[1].split("/", 1)[0].rsplit(":", 1)[1]
    assert not pids_matching("rerun", "--serve-web", "--web-viewer-port", web_port)
