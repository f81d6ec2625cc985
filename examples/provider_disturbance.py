"""Template: an external ``disturbance`` provider, e.g. a bridge to the boat's MRU/IMU.

It publishes ``usv/state`` (winch point A: position, velocity, heave, sea level) and
``env/wind`` (the wind at the UAV's height) for every tick, with zenoh and protobuf only
(the kit ``tethertwin-msgs``: ``pip install ./kit``, or run it from this repository).
Replace :class:`Mru` by the device: read its heave (m, up) and heave rate (m/s) at each
step; the winch point is ``freeboard_m`` (0.8 m, ``[tether] freeboard_m``) above the sea
surface at the boat, and the wind is given at ``--wind-height`` (50.8 m: the freeboard plus
the planner's 50 m station height). ``health/disturbance`` carries ``heave_max_m`` (the
largest |heave| so far, m) and ``wind_max_mps`` (the largest wind speed so far, m/s), which
the run summary shows. Lockstep and real time, started before or after the twin, killed
and started again by hand: docs/interfaces.md ("Providers"). Try it::

    twin launch --external disturbance &
    python examples/provider_disturbance.py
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


class Mru:
    """Stand-in for a motion reference unit: heave as two swells (8 s and 4 s, so the
    motion repeats every 8 s of sim time), a steady wind along +x. World frame, SI units."""

    SWELLS = ((0.6, 8.0, 0.0), (0.25, 4.0, 1.0))  # amplitude m, period s, phase rad

    def __init__(self, freeboard_m: float, wind_height_m: float, wind_mps: float) -> None:
        self.freeboard_m, self.wind_height_m, self.wind_mps = freeboard_m, wind_height_m, wind_mps
        self.heave_max_m = self.wind_max_mps = 0.0

    def heave(self, t_s: float) -> tuple[float, float]:
        """Heave (m, up) and heave rate (m/s) at sim time t_s: the device's reading."""
        z = sum(a * math.sin(2 * math.pi * t_s / p + f) for a, p, f in self.SWELLS)
        rate = sum(
            a * 2 * math.pi / p * math.cos(2 * math.pi * t_s / p + f) for a, p, f in self.SWELLS
        )
        return z, rate

    def step(self, tick: int, t_s: float, dt_s: float, inputs: dict) -> dict:
        z, rate = self.heave(t_s)
        self.heave_max_m = max(self.heave_max_m, abs(z))
        self.wind_max_mps = max(self.wind_max_mps, self.wind_mps)
        usv = tm.UsvState(
            winch_point=tm.Vector3(x=0.0, y=0.0, z=self.freeboard_m + z),
            winch_velocity=tm.Vector3(x=0.0, y=0.0, z=rate),
            heave_m=z,
            sea_surface_z_m=z,
            hs_m=4.0 * math.sqrt(sum(a * a / 2 for a, _, _ in self.SWELLS)),
            tp_s=self.SWELLS[0][1],
        )
        wind = tm.WindState(
            velocity=tm.Vector3(x=self.wind_mps, y=0.0, z=0.0),
            mean_speed=self.wind_mps,
            height_m=self.wind_height_m,
        )
        return {"usv/state": usv, "env/wind": wind}

    def stats(self) -> dict[str, float]:
        return {"heave_max_m": self.heave_max_m, "wind_max_mps": self.wind_max_mps}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    provider.arguments(p, "disturbance")
    p.add_argument("--freeboard", type=float, default=0.8, help="winch point above the sea (m)")
    p.add_argument("--wind-height", type=float, default=50.8, help="wind given at (m)")
    p.add_argument("--wind", type=float, default=8.0, help="wind speed (m/s)")
    args = p.parse_args(argv)
    return provider.serve("disturbance", Mru(args.freeboard, args.wind_height, args.wind), args)


if __name__ == "__main__":
    sys.exit(main())
