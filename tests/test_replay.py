"""`twin replay`: a recording converted to Rerun, the .rrd read back with rerun.chunk."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _recording import launch_recorded, run_twin
from mcap.reader import make_reader
from rerun.chunk import RrdReader

from twin import msgs, record, replay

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
    "/events": "events",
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
    record.write_synthetic(src, duration_s=29.0, rate_hz=50.0, rotate_s=10.0)
    assert len(record.recording_files(src)) == 3
    out = tmp_path / "syn.rrd"
    proc = run_twin("replay", str(src), "--save", str(out))
    assert "saved" in proc.stdout
    counts: dict[str, int] = {}
    for f in record.recording_files(src):
        for topic, ch in record.scan(f).by_topic.items():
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
    for f in record.recording_files(src):
        with f.open("rb") as fh:
            for _, _, m in make_reader(fh).iter_messages(topics=["tether/state"]):
                shaped += len(msgs.TetherState.FromString(m.data).shape) > 0
    assert shaped == summary["ticks"] // 5 + 1
    for entity, key in ENTITIES_PER_TICK.items():
        expected = shaped if entity == "/world/tether/flown" else summary["ticks"] + 1
        if key != "events":
            assert rows.get(entity) == expected, entity


def test_reference_tether_ends_at_the_measured_uav(tmp_path: Path) -> None:
    src = tmp_path / "short.mcap"
    record.write_synthetic(src, duration_s=4.0)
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
    record.write_synthetic(src, duration_s=20.0)
    broken = tmp_path / "broken.mcap"
    data = src.read_bytes()
    broken.write_bytes(data[: len(data) // 2])
    out = tmp_path / "broken.rrd"
    replay.convert(broken, save=out)
    rows, _ = _rows(out)
    assert 0 < rows["/world/tether/flown"] < 1001
