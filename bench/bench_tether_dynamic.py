"""The dynamic tether plant (MoorDyn): its cost per tick, and its dynamic amplification.

    python bench/bench_tether_dynamic.py [--ticks 500]          # CPU per 20 ms tick
    python bench/bench_tether_dynamic.py --table [--json PATH]  # ~10 min of CPU

Speed: CPU time (process_time) per 50 Hz tick of ``DynamicTether.step`` at the scenario's
station (dx 23 m, dy 50 m, L 57.67 m; the default 30-segment main line and 25-segment reel,
RK4 at 0.165 ms), calm and in a Beaufort 5 wind toward the UAV, A still and heaving; and of
the quasi-static ``PlantTether.solve`` on the same ticks.

Table: sinusoidal heave of A (amplitude ramped in over two periods with sin^2, then two
periods measured), B fixed at the station, calm air; fixed length, or the compensating
length (the planner's robust length, 5 % limit, at the instantaneous dy, as
``twin.physics.reference`` computes it). For T_A and T_B: the peak ratio max(dynamic) /
max(quasi-static) over the measured periods, and the first-harmonic amplitude of each (at
the heave frequency) and their ratio; also whether a segment went slack.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from twin.physics import catenary, sea
from twin.physics import tether_drag as td
from twin.physics.tether import PlantTether, TetherParams
from twin.physics.tether_dynamic import DynamicTether

A = (0.0, 0.0, 0.8)
B = (23.0, 0.0, 50.8)
L = 57.67
DT = 0.02
PERIODS_S = (4.0, 6.0, 8.0, 10.0, 14.0)
AMPLITUDES_M = (0.5, 1.0, 1.5)


def bench_speed(ticks: int) -> list[tuple[str, float, float]]:
    """(case, dynamic µs/tick, quasi-static µs/tick)."""
    station = B[2]
    wind = td.WindProfile(
        (float(sea.power_law_speed(sea.beaufort_mean_speed(5), station)), 0.0, 0.0), station
    )
    rows = []
    for name, air, heave in (
        ("calm, A still", None, 0.0),
        ("calm, A heaving 1 m at 8 s", None, 1.0),
        ("Beaufort 5 toward the UAV, A heaving", wind, 1.0),
    ):
        plant = DynamicTether(TetherParams(model="dynamic"), A, B, L, air)
        qs = PlantTether(TetherParams())
        geometry = [
            (A[0], A[1], A[2] + heave * math.sin(2 * math.pi * k * DT / 8.0))
            for k in range(1, ticks + 1)
        ]
        t0 = time.process_time()
        for a in geometry:
            plant.step(a, B, L, DT, 0.0, True, air)
        dyn = (time.process_time() - t0) / ticks * 1e6
        t0 = time.process_time()
        for a in geometry:
            qs.solve(a, B, L, 0.0, True, air)
        rows.append((name, dyn, (time.process_time() - t0) / ticks * 1e6))
        plant.close()
    return rows


def _harmonic(x: np.ndarray, t: np.ndarray, period: float) -> float:
    """Amplitude of x's component at 1 / period (x over whole periods)."""
    w = 2 * math.pi / period
    return float(2.0 * math.hypot(np.mean(x * np.cos(w * t)), np.mean(x * np.sin(w * t))))


def run_case(period: float, amplitude: float, compensate: bool) -> dict:
    """One heave case (module docstring); ratios dynamic / quasi-static."""
    n_ramp, n_meas = round(2 * period / DT), round(2 * period / DT)
    plant = DynamicTether(TetherParams(model="dynamic"), A, B, L, None)
    qs = PlantTether(TetherParams())
    k_all = np.arange(1, n_ramp + n_meas + 1)
    t = k_all * DT
    env = np.where(k_all <= n_ramp, np.sin(0.5 * math.pi * np.minimum(k_all / n_ramp, 1)) ** 2, 1)
    za = A[2] + amplitude * env * np.sin(2 * math.pi * t / period)
    dy = B[2] - za
    lengths = catenary.robust_length(B[0] - A[0], dy, 0.05) if compensate else np.full_like(dy, L)
    lengths = lengths - (float(catenary.robust_length(23.0, 50.0, 0.05)) - L) * compensate
    rows, slack = [], False
    for k, z, length in zip(k_all, za, lengths, strict=True):
        a = (A[0], A[1], float(z))
        s = plant.step(a, B, float(length), DT, 0.0, with_shape=False)
        if k > n_ramp:
            q = qs.solve(a, B, float(length), 0.0, False)
            rows.append((s.tension_a_n, s.tension_b_n, q.tension_a_n, q.tension_b_n))
            slack |= s.slack
    plant.close()
    x = np.array(rows)
    tm = t[n_ramp:]
    out = {"period_s": period, "amplitude_m": amplitude, "compensating": compensate}
    for end, (d, q) in (("a", (0, 2)), ("b", (1, 3))):
        out[f"peak_{end}"] = float(x[:, d].max() / x[:, q].max())
        out[f"max_{end}_n"] = float(x[:, d].max())
        out[f"h1_{end}_dyn_n"] = _harmonic(x[:, d], tm, period)
        out[f"h1_{end}_qs_n"] = _harmonic(x[:, q], tm, period)
        out[f"h1_{end}"] = out[f"h1_{end}_dyn_n"] / out[f"h1_{end}_qs_n"]
    out["slack"] = slack
    out["length_range_m"] = float(lengths.max() - lengths.min())
    return out


def table() -> list[dict]:
    results = []
    for compensate in (False, True):
        for amplitude in AMPLITUDES_M:
            for period in PERIODS_S:
                t0 = time.process_time()
                r = run_case(period, amplitude, compensate)
                r["cpu_s"] = time.process_time() - t0
                results.append(r)
                print(
                    f"{'comp' if compensate else 'fixed'} {amplitude:.1f} m {period:4.0f} s: "
                    f"peak A {r['peak_a']:.2f} B {r['peak_b']:.2f}  "
                    f"H1 A {r['h1_a']:.2f} ({r['h1_a_dyn_n']:.2f}/{r['h1_a_qs_n']:.2f} N) "
                    f"B {r['h1_b']:.2f} ({r['h1_b_dyn_n']:.2f}/{r['h1_b_qs_n']:.2f} N)  "
                    f"max A {r['max_a_n']:.1f} B {r['max_b_n']:.1f} N"
                    f"{'  slack' if r['slack'] else ''}  [{r['cpu_s']:.0f} s]",
                    flush=True,
                )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument("--table", action="store_true", help="the amplification table")
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args()
    if args.table:
        results: object = table()
    else:
        results = bench_speed(args.ticks)
        for name, dyn, qs in results:
            print(f"{name:40s} dynamic {dyn:8.0f} µs/tick ({dyn / 200:.0f} % of real time)")
            print(f"{'':40s} quasi-static {qs:5.0f} µs/tick")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
