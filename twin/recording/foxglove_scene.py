"""Foxglove well-known messages derived from the twin's, for 3-D viewers (:class:`Foxglove3D`).

The recorder writes them beside the twin's own channels (so Foxglove and ``rerun FILE.mcap``
show the scene as it is) and the live bridge (``twin foxglove``) sends the same.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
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

from twin.contract import msgs
from twin.recording.format import FOXGLOVE_PREFIX

TOPIC_TRANSFORMS = f"{FOXGLOVE_PREFIX}transforms"
"""Prefix of the transform channels: one a child frame (``foxglove/transforms/uav``), so each
channel's log times only go forward (one publisher feeds each)."""
TOPIC_SCENE = f"{FOXGLOVE_PREFIX}scene"
TOPIC_TETHER_POINTS = f"{FOXGLOVE_PREFIX}tether_points"
TOPIC_LOG = f"{FOXGLOVE_PREFIX}log"
#: Default rate (sim time) of the derived Foxglove scene and tether point cloud: a scene is
#: ~1.5 kB, at 50 Hz it would outweigh the twin's own data.
SCENE_HZ = 10.0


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
