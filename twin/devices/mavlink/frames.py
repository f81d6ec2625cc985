"""The autopilot's frames and the twin's world (the bridge's docstring gives the maths): NED
and FRD against world z-up and FLU, the heading and origins that tie them."""

from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6371008.8


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


# -- frames --------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameMap:
    """The autopilot's NED frame <-> the twin's world frame (module docstring, "Frames")."""

    heading_rad: float = math.pi / 2
    origin_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    origin_lla: tuple[float, float, float] | None = None

    def vector_to_world(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """A NED vector (offset, velocity) in world axes."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return (n * c + e * s, n * s - e * c, -d)

    def vector_to_ned(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """A world vector in NED axes (the same matrix: it is its own inverse)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return (x * c + y * s, x * s - y * c, -z)

    def position_to_world(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        o = self.origin_ned
        return self.vector_to_world(n - o[0], e - o[1], d - o[2])

    def position_to_ned(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        n, e, d = self.vector_to_ned(x, y, z)
        o = self.origin_ned
        return (n + o[0], e + o[1], d + o[2])

    def attitude_to_world(
        self, roll: float, pitch: float, yaw: float
    ) -> tuple[float, float, float]:
        """ZYX roll, pitch, yaw of FRD in NED -> of FLU in the world frame."""
        return (roll, -pitch, _wrap(self.heading_rad - yaw))

    def yaw_to_ned(self, yaw_w: float) -> float:
        return _wrap(self.heading_rad - yaw_w)

    def global_to_world(
        self, lat_deg: float, lon_deg: float, alt_m: float
    ) -> tuple[float, float, float]:
        """Geodetic position -> world, about ``origin_lla`` (which must be set)."""
        assert self.origin_lla is not None
        lat0, lon0, alt0 = self.origin_lla
        n = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
        e = math.radians(_wrap_deg(lon_deg - lon0)) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        x, y, _ = self.vector_to_world(n, e, 0.0)
        return (x, y, alt_m - alt0)


def _wrap_deg(angle: float) -> float:
    return math.remainder(angle, 360.0)
