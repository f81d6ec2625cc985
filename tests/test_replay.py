"""`twin replay`: a recording converted to Rerun, the .rrd read back with rerun.chunk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from tests.support import synthetic
from tests.support.cli import launch_recorded, run_twin
from twin import recording
from twin.contract import msgs
from twin.viewers import rrd as replay
from twin.viewers import scene as rerun_scene
from twin.viewers.layout import blueprint

pytestmark = pytest.mark.timeout(120)

ENTITIES_PER_TICK = {
    # entity -> the key whose every sample it shows
    "/world/winch_point": "usv/state",
    "/world/boat": "usv/state",
    "/world/sea_surface": "usv/state",
    "/world/uav": "uav/state",
    "/world/wind": "uav/state",
    "/world/uav_station": "uav/setpoint",
    "/world/tether/flown": "tether/state",
    "/world/tether/lowest_point": "tether/state",
    "/world/tether/reference": "planner/reference",
    "/plots/tension/A": "tether/state",
    "/plots/tension/B": "tether/state",
    "/plots/tension/least": "tether/state",
    "/plots/tension/A_pred": "planner/reference",
    "/plots/tension/B_pred": "planner/reference",
    "/plots/length/paid_out": "winch/state",
    "/plots/length/reference": "planner/reference",
    "/plots/heave/heave": "usv/state",
    "/plots/heave/tolerance_up": "planner/reference",
    "/plots/clearance/clearance": "tether/state",
    "/plots/wind/speed": "env/wind",
    "/plots/power/uav": "uav/state",
    "/plots/power/winch": "winch/state",
}


def _rows(path: Path) -> tuple[dict[str, int], dict[str, set[str]]]:
    rows: dict[str, int] = {}
    timelines: dict[str, set[str]] = {}
    for chunk in RrdReader(path).stream():
        if chunk.is_static:
            continue
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
        timelines.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
    return rows, timelines


def test_replay_saves_every_sample_on_sim_time(tmp_path: Path) -> None:
    src = tmp_path / "syn.mcap"
    # 29 s at 50 Hz in three rotated files ([0, 10), [10, 20), [20, 30) s of sim time).
    synthetic.write_synthetic(src, duration_s=29.0, rate_hz=50.0, rotate_s=10.0)
    assert len(recording.recording_files(src)) == 3
    out = tmp_path / "syn.rrd"
    proc = run_twin("replay", str(src), "--save", str(out))
    assert "saved" in proc.stdout
    counts: dict[str, int] = {}
    for f in recording.recording_files(src):
        for topic, ch in recording.scan(f).by_topic.items():
            counts[topic] = counts.get(topic, 0) + ch.messages
    rows, timelines = _rows(out)
    for entity, key in ENTITIES_PER_TICK.items():
        assert rows.get(entity) == counts[key], (entity, rows.get(entity), counts[key])
        assert replay.TIMELINE in timelines[entity]
    reader = RrdReader(out)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    assert reader.recordings()[0].application_id == replay.APP_ID


def test_replay_of_a_real_rotated_run(tmp_path: Path) -> None:
    # A real lockstep run in 1.5-s files: near a boundary the A and B a reference was
    # computed from may have landed in the neighbouring file; none is lost.
    src = tmp_path / "real.mcap"
    summary = launch_recorded("test-replay-rot", src, "--rotate-s", "1.5", duration=5.0)
    assert len(summary["recording"]["files"]) == 4
    out = tmp_path / "real.rrd"
    replay.convert(src, save=out)
    rows, _ = _rows(out)
    # The flown tether is drawn where tether/state carries its shape (10 Hz, not every tick).
    shaped = 0
    for f in recording.recording_files(src):
        with f.open("rb") as fh:
            for _, _, m in make_reader(fh).iter_messages(topics=["tether/state"]):
                shaped += len(msgs.TetherState.FromString(m.data).shape) > 0
    assert shaped == summary["ticks"] // 5 + 1
    for entity in ENTITIES_PER_TICK:
        expected = shaped if entity == "/world/tether/flown" else summary["ticks"] + 1
        assert rows.get(entity) == expected, entity


def test_reference_tether_ends_at_the_measured_uav(tmp_path: Path) -> None:
    src = tmp_path / "short.mcap"
    synthetic.write_synthetic(src, duration_s=4.0)
    cols = replay.load(src)
    t, ticks, shapes = replay.reference_shapes(cols)
    assert len(t) == len(cols.reference["t"]) and shapes.shape[1:] == (24, 3)
    # Computed from A and B stamped one tick earlier, as the planner did.
    idx = np.searchsorted(cols.uav["tick"], np.maximum(ticks - 1, 0))
    np.testing.assert_allclose(shapes[:, -1, :], cols.uav["b"][idx], atol=1e-6)
    idx = np.searchsorted(cols.usv["tick"], np.maximum(ticks - 1, 0))
    np.testing.assert_allclose(shapes[:, 0, :], cols.usv["a"][idx], atol=1e-9)


def test_replay_of_a_truncated_file(tmp_path: Path) -> None:
    src = tmp_path / "whole.mcap"
    synthetic.write_synthetic(src, duration_s=20.0)
    broken = tmp_path / "broken.mcap"
    data = src.read_bytes()
    broken.write_bytes(data[: len(data) // 2])
    out = tmp_path / "broken.rrd"
    replay.convert(broken, save=out)
    rows, _ = _rows(out)
    assert 0 < rows["/world/tether/flown"] < 1001


def _event(t: float, tick: int, service: str, kind: str, text: str, sev: int) -> msgs.Event:
    ev = msgs.Event(severity=sev, kind=kind, service=service, text=text)
    ev.header.sim_time_s, ev.header.tick, ev.header.source = t, tick, service
    return ev


def test_events_per_service_on_both_timelines(tmp_path: Path) -> None:
    events = [
        _event(45.92, 2296, "winch", "fouled", "tether fouled: clearance -0.00 m", 2),
        _event(50.0, 2500, "winch", "taut", "tether taut: T_B 80.1 N", 2),
        _event(60.0, 3000, "supervisor", "service-lost", "uav: killed by SIGKILL", 3),
        _event(61.0, 3050, "uav#1", "service-restarted", "from tick 2975", 1),
    ]
    cols = rerun_scene.columns_of({"events": events})
    assert [e[4] for e in cols.events] == [
        "tether fouled: clearance 0.00 m",  # neither "fouled: tether fouled" nor "-0.00"
        "tether taut: T_B 80.1 N",
        "service-lost: uav: killed by SIGKILL",
        "service-restarted: from tick 2975",
    ]
    assert rerun_scene.first_event_s(cols) == 45.92
    import rerun as rr

    out = tmp_path / "events.rrd"
    rec = rr.RecordingStream(rerun_scene.APP_ID, recording_id="events", send_properties=False)
    rec.set_sinks(rr.FileSink(str(out)))
    sent = rerun_scene.send(cols, rec)
    rec.flush()
    rec.disconnect()
    assert sent == {"events/supervisor": 1, "events/uav_1": 1, "events/winch": 2}
    rows, timelines = _rows(out)
    assert rows == {"/events/supervisor": 1, "/events/uav_1": 1, "/events/winch": 2}
    assert all(tl == {replay.TIMELINE, "tick"} for tl in timelines.values())
    levels = [rerun_scene.level_of(e[2], e[4]) for e in cols.events]
    assert levels == ["ERROR", "WARN", "ERROR", "INFO"]  # a foul is an error, whatever it says


def test_blueprint_layout() -> None:
    import rerun.blueprint as rrb

    views: list[str] = []

    def walk(node: object) -> None:
        if isinstance(node, rrb.Container):
            for child in node.contents:
                walk(child)
        else:
            views.append(type(node).__name__)

    walk(blueprint(rerun_scene.columns_of({})).root_container)
    # Whole scene and close-up; three tabs of two plots (was six stacked); one short log.
    assert sorted(views) == sorted(["Spatial3DView"] * 2 + ["TimeSeriesView"] * 6 + ["TextLogView"])


def test_info_wraps_at_80_columns(tmp_path: Path) -> None:
    from rich.console import Console

    from twin.commands import info

    src = tmp_path / "info.mcap"
    synthetic.write_synthetic(src, duration_s=1.0)
    d = info.describe(src)
    console = Console(width=80, record=True, highlight=False)
    info.print_info(d, console)
    text = console.export_text()
    assert "…" not in text and max(len(line) for line in text.splitlines()) <= 80
    # The topic column read top to bottom is every topic, whole, in order.
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.lstrip().startswith("topic")) + 2
    width = lines[start - 2].index("schema")
    column = "".join(line[:width].strip() for line in lines[start : start + 3 * len(d["channels"])])
    assert "".join(c["topic"] for c in d["channels"]) in column
    assert all(str(c["messages"]) in text for c in d["channels"])
