"""The dynamic tether plant (MoorDyn): its cost per tick, and its dynamic amplification.

    python -m bench.bench_tether_dynamic [--ticks 500]          # CPU per 20 ms tick
    python -m bench.bench_tether_dynamic --table [--json PATH]  # ~10 min of CPU
    python -m bench.bench_tether_dynamic --irregular [--seconds 600]  # ~10 min of CPU
    python -m bench.bench_tether_dynamic --held                 # ~1 min
    python -m bench.bench_tether_dynamic --relay                # ~1 min
    python -m bench.bench_tether_dynamic --sea                  # ~2 min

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

Irregular (issue 15's comparison): the scenario's sea state 4 (JONSWAP, Hs 1.875 m, Tp 8 s)
heaving A for ``--seconds``, B fixed, calm air, fixed or compensating length as above: for T_A
and T_B the std, max and correlation of dynamic with quasi-static, and the slack fraction.

Held: A heaving 1 m at 4, 5 and 8 s, the plant fed its 50 Hz samples interpolated (the plant's
coupling) or held (each sample reached within 0.2 ms and held for the rest of the tick),
against 5 ms ticks: the first harmonic of T_A.

A heaves with the sea under it (the boat follows the surface, A 0.8 m above it), which is the
plant's contact plane.

Relay: the default plant reels in 10 m and pays out 10 m (a cosine ramp over 20 s, then 4 s
held), B on the station's line of sight from A scaled with the length (the UAV descending
and climbing, the line semi-slack throughout), calm air, its mesh re-laid beyond its reel's
travel: the re-lays, their CPU, the jump of T_A there (the largest second difference over
the re-lay's tick and the next two, against the largest elsewhere) and T_A, T_B against the
quasi-static plant; the same with the state merely interpolated along the arc at a re-lay.

Sea: A in a Hs 3 m sea (120 s, seed 1), B fixed, fixed length, calm air, the contact plane
heaving with the sea under the boat (the plant's) or fixed at the mean sea surface: peak T_A
and T_B. And a line lowered onto a calm sea (A 0.8 m, B 10 m out and 6.8 m up, paid out from
12 to 20 m over 10 s, then held 20 s): its least clearance while it lands, and over the last
10 s the vertical balance of the sea's contact force and the ends' pulls against its weight.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from pathlib import Path

import numpy as np

from twin.physics import catenary, sea, tether_dynamic
from twin.physics import tether_drag as td
from twin.physics.tether import PlantTether, TetherParams
from twin.physics.tether_dynamic import DynamicTether
from twin.physics.wind import beaufort_mean_speed, power_law_speed

A = (0.0, 0.0, 0.8)
B = (23.0, 0.0, 50.8)
L = 57.67
DT = 0.02
PERIODS_S = (4.0, 6.0, 8.0, 10.0, 14.0)
AMPLITUDES_M = (0.5, 1.0, 1.5)

DYNAMIC = TetherParams(model="dynamic")
"""The dynamic plant every measurement builds; ``--tether KEY=VALUE`` changes it (a reel
design against the default, say)."""


def bench_speed(ticks: int) -> list[tuple[str, float, float]]:
    """(case, dynamic µs/tick, quasi-static µs/tick)."""
    station = B[2]
    wind = td.WindProfile(
        (float(power_law_speed(beaufort_mean_speed(5), station)), 0.0, 0.0), station
    )
    rows = []
    for name, air, heave in (
        ("calm, A still", None, 0.0),
        ("calm, A heaving 1 m at 8 s", None, 1.0),
        ("Beaufort 5 toward the UAV, A heaving", wind, 1.0),
    ):
        plant = DynamicTether(DYNAMIC, A, B, L, air)
        qs = PlantTether(TetherParams())
        geometry = [
            (A[0], A[1], A[2] + heave * math.sin(2 * math.pi * k * DT / 8.0))
            for k in range(1, ticks + 1)
        ]
        t0 = time.process_time()
        for a in geometry:
            plant.step(a, B, L, DT, a[2] - A[2], True, air)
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


def _lengths(za: np.ndarray, compensate: bool) -> np.ndarray:
    """The fixed length, or the planner's robust length at the instantaneous dy, shifted to
    start at L."""
    if not compensate:
        return np.full_like(za, L)
    return catenary.robust_length(B[0] - A[0], B[2] - za, 0.05) - (
        float(catenary.robust_length(23.0, 50.0, 0.05)) - L
    )


def _sea_heave(seconds: float, seed: int = 1) -> np.ndarray:
    """A's height at every tick 1..N of the packaged sea state 4 (m, world)."""
    heave = sea.BoatHeave(sea.WaveField(sea.SeaParams(), seed))
    return A[2] + heave.heave(np.arange(1, round(seconds / DT) + 1) * DT)


def _drive(za: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The default dynamic plant, started still at A = (A_x, A_y, za[0]), B and lengths[0],
    and the quasi-static one, both driven through A's heights za[1:] and lengths[1:] with
    B fixed, calm air: per tick T_A, T_B (dynamic), T_A, T_B (quasi-static), slack (0/1)."""
    a0 = (A[0], A[1], float(za[0]))
    plant = DynamicTether(DYNAMIC, a0, B, float(lengths[0]), None, sea_surface_z_m=a0[2] - A[2])
    qs = PlantTether(TetherParams())
    rows = []
    for z, length in zip(za[1:], lengths[1:], strict=True):
        a = (A[0], A[1], float(z))
        s = plant.step(a, B, float(length), DT, a[2] - A[2], with_shape=False)
        q = qs.solve(a, B, float(length), 0.0, False)
        rows.append((s.tension_a_n, s.tension_b_n, q.tension_a_n, q.tension_b_n, s.slack))
    plant.close()
    return np.array(rows, dtype=float)


def run_case(period: float, amplitude: float, compensate: bool) -> dict:
    """One heave case (module docstring); ratios dynamic / quasi-static."""
    n_ramp, n_meas = round(2 * period / DT), round(2 * period / DT)
    k_all = np.arange(0, n_ramp + n_meas + 1)  # tick 0: the start, A at rest at A[2]
    t = k_all * DT
    env = np.where(k_all <= n_ramp, np.sin(0.5 * math.pi * np.minimum(k_all / n_ramp, 1)) ** 2, 1)
    za = A[2] + amplitude * env * np.sin(2 * math.pi * t / period)
    lengths = _lengths(za, compensate)
    x = _drive(za, lengths)[n_ramp:]  # row i is tick i + 1: the measured ticks n_ramp + 1 ...
    slack = bool(x[:, 4].any())
    tm = t[n_ramp + 1 :]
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


def irregular(seconds: float) -> list[dict]:
    """Sea state 4 at A, fixed and compensating length (module docstring)."""
    za = _sea_heave(seconds)
    results = []
    for compensate in (False, True):
        lengths = _lengths(za, compensate)
        t0 = time.process_time()
        rows = _drive(za, lengths)
        x = rows[round(10.0 / DT) :]  # after the start's first 10 s
        slack_fraction = float(rows[:, 4].mean())
        r = {"compensating": compensate, "seconds": seconds, "slack_fraction": slack_fraction}
        for end, (d, q) in (("a", (0, 2)), ("b", (1, 3))):
            r[f"std_{end}_dyn_n"], r[f"std_{end}_qs_n"] = float(x[:, d].std()), float(x[:, q].std())
            r[f"max_{end}_dyn_n"], r[f"max_{end}_qs_n"] = float(x[:, d].max()), float(x[:, q].max())
            r[f"corr_{end}"] = float(np.corrcoef(x[:, d], x[:, q])[0, 1])
        r["cpu_s"] = time.process_time() - t0
        results.append(r)
        print(
            f"{'compensating' if compensate else 'fixed'}: "
            + "  ".join(
                f"T_{e.upper()} std {r[f'std_{e}_dyn_n']:.2f}/{r[f'std_{e}_qs_n']:.2f} N, "
                f"max {r[f'max_{e}_dyn_n']:.1f}/{r[f'max_{e}_qs_n']:.1f} N, "
                f"corr {r[f'corr_{e}']:.2f}"
                for e in ("a", "b")
            )
            + f"  slack {100 * r['slack_fraction']:.2f} %  [{r['cpu_s']:.0f} s]",
            flush=True,
        )
    return results


def held() -> list[dict]:
    """The T_A harmonic with A's samples interpolated, held, and at 5 ms (module docstring)."""
    seconds = 24.0

    def run(period: float, amplitude: float, tick: float, hold: bool) -> float:
        plant = DynamicTether(DYNAMIC, A, B, L, None, tick_s=tick)
        t = np.arange(1, round(seconds / tick) + 1) * tick
        za = A[2] + amplitude * np.minimum(t / 8.0, 1.0) * np.sin(2 * math.pi * t / period)
        t_a = []
        for z in za:
            a = (A[0], A[1], float(z))
            if hold:  # reach the sample at once, then keep it for the tick
                plant.step(a, B, L, 2e-4, a[2] - A[2], with_shape=False)
                s = plant.step(a, B, L, tick - 2e-4, a[2] - A[2], with_shape=False)
            else:
                s = plant.step(a, B, L, tick, a[2] - A[2], with_shape=False)
            t_a.append(s.tension_a_n)
        plant.close()
        last = t > seconds - 2 * period
        return _harmonic(np.array(t_a)[last], t[last], period)

    results = []
    for period, amplitude in ((4.0, 1.0), (5.0, 1.0), (8.0, 1.0)):
        fine, smooth, stepped = (
            run(period, amplitude, tick, hold)
            for tick, hold in ((0.005, False), (DT, False), (DT, True))
        )
        results.append(
            {
                "period_s": period,
                "amplitude_m": amplitude,
                "h1_a_5ms_n": fine,
                "h1_a_interpolated_n": smooth,
                "h1_a_held_n": stepped,
            }
        )
        print(
            f"T_A first harmonic, {amplitude:g} m at {period:g} s: 5 ms ticks {fine:.3f} N; "
            f"50 Hz interpolated {smooth:.3f} N ({100 * (smooth / fine - 1):+.1f} %); "
            f"50 Hz held {stepped:.3f} N ({100 * (stepped / fine - 1):+.1f} %)",
            flush=True,
        )
    return results


def _interpolated(old, x, v, new, ea_n):
    """A re-lay's state merely interpolated along the arc (the comparison)."""
    s = np.clip(new.arc_m, old.arc_m[0], old.arc_m[-1])
    return tuple(
        np.column_stack([np.interp(s, old.arc_m, f[:, k]) for k in range(3)]) for f in (x, v)
    )


def _reel(span_m: float, seconds: float = 20.0) -> dict:
    """The default plant reeling ``span_m`` (module docstring: relay), with the quasi-static."""
    plant = DynamicTether(DYNAMIC, A, B, L, None)
    qs = PlantTether(TetherParams())
    rows, relays, cpu = [], [], []
    for k in range(1, round((seconds + 4.0) / DT) + 1):
        length = L + 0.5 * span_m * (1.0 - math.cos(math.pi * min(k * DT / seconds, 1.0)))
        b = tuple(np.array(A) + (np.array(B) - A) * length / L)
        before, t0 = plant.relays, time.process_time()
        s = plant.step(A, b, length, DT, 0.0, with_shape=False)
        cpu.append(time.process_time() - t0)
        if plant.relays != before:
            relays.append(k - 1)
        q = qs.solve(A, b, length, 0.0, False)
        rows.append((s.tension_a_n, s.tension_b_n, q.tension_a_n, q.tension_b_n))
    plant.close()
    x, cpu = np.array(rows), np.array(cpu)
    jump = np.abs(x[2:, 0] - 2.0 * x[1:-1, 0] + x[:-2, 0])  # [i]: about row i + 1
    near = np.zeros(len(jump), dtype=bool)
    for i in relays:
        near[max(i - 1, 0) : i + 2] = True
    error = np.abs(x[:, :2] / x[:, 2:] - 1.0)
    return {
        "span_m": span_m,
        "relays": len(relays),
        "relay_cpu_ms": float(1e3 * cpu[relays].mean()) if relays else 0.0,
        "tick_cpu_ms": float(1e3 * np.delete(cpu, relays).mean()),
        "jump_a_relay_n": float(jump[near].max()) if relays else 0.0,
        "jump_a_elsewhere_n": float(jump[~near].max()),
        "max_a_n": float(x[:, 0].max()),
        "max_b_n": float(x[:, 1].max()),
        "worst_a": float(error[:, 0].max()),
        "worst_b": float(error[:, 1].max()),
        "end_a": float(error[-1, 0]),
        "end_b": float(error[-1, 1]),
    }


def relay() -> list[dict]:
    """Reel in and pay out 10 m, re-laid as the plant does and merely interpolated."""
    results, real = [], tether_dynamic.remesh
    for how, remesh in (("re-laid", real), ("interpolated", _interpolated)):
        for span in (-10.0, 10.0):
            tether_dynamic.remesh = remesh  # what DynamicTether's re-lay calls
            try:
                r = _reel(span) | {"state": how}
            finally:
                tether_dynamic.remesh = real
            results.append(r)
            print(
                f"{how} {span:+.0f} m: {r['relays']} re-lays at {r['relay_cpu_ms']:.1f} ms of CPU "
                f"(a tick {r['tick_cpu_ms']:.1f} ms); T_A's jump {r['jump_a_relay_n']:.3f} N "
                f"there, {r['jump_a_elsewhere_n']:.3f} N elsewhere; max T_A {r['max_a_n']:.2f} "
                f"T_B {r['max_b_n']:.2f} N; against quasi-static worst {100 * r['worst_a']:.1f} "
                f"/ {100 * r['worst_b']:.1f} %, at the end {100 * r['end_a']:.2f} / "
                f"{100 * r['end_b']:.2f} %",
                flush=True,
            )
    return results


def _rough_sea(contact_heaves: bool, seconds: float = 120.0) -> dict:
    """A in a Hs 3 m sea, the contact plane heaving with it or fixed (module docstring)."""
    heave = sea.BoatHeave(sea.WaveField(sea.SeaParams(hs_m=3.0), 1))
    za = A[2] + heave.heave(np.arange(0, round(seconds / DT) + 1) * DT)
    a0 = (A[0], A[1], float(za[0]))
    plane = (lambda z: z - A[2]) if contact_heaves else (lambda z: 0.0)
    plant = DynamicTether(DYNAMIC, a0, B, L, None, sea_surface_z_m=plane(za[0]))
    peaks = np.zeros(2)
    for z in za[1:]:
        s = plant.step((A[0], A[1], float(z)), B, L, DT, plane(float(z)), with_shape=False)
        peaks = np.maximum(peaks, (s.tension_a_n, s.tension_b_n))
    plant.close()
    return {"heaving": contact_heaves, "max_a_n": float(peaks[0]), "max_b_n": float(peaks[1])}


def _landing() -> dict:
    """A line lowered onto a calm sea (module docstring): clearance and vertical balance."""
    a, b, start, end = (0.0, 0.0, 0.8), (10.0, 0.0, 6.8), 12.0, 20.0
    plant = DynamicTether(DYNAMIC, a, b, start, None)
    lowest, balance = math.inf, []
    for k in range(1, round(30.0 / DT) + 1):
        length = start + 0.5 * (end - start) * (1.0 - math.cos(math.pi * min(k * DT / 10.0, 1.0)))
        s = plant.step(a, b, length, DT, 0.0, with_shape=False)
        lowest = min(lowest, s.clearance_m)
        if k * DT > 20.0:
            balance.append(_vertical_balance(plant, s))
    plant.close()
    weight = TetherParams().lam_kg_m * catenary.G * end
    return {"least_clearance_m": lowest, "balance_n": float(np.mean(balance)), "weight_n": weight}


def _vertical_balance(plant: DynamicTether, s) -> float:
    """What holds the line up (N): the sea's push and A and B (the line pulls A by T_A, at
    alpha_rad above the horizontal, and the UAV by force_on_uav): its weight when it is
    still, in calm air."""
    return plant.sea_push_n() - s.tension_a_n * math.sin(s.alpha_rad) - s.force_on_uav[2]


def sea_contact() -> list[dict]:
    """The contact plane in a rough sea, heaving and fixed; a line lowered onto the sea."""
    results = [_rough_sea(heaves) for heaves in (True, False)]
    for r in results:
        print(
            f"Hs 3 m, the contact {'heaving with the sea' if r['heaving'] else 'fixed at z = 0'}: "
            f"max T_A {r['max_a_n']:.1f} N, T_B {r['max_b_n']:.1f} N",
            flush=True,
        )
    land = _landing()
    results.append(land)
    print(
        f"lowered onto the sea: least clearance {1e3 * land['least_clearance_m']:.2f} mm; over "
        f"the last 10 s the sea and the ends hold up {land['balance_n']:.4f} N of its "
        f"{land['weight_n']:.4f} N weight",
        flush=True,
    )
    return results


def _with_fields(params: TetherParams, items: list[str]) -> TetherParams:
    """``params`` with each ``KEY=VALUE`` set (the value as the field's type), validated."""
    changes: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or key not in {f.name for f in dataclasses.fields(params)}:
            raise ValueError(f"--tether {item!r}: not KEY=VALUE with KEY a TetherParams field")
        changes[key] = type(getattr(params, key))(value)
    out = dataclasses.replace(params, **changes)
    out.validate()
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=500)
    parser.add_argument("--table", action="store_true", help="the amplification table")
    parser.add_argument(
        "--irregular", action="store_true", help="sea state 4, fixed and compensating"
    )
    parser.add_argument("--held", action="store_true", help="held against interpolated samples")
    parser.add_argument("--relay", action="store_true", help="10 m reeled in and out, re-laid")
    parser.add_argument("--sea", action="store_true", help="the sea's contact plane")
    parser.add_argument("--seconds", type=float, help="simulated s (--irregular: 600)")
    parser.add_argument("--json", type=Path, help="write the results here")
    parser.add_argument(
        "--tether",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a field of the dynamic plant's TetherParams, e.g. reel_segment_m=1.0 (repeatable)",
    )
    args = parser.parse_args()
    global DYNAMIC
    try:
        DYNAMIC = _with_fields(DYNAMIC, args.tether)
    except ValueError as exc:
        parser.error(str(exc))
    if args.table:
        results: object = table()
    elif args.irregular:
        results = irregular(args.seconds or 600.0)
    elif args.held:
        results = held()
    elif args.relay:
        results = relay()
    elif args.sea:
        results = sea_contact()
    else:
        results = bench_speed(args.ticks)
        for name, dyn, qs in results:
            print(f"{name:40s} dynamic {dyn:8.0f} µs/tick ({dyn / 200:.0f} % of real time)")
            print(f"{'':40s} quasi-static {qs:5.0f} µs/tick")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
