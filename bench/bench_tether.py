#!/usr/bin/env python3
"""Cost per tick of the plant tether with wind drag, against today's no-drag plant, one run.

Usage::

    python bench/bench_tether.py [--ticks 3000] [--moordyn]

Both plants solve the same sequence: the sea-state-4 station with the boat heaving and
drifting and the UAV wandering around its station (0.3 m), the wind of the scenario's
disturbance model (Beaufort 5 toward the UAV, Dryden turbulence, gusts) at 50 Hz, the
shape at 10 Hz as in the winch service. Each plant's CPU time per tick (process time,
best of --repeats, interleaved so load changes hit both alike) and the ratio. With
--moordyn, the issue-15 cases against MoorDyn's static equilibrium (30 segments) too.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from twin.physics import sea
from twin.physics.tether import PlantTether
from twin.physics.tether_drag import WindProfile
from twin.runtime import scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _inputs(ticks: int) -> list[tuple]:
    """(A, B, length, sea level, with_shape, wind) per tick, from the scenario's models."""
    sc = scenario.load("sea-state-4")
    dt = sc.run.dt_s
    heave = sea.BoatHeave(sea.WaveField(sc.sea, 1))
    wind_model = sea.WindModel(sc.wind, 2)
    height = sc.tether.freeboard_m + sc.planner.height_m
    rng = np.random.default_rng(3)
    wander = np.cumsum(rng.normal(0.0, 0.003, (ticks, 3)), axis=0).clip(-0.3, 0.3)
    rows = []
    for k in range(ticks):
        t = k * dt
        z = float(heave.heave(t))
        velocity, _, _ = wind_model.step(dt, height)
        a = (0.0, 0.0, sc.tether.freeboard_m + z)
        b = tuple(float(v) for v in (23.0, 0.0, height) + wander[k])
        air = WindProfile(tuple(float(v) for v in velocity), height, sc.wind.shear_exponent)
        rows.append((a, b, 57.67 + 0.5 * z, z, k % 5 == 0, air))
    return rows


def _time(tether: PlantTether, rows: list[tuple], drag: bool) -> float:
    start = time.process_time()
    for a, b, length, sea_z, with_shape, air in rows:
        tether.solve(a, b, length, sea_z, with_shape, air if drag else None)
    return (time.process_time() - start) / len(rows)


def bench_cost(ticks: int, repeats: int) -> dict[str, float]:
    rows = _inputs(ticks)
    sc = scenario.load("sea-state-4")
    best = {"calm": math.inf, "drag": math.inf}
    for _ in range(repeats):
        for name in best:
            best[name] = min(best[name], _time(PlantTether(sc.tether), rows, name == "drag"))
    return {
        "calm_us": best["calm"] * 1e6,
        "drag_us": best["drag"] * 1e6,
        "ratio": best["drag"] / best["calm"],
    }


def bench_moordyn() -> list[tuple[str, float, float, float, float]]:
    """(case, our T_A, MoorDyn's T_A, our T_B, MoorDyn's T_B) for the issue-15 cases."""
    import _moordyn

    from twin.physics import tether_drag as td

    a, b, length, station = (0.0, 0.0, 0.8), (23.0, 0.0, 50.8), 57.67, 50.8
    speed = float(sea.power_law_speed(sea.beaufort_mean_speed(5), station))
    line = td.DragLine(0.042 * 9.81, 2e5, 0.5 * 1.225 * 1.2 * 0.005)
    out = []
    for name, d in (("toward the UAV", 1.0), ("toward the boat", -1.0), ("crosswind", 0.0)):
        velocity = (speed * d, speed * (d == 0.0), 0.0)
        ours = td.solve(a, b, length, line, td.WindProfile(velocity, station))
        ref = _moordyn.static(a, b, length, velocity, station, segments=30)
        out.append(
            (
                name,
                math.hypot(*ours.tension_a),
                float(np.linalg.norm(ref.tension_a)),
                math.hypot(*ours.tension_b),
                float(np.linalg.norm(ref.tension_b)),
            )
        )
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=3000, help="ticks per plant (50 Hz)")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many")
    parser.add_argument("--moordyn", action="store_true", help="compare with MoorDyn too")
    args = parser.parse_args()
    cost = bench_cost(args.ticks, args.repeats)
    print(
        f"per tick: no drag {cost['calm_us']:.0f} us, with drag {cost['drag_us']:.0f} us "
        f"(x{cost['ratio']:.1f}); at 50 Hz the drag plant uses "
        f"{cost['drag_us'] * 50 / 1e4:.1f} % of a core"
    )
    if args.moordyn:
        print("case | T_A ours / MoorDyn (N) | T_B ours / MoorDyn (N)")
        for name, ta, ta_ref, tb, tb_ref in bench_moordyn():
            print(
                f"{name} | {ta:.2f} / {ta_ref:.2f} ({ta / ta_ref - 1:+.2%}) | "
                f"{tb:.2f} / {tb_ref:.2f} ({tb / tb_ref - 1:+.2%})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
