"""Recordings back out: MCAP -> Rerun (``twin replay``) and MCAP -> Zenoh (``twin play``).

``twin replay`` reads a recording (every file of a rotated one), turns each key into columns
and sends them to Rerun in bulk (``send_columns``: one call per entity, not one per sample),
with a blueprint made for this twin: a 3-D view (sea surface, boat and winch point, the
tether as flown, the planner's reference tether, the UAV, its station, the wind at the UAV),
time series (tension at both ends against the planner's prediction, paid-out length against
the reference, heave and the reference's heave tolerance, clearance, wind, power) and the
events as a text log, all on a ``sim_time`` timeline.

``twin play`` publishes a recording back onto Zenoh with its original timing (scaled by
``--rate``). ``--replace SERVICE`` leaves out that service's keys, starts a fresh process of
it (the code in this checkout) and, for a lockstep recording, paces the recorded clock by the
fresh service's acknowledgements, so it sees exactly the inputs it saw in the recorded run: a
deterministic service reproduces its recorded output bit for bit.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import queue
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError

from twin import msgs, record, scenario

APP_ID = "tethertwin"
TIMELINE = "sim_time"
WIND_ARROW_S = 1.0
"""Length of the wind arrow per m/s of wind (m)."""

# -- reading a recording into columns -------------------------------------------------------


def run_info(path: str | Path) -> tuple[dict[str, str], str | None]:
    """The ``tethertwin.run`` metadata and the scenario TOML of a recording's file.

    The recorder writes both before the first message, so reading stops at the first one.
    Raises :class:`twin.record.NotMcapError` for a file that is not MCAP.
    """
    reader = record.FastReader(path)
    next(reader.messages(), None)
    run: dict[str, str] = {}
    for m in reader.metadata:
        if m.name == record.RUN_METADATA:
            run.update(m.metadata)
    tomls = [a for a in reader.attachments if a.media_type == "application/toml"]
    return run, tomls[0].data.decode("utf-8", errors="replace") if tomls else None


def iter_payloads(
    files: list[Path],
    *,
    time_order: bool = True,
    topics: set[str] | None = None,
    dedup: record.Dedup | None = None,
) -> Iterator[tuple[str, int, bytes]]:
    """(topic, log_time ns, payload) of the messages of the files, file after file.

    ``time_order``: in log-time order within each file (ties in file order; sorted in
    memory, one file at a time), else as stored. ``topics`` keeps only those. Every file is
    read past damage (see :class:`twin.record.FastReader`); a message in two segments comes
    once (``dedup``, a fresh one if not given).
    """
    dedup = dedup if dedup is not None else record.Dedup()
    for f in files:
        fast = record.FastReader(f)
        items = (
            (log_time, ch.topic, data)
            for cid, log_time, _pub, _seq, data in fast.messages(topics)
            if (ch := fast.channels.get(cid)) is not None  # a message needs its channel
            and dedup.fresh(ch.topic, log_time, data)
        )
        if time_order:
            items = iter(sorted(items, key=lambda it: it[0]))
        yield from ((t, lt, d) for lt, t, d in items)
        dedup.next_file()


@dataclass
class Columns:
    """The decoded recording: per key, numpy arrays of the fields ``twin replay`` shows."""

    usv: dict[str, np.ndarray] = field(default_factory=dict)
    wind: dict[str, np.ndarray] = field(default_factory=dict)
    winch: dict[str, np.ndarray] = field(default_factory=dict)
    tether: dict[str, np.ndarray] = field(default_factory=dict)
    uav: dict[str, np.ndarray] = field(default_factory=dict)
    setpoint: dict[str, np.ndarray] = field(default_factory=dict)
    reference: dict[str, np.ndarray] = field(default_factory=dict)
    events: list[tuple[float, int, str]] = field(default_factory=list)
    run: dict[str, str] = field(default_factory=dict)
    messages: int = 0


_WANTED = {
    "usv/state": msgs.UsvState,
    "env/wind": msgs.WindState,
    "winch/state": msgs.WinchState,
    "tether/state": msgs.TetherState,
    "uav/state": msgs.UavState,
    "uav/setpoint": msgs.UavSetpoint,
    "planner/reference": msgs.PlannerReference,
    "events": msgs.Event,
}


def _vec(items: list[Any], attr: str) -> np.ndarray:
    return np.array([(v.x, v.y, v.z) for v in (getattr(m, attr) for m in items)], dtype=float)


def _scalars(items: list[Any], *names: str) -> dict[str, np.ndarray]:
    return {n: np.fromiter((getattr(m, n) for m in items), float, len(items)) for n in names}


def _sorted_by_tick(items: list[Any]) -> list[Any]:
    # Recordings are in time order already; a stable sort on (sim time, tick) keeps them so.
    return sorted(items, key=lambda m: (m.header.sim_time_s, m.header.tick))


def load(path: str | Path) -> Columns:
    """Decode the keys ``twin replay`` shows, from every file of the recording at ``path``."""
    files = record.recording_files(path)
    if not files:
        raise FileNotFoundError(path)
    return load_files(files)


def _decoded(cls: type, payloads: list[bytes]) -> list[Any]:
    """The payloads that decode as ``cls`` with a usable header, in (sim time, tick) order.

    A damaged or forged message (does not parse, no header, sim time not finite) is left
    out: it cannot be placed on the timeline.
    """
    out = []
    for b in payloads:
        try:
            m = cls.FromString(b)
        except DecodeError:
            continue
        if m.HasField("header") and record.plausible_time(m.header.sim_time_s):
            out.append(m)
    return _sorted_by_tick(out)


def load_files(files: list[Path], dedup: record.Dedup | None = None) -> Columns:
    """Decode the keys ``twin replay`` shows from these files (one segment at a time is
    what :func:`convert` does, which bounds memory for long rotated recordings); ``dedup``
    carries what earlier segments held, so a message in two of them is shown once."""
    raw: dict[str, list[bytes]] = {k: [] for k in _WANTED}
    n = 0
    for topic, _log_time, data in iter_payloads(
        files, time_order=False, topics=set(_WANTED), dedup=dedup
    ):
        raw[topic].append(data)
        n += 1
    decoded = {}
    for k, cls in _WANTED.items():
        decoded[k] = _decoded(cls, raw[k])
        raw[k] = []
    cols = Columns(run=run_info(files[0])[0], messages=n)

    def base(items: list[Any]) -> dict[str, np.ndarray]:
        return {
            "t": np.fromiter((m.header.sim_time_s for m in items), float, len(items)),
            "tick": np.fromiter((m.header.tick for m in items), np.int64, len(items)),
        }

    if items := decoded["usv/state"]:
        cols.usv = {
            **base(items),
            "a": _vec(items, "winch_point"),
            **_scalars(items, "heave_m", "sea_surface_z_m"),
        }
    if items := decoded["env/wind"]:
        cols.wind = {**base(items), "v": _vec(items, "velocity"), **_scalars(items, "mean_speed")}
    if items := decoded["winch/state"]:
        cols.winch = {
            **base(items),
            **_scalars(items, "length_m", "length_ref_m", "tension_n", "motor_power_w"),
        }
    if items := decoded["tether/state"]:
        cols.tether = {
            **base(items),
            **_scalars(items, "tension_a_n", "tension_b_n", "clearance_m", "length_m"),
            "lowest": _vec(items, "lowest_point"),
        }
        counts = np.fromiter((len(m.shape) for m in items), np.int64, len(items))
        cols.tether["shape_n"] = counts
        cols.tether["shape"] = np.array(
            [(p.x, p.y, p.z) for m in items for p in m.shape], dtype=float
        ).reshape(-1, 3)
    if items := decoded["uav/state"]:
        cols.uav = {
            **base(items),
            "b": _vec(items, "position"),
            **_scalars(items, "electrical_power_w", "thrust_n"),
        }
    if items := decoded["uav/setpoint"]:
        cols.setpoint = {**base(items), "p": _vec(items, "position")}
    if items := decoded["planner/reference"]:
        cols.reference = {
            **base(items),
            **_scalars(
                items,
                "dx_m",
                "dy_m",
                "length_ref_m",
                "length_slack_m",
                "length_min_m",
                "length_taut_m",
                "tension_a_pred_n",
                "tension_b_pred_n",
                "heave_tol_up_m",
                "heave_tol_down_m",
            ),
        }
    for ev in decoded["events"]:
        who = ev.service or ev.header.source
        cols.events.append((ev.header.sim_time_s, ev.severity, f"{who}: {ev.kind}: {ev.text}"))
    return cols


def _merged(key: str, *tables: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Ticks and ``key`` of several files' tables, in tick order (stable)."""
    parts = [t for t in tables if t and len(t["tick"])]
    if len(parts) <= 1:
        return parts[0] if parts else {}
    ticks = np.concatenate([t["tick"] for t in parts])
    values = np.concatenate([t[key] for t in parts])
    order = np.argsort(ticks, kind="stable")
    return {"tick": ticks[order], key: values[order]}


def reference_shapes(
    cols: Columns, n: int = 24, before: Columns | None = None, after: Columns | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The planner's reference tether in world frame: (times, ticks, points (k, n, 3)).

    The reference at tick k was computed from the winch point and UAV stamped k - 1: its
    shape is the rigid catenary at ``length_ref_m`` between that A and B, in their vertical
    plane. Samples without a valid geometry (no A/B yet, length not above taut) are left out.
    ``before``/``after``: the neighbouring files of a rotated recording. Near a file boundary
    the A or B a reference was computed from may sit in either: a file rotates on the first
    message past its end, and a slower publisher's last samples land in the next file.
    """
    from twin.physics import catenary

    ref, usv, uav = cols.reference, cols.usv, cols.uav
    if before is not None or after is not None:
        usv = _merged("a", before.usv if before else {}, usv, after.usv if after else {})
        uav = _merged("b", before.uav if before else {}, uav, after.uav if after else {})
    empty = (np.zeros(0), np.zeros(0, np.int64), np.zeros((0, n, 3)))
    if not ref or not usv or not uav:
        return empty

    def at(table: dict[str, np.ndarray], ticks: np.ndarray, key: str) -> tuple[np.ndarray, ...]:
        idx = np.searchsorted(table["tick"], ticks)
        idx = np.clip(idx, 0, len(table["tick"]) - 1)
        return table[key][idx], table["tick"][idx] == ticks

    want = np.maximum(ref["tick"] - 1, 0)
    a, ok_a = at(usv, want, "a")
    b, ok_b = at(uav, want, "b")
    dx, dy, length = ref["dx_m"], ref["dy_m"], ref["length_ref_m"]
    ok = (
        ok_a
        & ok_b
        & np.isfinite(dx)
        & np.isfinite(dy)
        & np.isfinite(length)
        & (dx >= 0)
        & (length > np.hypot(dx, dy) * (1 + 1e-12))
    )
    if not ok.any():
        return empty
    pts, _low = catenary.shape(dx[ok], dy[ok], length[ok], n=n)
    a, b = a[ok], b[ok]
    horiz = b[:, :2] - a[:, :2]
    norm = np.hypot(horiz[:, 0], horiz[:, 1])
    u = np.where(norm[:, None] > 1e-9, horiz / np.maximum(norm, 1e-12)[:, None], [1.0, 0.0])
    world = np.empty((len(a), n, 3))
    world[..., 0] = a[:, None, 0] + pts[..., 0] * u[:, None, 0]
    world[..., 1] = a[:, None, 1] + pts[..., 0] * u[:, None, 1]
    world[..., 2] = a[:, None, 2] + pts[..., 1]
    return ref["t"][ok], ref["tick"][ok], world


# -- Rerun ----------------------------------------------------------------------------------

_SERIES = {
    # entity: (name, colour)
    "plots/tension/A": ("T_A measured", [255, 140, 0]),
    "plots/tension/B": ("T_B measured", [220, 30, 30]),
    "plots/tension/A_pred": ("T_A predicted", [255, 200, 120]),
    "plots/tension/B_pred": ("T_B predicted", [250, 130, 130]),
    "plots/length/paid_out": ("paid out", [30, 120, 220]),
    "plots/length/reference": ("reference", [20, 180, 80]),
    "plots/length/slack": ("slack", [160, 160, 160]),
    "plots/length/taut": ("taut", [90, 90, 90]),
    "plots/heave/heave": ("heave", [30, 120, 220]),
    "plots/heave/tolerance_up": ("tolerance up", [20, 180, 80]),
    "plots/heave/tolerance_down": ("-tolerance down", [220, 30, 30]),
    "plots/clearance/clearance": ("clearance above sea", [30, 120, 220]),
    "plots/wind/speed": ("speed at UAV", [20, 170, 200]),
    "plots/wind/mean": ("mean speed", [100, 100, 100]),
    "plots/power/uav": ("UAV electrical", [220, 30, 30]),
    "plots/power/winch": ("winch motor", [30, 120, 220]),
}


def _scene_centre(cols: Columns) -> tuple[np.ndarray, float] | None:
    """Middle of the mean winch point and UAV, and their distance (for the 3-D camera)."""
    if not cols.usv or not cols.uav or not len(cols.usv["t"]) or not len(cols.uav["t"]):
        return None
    a, b = cols.usv["a"].mean(axis=0), cols.uav["b"].mean(axis=0)
    return (a + b) / 2, float(np.linalg.norm(b - a))


def blueprint(cols: Columns | None = None) -> Any:
    """The layout ``twin replay`` sends: 3-D scene and events left, time series right.

    With ``cols`` the 3-D camera looks at the tether from the side (the -y direction).
    """
    import rerun.blueprint as rrb

    eye = None
    centre = _scene_centre(cols) if cols is not None else None
    if centre is not None:
        mid, span = centre
        span = max(span, 5.0)
        eye = rrb.EyeControls3D(
            position=mid + np.array([-0.2 * span, -1.5 * span, 0.1 * span]),
            look_target=mid,
            eye_up=[0.0, 0.0, 1.0],
        )

    plots = [
        rrb.TimeSeriesView(origin="plots/tension", name="tension at A and B vs predicted (N)"),
        rrb.TimeSeriesView(origin="plots/length", name="tether length vs reference (m)"),
        rrb.TimeSeriesView(origin="plots/heave", name="heave and heave tolerance (m)"),
        rrb.TimeSeriesView(origin="plots/clearance", name="clearance above the sea (m)"),
        rrb.TimeSeriesView(origin="plots/wind", name="wind at the UAV (m/s)"),
        rrb.TimeSeriesView(origin="plots/power", name="power (W)"),
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin="world", name="tether, boat and UAV", eye_controls=eye),
                rrb.TextLogView(origin="events", name="events"),
                row_shares=[3, 1],
            ),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def _times(t: np.ndarray, ticks: np.ndarray) -> list[Any]:
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=t), rr.TimeColumn("tick", sequence=ticks)]


def send(
    cols: Columns, rec: Any, before: Columns | None = None, after: Columns | None = None
) -> dict[str, int]:
    """Send the columns to a Rerun recording stream; returns rows sent per entity.

    ``before``/``after``: the neighbouring files' columns, for a rotated recording.
    """
    import rerun as rr

    sent: dict[str, int] = {}

    def columns(entity: str, t: np.ndarray, ticks: np.ndarray, cols_: Any) -> None:
        if len(t):
            rr.send_columns(entity, indexes=_times(t, ticks), columns=cols_, recording=rec)
            sent[entity] = sent.get(entity, 0) + len(t)

    def series(entity: str, t: np.ndarray, ticks: np.ndarray, values: np.ndarray) -> None:
        name, color = _SERIES[entity]
        rec.log(entity, rr.SeriesLines(names=[name], colors=[color], widths=[1.5]), static=True)
        columns(entity, t, ticks, rr.Scalars.columns(scalars=values))

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    usv, uav, tether, ref, winch, wind = (
        cols.usv,
        cols.uav,
        cols.tether,
        cols.reference,
        cols.winch,
        cols.wind,
    )
    if usv:
        t, k, a = usv["t"], usv["tick"], usv["a"]
        sea_z = usv["sea_surface_z_m"]
        rec.log(
            "world/winch_point",
            rr.Points3D.from_fields(radii=[0.25], colors=[[250, 200, 0]], labels=["A (winch)"]),
            static=True,
        )
        columns("world/winch_point", t, k, rr.Points3D.columns(positions=a))
        hull = np.maximum(a[:, 2] - sea_z, 0.2)
        centers = np.column_stack([a[:, 0], a[:, 1], a[:, 2] - hull / 2])
        rec.log(
            "world/boat",
            rr.Boxes3D.from_fields(colors=[[215, 215, 215]], fill_mode="solid"),
            static=True,
        )
        columns(
            "world/boat",
            t,
            k,
            rr.Boxes3D.columns(
                centers=centers,
                half_sizes=np.column_stack([np.full(len(t), 2.0), np.full(len(t), 0.9), hull / 2]),
            ),
        )
        series("plots/heave/heave", t, k, usv["heave_m"])
        # The sea patch follows the middle of A and B (where the tether hangs).
        mid = a[:, :2].copy()
        if uav:
            idx = np.clip(np.searchsorted(uav["tick"], k), 0, len(uav["tick"]) - 1)
            mid = (a[:, :2] + uav["b"][idx, :2]) / 2
        rec.log(
            "world/sea_surface",
            rr.Boxes3D.from_fields(
                half_sizes=[[record.SEA_PATCH_M / 2, record.SEA_PATCH_M / 2, 0.01]],
                colors=[[30, 90, 200, 90]],
                fill_mode="solid",
            ),
            static=True,
        )
        columns(
            "world/sea_surface",
            t,
            k,
            rr.Boxes3D.columns(centers=np.column_stack([mid, sea_z - 0.01])),
        )
    if uav:
        t, k, b = uav["t"], uav["tick"], uav["b"]
        rec.log(
            "world/uav",
            rr.Points3D.from_fields(radii=[0.5], colors=[[220, 30, 30]], labels=["UAV (B)"]),
            static=True,
        )
        columns("world/uav", t, k, rr.Points3D.columns(positions=b))
        series("plots/power/uav", t, k, uav["electrical_power_w"])
        if wind:
            idx = np.clip(np.searchsorted(wind["tick"], k), 0, len(wind["tick"]) - 1)
            rec.log(
                "world/wind",
                rr.Arrows3D.from_fields(colors=[[20, 170, 200]], radii=[0.15]),
                static=True,
            )
            columns(
                "world/wind",
                t,
                k,
                rr.Arrows3D.columns(origins=b, vectors=wind["v"][idx] * WIND_ARROW_S),
            )
    if cols.setpoint:
        sp = cols.setpoint
        rec.log(
            "world/uav_station",
            rr.Points3D.from_fields(radii=[0.3], colors=[[120, 120, 120]], labels=["station"]),
            static=True,
        )
        columns("world/uav_station", sp["t"], sp["tick"], rr.Points3D.columns(positions=sp["p"]))
    if wind:
        t, k = wind["t"], wind["tick"]
        series("plots/wind/speed", t, k, np.linalg.norm(wind["v"], axis=1))
        series("plots/wind/mean", t, k, wind["mean_speed"])
    if tether:
        t, k = tether["t"], tether["tick"]
        counts = tether["shape_n"]
        rec.log(
            "world/tether/flown",
            rr.LineStrips3D.from_fields(colors=[[255, 140, 0]], radii=[0.05]),
            static=True,
        )
        has = counts > 0  # the shape comes with some ticks only (tether.shape_rate_hz)
        if has.any():
            n_pts = counts[has]
            if len(set(n_pts.tolist())) == 1:
                strips = tether["shape"].reshape(int(has.sum()), int(n_pts[0]), 3)
            else:
                strips = np.split(tether["shape"], np.cumsum(n_pts)[:-1])
            columns("world/tether/flown", t[has], k[has], rr.LineStrips3D.columns(strips=strips))
        rec.log(
            "world/tether/lowest_point",
            rr.Points3D.from_fields(radii=[0.2], colors=[[255, 140, 0]]),
            static=True,
        )
        columns("world/tether/lowest_point", t, k, rr.Points3D.columns(positions=tether["lowest"]))
        series("plots/tension/A", t, k, tether["tension_a_n"])
        series("plots/tension/B", t, k, tether["tension_b_n"])
        series("plots/clearance/clearance", t, k, tether["clearance_m"])
    if ref:
        t, k = ref["t"], ref["tick"]
        series("plots/tension/A_pred", t, k, ref["tension_a_pred_n"])
        series("plots/tension/B_pred", t, k, ref["tension_b_pred_n"])
        series("plots/length/reference", t, k, ref["length_ref_m"])
        series("plots/length/slack", t, k, ref["length_slack_m"])
        series("plots/length/taut", t, k, ref["length_taut_m"])
        series("plots/heave/tolerance_up", t, k, ref["heave_tol_up_m"])
        series("plots/heave/tolerance_down", t, k, -ref["heave_tol_down_m"])
        n = int(tether["shape_n"].max()) if tether and tether["shape_n"].max() > 1 else 24
        rt, rk, shapes = reference_shapes(cols, n=n, before=before, after=after)
        rec.log(
            "world/tether/reference",
            rr.LineStrips3D.from_fields(colors=[[20, 180, 80]], radii=[0.03]),
            static=True,
        )
        columns("world/tether/reference", rt, rk, rr.LineStrips3D.columns(strips=shapes))
    if winch:
        t, k = winch["t"], winch["tick"]
        series("plots/length/paid_out", t, k, winch["length_m"])
        series("plots/power/winch", t, k, winch["motor_power_w"])
    if cols.events:
        t = np.array([e[0] for e in cols.events])
        levels = {msgs.SEVERITY_WARNING: "WARN", msgs.SEVERITY_ERROR: "ERROR"}
        rr_t = [rr.TimeColumn(TIMELINE, duration=t)]
        rr.send_columns(
            "events",
            indexes=rr_t,
            columns=rr.TextLog.columns(
                text=[e[2] for e in cols.events],
                level=[levels.get(e[1], "INFO") for e in cols.events],
            ),
            recording=rec,
        )
        sent["events"] = len(t)
    return sent


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_binary() -> str:
    """The real ``rerun`` executable shipped in rerun-sdk (not the Python shim on PATH)."""
    import rerun_cli

    path = Path(rerun_cli.__file__).with_name("rerun")
    return str(path) if path.exists() else (shutil.which("rerun") or "rerun")


def convert(
    path: str | Path,
    *,
    save: str | Path | None = None,
    connect: str | None = None,
    recording_id: str | None = None,
) -> tuple[Columns, dict[str, int], float]:
    """Load a recording and send it to Rerun (an .rrd file and/or a gRPC URL).

    Returns the (last file's) columns with the message count of all files, rows per entity
    and the wall time it took (s).
    """
    import rerun as rr

    started = time.perf_counter()
    files = record.recording_files(path)
    if not files:
        raise FileNotFoundError(path)
    record.require_mcap(files[0])
    dedup = record.Dedup()
    cols = load_files(files[:1], dedup)
    rid = recording_id or f"{Path(path).stem}"
    rec = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False)
    bp = blueprint(cols)
    sinks = []
    if save is not None:
        Path(save).parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(save)))
    if connect is not None:
        sinks.append(rr.GrpcSink(connect))
    rec.set_sinks(*sinks, default_blueprint=bp)
    run = cols.run
    if run:
        rec.send_recording_name(
            f"{run.get('scenario', '?')} seed {run.get('seed', '?')} ({Path(path).name})"
        )
        epoch = record.epoch_of(run)
        if epoch:
            rec.send_recording_start_time_nanos(epoch)
    # A rotated recording goes one file at a time, with its neighbours for the boundaries.
    sent: dict[str, int] = {}
    messages = 0
    before: Columns | None = None
    for i in range(len(files)):
        after = load_files([files[i + 1]], dedup) if i + 1 < len(files) else None
        messages += cols.messages
        for entity, rows in send(cols, rec, before, after).items():
            sent[entity] = sent.get(entity, 0) + rows
        before, cols = cols, after
    cols = before
    cols.messages = messages
    rec.flush()
    rec.disconnect()
    return cols, sent, time.perf_counter() - started


def web_url(web_port: int, grpc_port: int) -> str:
    """The address of ``--web``'s viewer, already pointed at its gRPC server."""
    return f"http://127.0.0.1:{web_port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc_port}%2Fproxy"


def _interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def serve_web(rrd: Path, web_port: int, grpc_port: int) -> int:
    """Serve ``rrd`` with Rerun's web viewer on loopback until Ctrl-C or SIGTERM.

    ``--serve-web`` only serves (``--web-viewer`` would also open a browser on this host).
    Either signal stops the Rerun server's whole process group, so no port stays bound.
    Returns the server's exit code, or 0 when stopped by a signal.
    """
    cmd = [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port)]
    cmd += ["--web-viewer-port", str(web_port), str(rrd)]
    previous = signal.signal(signal.SIGTERM, _interrupt)
    proc = subprocess.Popen(cmd, start_new_session=True, stdin=subprocess.DEVNULL)
    try:
        print(f"serving the web viewer (loopback only): {web_url(web_port, grpc_port)}")
        print("Ctrl-C to stop", flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)


def _replay(args: argparse.Namespace) -> int:
    src = Path(args.file)
    if not src.exists():
        print(f"twin replay: error: {src}: no such file", file=sys.stderr)
        return 2
    out: Path | None = Path(args.save) if args.save else src.with_suffix(".rrd")
    if args.connect and not args.save:
        out = None
    try:
        cols, sent, wall = convert(src, save=out, connect=args.connect)
    except (OSError, ValueError) as exc:  # not MCAP, unreadable, cannot write the .rrd
        print(f"twin replay: error: {exc}", file=sys.stderr)
        return 2
    rows = sum(sent.values())
    print(
        f"{src}: {cols.messages} messages -> {rows} rows on {len(sent)} entities "
        f"in {wall:.2f} s" + (f", saved {out}" if out else "")
    )
    if args.connect:
        print(f"sent to {args.connect}")
        return 0
    binary = rerun_binary()
    if args.web:
        return serve_web(out, args.web_port, args.grpc_port)
    if args.spawn or (not args.save and _has_display()):
        subprocess.Popen([binary, str(out)], start_new_session=True)
        print(f"opened {out} in the Rerun viewer")
    else:
        print(f"open it with: rerun {out}   (or: twin replay {src} --web)")
    return 0


def add_replay_cli(sub: argparse._SubParsersAction) -> None:
    """``twin replay``."""
    p = sub.add_parser(
        "replay",
        help="show a recording in Rerun (3-D scene, time series, events on sim time)",
        description=(
            "Convert an MCAP recording (all files of a rotated one) to Rerun with a blueprint "
            "made for this twin: a 3-D view (sea surface, boat and winch point, the tether as "
            "flown and the planner's reference tether, the UAV and its station, the wind), "
            "time series (tension at both ends vs predicted, length vs reference, heave and "
            "heave tolerance, clearance, wind, power) and the events, on the sim_time "
            "timeline. Without an option it saves FILE.rrd next to the recording and, when "
            "a display exists (DISPLAY or WAYLAND_DISPLAY), opens it in the native viewer; "
            "on a headless machine it prints how to open it."
        ),
    )
    p.add_argument("file", metavar="FILE.mcap", help="the recording (its first file if rotated)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--save", metavar="OUT.rrd", help="write the Rerun recording here")
    out.add_argument(
        "--web",
        action="store_true",
        help="serve Rerun's web viewer with the recording, bound to 127.0.0.1 only",
    )
    p.add_argument(
        "--connect",
        metavar="URL",
        help="send to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
    )
    p.add_argument(
        "--spawn", action="store_true", help="open the native viewer afterwards (needs a display)"
    )
    p.add_argument("--web-port", type=int, default=9090, help="HTTP port of --web (9090)")
    p.add_argument("--grpc-port", type=int, default=9876, help="gRPC port of --web (9876)")
    p.set_defaults(func=_replay)


# -- Zenoh ----------------------------------------------------------------------------------


def _matcher(patterns: list[str]) -> Any:
    import zenoh

    exprs = [zenoh.KeyExpr(f"x/{p}") for p in patterns]
    return lambda suffix: any(e.intersects(zenoh.KeyExpr(f"x/{suffix}")) for e in exprs)


@dataclass
class PlayOptions:
    """What ``twin play`` was asked for."""

    rate: float = 1.0
    loop: bool = False
    only: list[str] = field(default_factory=list)
    replace: list[str] = field(default_factory=list)
    twin_id: str | None = None
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    start: bool = True
    record: str | None = None
    start_timeout_s: float = 60.0
    verbose: bool = True


@dataclass
class PlayResult:
    """What ``twin play`` did."""

    published: int = 0
    skipped: int = 0
    clocks: int = 0
    wall_s: float = 0.0
    completed: bool = False
    endpoint: str = ""
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    recording: str | None = None


class Player:
    """Publishes a recording onto Zenoh; owns the replacement processes it starts."""

    def __init__(self, path: str | Path, opts: PlayOptions) -> None:
        self.files = record.recording_files(path)
        if not self.files:
            raise FileNotFoundError(path)
        record.require_mcap(self.files[0])
        self.opts = opts
        self.run, text = run_info(self.files[0])
        self.twin_id = opts.twin_id or self.run.get("twin_id") or "default"
        self.lockstep = self.run.get("mode", "lockstep") == "lockstep"
        unknown = [s for s in opts.replace if s not in scenario.SERVICES]
        if unknown:
            raise ValueError(f"--replace: unknown service(s) {unknown}; known {scenario.SERVICES}")
        if opts.loop and opts.replace and self.lockstep:
            raise ValueError("--loop cannot drive a replacement in lockstep (ticks rewind)")
        self._tmp = Path(tempfile.mkdtemp(prefix="twin-play-"))
        self.scenario_path = self._tmp / "scenario.toml"
        self.scenario_path.write_text(text or "", encoding="utf-8")
        self.window = 16
        if text:
            with contextlib.suppress(scenario.ScenarioError):
                self.window = scenario.loads(text, str(self.scenario_path)).run.window
        omit: set[str] = set()
        for s in opts.replace:
            omit |= {*scenario.PROVIDES.get(s, ()), f"ack/{s}", f"health/{s}"}
        self.omit = omit
        self.only = _matcher(opts.only) if opts.only else None
        self.children: dict[str, subprocess.Popen] = {}
        self.recording_path: Path | None = None

    def keep(self, topic: str, payload: bytes) -> bool:
        """Whether a recorded message goes out (derived, replaced and --only filters)."""
        if topic.startswith(record.FOXGLOVE_PREFIX) or topic in self.omit:
            return False
        if self.opts.replace and topic == "events":
            h = record.parse_header(payload)
            if h is not None and h.source in self.opts.replace:
                return False
        if topic == "clock" and self.opts.replace:
            return True  # the replacement steps on it
        return self.only is None or self.only(topic)

    def _command(self, name: str, endpoint: str) -> list[str]:
        run = self.run
        cmd = [sys.executable, "-m", f"services.{name}", "--twin-id", self.twin_id]
        cmd += ["--connect", endpoint, "--scenario", str(self.scenario_path)]
        if run.get("seed"):
            cmd += ["--seed", run["seed"]]
        cmd += ["--clock", "lockstep" if self.lockstep else "realtime"]
        if run.get("rate_hz"):
            cmd += ["--rate", run["rate_hz"]]
        cmd += ["--parent-pid", str(os.getpid())]
        for absent in filter(None, run.get("without", "").split(",")):
            cmd += ["--without", absent]
        return cmd

    def _start(self, endpoint: str) -> list[str]:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        wanted = []
        if self.opts.record:
            name = f"{self.run.get('scenario', 'replay')}-replay"
            self.recording_path = record.resolve_output(self.opts.record, name, self.twin_id)
            cmd = [*self._command("recorder", endpoint), "--record", str(self.recording_path)]
            self.children["recorder"] = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL)
            wanted.append("alive/recorder")
        for name in self.opts.replace:
            cmd = self._command(name, endpoint)
            if self.opts.start:
                self.children[name] = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL)
            else:
                print(f"waiting for {name}; start it with:\n  {' '.join(cmd)}")
            wanted.append(f"alive/{name}")
        return wanted

    def play(self) -> PlayResult:
        """Publish the recording; returns what was done."""
        from twin.bus import Bus, BusConfig, StopFlag, free_port, start_router
        from twin.launch import stop_processes
        from twin.validate import InvalidMessage, decode

        stop = StopFlag()
        result = PlayResult()
        if self.opts.connect:
            bus = Bus(BusConfig(twin_id=self.twin_id, connect=self.opts.connect))
            endpoint = self.opts.connect[0]
        else:
            listen = self.opts.listen or [f"tcp/127.0.0.1:{free_port()}"]
            bus = start_router(listen, twin_id=self.twin_id)
            endpoint = listen[0]
        result.endpoint = endpoint
        started = time.monotonic()
        acks: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        acked = {s: -1 for s in self.opts.replace}
        with bus:
            for s in self.opts.replace:
                bus.subscribe(f"ack/{s}", lambda _s, p: acks.put(p))
            try:
                wanted = self._start(endpoint)
                if self.opts.verbose:
                    replacing = ", ".join(self.opts.replace)
                    print(
                        f"playing {self.files[0]} ({len(self.files)} file(s)) as twin "
                        f"{self.twin_id} on {endpoint}"
                        + (f", replacing {replacing}" if replacing else "")
                    )
                if wanted and not bus.wait_alive(wanted, timeout_s=self.opts.start_timeout_s):
                    raise RuntimeError(f"not up after {self.opts.start_timeout_s} s: {wanted}")
                pubs: dict[str, Any] = {}
                timeout_s = 5.0

                def take_acks(until: int) -> None:
                    deadline = time.monotonic() + timeout_s
                    while not stop and any(v < until for v in acked.values()):
                        try:
                            payload = acks.get(timeout=0.05)
                        except queue.Empty:
                            dead = [n for n, p in self.children.items() if p.poll() is not None]
                            if dead:
                                raise RuntimeError(f"{', '.join(dead)} exited") from None
                            if time.monotonic() > deadline:
                                late = [s for s, v in acked.items() if v < until]
                                raise RuntimeError(f"no ack for tick {until} from {late}") from None
                            continue
                        try:
                            ack = decode(msgs.Ack, payload)
                        except InvalidMessage:
                            continue
                        if ack.service in acked:
                            acked[ack.service] = max(acked[ack.service], ack.tick)
                            deadline = time.monotonic() + timeout_s

                last_tick = -1
                while not stop:
                    t0: int | None = None
                    wall0 = time.monotonic()
                    for topic, log_time, payload in iter_payloads(self.files):
                        if stop:
                            break
                        if not self.keep(topic, payload):
                            result.skipped += 1
                            continue
                        if t0 is None:
                            t0 = log_time
                        if self.opts.rate > 0:
                            target = wall0 + (log_time - t0) / 1e9 / self.opts.rate
                            while not stop and (dt := target - time.monotonic()) > 0:
                                time.sleep(min(dt, 0.05))
                        if topic == "clock" and self.lockstep and self.opts.replace:
                            try:
                                clock = decode(msgs.Clock, payload)
                            except InvalidMessage:  # damaged: the replacement cannot step on it
                                result.skipped += 1
                                continue
                            take_acks(clock.tick - self.window)
                            last_tick = clock.tick
                            result.clocks += 1
                        pub = pubs.get(topic)
                        if pub is None:
                            pub = pubs[topic] = bus.publisher(topic)
                        pub.put(payload)
                        result.published += 1
                    if not self.opts.loop:
                        break
                if self.lockstep and self.opts.replace and last_tick >= 0 and not stop:
                    take_acks(last_tick)
                result.completed = not stop or self.opts.loop  # Ctrl-C ends a loop
            finally:
                result.exit_codes = stop_processes(self.children, 5.0)
                result.wall_s = time.monotonic() - started
        shutil.rmtree(self._tmp, ignore_errors=True)
        result.recording = str(self.recording_path) if self.recording_path else None
        return result


def _play(args: argparse.Namespace) -> int:
    opts = PlayOptions(
        rate=args.rate,
        loop=args.loop,
        only=[k for item in args.only for k in item.split(",") if k],
        replace=args.replace,
        twin_id=args.twin_id,
        connect=args.connect,
        listen=args.listen,
        start=not args.no_start,
        record=args.record,
        start_timeout_s=args.start_timeout,
    )
    try:
        player = Player(args.file, opts)
        result = player.play()
    except (OSError, ValueError, RuntimeError) as exc:
        print(f"twin play: error: {exc}", file=sys.stderr)
        return 1
    print(
        f"published {result.published} messages ({result.skipped} left out) in "
        f"{result.wall_s:.2f} s" + (f"; recorded to {result.recording}" if result.recording else "")
    )
    bad = {n: c for n, c in result.exit_codes.items() if c not in (0, None)}
    if bad:
        print(f"exit codes: {bad}", file=sys.stderr)
    return 0 if result.completed and not bad else 1


def add_play_cli(sub: argparse._SubParsersAction) -> None:
    """``twin play``."""
    p = sub.add_parser(
        "play",
        help="publish a recording back onto Zenoh (optionally replacing a service)",
        description=(
            "Publish every recorded message (not the derived Foxglove channels) onto Zenoh "
            "with its recorded timing: sim time, scaled by --rate (0: as fast as possible). "
            "It hosts a router on a free loopback port unless --connect is given. "
            "--replace SERVICE leaves that service's keys, acks, health and events out and "
            "starts a fresh process of it from this checkout (with the recorded scenario, "
            "seed and rate); for a lockstep recording the recorded clock is held back until "
            "the fresh service has acknowledged, so it steps on exactly the recorded inputs. "
            "--record PATH records the replay (e.g. to compare the new service's output)."
        ),
    )
    p.add_argument("file", metavar="FILE.mcap", help="the recording (its first file if rotated)")
    p.add_argument(
        "--rate",
        type=float,
        default=1.0,
        metavar="X",
        help="speed factor (1: real time; 0: as fast as possible)",
    )
    p.add_argument("--loop", action="store_true", help="start over at the end (until Ctrl-C)")
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="KEYS",
        help="publish only these keys (comma-separated Zenoh patterns, e.g. 'tether/*,uav/state')",
    )
    p.add_argument(
        "--replace",
        action="append",
        default=[],
        metavar="SERVICE",
        help=f"run a fresh SERVICE instead of its recorded output ({', '.join(scenario.SERVICES)})",
    )
    p.add_argument(
        "--no-start", action="store_true", help="do not start the replacement: wait for yours"
    )
    p.add_argument("--record", metavar="PATH", help="record the replay to this .mcap or directory")
    p.add_argument(
        "--start-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="wall time to wait for the replacement and recorder to come up (default 60)",
    )
    p.add_argument("--twin-id", help="namespace to publish under (default: the recorded one)")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="join an existing Zenoh network (e.g. tcp/127.0.0.1:7447) instead of hosting one",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint of the router it hosts (default tcp/127.0.0.1:<free port>)",
    )
    p.set_defaults(func=_play)
