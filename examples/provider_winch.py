"""Template: an external ``winch`` provider, e.g. a bridge to the drum's encoder and load cell.

It reads ``winch/command`` (the planner's length reference), ``usv/state`` (winch point A)
and ``uav/state`` (the UAV at B), and publishes ``winch/state`` (length, rate, tension at the
drum) and ``tether/state`` (the catenary between A and B: tensions, angles, clearance,
regime, the force on the UAV) for every tick, with zenoh and protobuf only (the kit
``tethertwin-msgs``). Replace :class:`Drum` by the device (encoder length and rate, load
cell tension) and keep :func:`catenary` for the tether the device cannot measure.
``health/winch`` carries the figures the run summary shows (``time_taut_s``,
``time_slack_s``, ``time_fouled_s``, ``tension_b_max_n``, ``tension_b_mean_n``,
``length_error_max_m``, ``length_error_rms_m``, ``energy_j``). Try it::

    twin launch --external winch &
    python examples/provider_winch.py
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
TRACK, HOLD, REEL_IN = 1, 2, 3  # WinchMode
SLACK, SEMI_SLACK, TAUT, FOULED = 1, 2, 3, 4  # TetherRegime


def catenary(dx: float, dy: float, length: float, lam_kg_m: float) -> tuple[float, float, float]:
    """Static catenary of ``length`` m between ends dx apart and dy up: (a m, T_A N, T_B N).

    Solves sinh(u)/u = sqrt(L^2 - dy^2)/dx for u = dx/(2a) by bisection; a taut or vertical
    tether gets a huge a (the tensions then follow the chord's weight only).
    """
    chord2 = dx * dx + dy * dy
    if dx < 1e-6 or length * length <= chord2 * (1 + 1e-9):
        a = 1e6
        return a, lam_kg_m * G * a, lam_kg_m * G * (a + max(dy, 0.0))
    target = math.sqrt(length * length - dy * dy) / dx
    lo, hi = 1e-9, 50.0
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if math.sinh(mid) / mid < target else (lo, mid)
    u = 0.5 * (lo + hi)
    a = dx / (2 * u)
    coth = math.cosh(u) / math.sinh(u)
    half_w = 0.5 * lam_kg_m * G
    return a, half_w * (length * coth - dy), half_w * (length * coth + dy)


class Drum:
    """Stand-in for the drum: tracks the commanded length under rate and acceleration
    limits; the tether from A to B is the static catenary of the paid-out length."""

    def __init__(self, length_m: float, lam_kg_m: float = 0.042) -> None:
        self.length, self.rate, self.lam = length_m, 0.0, lam_kg_m
        self.gain_per_s, self.rate_max, self.accel_max = 2.0, 2.0, 4.0
        self.figures = dict.fromkeys(
            ("time_taut_s", "time_slack_s", "time_fouled_s", "tension_b_max_n", "energy_j"), 0.0
        )
        self.steps = 0
        self.sum_tb = self.err_max = self.sum_err2 = 0.0

    def step(self, tick: int, t_s: float, dt_s: float, inputs: dict) -> dict:
        cmd, usv, uav = (inputs.get(k) for k in ("winch/command", "usv/state", "uav/state"))
        ref = cmd.length_ref_m if cmd is not None and cmd.mode == TRACK else self.length
        if cmd is not None and cmd.mode == REEL_IN:
            ref = 0.0
        ff = cmd.rate_ff_mps if cmd is not None and cmd.mode == TRACK else 0.0
        want = max(-self.rate_max, min(self.rate_max, self.gain_per_s * (ref - self.length) + ff))
        dv = max(-self.accel_max * dt_s, min(self.accel_max * dt_s, want - self.rate))
        self.rate += dv
        self.length = max(0.0, self.length + self.rate * dt_s)
        a_pt = usv.winch_point if usv is not None else tm.Vector3(z=0.8)
        b_pt = uav.position if uav is not None else tm.Vector3(x=23.0, z=50.8)
        sea = usv.sea_surface_z_m if usv is not None else 0.0
        tether = self.tether(a_pt, b_pt, sea)
        self.account(tether, ref, dt_s)
        state = tm.WinchState(
            length_m=self.length,
            rate_mps=self.rate,
            accel_mps2=dv / dt_s,
            tension_n=tether.tension_a_n,
            motor_power_w=max(0.0, -self.rate * tether.tension_a_n),
            length_ref_m=ref,
            mode=cmd.mode if cmd is not None else HOLD,
        )
        return {"winch/state": state, "tether/state": tether}

    def tether(self, a_pt, b_pt, sea_z: float):
        ex, ey = b_pt.x - a_pt.x, b_pt.y - a_pt.y
        dx, dy = math.hypot(ex, ey), b_pt.z - a_pt.z
        a, t_a, t_b = catenary(dx, dy, self.length, self.lam)
        h = self.lam * G * a
        v_b = math.sqrt(max(t_b * t_b - h * h, 0.0))
        v_a = v_b - self.lam * G * self.length  # vertical pull at A toward B (up > 0)
        alpha, beta = math.atan2(v_a, h), math.atan2(v_b, h)
        low = a_pt.z - (max(t_a - h, 0.0) / (self.lam * G) if v_a < 0 else 0.0)
        clearance = low - sea_z
        taut = math.hypot(dx, dy) >= self.length
        regime = FOULED if clearance <= 0 else TAUT if taut else SLACK if v_a < 0 else SEMI_SLACK
        ux, uy = (ex / dx, ey / dx) if dx > 1e-9 else (0.0, 0.0)
        return tm.TetherState(
            dx_m=dx,
            dy_m=dy,
            length_m=self.length,
            a_m=a,
            tension_a_n=t_a,
            tension_b_n=t_b,
            alpha_rad=alpha,
            beta_rad=beta,
            clearance_m=clearance,
            regime=regime,
            force_on_uav=tm.Vector3(x=-h * ux, y=-h * uy, z=-v_b),
            min_segment_tension_n=h if v_a < 0 else t_a,  # at the lowest point, where V = 0
        )

    def account(self, tether, ref: float, dt_s: float) -> None:
        f = self.figures
        name = {TAUT: "time_taut_s", SLACK: "time_slack_s", FOULED: "time_fouled_s"}
        if tether.regime in name:
            f[name[tether.regime]] += dt_s
        f["tension_b_max_n"] = max(f["tension_b_max_n"], tether.tension_b_n)
        f["energy_j"] += max(0.0, -self.rate * tether.tension_a_n) * dt_s
        err = abs(ref - self.length)
        self.steps += 1
        self.sum_tb += tether.tension_b_n
        self.err_max = max(self.err_max, err)
        self.sum_err2 += err * err

    def stats(self) -> dict[str, float]:
        n = max(self.steps, 1)
        return self.figures | {
            "tension_b_mean_n": self.sum_tb / n,
            "length_error_max_m": self.err_max,
            "length_error_rms_m": math.sqrt(self.sum_err2 / n),
        }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    provider.arguments(p, "winch")
    p.add_argument("--length", type=float, default=56.0, help="paid-out length at start (m)")
    args = p.parse_args(argv)
    return provider.serve("winch", Drum(args.length), args)


if __name__ == "__main__":
    sys.exit(main())
