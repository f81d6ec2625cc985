#!/usr/bin/env python3
"""Cost per tick of the plant tether with wind drag, against today's no-drag plant, one run.

Usage::

    python -m bench.bench_tether [--ticks 3000] [--moordyn] [--fallback] [--fold]

Both plants solve the same sequence: the sea-state-4 station with the boat heaving and
drifting and the UAV wandering around its station (0.3 m), the wind of the scenario's
disturbance model (Beaufort 5 toward the UAV, Dryden turbulence, gusts) at 50 Hz, the
shape at 10 Hz as in the winch service. Each plant's CPU time per tick (process time,
best of --repeats, interleaved so load changes hit both alike) and the ratio. With
--moordyn, the issue-15 cases against MoorDyn's static equilibrium (30 segments) too.

--fallback: the same sequence in issue 22's headwind (Beaufort 5 from the UAV toward the
boat, the slack length at r = 0.6, and the default robust length at r = 0.46): how often
the chain (``twin.physics.tether_lumped``) stands in for the shot, and the cost of a tick
on each. --fold: the frozen tick the shot failed at, against the continuous line (256 RK4
steps), the 16-step shot, and MoorDyn's static equilibrium at 50 segments (~2 min).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from twin.contract import scenario
from twin.physics import sea, tether_drag, tether_lumped
from twin.physics.reference import nominal_length, station
from twin.physics.tether import PlantTether, regime
from twin.physics.tether_drag import WindProfile
from twin.physics.wind import WindModel, beaufort_mean_speed, power_law_speed


def _inputs(ticks: int, sets: tuple[str, ...] = ()) -> list[tuple]:
    """(A, B, length, sea level, with_shape, wind) per tick, from the scenario's models (the
    packaged sea-state-4 with ``sets``, ``--set``'s TABLE.KEY=VALUE)."""
    sc = scenario.load("sea-state-4").with_overrides(list(sets))
    a0 = (0.0, 0.0, sc.tether.freeboard_m)
    station_b, length0 = station(sc.planner, a0), nominal_length(sc.planner, sc.tether.lam_kg_m)
    dt = sc.run.dt_s
    heave = sea.BoatHeave(sea.WaveField(sc.sea, 1))
    wind_model = WindModel(sc.wind, 2)
    height = sc.tether.freeboard_m + sc.planner.height_m
    rng = np.random.default_rng(3)
    wander = np.cumsum(rng.normal(0.0, 0.003, (ticks, 3)), axis=0).clip(-0.3, 0.3)
    rows = []
    for k in range(ticks):
        t = k * dt
        z = float(heave.heave(t))
        velocity, _, _ = wind_model.step(dt, height)
        a = (0.0, 0.0, sc.tether.freeboard_m + z)
        b = tuple(float(v) for v in np.add(station_b, wander[k]))
        air = WindProfile(tuple(float(v) for v in velocity), height, sc.wind.shear_exponent)
        rows.append((a, b, length0 + 0.5 * z, z, k % 5 == 0, air))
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
    from tests.support import moordyn_static
    from twin.physics import tether_drag as td

    a, b, length, station = (0.0, 0.0, 0.8), (23.0, 0.0, 50.8), 57.67, 50.8
    speed = float(power_law_speed(beaufort_mean_speed(5), station))
    line = td.DragLine(0.042 * 9.81, 2e5, 0.5 * 1.225 * 1.2 * 0.005)
    out = []
    for name, d in (("toward the UAV", 1.0), ("toward the boat", -1.0), ("crosswind", 0.0)):
        velocity = (speed * d, speed * (d == 0.0), 0.0)
        ours = td.solve(a, b, length, line, td.WindProfile(velocity, station))
        ref = moordyn_static.static(a, b, length, velocity, station, segments=30)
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


HEADWIND = (f"wind.direction_rad={math.pi}",)
FALLBACK_CASES = (
    ("headwind, slack, r 0.6", (*HEADWIND, "planner.method=slack", "planner.offset_ratio=0.6")),
    ("headwind, robust, r 0.46", HEADWIND),
    ("sea-state-4 as packaged", ()),
)


def bench_fallback(ticks: int) -> list[tuple[str, float, float, float]]:
    """(case, share of ticks on the chain, CPU us a shot tick, CPU us a chain tick)."""
    out = []
    for name, sets in FALLBACK_CASES:
        tether = PlantTether(scenario.load("sea-state-4").tether)
        spent = {True: [], False: []}
        for a, b, length, sea_z, with_shape, air in _inputs(ticks, sets):
            before, start = tether.chain_solves, time.process_time()
            tether.solve(a, b, length, sea_z, with_shape, air)
            spent[tether.chain_solves > before].append(time.process_time() - start)
        mean = {k: 1e6 * sum(v) / len(v) if v else math.nan for k, v in spent.items()}
        out.append((name, len(spent[True]) / ticks, mean[False], mean[True]))
    return out


def bench_fold() -> list[tuple[str, float, float, float, str]]:
    """(solver, T_A N, T_B N, least tension N, regime) at the frozen tick the shot failed."""
    from tests.support import moordyn_static

    a = (0.005698183270512755, 0.0007005797013076315, 0.9303150001932885)
    b = (29.95589482107991, 0.030599273987055416, 50.787192639392615)
    length, wind = 61.830664650402056, (-11.66791467973049, 0.8417813550451271, -0.84149242199596)
    air = WindProfile(wind, 50.8)
    line = PlantTether(scenario.load("sea-state-4").tether).line
    chain = tether_lumped.solve(a, b, length, line, air)
    fine = tether_drag.DragLine(line.w, line.ea_n, line.k, 256)
    shots = [
        (name, tether_drag.solve(a, b, length, dl, air, chain.tension_a))
        for name, dl in (("shot, 16 RK4 steps", line), ("shot, 256 RK4 steps", fine))
    ]
    md = moordyn_static.static(a, b, length, wind, 50.8, segments=50)
    seg = np.diff(md.nodes, axis=0)
    md_least = float((2e5 * (np.linalg.norm(seg, axis=1) / (length / 50) - 1.0)).min())

    def row(name, t_a, t_b, least, lowest_z):
        alpha = math.atan2(t_a[2], math.hypot(t_a[0], t_a[1]))
        chord = math.dist(a, b)
        return (
            name,
            math.hypot(*t_a),
            math.hypot(*t_b),
            least,
            regime(alpha, chord, length, lowest_z),
        )

    out = [
        row(
            "chain, 100 segments",
            chain.tension_a,
            chain.tension_b,
            chain.min_tension_n,
            float(chain.nodes[:, 2].min()),
        )
    ]
    for name, sol in shots:
        least = min(math.hypot(*t) for t in sol.tensions)
        out.append(row(name, sol.tension_a, sol.tension_b, least, min(p[2] for p in sol.nodes)))
    out.append(
        row(
            "MoorDyn, 50 segments",
            md.tension_a,
            md.tension_b,
            md_least,
            float(md.nodes[:, 2].min()),
        )
    )
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--ticks", type=int, default=3000, help="ticks per plant (50 Hz)")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many")
    parser.add_argument("--moordyn", action="store_true", help="compare with MoorDyn too")
    parser.add_argument(
        "--fallback", action="store_true", help="the chain's share and cost in a headwind"
    )
    parser.add_argument(
        "--fold", action="store_true", help="the fold band against MoorDyn (~2 min)"
    )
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
    if args.fallback:
        print("case | ticks on the chain | CPU a shot tick / a chain tick")
        for name, share, shot_us, chain_us in bench_fallback(args.ticks):
            print(f"{name} | {share:.1%} | {shot_us:.0f} us / {chain_us:.0f} us")
    if args.fold:
        print("solver | T_A (N) | T_B (N) | least tension (N) | regime")
        for name, t_a, t_b, least, reg in bench_fold():
            print(f"{name} | {t_a:.3f} | {t_b:.3f} | {least:.3f} | {reg}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
