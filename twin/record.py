"""MCAP recording of a twin: the writer behind ``services/recorder.py``, and file scanning.

A recording holds every message published under ``tethertwin/<twin-id>/`` exactly as it was
received (the payload bytes are never decoded and re-encoded), one MCAP channel per key:

- topic = the key suffix (``tether/state``, ``ack/winch``, ...), message encoding
  ``protobuf``, schema = the full ``FileDescriptorSet`` of ``tethertwin.proto`` named after
  the message (``tethertwin.v1.TetherState``), zstd-compressed chunks;
- log_time = publish_time = the run's start epoch (ns, wall clock when recording began) plus
  the message's own sim time (``header.sim_time_s``), so viewers show sim time on a wall-clock
  axis and a recording is ordered the way the twin experienced it; the MCAP ``sequence`` is
  ``header.seq`` (mod 2^32);
- metadata ``tethertwin.run`` (scenario, seed, mode, rate, twin id, versions, git revision,
  start epoch) at the start of every file, ``tethertwin.recorder`` (per-key received, written,
  sequence gaps, why the recording ended) at its end, and the scenario TOML as an attachment;
- derived Foxglove well-known messages for 3-D (see :class:`Foxglove3D`), so Foxglove and
  ``rerun FILE.mcap`` show the scene as it is.

Crash safety: the open chunk is closed and written out every ``flush_s`` (0.2 s by default),
so a SIGKILLed recorder loses at most that much; the file then lacks its summary and index
but reads with :func:`scan` (``twin info``) and is made whole by :func:`recover`
(``twin recover``). Long runs rotate into numbered files (``rotate_s`` of sim time each).
"""

from __future__ import annotations

import bisect
import contextlib
import functools
import io
import json
import math
import os
import platform
import struct
import subprocess
import tempfile
import time
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from foxglove_schemas_protobuf.ArrowPrimitive_pb2 import ArrowPrimitive
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
from google.protobuf.message import DecodeError, Message
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    Footer,
    MessageIndex,
    Metadata,
    Schema,
    Statistics,
)
from mcap.records import Header as McapHeader
from mcap.records import Message as McapMessage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from twin import __version__, msgs, scenario

RUN_METADATA = "tethertwin.run"
RECORDER_METADATA = "tethertwin.recorder"
RECOVERED_METADATA = "tethertwin.recovered"
PROFILE = ""  # protobuf has no MCAP profile of its own
#: Prefix of the derived (non-twin) topics; ``twin play`` never publishes them.
FOXGLOVE_PREFIX = "foxglove/"
TOPIC_TRANSFORMS = "foxglove/transforms"
"""Prefix of the transform channels: one a child frame (``foxglove/transforms/uav``), so each
channel's log times only go forward (one publisher feeds each)."""
TOPIC_SCENE = "foxglove/scene"
TOPIC_TETHER_POINTS = "foxglove/tether_points"
TOPIC_LOG = "foxglove/log"
FLUSH_S = 0.2
#: Default rate (sim time) of the derived Foxglove scene and tether point cloud: a scene is
#: ~1.5 kB, at 50 Hz it would outweigh the twin's own data.
SCENE_HZ = 10.0
CHUNK_BYTES = 512 * 1024
MAX_SIM_S = 1e9
"""Largest header sim time taken as a time (s, ~32 years): a log time stays in uint64 and a
forged far-future stamp cannot move the recording's clock."""


# -- headers without decoding the message ---------------------------------------------------


def _varint(buf: bytes, i: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        b = buf[i]
        i += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, i
        shift += 7
        if shift > 63:
            raise ValueError("varint too long")


def _header_span(payload: bytes) -> tuple[int, int] | None:
    """Byte range of field 1 (the Header) of a serialised tethertwin message, or None."""
    i, n = 0, len(payload)
    while i < n:
        tag, i = _varint(payload, i)
        number, wire = tag >> 3, tag & 7
        if wire == 0:
            _, i = _varint(payload, i)
        elif wire == 1:
            i += 8
        elif wire == 2:
            length, i = _varint(payload, i)
            if number == 1:
                return (i, i + length) if i + length <= n else None
            i += length
        elif wire == 5:
            i += 4
        else:
            return None
    return None


def parse_header(payload: bytes) -> msgs.Header | None:
    """The ``Header`` (field 1) of any tethertwin message, parsing nothing else; None if absent.

    About 0.6 us a message, against several for a full decode of a TetherState: this is what
    lets the recorder stamp every message with its sim time at tens of thousands a second.
    """
    try:
        if len(payload) > 1 and payload[0] == 0x0A and payload[1] < 0x80:  # the usual layout
            start, end = 2, 2 + payload[1]
            if end > len(payload):
                return None
        else:
            span = _header_span(payload)
            if span is None:
                return None
            start, end = span
        return msgs.Header.FromString(payload[start:end])
    except (IndexError, ValueError, DecodeError):
        return None


def plausible_time(sim_time_s: float) -> bool:
    """Whether a header's sim time can stamp a message (finite, >= 0, <= MAX_SIM_S)."""
    return 0.0 <= sim_time_s <= MAX_SIM_S  # False for NaN


# -- run description ------------------------------------------------------------------------


def _version(dist: str) -> str:
    try:
        return importlib_metadata.version(dist)
    except importlib_metadata.PackageNotFoundError:
        return "unknown"


def git_revision(start: Path | None = None) -> str:
    """``git rev-parse HEAD`` of the checkout tethertwin runs from (+ "-dirty"), or ""."""
    where = start or Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "-C", str(where), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=2.0,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(where), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=2.0,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""
    return rev + ("-dirty" if dirty else "")


def run_metadata(
    *,
    scenario_name: str = "",
    scenario_path: str = "",
    scenario_digest: str = "",
    seed: int | None = None,
    mode: str = "",
    rate_hz: float | None = None,
    duration_s: float | None = None,
    twin_id: str = "default",
    without: Iterable[str] = (),
    start_epoch_ns: int = 0,
) -> dict[str, str]:
    """The ``tethertwin.run`` metadata record: what a run was and what it ran on."""
    return {
        "scenario": scenario_name,
        "scenario_path": scenario_path,
        "scenario_digest": scenario_digest,
        "seed": "" if seed is None else str(seed),
        "mode": mode,
        "rate_hz": "" if rate_hz is None else repr(float(rate_hz)),
        "duration_s": "" if duration_s is None else repr(float(duration_s)),
        "twin_id": twin_id,
        "without": ",".join(without),
        "start_epoch_ns": str(start_epoch_ns),
        "started_utc": datetime.fromtimestamp(start_epoch_ns / 1e9, UTC).isoformat(),
        "tethertwin_version": __version__,
        "zenoh_version": _version("eclipse-zenoh"),
        "mcap_version": _version("mcap"),
        "protobuf_version": _version("protobuf"),
        "python_version": platform.python_version(),
        "git_revision": git_revision(),
        "host": platform.node(),
    }


def default_file(directory: str | Path, scenario_name: str, twin_id: str = "default") -> Path:
    """A fresh file name in ``directory``: ``<scenario>-<twin>-<UTC yyyymmdd-hhmmss>.mcap``."""
    directory = Path(directory)
    stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
    stem = f"{scenario_name}-{twin_id}-{stamp}"
    path = directory / f"{stem}.mcap"
    n = 1
    while path.exists():
        path = directory / f"{stem}-{n}.mcap"
        n += 1
    return path


def resolve_output(record: str | Path, scenario_name: str, twin_id: str = "default") -> Path:
    """``--record PATH``: a ``.mcap`` file as given, anything else a directory for a new file."""
    path = Path(record)
    if path.suffix == ".mcap":
        return path
    return default_file(path, scenario_name, twin_id)


def segment_path(first: Path, index: int) -> Path:
    """File ``index`` of a rotated recording: the first as given, then ``<stem>.001.mcap``..."""
    first = Path(first)
    return first if index == 0 else first.with_name(f"{first.stem}.{index:03d}{first.suffix}")


def recording_files(first: str | Path) -> list[Path]:
    """The files of a (possibly rotated) recording, in order, starting from its first file."""
    first = Path(first)
    files = [first] if first.exists() else []
    index = 1
    while segment_path(first, index).exists():
        files.append(segment_path(first, index))
        index += 1
    return files


def epoch_of(run: dict[str, str]) -> int:
    """The ``start_epoch_ns`` of a ``tethertwin.run`` record (0 if absent or damaged)."""
    value = run.get("start_epoch_ns", "")
    return int(value) if value.isdigit() and len(value) < 20 else 0


def recording_epoch_ns(first: str | Path) -> int | None:
    """The ``start_epoch_ns`` of a recording's first file (None if it has none or is unreadable)."""
    try:
        reader = FastReader(first)
        next(reader.messages(), None)
    except (OSError, ValueError):
        return None
    return epoch_of(_merged_meta(reader.metadata, RUN_METADATA)) or None


def next_segment(first: str | Path) -> int:
    """The index of the first segment file of the recording that does not exist yet."""
    index = 0
    while segment_path(first, index).exists():
        index += 1
    return index


def remove_segments(first: str | Path, start: int = 1) -> list[Path]:
    """Delete segment files ``start``, ``start + 1``, ... of a recording (before overwriting
    it, so an old run's later segments are not read as part of the new one)."""
    removed = []
    index = start
    while (path := segment_path(first, index)).exists():
        path.unlink()
        removed.append(path)
        index += 1
    return removed


class RecordingTargetError(ValueError):
    """A recording cannot be written where it was asked for (the message is one line)."""


def _check_writable(directory: Path) -> None:
    """Raise RecordingTargetError unless a file can be created in ``directory`` (or in the
    nearest existing parent, when it is yet to be made)."""
    probe = directory
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise RecordingTargetError(f"cannot record in {directory}: {probe} is not a directory")
    try:
        with tempfile.TemporaryFile(dir=probe):
            pass
    except OSError as exc:
        raise RecordingTargetError(f"cannot record in {directory}: {exc.strerror or exc}") from None


def check_target(path: str | Path, overwrite: bool = False) -> None:
    """Check, before a run starts, that a recording can be written at ``path``.

    ``path`` is what ``--record`` takes: a ``.mcap`` file, or a directory (made if missing)
    for a fresh file. Raises :class:`RecordingTargetError` with a one-line reason for a
    directory that cannot be written (read-only, no permission), a path that is neither a
    directory nor a regular ``.mcap`` file (``/dev/null``, ``/etc/passwd``, a directory
    named ``X.mcap``), and a ``.mcap`` file that exists unless ``overwrite``.
    """
    path = Path(path)
    if path.suffix != ".mcap":
        if path.exists() and not path.is_dir():
            raise RecordingTargetError(
                f"cannot record to {path}: it is neither a directory nor a .mcap file"
            )
        _check_writable(path)
        return
    if path.is_dir():
        raise RecordingTargetError(f"cannot record to {path}: it is a directory")
    if path.exists() or path.is_symlink():
        if not path.is_file():
            raise RecordingTargetError(f"cannot record to {path}: not a regular file")
        if not overwrite:
            raise RecordingTargetError(
                f"cannot record to {path}: the file exists (--overwrite replaces it)"
            )
    _check_writable(path.parent)


# -- per-key bookkeeping --------------------------------------------------------------------


@dataclass
class SeqStats:
    """Sequence accounting of one publisher on one key (``header.seq``)."""

    messages: int = 0
    gaps: int = 0
    repeats: int = 0
    first_seq: int = -1
    last_seq: int = -1

    def see(self, seq: int) -> int:
        """Count ``seq``; returns how many messages its gap says were lost (0 if none)."""
        self.messages += 1
        lost = 0
        if self.last_seq < 0:
            self.first_seq = seq
        elif seq <= self.last_seq:
            self.repeats += 1
        else:
            lost = seq - self.last_seq - 1
            self.gaps += lost
        self.last_seq = max(self.last_seq, seq)
        return lost


@dataclass
class KeyStats:
    """One key as the recorder saw it: messages, headerless ones, sequences per source."""

    received: int = 0
    written: int = 0
    no_header: int = 0
    bad_time: int = 0
    sources: dict[str, SeqStats] = field(default_factory=dict)

    @property
    def dropped(self) -> int:
        """Messages lost in transit: the sequence gaps of all publishers on this key."""
        return sum(s.gaps for s in self.sources.values())

    def as_dict(self) -> dict[str, Any]:
        """Plain data for metadata and JSON."""
        return {
            "received": self.received,
            "written": self.written,
            "dropped": self.dropped,
            "no_header": self.no_header,
            "bad_time": self.bad_time,
            "sources": {k: asdict(v) for k, v in sorted(self.sources.items())},
        }


# -- Foxglove well-known messages derived from the twin's ------------------------------------


def _quat_rpy(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of ZYX roll/pitch/yaw."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def _quat_x_to(vx: float, vy: float, vz: float) -> tuple[float, float, float, float]:
    """Quaternion turning +x onto the direction (vx, vy, vz) (identity for a zero vector)."""
    n = math.sqrt(vx * vx + vy * vy + vz * vz)
    if n < 1e-12:
        return (0.0, 0.0, 0.0, 1.0)
    vx, vy, vz = vx / n, vy / n, vz / n
    # half-way quaternion between +x and v: axis = x cross v, w = 1 + x.v
    w = 1.0 + vx
    if w < 1e-9:  # v points along -x: half a turn about z
        return (0.0, 0.0, 1.0, 0.0)
    qx, qy, qz = 0.0, -vz, vy
    s = math.sqrt(w * w + qy * qy + qz * qz)
    return (qx / s, qy / s, qz / s, w / s)


def _require_finite(*values: msgs.Vector3 | float) -> None:
    """Raise ValueError if any of the vectors or numbers holds a NaN or an infinity."""
    for v in values:
        xs = (v,) if isinstance(v, float) else (v.x, v.y, v.z)
        if not all(math.isfinite(x) for x in xs):
            raise ValueError("not finite")


def _stamp(ts: Any, log_time_ns: int) -> None:
    ts.seconds, ts.nanos = divmod(log_time_ns, 1_000_000_000)


_XYZ_FIELDS = [
    PackedElementField(name=n, offset=4 * i, type=PackedElementField.FLOAT32)
    for i, n in enumerate("xyz")
]
_TETHER_COLOR = Color(r=1.0, g=0.55, b=0.0, a=1.0)
_SEA_COLOR = Color(r=0.1, g=0.35, b=0.8, a=0.35)
_BOAT_COLOR = Color(r=0.85, g=0.85, b=0.85, a=1.0)
_UAV_COLOR = Color(r=0.9, g=0.1, b=0.1, a=1.0)
_WIND_COLOR = Color(r=0.2, g=0.8, b=0.9, a=1.0)
_SEVERITY_LEVEL = {
    msgs.SEVERITY_INFO: Log.INFO,
    msgs.SEVERITY_WARNING: Log.WARNING,
    msgs.SEVERITY_ERROR: Log.ERROR,
}
SEA_PATCH_M = 80.0
"""Side of the square sea-surface patch drawn around the boat and the UAV (m)."""
WIND_ARROW_M_PER_MPS = 0.5
"""Length of the wind arrow at the UAV per m/s of wind, head included (m), in Foxglove and
Rerun alike."""


class Foxglove3D:
    """Foxglove well-known messages derived from the twin's own, for 3-D viewers.

    - ``foxglove/transforms/winch`` and ``foxglove/transforms/uav``
      (``foxglove.FrameTransforms``): ``world`` -> ``winch`` on each ``usv/state`` (winch
      point A), ``world`` -> ``uav`` on each ``uav/state`` (B, with the UAV's attitude); one
      channel per child frame, so each channel's log times only go forward;
    - ``foxglove/scene`` (``foxglove.SceneUpdate``) on each ``tether/state``: the tether as a
      line strip, a sea-surface patch at the boat's surface level, the boat, the UAV, its
      lowest point and the wind at the UAV as an arrow, all in ``world``;
    - ``foxglove/tether_points`` (``foxglove.PointCloud``): the tether's shape points, which
      Rerun's MCAP import reads (it does not read SceneUpdate);
    - ``foxglove/log`` (``foxglove.Log``) from ``events``.

    ``period_s`` (sim time) thins the scene and point cloud out (0: every tether/state).
    A message that does not decode or holds a NaN or infinity where the scene needs a number
    derives nothing and is counted in ``skipped``.
    """

    def __init__(self, period_s: float = 0.0) -> None:
        self.period_s = period_s
        self.skipped = 0
        self._next_scene_s = -math.inf
        self.usv: msgs.UsvState | None = None
        self.uav: msgs.UavState | None = None
        self.wind: msgs.WindState | None = None

    def feed(self, suffix: str, payload: bytes, log_time_ns: int) -> list[tuple[str, Message]]:
        """The derived messages for one received message (often none)."""
        try:
            return self._derive(suffix, payload, log_time_ns)
        except (DecodeError, ValueError, OverflowError):  # bad input derives nothing
            self.skipped += 1
            return []

    def _derive(self, suffix: str, payload: bytes, log_time_ns: int) -> list[tuple[str, Message]]:
        if suffix == "usv/state":
            usv = msgs.UsvState.FromString(payload)
            _require_finite(usv.winch_point, usv.sea_surface_z_m)
            self.usv = usv
            tf = self._transform("winch", usv.winch_point, None, log_time_ns)
            return [(f"{TOPIC_TRANSFORMS}/winch", tf)]
        if suffix == "uav/state":
            uav = msgs.UavState.FromString(payload)
            _require_finite(uav.position, uav.attitude_rpy)
            self.uav = uav
            tf = self._transform("uav", uav.position, uav.attitude_rpy, log_time_ns)
            return [(f"{TOPIC_TRANSFORMS}/uav", tf)]
        if suffix == "env/wind":
            wind = msgs.WindState.FromString(payload)
            _require_finite(wind.velocity)
            self.wind = wind
            return []
        if suffix == "tether/state":
            tether = msgs.TetherState.FromString(payload)
            t = tether.header.sim_time_s
            if t + 1e-6 < self._next_scene_s:
                return []
            _require_finite(tether.lowest_point, *tether.shape)
            if self.period_s > 0:  # on a grid of the period, robust to rounding of t
                self._next_scene_s = (math.floor(t / self.period_s + 1e-6) + 1) * self.period_s
            return self._scene(tether, log_time_ns)
        if suffix == "events":
            ev = msgs.Event.FromString(payload)
            log = Log(
                level=_SEVERITY_LEVEL.get(ev.severity, Log.UNKNOWN),
                message=f"{ev.kind}: {ev.text}",
                name=ev.service or ev.header.source,
            )
            _stamp(log.timestamp, log_time_ns)
            return [(TOPIC_LOG, log)]
        return []

    @staticmethod
    def _transform(
        child: str, p: msgs.Vector3, rpy: msgs.Vector3 | None, log_time_ns: int
    ) -> FrameTransforms:
        tf = FrameTransform(parent_frame_id="world", child_frame_id=child)
        _stamp(tf.timestamp, log_time_ns)
        tf.translation.x, tf.translation.y, tf.translation.z = p.x, p.y, p.z
        q = _quat_rpy(rpy.x, rpy.y, rpy.z) if rpy is not None else (0.0, 0.0, 0.0, 1.0)
        tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
        return FrameTransforms(transforms=[tf])

    def _scene(self, tether: msgs.TetherState, log_time_ns: int) -> list[tuple[str, Message]]:
        shape = [(p.x, p.y, p.z) for p in tether.shape]
        out: list[tuple[str, Message]] = []
        update = SceneUpdate()
        if shape:
            a, b = shape[0], shape[-1]
            line = LinePrimitive(type=LinePrimitive.LINE_STRIP, thickness=0.06, color=_TETHER_COLOR)
            line.pose.orientation.w = 1.0
            for x, y, z in shape:
                pt = line.points.add()
                pt.x, pt.y, pt.z = x, y, z
            self._entity(update, "tether", log_time_ns).lines.append(line)
            low = tether.lowest_point
            self._entity(update, "lowest_point", log_time_ns).spheres.append(
                self._sphere((low.x, low.y, low.z), 0.4, _TETHER_COLOR)
            )
            cloud = PointCloud(frame_id="world", point_stride=12, fields=_XYZ_FIELDS)
            _stamp(cloud.timestamp, log_time_ns)
            cloud.pose.orientation.w = 1.0
            cloud.data = np.asarray(shape, dtype="<f4").tobytes()
            out.append((TOPIC_TETHER_POINTS, cloud))
        else:
            a = self._xyz(self.usv.winch_point) if self.usv else (0.0, 0.0, 0.0)
            b = self._xyz(self.uav.position) if self.uav else a
        sea_z = self.usv.sea_surface_z_m if self.usv else 0.0
        sea = CubePrimitive(color=_SEA_COLOR)
        sea.pose.position.x, sea.pose.position.y = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
        sea.pose.position.z = sea_z - 0.01
        sea.pose.orientation.w = 1.0
        sea.size.x = sea.size.y = SEA_PATCH_M
        sea.size.z = 0.02
        self._entity(update, "sea_surface", log_time_ns).cubes.append(sea)
        hull_h = max(a[2] - sea_z, 0.2)
        boat = CubePrimitive(color=_BOAT_COLOR)
        boat.pose.position.x, boat.pose.position.y = a[0], a[1]
        boat.pose.position.z = a[2] - hull_h / 2
        boat.pose.orientation.w = 1.0
        boat.size.x, boat.size.y, boat.size.z = 4.0, 1.8, hull_h
        self._entity(update, "boat", log_time_ns).cubes.append(boat)
        self._entity(update, "uav", log_time_ns).spheres.append(self._sphere(b, 0.8, _UAV_COLOR))
        if self.wind is not None:
            v = self.wind.velocity
            speed = math.sqrt(v.x * v.x + v.y * v.y + v.z * v.z)
            length = max(speed * WIND_ARROW_M_PER_MPS, 0.02)
            head = min(0.6, 0.3 * length)  # the head is part of the length
            arrow = ArrowPrimitive(
                shaft_length=length - head,
                shaft_diameter=0.15,
                head_length=head,
                head_diameter=0.4,
                color=_WIND_COLOR,
            )
            arrow.pose.position.x, arrow.pose.position.y, arrow.pose.position.z = b
            q = _quat_x_to(v.x, v.y, v.z)
            o = arrow.pose.orientation
            o.x, o.y, o.z, o.w = q
            self._entity(update, "wind", log_time_ns).arrows.append(arrow)
        out.append((TOPIC_SCENE, update))
        return out

    @staticmethod
    def _xyz(v: msgs.Vector3) -> tuple[float, float, float]:
        return (v.x, v.y, v.z)

    @staticmethod
    def _entity(update: SceneUpdate, name: str, log_time_ns: int) -> SceneEntity:
        ent = update.entities.add(frame_id="world", id=name)
        _stamp(ent.timestamp, log_time_ns)
        return ent

    @staticmethod
    def _sphere(p: tuple[float, float, float], d: float, color: Color) -> SpherePrimitive:
        s = SpherePrimitive(color=color)
        s.pose.position.x, s.pose.position.y, s.pose.position.z = p
        s.pose.orientation.w = 1.0
        s.size.x = s.size.y = s.size.z = d
        return s


def schema_data(cls: type[Message]) -> bytes:
    """The protobuf schema data (a serialised ``FileDescriptorSet``) of a message class:
    the whole of tethertwin.proto for the twin's messages, else the class's own file and its
    imports (Foxglove's). The MCAP writer and the live bridge (twin/foxglove_live.py) use it."""
    if cls.DESCRIPTOR.file.package == msgs.Header.DESCRIPTOR.file.package:
        return _twin_fd_set()
    return build_file_descriptor_set(cls).SerializeToString()


@functools.cache
def _twin_fd_set() -> bytes:
    return msgs.file_descriptor_set()


# -- the writer -----------------------------------------------------------------------------


class _File:
    """An unbuffered file for the MCAP writer that knows how much of it is whole on disk.

    Each ``write`` from the writer holds whole records; ``good`` is the size after the last
    one written completely, so a failed write (disk full) can be cut back to a record
    boundary.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.good = 0

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        done = 0
        while done < len(view):
            done += os.write(self._fd, view[done:])
        self.good += done
        return done

    def tell(self) -> int:
        return self.good

    def flush(self) -> None:
        """Nothing is buffered here."""

    def cut_back(self) -> None:
        """Drop whatever a failed write left after the last whole record."""
        os.ftruncate(self._fd, self.good)
        os.lseek(self._fd, self.good, os.SEEK_SET)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _metadata_record(name: str, data: dict[str, str]) -> bytes:
    builder = RecordBuilder()
    Metadata(name=name, metadata=data).write(builder)
    return builder.end()


class Recorder:
    """Writes received payloads into an MCAP recording (rotated, crash-safe).

    ``write(suffix, payload)`` is the hot path: one header parse, one ``add_message``. Call
    :meth:`tick` regularly (the recorder's loop does, every 50 ms at most): it closes the open
    chunk and flushes every ``flush_s``. :meth:`close` writes the summary and index.

    ``run_info`` is the ``tethertwin.run`` metadata (see :func:`run_metadata`); its
    ``start_epoch_ns`` is the epoch log times count from. ``rotate_s`` starts a new file
    every that many seconds of sim time (see :func:`segment_path`); ``first_segment`` is the
    index of the first file written (a restarted recorder continues with the next one).

    A message whose header is missing or whose sim time is not plausible (NaN, negative,
    beyond :data:`MAX_SIM_S`) is still written, at the last good log time, and counted
    (``no_header``, ``bad_time``). If writing fails (disk full, I/O error) the file is cut
    back to its last whole record and closed; :attr:`failure` says why and
    :attr:`failed_at_s` up to which sim time the file holds; messages are still counted.
    """

    def __init__(
        self,
        path: str | Path,
        run_info: dict[str, str] | None = None,
        *,
        scenario_text: str | None = None,
        scenario_name: str = "scenario.toml",
        rotate_s: float | None = None,
        flush_s: float = FLUSH_S,
        chunk_size: int = CHUNK_BYTES,
        foxglove: bool = True,
        scene_period_s: float = 1.0 / SCENE_HZ,
        first_segment: int = 0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if rotate_s is not None and not rotate_s > 0:
            raise ValueError(f"rotate_s must be > 0, got {rotate_s!r}")
        self.first_path = Path(path)
        self.first_path.parent.mkdir(parents=True, exist_ok=True)
        info = dict(run_info or {})
        if info.get("start_epoch_ns", "0") == "0":
            info["start_epoch_ns"] = str(time.time_ns())
        self.run_info = info
        self.epoch_ns = int(info["start_epoch_ns"])
        self.scenario_text = scenario_text
        self.scenario_name = scenario_name
        self.rotate_s = rotate_s
        self.flush_s = flush_s
        self.chunk_size = chunk_size
        self.foxglove = Foxglove3D(scene_period_s) if foxglove else None
        self._clock = clock
        self.keys: dict[str, KeyStats] = {}
        self.files: list[Path] = []
        self.written = 0
        self.derived = 0
        self.derived_late = 0
        self.finished = False
        self.failure = ""
        self.failed_at_s: float | None = None
        self._last_log_ns = self.epoch_ns
        self._flushed_log_ns = self.epoch_ns
        self._derived_ns: dict[str, int] = {}
        self._seen: dict[tuple[str, str], SeqRanges] = {}
        # Written from the cache subscription and not (yet) met live: crc32 of the bytes.
        self._via_cache: dict[tuple[str, str, int], int] = {}
        self.duplicates = 0
        self._segment = -1  # the rotate_s slot of the open file: set by its first message
        self._dirty = False
        self._last_flush = clock()
        self.first_segment = first_segment
        self._guarded(self._open, first_segment)

    # -- files ---------------------------------------------------------------------------

    def _open(self, index: int) -> None:
        path = segment_path(self.first_path, index)
        self._file_index = index
        self.files.append(path)
        self._stream = _File(path)  # closed in _finish_file or _fail
        self._writer = Writer(
            self._stream, chunk_size=self.chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile=PROFILE, library=f"tethertwin/{__version__}")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        info = dict(self.run_info, segment=str(index))
        if self.rotate_s:
            info["rotate_s"] = repr(self.rotate_s)
        self._writer.add_metadata(RUN_METADATA, info)
        if self.scenario_text is not None:
            self._writer.add_attachment(
                create_time=self.epoch_ns,
                log_time=self._last_log_ns,
                name=self.scenario_name,
                media_type="application/toml",
                data=self.scenario_text.encode("utf-8"),
            )

    def _stats(self, reason: str) -> dict[str, str]:
        return {
            "reason": reason,
            "segment": str(self._file_index),
            "files": json.dumps([str(p) for p in self.files]),
            "received": str(sum(k.received for k in self.keys.values())),
            "written": str(self.written),
            "dropped": str(self.dropped),
            "rejected": str(self.rejected),
            "derived": str(self.derived),
            "derived_late": str(self.derived_late),
            "recovered": str(self.recovered),
            "keys": json.dumps({k: v.as_dict() for k, v in sorted(self.keys.items())}),
            "finished_utc": datetime.now(UTC).isoformat(),
        }

    def _finish_file(self, reason: str) -> None:
        self._writer.add_metadata(RECORDER_METADATA, self._stats(reason))
        self._writer.finish()
        self._stream.close()

    def _rotate(self, segment: int) -> None:
        self._finish_file("rotated")
        self._segment = segment
        self._open(self._file_index + 1)

    def _guarded(self, action: Callable[..., Any], *args: Any) -> None:
        """Run a writing step; a failure (disk full, ...) ends the file instead of raising."""
        if self.failure:
            return
        try:
            action(*args)
        except OSError as exc:
            self._fail(exc)

    def _fail(self, exc: OSError) -> None:
        """Cut the file back to its last whole record, note why there, close it."""
        self.failed_at_s = (self._flushed_log_ns - self.epoch_ns) / 1e9
        reason = os.strerror(exc.errno) if exc.errno else str(exc)
        self.failure = (
            f"recording failed: {reason} ({self.files[-1]}); the file holds sim time up to "
            f"{self.failed_at_s:.2f} s"
        )
        stream = getattr(self, "_stream", None)
        if stream is None:
            return
        with contextlib.suppress(OSError):
            stream.cut_back()
            # The reason, where the file ends, if the disk takes that much (no footer: the
            # file reads as unfinished, which it is).
            try:
                stream.write(_metadata_record(RECORDER_METADATA, self._stats(self.failure)))
            except OSError:
                stream.cut_back()
        stream.close()

    # -- channels ------------------------------------------------------------------------

    def _schema_id(self, cls: type[Message] | None) -> int:
        if cls is None:
            return 0
        name = cls.DESCRIPTOR.full_name
        sid = self._schemas.get(name)
        if sid is None:
            data = schema_data(cls)
            sid = self._writer.register_schema(name=name, encoding="protobuf", data=data)
            self._schemas[name] = sid
        return sid

    def _channel_id(self, topic: str, cls: type[Message] | None) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._schema_id(cls)
            # A key no schema is known for is kept as opaque bytes.
            encoding = "protobuf" if sid else ""
            meta = {"key": topic} if not topic.startswith(FOXGLOVE_PREFIX) else {"derived": "1"}
            cid = self._writer.register_channel(topic, encoding, sid, meta)
            self._channels[topic] = cid
        return cid

    # -- writing -------------------------------------------------------------------------

    def _stamp(self, stats: KeyStats, header: msgs.Header | None) -> int | None:
        """The log time of a message (None if its header cannot give one), counting it."""
        if header is None:
            stats.no_header += 1
            return None
        t = header.sim_time_s
        if not plausible_time(t):
            stats.bad_time += 1
            return None
        src = stats.sources.get(header.source)
        if src is None:
            src = stats.sources[header.source] = SeqStats()
        src.see(header.seq)
        if self.rotate_s is not None:
            segment = int(t // self.rotate_s)
            if self._segment < 0:
                self._segment = segment
            elif segment > self._segment:
                self._guarded(self._rotate, segment)
        log_ns = self.epoch_ns + round(t * 1e9)
        self._last_log_ns = max(self._last_log_ns, log_ns)
        return log_ns

    def _first_time(self, suffix: str, header: msgs.Header) -> bool:
        """Note (key, source, seq); False if it was met before."""
        r = self._seen.get((suffix, header.source))
        if r is None:
            r = self._seen[(suffix, header.source)] = SeqRanges()
        return r.add(header.seq)

    def write(self, suffix: str, payload: bytes, *, recovered: bool = False) -> None:
        """Record one payload received on key ``suffix`` (bytes stored as they are).

        ``recovered``: it came through the subscription to the publishers' caches (history,
        recovery of a missed sample, and every live sample too), so it is written only if no
        message with its key, source and seq was met yet, and only with a usable header. A
        live message is always written, unless it is the same bytes as one written so.
        """
        header = parse_header(payload)
        usable = header is not None and plausible_time(header.sim_time_s)
        if recovered:
            if not usable or not self._first_time(suffix, header):
                self.duplicates += 1
                return
            self._via_cache[(suffix, header.source, header.seq)] = zlib.crc32(payload)
        elif usable and not self._first_time(suffix, header) and self._via_cache:
            crc = self._via_cache.pop((suffix, header.source, header.seq), None)
            if crc == zlib.crc32(payload):
                self.duplicates += 1
                return
        stats = self.keys.get(suffix)
        if stats is None:
            stats = self.keys[suffix] = KeyStats()
        stats.received += 1
        log_ns = self._stamp(stats, header)
        if self.failure:
            return
        try:
            self._add(suffix, payload, header, log_ns)
        except OSError as exc:
            self._fail(exc)
            return
        stats.written += 1

    def _add(self, suffix: str, payload: bytes, header: msgs.Header | None, log_ns: int | None):
        seq = header.seq if header is not None else 0
        at = self._last_log_ns if log_ns is None else log_ns
        cid = self._channels.get(suffix)
        if cid is None:
            cid = self._channel_id(suffix, msgs.message_type_for(suffix))
        self._writer.add_message(cid, at, payload, at, seq & 0xFFFFFFFF)
        self.written += 1
        self._dirty = True
        if self.foxglove is None or log_ns is None:
            return  # nothing is derived from a message without a time of its own
        for topic, derived in self.foxglove.feed(suffix, payload, log_ns):
            if log_ns < self._derived_ns.get(topic, 0):
                self.derived_late += 1  # a derived channel's log times only go forward
                continue
            self._derived_ns[topic] = log_ns
            dcid = self._channels.get(topic) or self._channel_id(topic, type(derived))
            self._writer.add_message(dcid, log_ns, derived.SerializeToString(), log_ns, 0)
            self.derived += 1

    def tick(self, now: float | None = None) -> bool:
        """Flush if ``flush_s`` passed since the last flush; returns True when it flushed."""
        now = self._clock() if now is None else now
        if self._dirty and now - self._last_flush >= self.flush_s:
            self.flush()
            self._last_flush = now
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk and write everything out (survives a SIGKILL after this)."""
        log_ns = self._last_log_ns
        self._guarded(self._writer.flush)
        if not self.failure:
            self._flushed_log_ns = log_ns
        self._dirty = False

    def close(self, reason: str = "stopped") -> list[Path]:
        """Write the summary and index of the current file; returns every file written."""
        if not self.finished:
            self._guarded(self._finish_file, reason)
            self.finished = True
        return list(self.files)

    @property
    def dropped(self) -> int:
        """Sequence numbers not met between the first and last met, over every key and
        publisher so far (what was lost in transit and not recovered)."""
        return sum(r.interior_gaps for r in self._seen.values())

    @property
    def recovered(self) -> int:
        """Messages written that only the publishers' caches gave (never met live)."""
        return len(self._via_cache)

    @property
    def segment_index(self) -> int:
        """The index of the file being written (see :func:`segment_path`)."""
        return self._file_index

    @property
    def rejected(self) -> int:
        """Messages without a usable header or time, and those no scene could be made of."""
        bad = sum(k.no_header + k.bad_time for k in self.keys.values())
        return bad + (self.foxglove.skipped if self.foxglove is not None else 0)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close("closed" if exc[0] is None else f"error: {exc[0].__name__}")


# -- reading any recording, whole, truncated or damaged -------------------------------------

MAGIC = b"\x89MCAP0\r\n"
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 0x03, 0x04, 0x05, 0x06
_OP_FOOTER, _OP_MESSAGE_INDEX = 0x02, 0x07
_RECORD_TYPES: dict[int, Any] = {
    0x01: McapHeader,
    0x02: Footer,
    0x03: Schema,
    0x04: Channel,
    0x05: McapMessage,
    0x06: Chunk,
    0x07: MessageIndex,
    0x08: None,  # chunk index, attachment index, ...: rebuilt by any writer, not needed here
    0x09: Attachment,
    0x0A: None,
    0x0B: Statistics,
    0x0C: Metadata,
    0x0D: None,
    0x0E: None,
    0x0F: None,
}
#: The compression name after a chunk's fixed fields; a resync looks for it to find a chunk.
_ZSTD_NAME = struct.pack("<I", 4) + b"zstd"
_CHUNK_HEAD = 9 + 8 + 8 + 8 + 4  # opcode, length, start, end, uncompressed size, CRC
_RECORD = struct.Struct("<BQ")
_MESSAGE = struct.Struct("<HIQQ")


class NotMcapError(ValueError):
    """The file does not start with the MCAP magic: empty, text, or another format."""


@dataclass
class Damage:
    """A part of a file that could not be read.

    ``kind``: ``chunk`` (a chunk whose CRC, size or compression is bad), ``bytes`` (framing
    broken: skipped up to the next intact chunk), ``tail`` (the file ends mid-record, as a
    killed writer leaves it), ``index`` (a message index that does not match its chunk;
    nothing lost, ``twin recover`` rebuilds indexes), ``summary`` (summary CRC mismatch).
    ``messages``: how many it held as the message index after it says (-1: unknown);
    ``start_ns``/``end_ns``: its log-time range when known (0: unknown).
    """

    kind: str
    offset: int
    end: int
    error: str
    chunk: int = -1
    messages: int = -1
    start_ns: int = 0
    end_ns: int = 0

    @property
    def loses_data(self) -> bool:
        """Whether messages were lost with it (a bad index or summary loses none)."""
        return self.kind in ("chunk", "bytes", "tail") and self.messages != 0

    def describe(self, epoch_ns: int = 0) -> str:
        """One line: what, where, how many messages, when in sim time (from ``epoch_ns``)."""
        what = {
            "chunk": f"chunk {self.chunk}",
            "bytes": "unreadable bytes",
            "tail": "cut-off end",
            "index": f"message index after chunk {self.chunk}",
            "summary": "summary",
        }[self.kind]
        text = f"{what} at bytes {self.offset}..{self.end}"
        if self.messages >= 0 and self.kind != "index":
            text += f", {self.messages} messages"
        if epoch_ns <= self.start_ns <= self.end_ns and self.start_ns:
            t0, t1 = (self.start_ns - epoch_ns) / 1e9, (self.end_ns - epoch_ns) / 1e9
            text += f", sim time {t0:.2f}..{t1:.2f} s"
        return f"{text}: {self.error}"


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    elif chunk.compression == "lz4":
        import lz4.frame  # only for files from other writers

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk size mismatch")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _parse(op: int, body: bytes | memoryview) -> Any:
    """The record of opcode ``op`` from its body (None for records not needed to read)."""
    cls = _RECORD_TYPES[op]
    if cls is None:
        return None
    stream = ReadDataStream(io.BytesIO(body))
    rec = cls.read(stream)
    if op != _OP_MESSAGE and stream.count != len(body):
        raise ValueError(f"{len(body) - stream.count} stray bytes in a {cls.__name__} record")
    return rec


def _index_matches(index: MessageIndex, chunk: dict[int, dict[int, int]]) -> bool:
    """Whether a message index lists exactly its channel's messages of the chunk before it."""
    have = chunk.get(index.channel_id, {})
    return len(index.records) == len(have) and all(have.get(o) == t for t, o in index.records)


class FastReader:
    """Reads one MCAP file, whole, cut off or damaged: messages as plain tuples.

    It walks the records itself rather than through a reader that gives up at the first
    bad byte:

    - a chunk whose CRC, size or compression is bad is skipped (its message index says
      how many messages it held);
    - a record whose framing is broken (unknown opcode, fields that do not parse, a length
      past the end) makes it resync on the next chunk that frames;
    - message indexes, which have no CRC, are checked against the chunk before them;
    - a file cut off mid-record (a killed recorder) ends there;
    - the summary (checked against its CRC) supplies channels and schemas that only a lost
      chunk held.

    Each problem is a :class:`Damage` in :attr:`damage`. A file without the MCAP magic
    raises :class:`NotMcapError`. Channels, schemas, metadata, attachments, statistics and
    the footer met on the way are collected on the reader.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.header: McapHeader | None = None
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}
        self.metadata: list[Metadata] = []
        self.attachments: list[Attachment] = []
        self.statistics: Statistics | None = None
        self.footer: Footer | None = None
        self.chunks = 0
        self.chunks_seen = 0
        self.damage: list[Damage] = []
        self.orphans = 0
        self._wanted: set[int] | None = None
        self._topics: set[str] | None = None

    @property
    def error(self) -> str:
        """The first problem met, as one line ("" when none)."""
        if not self.damage:
            return ""
        more = f" (+{len(self.damage) - 1} more)" if len(self.damage) > 1 else ""
        return self.damage[0].describe() + more

    @property
    def complete(self) -> bool:
        """True once a footer and the closing magic were read without any damage."""
        return self.footer is not None and not self.damage

    def _keep(self, rec: Any) -> None:
        """Collect a record that is not a message."""
        if isinstance(rec, Channel):
            self.channels.setdefault(rec.id, rec)
            if self._wanted is not None and rec.topic in self._topics:
                self._wanted.add(rec.id)
        elif isinstance(rec, Schema):
            self.schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Metadata):
            if rec not in self.metadata:
                self.metadata.append(rec)
        elif isinstance(rec, Attachment):
            self.attachments.append(rec)
        elif isinstance(rec, McapHeader):
            self.header = rec
        elif isinstance(rec, Statistics):
            self.statistics = rec
        elif isinstance(rec, Footer):
            self.footer = rec

    def _chunk(self, data: bytes) -> tuple[list[tuple[int, int, int, int, bytes]], dict]:
        """The wanted messages of a decompressed chunk, and its messages' offsets by channel."""
        view = memoryview(data)
        off, n = 0, len(data)
        rec_unpack, msg_unpack = _RECORD.unpack_from, _MESSAGE.unpack_from
        out = []
        offsets: dict[int, dict[int, int]] = {}
        while off < n:
            op, length = rec_unpack(data, off)
            body, end = off + 9, off + 9 + length
            if end > n:
                raise ValueError("record runs past the end of its chunk")
            if op == _OP_MESSAGE:
                cid, seq, log_time, pub_time = msg_unpack(data, body)
                offsets.setdefault(cid, {})[off] = log_time
                if self._wanted is None or cid in self._wanted or cid not in self.channels:
                    out.append((cid, log_time, pub_time, seq, view[body + 22 : end]))
            elif op in (_OP_CHANNEL, _OP_SCHEMA):
                self._keep(_parse(op, view[body:end]))
            off = end
        return [(c, lt, pt, s, bytes(d)) for c, lt, pt, s, d in out], offsets

    def _summary(self, raw: bytes) -> None:
        """Channels and schemas from the summary section, if the footer and its CRC hold."""
        foot = len(raw) - len(MAGIC) - 29  # the footer record: 9 + 8 + 8 + 4 bytes
        if foot < len(MAGIC) or not raw.endswith(MAGIC) or raw[foot] != _OP_FOOTER:
            return
        footer = _parse(_OP_FOOTER, raw[foot + 9 : foot + 29])
        start = footer.summary_start
        if not len(MAGIC) <= start < foot:
            return
        # The CRC covers the summary and the footer up to its own CRC field.
        if footer.summary_crc and zlib.crc32(raw[start : foot + 25]) != footer.summary_crc:
            self.damage.append(Damage("summary", start, foot, "summary CRC mismatch"))
            return
        off = start
        while off + 9 <= foot:
            op, length = _RECORD.unpack_from(raw, off)
            end = off + 9 + length
            if end > foot or op not in _RECORD_TYPES:
                return
            if op in (_OP_CHANNEL, _OP_SCHEMA):
                self._keep(_parse(op, raw[off + 9 : end]))
            off = end

    @staticmethod
    def _next_chunk(raw: bytes, start: int) -> int:
        """Offset of the next chunk record at or after ``start`` that fits the file, or -1."""
        pos = start + _CHUNK_HEAD
        while (pos := raw.find(_ZSTD_NAME, pos)) >= 0:
            off = pos - _CHUNK_HEAD
            if raw[off] == _OP_CHUNK and off + 9 + _RECORD.unpack_from(raw, off)[1] <= len(raw):
                return off
            pos += 1
        return -1

    def messages(
        self, topics: Iterable[str] | None = None
    ) -> Iterator[tuple[int, int, int, int, bytes]]:
        """(channel id, log_time, publish_time, sequence, data) in file order.

        ``topics`` keeps only those channels. A message whose channel or schema record is
        not known yet (it was in a lost chunk) is held back and comes at the end if a later
        record (the summary's) defines it; :attr:`orphans` counts those that never get one.
        """
        self._topics = set(topics) if topics is not None else None
        self._wanted = set() if topics is not None else None
        raw = self.path.read_bytes()
        if not raw.startswith(MAGIC):
            raise NotMcapError(f"{self.path}: not an MCAP file")
        self._summary(raw)
        held: list[tuple[int, int, int, int, bytes]] = []
        for item in self._walk(raw):
            if self._known(item[0]):
                yield item
            else:
                held.append(item)
        for item in held:
            if not self._known(item[0]):
                self.orphans += 1
            elif self._wanted is None or item[0] in self._wanted:
                yield item

    def _known(self, cid: int) -> bool:
        """Whether the channel and its schema are known (both are needed to read a message)."""
        ch = self.channels.get(cid)
        return ch is not None and (ch.schema_id == 0 or ch.schema_id in self.schemas)

    def _walk(self, raw: bytes) -> Iterator[tuple[int, int, int, int, bytes]]:
        """The records of the file in order, past damage (see the class docstring)."""
        n, off = len(raw), len(MAGIC)
        chunk: dict[int, dict[int, int]] | None = None  # the last good chunk's messages
        lost: Damage | None = None  # the last bad chunk
        while off < n:
            op, length = _RECORD.unpack_from(raw, off) if off + 9 <= n else (0, n)
            end = off + 9 + length
            try:
                if op not in _RECORD_TYPES:
                    raise ValueError(f"unknown record opcode 0x{op:02x}")
                if end > n:
                    raise ValueError("file ends mid-record")
                rec = _parse(op, raw[off + 9 : end])
            except Exception as exc:  # framing broken: resync on the next chunk
                nxt = self._next_chunk(raw, off + 1)
                kind = "tail" if nxt < 0 and end > n else "bytes"
                self.damage.append(Damage(kind, off, nxt if nxt >= 0 else n, _describe(exc)))
                if nxt < 0:
                    return
                off, chunk, lost = nxt, None, None
                continue
            if op == _OP_CHUNK:
                self.chunks_seen += 1
                chunk = lost = None
                try:
                    batch, chunk = self._chunk(_decompress(rec))
                except Exception as exc:  # CRC, zstd, framing inside the chunk
                    lost = Damage(
                        "chunk",
                        off,
                        end,
                        _describe(exc),
                        chunk=self.chunks_seen - 1,
                        start_ns=rec.message_start_time,
                        end_ns=rec.message_end_time,
                    )
                    self.damage.append(lost)
                else:
                    self.chunks += 1
                    yield from batch
            elif op == _OP_MESSAGE_INDEX:
                if lost is not None:
                    lost.messages = max(lost.messages, 0) + len(rec.records)
                elif chunk is not None and not _index_matches(rec, chunk):
                    self.damage.append(
                        Damage(
                            "index", off, end, "does not match its chunk", self.chunks_seen - 1, 0
                        )
                    )
            else:
                chunk = lost = None
                self._keep(rec)
                if op == _OP_MESSAGE and (
                    self._wanted is None
                    or rec.channel_id in self._wanted
                    or rec.channel_id not in self.channels
                ):
                    yield rec.channel_id, rec.log_time, rec.publish_time, rec.sequence, rec.data
                if op == _OP_FOOTER:
                    if raw[end:] != MAGIC:
                        self.damage.append(Damage("tail", end, n, "no closing magic", messages=0))
                    return
            off = end


def _merged_meta(records: list[Metadata], name: str) -> dict[str, str]:
    merged: dict[str, str] = {}
    for m in records:
        if m.name == name:
            merged.update(m.metadata)
    return merged


def require_mcap(path: str | Path) -> Path:
    """``path`` if it is an MCAP file (by its magic); :class:`NotMcapError` if not."""
    path = Path(path)
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise NotMcapError(f"{path}: not an MCAP file")
    return path


@dataclass
class ChannelScan:
    """What a scan found on one channel."""

    topic: str
    schema: str
    encoding: str
    messages: int = 0
    first_ns: int = 0
    last_ns: int = 0
    no_header: int = 0
    bad_time: int = 0
    sources: dict[str, SeqStats] = field(default_factory=dict)
    check_seq: bool = False

    @property
    def gaps(self) -> int:
        """Sequence gaps over all publishers on the channel."""
        return sum(s.gaps for s in self.sources.values())

    @property
    def repeats(self) -> int:
        """Duplicated or out-of-order sequence numbers."""
        return sum(s.repeats for s in self.sources.values())


@dataclass
class Scan:
    """A recording file read from start to end, past any damage.

    ``complete`` is True when the file ends with its footer and closing magic and nothing in
    it is damaged. ``damage`` lists what could not be read; ``error`` is the first of it as
    one line (``""`` when none).
    """

    path: Path
    size: int
    library: str = ""
    profile: str = ""
    complete: bool = False
    finished: bool = False
    has_summary: bool = False
    error: str = ""
    messages: int = 0
    chunks_ok: int = 0
    chunks_seen: int = 0
    damage: list[Damage] = field(default_factory=list)
    channels: dict[int, ChannelScan] = field(default_factory=dict)
    schemas: dict[int, Schema] = field(default_factory=dict)
    channel_records: dict[int, Channel] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    statistics: Statistics | None = None

    def meta(self, name: str) -> dict[str, str]:
        """The metadata records called ``name``, merged in file order, or {}."""
        return _merged_meta(self.metadata, name)

    @property
    def by_topic(self) -> dict[str, ChannelScan]:
        """Channel scans keyed by topic."""
        return {c.topic: c for c in self.channels.values()}

    @property
    def first_ns(self) -> int:
        """Earliest log time over every channel (0 without messages)."""
        times = [c.first_ns for c in self.channels.values() if c.messages]
        return min(times) if times else 0

    @property
    def last_ns(self) -> int:
        """Latest log time over every channel (0 without messages)."""
        times = [c.last_ns for c in self.channels.values() if c.messages]
        return max(times) if times else 0

    @property
    def lost(self) -> list[Damage]:
        """The damage that lost messages (not a bad index or summary, which lose none)."""
        return [d for d in self.damage if d.loses_data]


def _channel_scan(reader: FastReader, cid: int, log_time: int) -> ChannelScan | None:
    rec = reader.channels.get(cid)
    if rec is None:
        return None  # a message without its channel record cannot be read
    schema = reader.schemas.get(rec.schema_id)
    ch = ChannelScan(
        topic=rec.topic,
        schema=schema.name if schema else "",
        encoding=rec.message_encoding,
        first_ns=log_time,
        last_ns=log_time,
    )
    ch.check_seq = rec.message_encoding == "protobuf" and not rec.topic.startswith(FOXGLOVE_PREFIX)
    return ch


def scan(path: str | Path, on_message: Callable[[str, msgs.Header], None] | None = None) -> Scan:
    """Read a recording through to its end, past damage: channels, counts, gaps, damage.

    Works on truncated and damaged files. ``on_message(topic, header)`` is called for every
    twin message whose header is usable (what :func:`scan_recording` builds its sets from).
    """
    path = Path(path)
    result = Scan(path=path, size=path.stat().st_size)
    reader = FastReader(path)
    chans = result.channels
    for cid, log_time, _pub, _seq, data in reader.messages():
        ch = chans.get(cid)
        if ch is None:
            ch = _channel_scan(reader, cid, log_time)
            if ch is None:
                continue
            chans[cid] = ch
        result.messages += 1
        ch.messages += 1
        ch.first_ns = min(ch.first_ns, log_time)
        ch.last_ns = max(ch.last_ns, log_time)
        if ch.check_seq:
            header = parse_header(data)
            if header is None:
                ch.no_header += 1
            elif not plausible_time(header.sim_time_s):
                ch.bad_time += 1
            else:
                src = ch.sources.get(header.source)
                if src is None:
                    src = ch.sources[header.source] = SeqStats()
                src.see(header.seq)
                if on_message is not None:
                    on_message(ch.topic, header)
    for cid, rec in reader.channels.items():  # channels without messages
        if cid not in chans:
            schema = reader.schemas.get(rec.schema_id)
            chans[cid] = ChannelScan(
                topic=rec.topic, schema=schema.name if schema else "", encoding=rec.message_encoding
            )
    result.schemas = dict(reader.schemas)
    result.channel_records = dict(reader.channels)
    result.metadata = reader.metadata
    result.attachments = reader.attachments
    result.statistics = reader.statistics
    result.chunks_ok = reader.chunks
    result.chunks_seen = reader.chunks_seen
    result.damage = reader.damage
    if reader.header is not None:
        result.library, result.profile = reader.header.library, reader.header.profile
    result.error = reader.error
    result.complete = reader.complete
    result.finished = reader.footer is not None
    result.has_summary = reader.statistics is not None or (
        reader.footer is not None and reader.footer.summary_start != 0
    )
    return result


def recover(path: str | Path, out: str | Path | None = None) -> tuple[Path, Scan]:
    """Rewrite every readable message of a (damaged) recording into a complete file.

    Bad chunks are skipped and reading resyncs after broken bytes (see :class:`FastReader`),
    so everything intact is kept. Schemas, channels, metadata and attachments are kept; a
    ``tethertwin.recovered`` metadata record says where the data came from and what was lost
    (``lost_chunks``, ``lost_messages``, ``lost``: one line per damage). Returns the new
    file's path and the scan of the source (its ``lost`` is what the new file lacks).
    """
    path = require_mcap(path)
    out = Path(out) if out is not None else path.with_name(f"{path.stem}.recovered.mcap")
    if out.resolve() == path.resolve():
        raise ValueError("recover writes a new file: give -o a different path")
    source = scan(path)
    epoch = epoch_of(source.meta(RUN_METADATA))
    out.parent.mkdir(parents=True, exist_ok=True)
    reader = FastReader(path)
    messages = 0
    with open(out, "wb") as stream:
        writer = Writer(stream, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        started = False
        for cid, log_time, pub_time, seq, data in reader.messages():
            if not started:
                h = reader.header
                writer.start(
                    profile=h.profile if h else PROFILE,
                    library=h.library if h else f"tethertwin/{__version__}",
                )
                started = True
            new = channel_ids.get(cid)
            if new is None:
                ch = reader.channels.get(cid)
                if ch is None:
                    continue
                sid = 0
                if ch.schema_id:
                    sch = reader.schemas.get(ch.schema_id)
                    if sch is None:
                        continue
                    if ch.schema_id not in schema_ids:
                        schema_ids[ch.schema_id] = writer.register_schema(
                            sch.name, sch.encoding, sch.data
                        )
                    sid = schema_ids[ch.schema_id]
                new = channel_ids[cid] = writer.register_channel(
                    ch.topic, ch.message_encoding, sid, dict(ch.metadata)
                )
            writer.add_message(new, log_time, data, pub_time, seq)
            messages += 1
        if not started:
            h = reader.header
            writer.start(
                profile=h.profile if h else PROFILE,
                library=h.library if h else f"tethertwin/{__version__}",
            )
        for m in reader.metadata:
            writer.add_metadata(m.name, dict(m.metadata))
        for a in reader.attachments:
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
        lost = source.lost
        writer.add_metadata(
            RECOVERED_METADATA,
            {
                "source": str(path),
                "messages": str(messages),
                "source_complete": str(source.complete).lower(),
                "source_error": source.error,
                "lost_chunks": str(sum(d.kind == "chunk" for d in lost)),
                "lost_messages": str(sum(max(d.messages, 0) for d in lost)),
                "lost_unknown": str(sum(d.messages < 0 for d in lost)),
                "lost": json.dumps([d.describe(epoch) for d in lost]),
                "recovered_utc": datetime.now(UTC).isoformat(),
            },
        )
        writer.finish()
    return out, source


# -- a recording as a set: every segment, duplicates once ------------------------------------


class SeqRanges:
    """The sequence numbers seen from one publisher on one key, as disjoint sorted ranges."""

    def __init__(self) -> None:
        self.ranges: list[list[int]] = []

    def add(self, seq: int) -> bool:
        """Count ``seq``; False if it was seen before (a duplicate)."""
        r = self.ranges
        if r and r[-1][1] + 1 == seq:  # the usual case: the next one
            r[-1][1] = seq
            return True
        if r and r[-1][0] <= seq <= r[-1][1]:  # the usual duplicate: a recent one
            return False
        i = bisect.bisect_right(r, [seq, math.inf])
        if i and r[i - 1][1] >= seq:
            return False
        join_left = bool(i) and r[i - 1][1] + 1 == seq
        join_right = i < len(r) and r[i][0] - 1 == seq
        if join_left and join_right:
            r[i - 1][1] = r[i][1]
            del r[i]
        elif join_left:
            r[i - 1][1] = seq
        elif join_right:
            r[i][0] = seq
        else:
            r.insert(i, [seq, seq])
        return True

    @property
    def count(self) -> int:
        """How many distinct sequence numbers were seen."""
        return sum(b - a + 1 for a, b in self.ranges)

    @property
    def interior_gaps(self) -> int:
        """How many are missing between the first and the last seen."""
        r = self.ranges
        return (r[-1][1] - r[0][0] + 1 - self.count) if r else 0

    def missing(self) -> list[tuple[int, int]]:
        """The ranges not seen, from seq 0 up to the last one seen (inclusive bounds)."""
        out, nxt = [], 0
        for a, b in self.ranges:
            if a > nxt:
                out.append((nxt, a - 1))
            nxt = b + 1
        return out


@dataclass
class RecordingScan:
    """Every segment of a recording read as one set of messages.

    ``seqs`` holds, per (topic, source), the sequence numbers recorded; a message in two
    segments (a restarted recorder recovers what publishers cached, some of which the old
    one had written) counts once, and ``duplicates`` says how many were dropped so.
    """

    files: list[Path]
    scans: list[Scan]
    seqs: dict[tuple[str, str], SeqRanges]
    duplicates: int = 0
    derived: int = 0
    no_header: int = 0

    @property
    def messages(self) -> int:
        """Distinct twin messages with a usable header, plus those without one."""
        return sum(r.count for r in self.seqs.values()) + self.no_header

    def missing(self) -> dict[str, dict[str, list[tuple[int, int]]]]:
        """Per topic and source, the sequence ranges no segment holds."""
        out: dict[str, dict[str, list[tuple[int, int]]]] = {}
        for (topic, source), r in sorted(self.seqs.items()):
            if gaps := r.missing():
                out.setdefault(topic, {})[source] = gaps
        return out

    @property
    def gaps(self) -> int:
        """How many sequence numbers are missing over every topic and source."""
        return sum(
            b - a + 1 for srcs in self.missing().values() for rs in srcs.values() for a, b in rs
        )

    def losses(self) -> list[str]:
        """Every loss as one line: missing sequence ranges, unreadable parts of a file."""
        lines = []
        for topic, srcs in self.missing().items():
            for source, ranges in srcs.items():
                text = ", ".join(f"{a}" if a == b else f"{a}-{b}" for a, b in ranges)
                n = sum(b - a + 1 for a, b in ranges)
                lines.append(f"{topic} from {source or '?'}: seq {text} missing ({n})")
        last = len(self.scans) - 1
        for i, s in enumerate(self.scans):
            epoch = epoch_of(s.meta(RUN_METADATA))
            for d in s.lost:
                if d.kind == "tail" and i < last:
                    continue  # a killed segment's cut-off end: what it held shows as seqs
                lines.append(f"{s.path.name}: {d.describe(epoch)}")
        if self.scans and not self.scans[-1].finished and not self.scans[-1].lost:
            lines.append(f"{self.scans[-1].path.name}: ends without a footer (recorder killed?)")
        return lines


class Dedup:
    """Drops the second copy of a message met while reading a recording's segments.

    A twin message counts once by (topic, source, seq); a derived one is dropped when its
    log time is not after what earlier files held on its topic. Call :meth:`next_file`
    between files.
    """

    def __init__(self) -> None:
        self._seqs: dict[tuple[str, str], SeqRanges] = {}
        self._derived: dict[str, int] = {}
        self._derived_before: dict[str, int] = {}
        self.dropped = 0

    def next_file(self) -> None:
        """The messages from now on come from the next file."""
        self._derived_before = dict(self._derived)

    def fresh(self, topic: str, log_time: int, payload: bytes) -> bool:
        """Whether this message was not met before (and count it)."""
        if topic.startswith(FOXGLOVE_PREFIX):
            new = log_time > self._derived_before.get(topic, -1)
            if new:
                self._derived[topic] = max(self._derived.get(topic, -1), log_time)
        else:
            header = parse_header(payload)
            if header is None:
                return True
            r = self._seqs.get((topic, header.source))
            if r is None:
                r = self._seqs[(topic, header.source)] = SeqRanges()
            new = r.add(header.seq)
        self.dropped += not new
        return new


def scan_recording(first: str | Path) -> RecordingScan:
    """Scan every segment of the recording that starts at ``first``, as one set."""
    files = recording_files(first)
    seqs: dict[tuple[str, str], SeqRanges] = {}
    result = RecordingScan(files=files, scans=[], seqs=seqs)

    def count(topic: str, header: msgs.Header) -> None:
        r = seqs.get((topic, header.source))
        if r is None:
            r = seqs[(topic, header.source)] = SeqRanges()
        if not r.add(header.seq):
            result.duplicates += 1

    for f in files:
        s = scan(f, on_message=count)
        result.scans.append(s)
        for ch in s.channels.values():
            if ch.topic.startswith(FOXGLOVE_PREFIX):
                result.derived += ch.messages
            result.no_header += ch.no_header + ch.bad_time
    return result


# -- checks used by twin launch -------------------------------------------------------------


def check(first: str | Path, health: dict[str, dict[str, float]] | None = None) -> dict[str, Any]:
    """A recording's figures for the run summary, over every segment, and what it lacks.

    ``health`` is the launcher's last ``health/<service>`` per service. A service's recorded
    output (its keys and events, by the header's source, without acks and health; a sample in
    two segments once) is compared with the ``published`` count it reports; ``missing`` is
    the sum of what is short. ``complete`` is True only when nothing is missing: no sequence
    gap on any key (from seq 0), no unreadable part of a file, the last file finished, and
    every service's output all there. ``losses`` names each loss in one line.
    """
    rs = scan_recording(first)
    keys: dict[str, dict[str, int]] = {}
    missing_seq = rs.missing()
    for (topic, source), r in rs.seqs.items():
        k = keys.setdefault(topic, {"messages": 0, "gaps": 0})
        k["messages"] += r.count
        k["gaps"] += sum(b - a + 1 for a, b in missing_seq.get(topic, {}).get(source, []))
    per_source = recorded_per_service(rs.seqs)
    services = {}
    missing = 0
    losses = rs.losses()
    for name, h in sorted((health or {}).items()):
        if name == "recorder":
            continue
        published = int(h.get("published", 0))
        recorded = per_source.get(name, 0)
        services[name] = {"published": published, "recorded": recorded}
        if published > recorded:
            missing += published - recorded
            losses.append(f"{name}: published {published}, recorded {recorded}")
    files = rs.files
    return {
        "path": str(files[0]) if files else str(first),
        "files": [str(f) for f in files],
        "bytes": sum(f.stat().st_size for f in files),
        "complete": bool(files) and not losses,
        "errors": [f"{s.path.name}: {s.error}" for s in rs.scans if s.error],
        "losses": losses if files else [f"{first}: no recording"],
        "missing_seq": missing_seq,
        "messages": rs.messages,
        "duplicates": rs.duplicates,
        "derived": rs.derived,
        "gaps": rs.gaps,
        "missing": missing,
        "services": services,
        "keys": keys,
    }


def recorded_per_service(seqs: dict[tuple[str, str], SeqRanges]) -> dict[str, int]:
    """Messages recorded per service, by who provides the key, never by the name in
    ``header.source`` (a device may call itself anything): a data key counts for its
    provider (:data:`twin.scenario.PROVIDES`), ``state/<name>`` for ``<name>``, an event for
    the service whose data keys carry its source (else the source up to ``#``, the name of
    a restarted process ``<name>#<n>``). Clock, acks and health are not counted."""
    provider = {k: name for name, ks in scenario.PROVIDES.items() for k in ks}
    owner = {src: provider[topic] for topic, src in seqs if topic in provider}
    counts: dict[str, int] = {}
    for (topic, source), r in seqs.items():
        if topic in provider:
            service = provider[topic]
        elif topic.startswith("state/"):
            service = topic.partition("/")[2]
        elif topic == "events":
            service = owner.get(source, source.split("#")[0])
        else:
            continue
        counts[service] = counts.get(service, 0) + r.count
    return counts


def describe_check(rec: dict[str, Any]) -> str:
    """One line (rich markup) about :func:`check`'s result, for the run summary, and the
    losses below it (the first few)."""
    files = rec["files"]
    where = rec["path"] + (f" (+{len(files) - 1} more segment(s))" if len(files) > 1 else "")
    published = sum(s["published"] for s in rec["services"].values())
    recorded = sum(s["recorded"] for s in rec["services"].values())
    state = "complete" if rec["complete"] else "[red]INCOMPLETE[/]"
    text = (
        f"[{'green' if rec['complete'] else 'red'}]recording[/] {where}: {rec['messages']} "
        f"messages (+{rec['derived']} Foxglove), {rec['bytes'] / 1e6:.1f} MB, {state}; services "
        f"published {published}, recorded {recorded}, missing {rec['missing']}; "
        f"sequence gaps {rec['gaps']}"
    )
    losses = rec.get("losses", [])
    for line in losses[:8]:
        text += f"\n  [red]lost:[/] {line}"
    if len(losses) > 8:
        text += f"\n  [red]... and {len(losses) - 8} more[/] (twin info {rec['path']})"
    return text


# -- a synthetic run, for benchmarks and tests ----------------------------------------------


def synthetic_messages(
    duration_s: float, rate_hz: float = 50.0, *, shape_points: int = 24, seed: int = 1
) -> Iterator[tuple[str, bytes]]:
    """(key, payload) of a plausible lockstep run, in the order a recorder receives them.

    Per tick: clock, then what each service publishes (disturbance: usv/state, env/wind;
    winch: winch/state, tether/state with its shape; uav: uav/state; planner:
    planner/reference, winch/command, uav/setpoint), and one ack per service; health once a
    second per service, an event now and then. The physics is simple motion, not the twin's
    models (the shape is a true catenary at the plant length, so the numbers look right).
    """
    from twin.physics import catenary

    rng = np.random.default_rng(seed)
    n = round(duration_s * rate_hz) + 1
    dt = 1.0 / rate_hz
    t = np.arange(n) * dt
    heave = 0.6 * np.sin(2 * np.pi * t / 8.0) + 0.25 * np.sin(2 * np.pi * t / 5.3 + 1.0)
    a = np.stack([0.3 * np.sin(t / 90.0), 0.2 * np.cos(t / 70.0), 0.8 + heave], axis=-1)
    b = np.stack(
        [23.0 + 0.3 * np.sin(t / 11.0), 0.1 * np.sin(t / 13.0), 50.0 + 0.2 * np.sin(t / 7.0)],
        axis=-1,
    )
    d = b - a
    dx = np.hypot(d[:, 0], d[:, 1])
    dy = d[:, 2]
    taut = np.hypot(dx, dy)
    length_ref = taut * 1.02
    length = length_ref + 0.05 * np.sin(t / 3.0)
    pts, low = catenary.shape(dx, dy, length, n=shape_points)
    st = catenary.solve(dx, dy, length)
    ux, uy = d[:, 0] / dx, d[:, 1] / dx
    wind = np.stack([6.0 + rng.normal(0, 0.8, n), rng.normal(0, 0.5, n), np.zeros(n)], axis=-1)
    services = ("disturbance", "winch", "uav", "planner")
    seqs: dict[tuple[str, str], int] = {}
    v3 = msgs.Vector3

    def hdr(key: str, source: str, k: int) -> msgs.Header:
        s = seqs.get((key, source), 0)
        seqs[(key, source)] = s + 1
        return msgs.Header(seq=s, tick=k, sim_time_s=float(t[k]), source=source)

    every = max(round(rate_hz), 1)
    for k in range(n):
        tk = float(t[k])
        clock = msgs.Clock(
            header=hdr("clock", "supervisor", k),
            tick=k,
            sim_time_s=tk,
            dt_s=dt,
            mode=msgs.CLOCK_MODE_LOCKSTEP,
            stop=k == n - 1,
        )
        yield "clock", clock.SerializeToString()
        ak, bk = a[k], b[k]
        yield (
            "usv/state",
            msgs.UsvState(
                header=hdr("usv/state", "disturbance", k),
                winch_point=v3(x=ak[0], y=ak[1], z=ak[2]),
                heave_m=float(heave[k]),
                sea_surface_z_m=float(heave[k]),
                hs_m=1.8,
                tp_s=8.0,
            ).SerializeToString(),
        )
        wk = wind[k]
        yield (
            "env/wind",
            msgs.WindState(
                header=hdr("env/wind", "disturbance", k),
                velocity=v3(x=wk[0], y=wk[1], z=wk[2]),
                mean_speed=6.0,
                height_m=50.0,
            ).SerializeToString(),
        )
        yield (
            "winch/state",
            msgs.WinchState(
                header=hdr("winch/state", "winch", k),
                length_m=float(length[k]),
                rate_mps=0.05 * math.cos(tk / 3.0) / 3.0,
                tension_n=float(st.tension_a[k]),
                motor_power_w=20.0 + 5.0 * math.sin(tk),
                length_ref_m=float(length_ref[k]),
                mode=msgs.WINCH_MODE_TRACK,
            ).SerializeToString(),
        )
        px, pz = pts[k, :, 0], pts[k, :, 1]
        shape = [
            v3(x=ak[0] + x * ux[k], y=ak[1] + x * uy[k], z=ak[2] + z)
            for x, z in zip(px.tolist(), pz.tolist(), strict=True)
        ]
        lk = low[k]
        low_z = ak[2] + lk[1]
        yield (
            "tether/state",
            msgs.TetherState(
                header=hdr("tether/state", "winch", k),
                dx_m=float(dx[k]),
                dy_m=float(dy[k]),
                length_m=float(length[k]),
                a_m=float(st.a[k]),
                tension_a_n=float(st.tension_a[k]),
                tension_b_n=float(st.tension_b[k]),
                alpha_rad=float(st.alpha[k]),
                beta_rad=float(st.beta[k]),
                clearance_m=float(low_z - heave[k]),
                regime=msgs.TETHER_REGIME_SEMI_SLACK,
                shape=shape,
                lowest_point=v3(x=ak[0] + lk[0] * ux[k], y=ak[1] + lk[0] * uy[k], z=low_z),
            ).SerializeToString(),
        )
        yield (
            "uav/state",
            msgs.UavState(
                header=hdr("uav/state", "uav", k),
                position=v3(x=bk[0], y=bk[1], z=bk[2]),
                thrust_n=60.0,
                electrical_power_w=1000.0 + 30.0 * math.sin(tk / 2.0),
                energy_j=1000.0 * tk,
            ).SerializeToString(),
        )
        p = max(k - 1, 0)  # the planner steps tick k on inputs stamped k - 1
        yield (
            "planner/reference",
            msgs.PlannerReference(
                header=hdr("planner/reference", "planner", k),
                dx_m=float(dx[p]),
                dy_m=float(dy[p]),
                r=float(dx[p] / dy[p]),
                length_ref_m=float(length_ref[p]),
                length_slack_m=float(length_ref[p] * 1.01),
                length_min_m=float(length_ref[p] * 1.005),
                length_taut_m=float(taut[p]),
                tension_a_pred_n=float(st.tension_a[k]),
                tension_b_pred_n=float(st.tension_b[k]),
                heave_tol_up_m=0.6,
                heave_tol_down_m=0.7,
                method=msgs.LENGTH_METHOD_ROBUST,
                tension_limit=0.05,
            ).SerializeToString(),
        )
        yield (
            "winch/command",
            msgs.WinchCommand(
                header=hdr("winch/command", "planner", k),
                mode=msgs.WINCH_MODE_TRACK,
                length_ref_m=float(length_ref[k]),
            ).SerializeToString(),
        )
        yield (
            "uav/setpoint",
            msgs.UavSetpoint(
                header=hdr("uav/setpoint", "planner", k), position=v3(x=23.0, y=0.0, z=50.0)
            ).SerializeToString(),
        )
        if k % 997 == 500:
            yield (
                "events",
                msgs.Event(
                    header=hdr("events", "winch", k),
                    severity=msgs.SEVERITY_WARNING,
                    kind="synthetic",
                    service="winch",
                    text=f"synthetic event at tick {k}",
                ).SerializeToString(),
            )
        for name in services:
            ack = msgs.Ack(header=hdr(f"ack/{name}", name, k), tick=k, service=name)
            yield f"ack/{name}", ack.SerializeToString()
        if k % every == 0:
            for name in services:
                health = msgs.Health(
                    header=hdr(f"health/{name}", name, k),
                    service=name,
                    received=k * 2,
                    published=k * 2,
                    loop_time_mean_ms=0.4,
                )
                yield f"health/{name}", health.SerializeToString()


def write_synthetic(
    path: str | Path,
    duration_s: float,
    rate_hz: float = 50.0,
    *,
    rotate_s: float | None = None,
    foxglove: bool = True,
) -> Recorder:
    """Record :func:`synthetic_messages` through :class:`Recorder` (the recorder's own path)."""
    info = run_metadata(
        scenario_name="synthetic",
        seed=1,
        mode="lockstep",
        rate_hz=rate_hz,
        duration_s=duration_s,
        start_epoch_ns=time.time_ns(),
    )
    rec = Recorder(path, info, rotate_s=rotate_s, foxglove=foxglove, scenario_text=None)
    try:
        for suffix, payload in synthetic_messages(duration_s, rate_hz):
            rec.write(suffix, payload)
            if rec.written % 20000 == 0:
                rec.flush()
    finally:
        rec.close("synthetic")
    return rec


__all__ = [
    "FOXGLOVE_PREFIX",
    "RECORDER_METADATA",
    "RUN_METADATA",
    "Damage",
    "Dedup",
    "FastReader",
    "Foxglove3D",
    "KeyStats",
    "NotMcapError",
    "Recorder",
    "RecordingScan",
    "RecordingTargetError",
    "Scan",
    "SeqStats",
    "check",
    "check_target",
    "default_file",
    "epoch_of",
    "git_revision",
    "next_segment",
    "parse_header",
    "recording_files",
    "recover",
    "remove_segments",
    "require_mcap",
    "resolve_output",
    "run_metadata",
    "scan",
    "scan_recording",
    "segment_path",
    "synthetic_messages",
    "write_synthetic",
]
