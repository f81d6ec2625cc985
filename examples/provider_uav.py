"""Template: an external ``uav`` provider, e.g. a bridge to a real multirotor.

It reads ``uav/setpoint`` (the planner's station; ``tether/state`` and ``env/wind`` are
there too) and publishes ``uav/state`` (position of the attachment point B, velocity,
attitude, thrust, power, energy) for every tick, with zenoh and protobuf only (the kit
``tethertwin-msgs``: ``pip install ./kit``, or run it from this repository). Replace
:class:`Hover` by the device's telemetry and the setpoint handling by its command interface.
``health/uav`` carries ``energy_j`` and ``power_max_w`` (the run summary's). It runs in
lockstep and in real time (``--realtime-only``: a device that cannot follow a lockstep
clock refuses one, exit 3), started before or after the twin, and comes back after a
crash: docs/interfaces.md ("Providers"). Try it::

    twin launch --external uav &
    python examples/provider_uav.py
    twin check uav
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

try:
    import tethertwin_msgs as tm
except ImportError:  # not installed: the kit of this repository
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "kit" / "src"))
    import tethertwin_msgs as tm
from tethertwin_msgs import provider

G = 9.81


class Hover:
    """Kinematic multirotor holding a station: velocity toward the setpoint (P gain, speed and
    acceleration limits), tilt from the acceleration, momentum-theory power. World frame:
    z up, SI units, attitude roll/pitch/yaw ZYX."""

    def __init__(self, position, mass_kg=6.0, disk_area_m2=0.5, merit=0.7) -> None:
        self.p = list(position)
        self.v = [0.0, 0.0, 0.0]
        self.a = [0.0, 0.0, 0.0]
        self.yaw = 0.0
        self.mass, self.area, self.merit = mass_kg, disk_area_m2, merit
        self.gain_per_s, self.v_max, self.a_max, self.yaw_tau_s = 0.8, 5.0, 3.0, 0.5
        self.energy_j = 0.0
        self.power_w = self.power_max_w = 0.0

    def step(self, dt, target, v_ff, yaw_target) -> None:
        k = self.gain_per_s
        v_want = [k * (t - p) + f for t, p, f in zip(target, self.p, v_ff, strict=True)]
        speed = math.sqrt(sum(c * c for c in v_want))
        if speed > self.v_max:
            v_want = [c * self.v_max / speed for c in v_want]
        a = [(w - v) / max(dt, 0.2) for w, v in zip(v_want, self.v, strict=True)]
        norm = math.sqrt(sum(c * c for c in a))
        if norm > self.a_max:
            a = [c * self.a_max / norm for c in a]
        self.a = a
        self.v = [v + c * dt for v, c in zip(self.v, a, strict=True)]
        self.p = [p + v * dt for p, v in zip(self.p, self.v, strict=True)]
        dyaw = math.remainder(yaw_target - self.yaw, 2 * math.pi)
        self.yaw = math.remainder(self.yaw + dyaw * min(1.0, dt / self.yaw_tau_s), 2 * math.pi)
        self.power_w = self.power(self.thrust())
        self.power_max_w = max(self.power_max_w, self.power_w)
        self.energy_j += self.power_w * dt

    def thrust(self) -> float:
        ax, ay, az = self.a
        return self.mass * math.sqrt(ax * ax + ay * ay + (G + az) ** 2)

    def power(self, thrust_n: float) -> float:
        return thrust_n**1.5 / math.sqrt(2 * 1.225 * self.area) / self.merit

    def attitude(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw (ZYX) that point the thrust along the acceleration plus gravity."""
        ax, ay, az = self.a
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        bx, by, bz = c * ax + s * ay, -s * ax + c * ay, G + az  # in the yawed frame
        return math.atan2(-by, math.hypot(bx, bz)), math.atan2(bx, bz), self.yaw


class Uav:
    """The provider's model: :class:`Hover` flown to the newest setpoint."""

    def __init__(self, start: list[float]) -> None:
        self.start = start
        self.hover = Hover(start)

    def step(self, tick: int, t_s: float, dt_s: float, inputs: dict) -> dict:
        sp = inputs.get("uav/setpoint")
        m = self.hover
        if sp is not None:
            target = (sp.position.x, sp.position.y, sp.position.z)
            v_ff = (sp.velocity_ff.x, sp.velocity_ff.y, sp.velocity_ff.z)
            m.step(dt_s, target, v_ff, sp.yaw_rad)
        else:
            m.step(dt_s, self.start, (0.0, 0.0, 0.0), 0.0)
        roll, pitch, yaw = m.attitude()
        state = tm.UavState(
            position=tm.Vector3(x=m.p[0], y=m.p[1], z=m.p[2]),
            velocity=tm.Vector3(x=m.v[0], y=m.v[1], z=m.v[2]),
            attitude_rpy=tm.Vector3(x=roll, y=pitch, z=yaw),
            thrust_n=m.thrust(),
            electrical_power_w=m.power_w,
            energy_j=m.energy_j,
        )
        return {"uav/state": state}

    def stats(self) -> dict[str, float]:
        return {"energy_j": self.hover.energy_j, "power_max_w": self.hover.power_max_w}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    provider.arguments(p, "uav")
    p.add_argument("--start", default="23,0,50.8", help="initial position x,y,z (m, world)")
    p.add_argument(
        "--realtime-only",
        action="store_true",
        help="a device that cannot follow a lockstep clock: refuse one (exit 3)",
    )
    args = p.parse_args(argv)
    try:
        start = [float(c) for c in args.start.split(",")]
    except ValueError:
        start = []
    if len(start) != 3 or not all(math.isfinite(c) for c in start):
        p.error(f"--start must be three numbers x,y,z, got {args.start!r}")
    return provider.serve("uav", Uav(start), args, realtime_only=args.realtime_only)


if __name__ == "__main__":
    sys.exit(main())
