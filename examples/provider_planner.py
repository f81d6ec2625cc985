"""Template: an external ``planner``, someone's own reference for the tether and the station.

It reads ``usv/state`` (winch point A) and ``uav/state``, and publishes ``uav/setpoint``
(the station to hold), ``winch/command`` (the length to pay out) and ``planner/reference``
(why) for every tick, with zenoh and protobuf only (the kit ``tethertwin-msgs``). Replace
:class:`Planner` by your own: this one holds the station at ``--r`` × ``--height`` ahead of
the boat's low-passed position (the paper's dx/dy ≈ 0.46 and 50 m) and pays out the chord
plus ``--sag`` (a fixed fraction). ``health/planner`` carries ``heave_tol_mean_m`` only if
a planner computes it (this one does not). Try it::

    twin launch --external planner &
    python examples/provider_planner.py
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

TRACK = 1  # WinchMode
FIXED = 4  # LengthMethod


class Planner:
    """Station r·h ahead of the boat's low-passed position, h above the winch point's mean
    height; length = chord × (1 + sag). World frame, SI units."""

    def __init__(self, r: float, height_m: float, sag: float, tau_s: float = 20.0) -> None:
        self.r, self.height, self.sag, self.tau = r, height_m, sag, tau_s
        self.boat: list[float] | None = None  # low-passed winch point (x, y, z)

    def step(self, tick: int, t_s: float, dt_s: float, inputs: dict) -> dict:
        usv = inputs.get("usv/state")
        a = (usv.winch_point.x, usv.winch_point.y, usv.winch_point.z) if usv else (0, 0, 0.8)
        if self.boat is None:
            self.boat = list(a)
        k = min(1.0, dt_s / self.tau)
        self.boat = [b + k * (x - b) for b, x in zip(self.boat, a, strict=True)]
        dx, dy = self.r * self.height, self.height
        station = tm.Vector3(x=self.boat[0] + dx, y=self.boat[1], z=self.boat[2] + dy)
        length = math.hypot(dx, dy) * (1.0 + self.sag)
        ref = tm.PlannerReference(dx_m=dx, dy_m=dy, r=self.r, length_ref_m=length, method=FIXED)
        return {
            "uav/setpoint": tm.UavSetpoint(position=station),
            "winch/command": tm.WinchCommand(mode=TRACK, length_ref_m=length),
            "planner/reference": ref,
        }

    def stats(self) -> dict[str, float]:
        return {}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    provider.arguments(p, "planner")
    p.add_argument("--r", type=float, default=0.46, help="dx/dy of the station")
    p.add_argument("--height", type=float, default=50.0, help="station above the winch (m)")
    p.add_argument("--sag", type=float, default=0.02, help="length over the chord (fraction)")
    args = p.parse_args(argv)
    return provider.serve("planner", Planner(args.r, args.height, args.sag), args)


if __name__ == "__main__":
    sys.exit(main())
