"""Decoded twin messages -> Rerun: the one code path of ``twin replay`` and ``twin viewer``.

Both turn batches of decoded messages into :class:`Columns` (:func:`columns_of`) and send
them with :func:`send` (one ``send_columns`` call per entity), after :func:`log_styles`
(colours, widths, labels: static, once per stream), with the layout of
:func:`twin.viewers.layout.blueprint`. ``twin replay`` makes one batch per recorded file, the
live viewer one per fraction of a second of wall time; the entity paths, timelines
(``sim_time``, ``tick``) and blueprint are the same. The Rerun program they send to is started
by :mod:`twin.viewers.rerun_process`.

Widths and point sizes are in ui points (scale-independent): a 1 px tether in a 60 m frame
was invisible. The wind arrow is :data:`twin.recording.WIND_ARROW_M_PER_MPS` long per m/s, as in
the recording's Foxglove scene.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError

from twin import recording
from twin.contract import msgs
from twin.physics import catenary_elastic

APP_ID = "tethertwin"
TIMELINE = "sim_time"

WANTED = {
    "usv/state": msgs.UsvState,
    "env/wind": msgs.WindState,
    "winch/state": msgs.WinchState,
    "tether/state": msgs.TetherState,
    "uav/state": msgs.UavState,
    "uav/setpoint": msgs.UavSetpoint,
    "planner/reference": msgs.PlannerReference,
    "power/state": msgs.PowerState,
    "events": msgs.Event,
}
"""The keys shown, and their message types."""

# -- messages -> columns --------------------------------------------------------------------


@dataclass
class Columns:
    """A batch of decoded messages: per key, numpy arrays of the fields shown."""

    usv: dict[str, np.ndarray] = field(default_factory=dict)
    wind: dict[str, np.ndarray] = field(default_factory=dict)
    winch: dict[str, np.ndarray] = field(default_factory=dict)
    tether: dict[str, np.ndarray] = field(default_factory=dict)
    uav: dict[str, np.ndarray] = field(default_factory=dict)
    setpoint: dict[str, np.ndarray] = field(default_factory=dict)
    reference: dict[str, np.ndarray] = field(default_factory=dict)
    power: dict[str, np.ndarray] = field(default_factory=dict)
    #: (sim time s, tick, severity, service, text)
    events: list[tuple[float, int, int, str, str]] = field(default_factory=list)
    run: dict[str, str] = field(default_factory=dict)
    messages: int = 0


def decoded(cls: type, payloads: Iterable[bytes]) -> list[Any]:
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
        if m.HasField("header") and recording.plausible_time(m.header.sim_time_s):
            out.append(m)
    return sorted(out, key=lambda m: (m.header.sim_time_s, m.header.tick))


def _vec(items: list[Any], attr: str) -> np.ndarray:
    out = np.array([(v.x, v.y, v.z) for v in (getattr(m, attr) for m in items)], dtype=float)
    return out.reshape(-1, 3)


def _scalars(items: list[Any], *names: str) -> dict[str, np.ndarray]:
    return {n: np.fromiter((getattr(m, n) for m in items), float, len(items)) for n in names}


def _base(items: list[Any]) -> dict[str, np.ndarray]:
    return {
        "t": np.fromiter((m.header.sim_time_s for m in items), float, len(items)),
        "tick": np.fromiter((m.header.tick for m in items), np.int64, len(items)),
    }


_NEGATIVE_ZERO = re.compile(r"-(0\.0+)(?![0-9])")


def event_line(kind: str, text: str) -> str:
    """An event as one line: the kind only where the text does not already say it, and no
    "-0.00" (a rounded negative zero)."""
    text = _NEGATIVE_ZERO.sub(r"\1", text)
    if not kind or kind.lower() in text.partition(":")[0].lower():
        return text or kind
    return f"{kind}: {text}" if text else kind


def columns_of(by_key: dict[str, list[Any]], run: dict[str, str] | None = None) -> Columns:
    """The columns of decoded messages (``by_key``: key -> messages in tick order)."""
    cols = Columns(run=run or {})
    if items := by_key.get("usv/state"):
        cols.usv = {
            **_base(items),
            "a": _vec(items, "winch_point"),
            **_scalars(items, "heave_m", "sea_surface_z_m"),
        }
    if items := by_key.get("env/wind"):
        cols.wind = {**_base(items), "v": _vec(items, "velocity"), **_scalars(items, "mean_speed")}
    if items := by_key.get("winch/state"):
        cols.winch = {
            **_base(items),
            **_scalars(items, "length_m", "length_ref_m", "tension_n", "motor_power_w"),
        }
    if items := by_key.get("tether/state"):
        cols.tether = {
            **_base(items),
            **_scalars(
                items,
                "tension_a_n",
                "tension_b_n",
                "min_segment_tension_n",
                "clearance_m",
                "length_m",
            ),
            "lowest": _vec(items, "lowest_point"),
            "regime": np.fromiter((m.regime for m in items), np.int64, len(items)),
            "shape_n": np.fromiter((len(m.shape) for m in items), np.int64, len(items)),
            "shape": np.array(
                [(p.x, p.y, p.z) for m in items for p in m.shape], dtype=float
            ).reshape(-1, 3),
        }
    if items := by_key.get("uav/state"):
        cols.uav = {
            **_base(items),
            "b": _vec(items, "position"),
            **_scalars(items, "electrical_power_w", "thrust_n"),
        }
    if items := by_key.get("uav/setpoint"):
        cols.setpoint = {**_base(items), "p": _vec(items, "position")}
    if items := by_key.get("planner/reference"):
        cols.reference = {
            **_base(items),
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
    if items := by_key.get("power/state"):
        cols.power = {
            **_base(items),
            **_scalars(
                items,
                "v_uav_v",
                "supply_v",
                "p_supply_w",
                "line_loss_w",
                "conductor_temp_c",
            ),
        }
    for ev in by_key.get("events", ()):
        who = ev.service or ev.header.source or "unknown"
        line = event_line(ev.kind, ev.text)
        cols.events.append((ev.header.sim_time_s, ev.header.tick, ev.severity, who, line))
    return cols


def first_event_s(cols: Columns) -> float | None:
    """Sim time of the first warning or error (what ``twin replay`` points the user at)."""
    times = [e[0] for e in cols.events if e[2] >= msgs.SEVERITY_WARNING]
    return min(times) if times else None


def _merged(key: str, *tables: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Ticks and ``key`` of several batches' tables, in tick order (stable)."""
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
    ``before``/``after``: the neighbouring batches (files of a rotated recording, or the live
    viewer's previous batch), where the A or B a reference was computed from may sit.
    """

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
    pts, _low = catenary_elastic.shape(dx[ok], dy[ok], length[ok], n=n)
    a, b = a[ok], b[ok]
    horiz = b[:, :2] - a[:, :2]
    norm = np.hypot(horiz[:, 0], horiz[:, 1])
    u = np.where(norm[:, None] > 1e-9, horiz / np.maximum(norm, 1e-12)[:, None], [1.0, 0.0])
    world = np.empty((len(a), n, 3))
    world[..., 0] = a[:, None, 0] + pts[..., 0] * u[:, None, 0]
    world[..., 1] = a[:, None, 1] + pts[..., 0] * u[:, None, 1]
    world[..., 2] = a[:, None, 2] + pts[..., 1]
    return ref["t"][ok], ref["tick"][ok], world


# -- styles ---------------------------------------------------------------------------------

_SERIES = {
    # entity: (name with unit, colour)
    "plots/tension/A": ("T_A (N)", [255, 140, 0]),
    "plots/tension/B": ("T_B (N)", [220, 30, 30]),
    "plots/tension/least": ("least along the line (N)", [140, 60, 200]),
    "plots/tension/A_pred": ("T_A planned (N)", [255, 200, 120]),
    "plots/tension/B_pred": ("T_B planned (N)", [250, 130, 130]),
    "plots/length/paid_out": ("paid out (m)", [30, 120, 220]),
    "plots/length/reference": ("reference (m)", [20, 180, 80]),
    "plots/length/slack": ("slack (m)", [160, 160, 160]),
    "plots/length/taut": ("taut (m)", [90, 90, 90]),
    "plots/heave/heave": ("heave (m)", [30, 120, 220]),
    "plots/heave/tolerance_up": ("up tol. (m)", [20, 180, 80]),
    "plots/heave/tolerance_down": ("-down tol. (m)", [220, 30, 30]),
    "plots/clearance/clearance": ("clearance (m)", [30, 120, 220]),
    "plots/wind/speed": ("at UAV (m/s)", [20, 170, 200]),
    "plots/wind/mean": ("mean (m/s)", [100, 100, 100]),
    "plots/power/uav": ("UAV (W)", [220, 30, 30]),
    "plots/power/winch": ("winch (W)", [30, 120, 220]),
    "plots/power/supply": ("from the supply (W)", [120, 60, 20]),
    "plots/power/line_loss": ("line loss I²R (W)", [250, 160, 30]),
    "plots/voltage/uav": ("at the UAV (V)", [220, 30, 30]),
    "plots/voltage/supply": ("supply at the winch (V)", [30, 120, 220]),
    "plots/conductor/temperature": ("conductor (C)", [250, 120, 30]),
}

_REGIME_COLOURS = {
    # regime -> colour of the flown tether: orange in the operating region, red when it is
    # taut or touches the sea, yellow when it dips below the winch point.
    msgs.TETHER_REGIME_SEMI_SLACK: [255, 140, 0, 220],
    msgs.TETHER_REGIME_SLACK: [240, 210, 40, 220],
    msgs.TETHER_REGIME_TAUT: [230, 0, 0, 255],
    msgs.TETHER_REGIME_FOULED: [230, 0, 0, 255],
}
_OTHER_REGIME = [150, 150, 150, 220]

_LEVEL = {msgs.SEVERITY_WARNING: "WARN", msgs.SEVERITY_ERROR: "ERROR"}
_ERROR_KINDS = {"fouled"}
"""Event kinds shown as errors whatever severity they came with: a foul loses the UAV."""


def level_of(severity: int, kind_line: str) -> str:
    """The Rerun text-log level of an event (its severity; a foul is always an error)."""
    if severity == msgs.SEVERITY_ERROR or any(k in kind_line for k in _ERROR_KINDS):
        return "ERROR"
    return _LEVEL.get(severity, "INFO")


def _pt(x: float) -> float:
    """A radius in ui points (scale-independent), as Rerun wants it: negative."""
    return -abs(x)


def log_styles(rec: Any) -> None:
    """The static part of every entity (colour, width, label): once per stream."""
    import rerun as rr

    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    static = {
        "world/winch_point": rr.Points3D.from_fields(
            radii=[_pt(5)], colors=[[250, 200, 0]], labels=["A"]
        ),
        "world/boat": rr.Boxes3D.from_fields(colors=[[215, 215, 215]], fill_mode="solid"),
        "world/sea_surface": rr.Boxes3D.from_fields(
            half_sizes=[[recording.SEA_PATCH_M / 2, recording.SEA_PATCH_M / 2, 0.01]],
            colors=[[30, 90, 200, 90]],
            fill_mode="solid",
        ),
        # The UAV is labelled, its station is not: the two labels printed over each other.
        "world/uav": rr.Points3D.from_fields(
            radii=[_pt(7)], colors=[[220, 30, 30]], labels=["UAV (B)"]
        ),
        "world/uav_station": rr.Points3D.from_fields(radii=[_pt(4)], colors=[[120, 120, 120]]),
        "world/wind": rr.Arrows3D.from_fields(colors=[[20, 170, 200]], radii=[_pt(2)]),
        "world/tether/flown": rr.LineStrips3D.from_fields(radii=[_pt(3.5)]),
        "world/tether/lowest_point": rr.Points3D.from_fields(
            radii=[_pt(4)], colors=[[255, 140, 0]]
        ),
        # Thinner and brighter than the flown tether, so it shows where they coincide.
        "world/tether/reference": rr.LineStrips3D.from_fields(
            colors=[[0, 230, 90]], radii=[_pt(1.5)]
        ),
    }
    for entity, arch in static.items():
        rec.log(entity, arch, static=True)
    for entity, (name, color) in _SERIES.items():
        rec.log(entity, rr.SeriesLines(names=[name], colors=[color], widths=[1.5]), static=True)


# -- columns -> Rerun -----------------------------------------------------------------------


def _times(t: np.ndarray, ticks: np.ndarray) -> list[Any]:
    import rerun as rr

    return [rr.TimeColumn(TIMELINE, duration=t), rr.TimeColumn("tick", sequence=ticks)]


def _at(table: dict[str, np.ndarray], ticks: np.ndarray, key: str) -> np.ndarray:
    """``table[key]`` at the sample of each tick (or the next one there is)."""
    idx = np.clip(np.searchsorted(table["tick"], ticks), 0, len(table["tick"]) - 1)
    return table[key][idx]


def _strips(tether: dict[str, np.ndarray], has: np.ndarray) -> Any:
    n_pts = tether["shape_n"][has]
    if len(set(n_pts.tolist())) == 1:
        return tether["shape"].reshape(int(has.sum()), int(n_pts[0]), 3)
    return np.split(tether["shape"], np.cumsum(n_pts)[:-1])


def send(
    cols: Columns, rec: Any, before: Columns | None = None, after: Columns | None = None
) -> dict[str, int]:
    """Send one batch of columns to a Rerun stream (styles: :func:`log_styles`); returns
    rows sent per entity. ``before``/``after``: the neighbouring batches (see
    :func:`reference_shapes`)."""
    import rerun as rr

    sent: dict[str, int] = {}

    def columns(entity: str, t: np.ndarray, ticks: np.ndarray, cols_: Any) -> None:
        if len(t):
            rr.send_columns(entity, indexes=_times(t, ticks), columns=cols_, recording=rec)
            sent[entity] = sent.get(entity, 0) + len(t)

    def series(entity: str, table: dict[str, np.ndarray], values: np.ndarray) -> None:
        columns(entity, table["t"], table["tick"], rr.Scalars.columns(scalars=values))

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
        columns("world/winch_point", t, k, rr.Points3D.columns(positions=a))
        hull = np.maximum(a[:, 2] - sea_z, 0.2)
        centres = np.column_stack([a[:, 0], a[:, 1], a[:, 2] - hull / 2])
        halves = np.column_stack([np.full(len(t), 2.0), np.full(len(t), 0.9), hull / 2])
        columns("world/boat", t, k, rr.Boxes3D.columns(centers=centres, half_sizes=halves))
        series("plots/heave/heave", usv, usv["heave_m"])
        # The sea patch follows the middle of A and B (where the tether hangs).
        mid = (a[:, :2] + _at(uav, k, "b")[:, :2]) / 2 if uav else a[:, :2]
        sea = np.column_stack([mid, sea_z - 0.01])
        columns("world/sea_surface", t, k, rr.Boxes3D.columns(centers=sea))
    if uav:
        t, k, b = uav["t"], uav["tick"], uav["b"]
        columns("world/uav", t, k, rr.Points3D.columns(positions=b))
        series("plots/power/uav", uav, uav["electrical_power_w"])
        if wind:
            arrows = _at(wind, k, "v") * recording.WIND_ARROW_M_PER_MPS
            columns("world/wind", t, k, rr.Arrows3D.columns(origins=b, vectors=arrows))
    if cols.setpoint:
        sp = cols.setpoint
        columns("world/uav_station", sp["t"], sp["tick"], rr.Points3D.columns(positions=sp["p"]))
    if wind:
        series("plots/wind/speed", wind, np.linalg.norm(wind["v"], axis=1))
        series("plots/wind/mean", wind, wind["mean_speed"])
    if tether:
        t, k = tether["t"], tether["tick"]
        has = tether["shape_n"] > 0  # the shape comes with some ticks only (shape_rate_hz)
        if has.any():
            colours = [_REGIME_COLOURS.get(int(r), _OTHER_REGIME) for r in tether["regime"][has]]
            strips = rr.LineStrips3D.columns(strips=_strips(tether, has), colors=colours)
            columns("world/tether/flown", t[has], k[has], strips)
        lowest = rr.Points3D.columns(positions=tether["lowest"])
        columns("world/tether/lowest_point", t, k, lowest)
        series("plots/tension/A", tether, tether["tension_a_n"])
        series("plots/tension/B", tether, tether["tension_b_n"])
        series("plots/tension/least", tether, tether["min_segment_tension_n"])
        series("plots/clearance/clearance", tether, tether["clearance_m"])
    if ref:
        series("plots/tension/A_pred", ref, ref["tension_a_pred_n"])
        series("plots/tension/B_pred", ref, ref["tension_b_pred_n"])
        series("plots/length/reference", ref, ref["length_ref_m"])
        series("plots/length/slack", ref, ref["length_slack_m"])
        series("plots/length/taut", ref, ref["length_taut_m"])
        series("plots/heave/tolerance_up", ref, ref["heave_tol_up_m"])
        series("plots/heave/tolerance_down", ref, -ref["heave_tol_down_m"])
        n = int(tether["shape_n"].max()) if tether and tether["shape_n"].max() > 1 else 24
        rt, rk, shapes = reference_shapes(cols, n=n, before=before, after=after)
        columns("world/tether/reference", rt, rk, rr.LineStrips3D.columns(strips=shapes))
    if winch:
        series("plots/length/paid_out", winch, winch["length_m"])
        series("plots/power/winch", winch, winch["motor_power_w"])
    if power := cols.power:
        series("plots/power/supply", power, power["p_supply_w"])
        series("plots/power/line_loss", power, power["line_loss_w"])
        series("plots/voltage/uav", power, power["v_uav_v"])
        series("plots/voltage/supply", power, power["supply_v"])
        series("plots/conductor/temperature", power, power["conductor_temp_c"])
    _send_events(cols.events, rec, sent)
    return sent


def _send_events(
    events: list[tuple[float, int, int, str, str]], rec: Any, sent: dict[str, int]
) -> None:
    """Events as text logs at ``events/<service>``, on both timelines."""
    import rerun as rr

    for who in sorted({e[3] for e in events}):
        mine = [e for e in events if e[3] == who]
        entity = f"events/{_path_part(who)}"
        rr.send_columns(
            entity,
            indexes=_times(np.array([e[0] for e in mine]), np.array([e[1] for e in mine])),
            columns=rr.TextLog.columns(
                text=[e[4] for e in mine], level=[level_of(e[2], e[4]) for e in mine]
            ),
            recording=rec,
        )
        sent[entity] = sent.get(entity, 0) + len(mine)


def _path_part(name: str) -> str:
    """A service name as one entity-path part (``uav#1`` -> ``uav_1``)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", name) or "unknown"
