"""The dynamic tether in the loop: the UAV's coupling, and the winch's pay-out replayed.

    python -m bench.bench_tether_coupling --coupling [--seconds 60] [--cutoffs 2]  # ~5 min
    python -m bench.bench_tether_coupling --replay [--seconds 60]                 # ~3 min
    python -m bench.bench_tether_coupling --start [--seconds 60] [--build-up 10]  # ~9 min

Coupling: the UAV model (``twin.physics.airframe``) holding station on the dynamic line, A heaving
in the packaged sea state 4, the compensating length (the planner's robust length at the
instantaneous dy), Beaufort 5 on the UAV. The twin's lockstep exchange (each side steps on
the other's output of the previous tick) with the raw pull and through the coupling low-pass
at each cutoff, against an implicit coupling (each tick iterated four times, both models
restored between iterations, so the UAV flies on the force its own path gives): T_B's std
and max after 5 s and the fraction of its variance above 1 Hz.

Replay: an in-process quasi-static twin run (``sea-state-4``, seed 1) gives each tick's boat
winch point, UAV position, drum length and wind; they drive the dynamic line open loop (no
UAV feedback): through the reel, rescaling the whole line (no reel), and with the length held
at its start. Is the pay-out (MoorDyn rescaling segments) what raises the peaks?

Start: in-process twin runs of sea state 4 with Hs 1, 2, 3 m, seeds 1-3, both plants: the
peak T_B and T_A and the ticks with a slack segment over the whole run (what the summary and
``twin campaign tether-plants`` report) and after its first 5 s (the start's chase left out);
``--build-up S``: the sea grows from calm over S seconds (``[sea] build_up_s``).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from bench.bench_tether_dynamic import DT, A, B, _lengths, _sea_heave
from twin.contract import msgs, scenario
from twin.coordinator import inproc
from twin.physics.airframe import Uav, UavParams
from twin.physics.coupling import ForceLowPass
from twin.physics.tether import TetherParams
from twin.physics.tether_drag import WindProfile
from twin.physics.tether_dynamic import DynamicTether
from twin.physics.wind import beaufort_mean_speed, power_law_speed


def above_1_hz(x: np.ndarray) -> float:
    """The fraction of x's variance above 1 Hz (50 Hz samples)."""
    power = np.abs(np.fft.rfft(x - x.mean())) ** 2
    return float(power[np.fft.rfftfreq(len(x), DT) > 1.0].sum() / power.sum())


def _stats(name: str, t_b: list[float], cpu_s: float, settle_s: float = 5.0) -> dict:
    x = np.array(t_b)[round(settle_s / DT) :]
    r = {
        "case": name,
        "std_b_n": float(x.std()),
        "max_b_n": float(x.max()),
        "above_1_hz": above_1_hz(x),
        "cpu_s": cpu_s,
    }
    print(
        f"{name:32s} T_B std {r['std_b_n']:.2f} N, max {r['max_b_n']:.1f} N, "
        f"{100 * r['above_1_hz']:.0f} % of its variance above 1 Hz  [{cpu_s:.0f} s]",
        flush=True,
    )
    return r


def coupling(seconds: float, cutoffs: list[float]) -> list[dict]:
    """The UAV on the dynamic line: lockstep raw, lockstep low-passed, implicit (docstring)."""
    za = _sea_heave(seconds, seed=2)
    lengths = _lengths(za, True)
    wind = (float(power_law_speed(beaufort_mean_speed(5), B[2])), 0.0, 0.0)
    cases = [("lockstep, raw pull", None)]
    cases += [(f"lockstep, {fc:g} Hz low-pass", fc) for fc in cutoffs]
    cases += [("implicit (iterated)", None)]
    results = []
    for name, cutoff in cases:
        a0 = (A[0], A[1], float(za[0]))
        # The sea under the boat, which the dynamic line rests on: the winch point's heave.
        plant = DynamicTether(
            TetherParams(model="dynamic"),
            a0,
            B,
            float(lengths[0]),
            None,
            sea_surface_z_m=a0[2] - A[2],
        )
        uav = Uav(UavParams(), position=B)
        s = plant.step(a0, B, float(lengths[0]), DT, a0[2] - A[2], with_shape=False)
        uav.trim(s.force_on_uav)
        lp = ForceLowPass(cutoff, DT) if cutoff else None
        b, t_b = B, []
        t0 = time.process_time()
        for z, length in zip(za[1:], lengths[1:], strict=True):
            a = (A[0], A[1], float(z))
            if name.startswith("implicit"):
                force, saved = s.force_on_uav, (uav.snapshot(), plant.snapshot())
                for _ in range(4):
                    uav.restore(saved[0])
                    plant.restore(saved[1])
                    b_new = uav.step(DT, B, (0, 0, 0), wind, force).position
                    s = plant.step(a, b_new, float(length), DT, a[2] - A[2], with_shape=False)
                    force = s.force_on_uav
            else:  # both step on the other's previous output
                pull = lp(s.force_on_uav) if lp else s.force_on_uav
                b_new = uav.step(DT, B, (0, 0, 0), wind, pull).position
                s = plant.step(a, b, float(length), DT, a[2] - A[2], with_shape=False)
                b = tuple(b_new)
            t_b.append(s.tension_b_n)
        plant.close()
        results.append(_stats(name, t_b, time.process_time() - t0))
    return results


def _quasi_static_run(seconds: float) -> tuple[scenario.Scenario, list[dict]]:
    """Every tick's winch point, UAV position (and their velocities), drum length, wind and
    T_B of a quasi-static in-process sea-state-4 run."""
    sc = scenario.load("sea-state-4").with_run(duration_s=seconds, seed=1)
    rows: dict[int, dict] = {}

    def tap(suffix: str, payload: bytes) -> None:
        if suffix == "usv/state":
            m = msgs.UsvState.FromString(payload)
            p, v = m.winch_point, m.winch_velocity
            rows.setdefault(m.header.tick, {}).update(
                a=(p.x, p.y, p.z), va=(v.x, v.y, v.z), sea=m.sea_surface_z_m
            )
        elif suffix == "uav/state":
            m = msgs.UavState.FromString(payload)
            p, v = m.position, m.velocity
            rows.setdefault(m.header.tick, {}).update(b=(p.x, p.y, p.z), vb=(v.x, v.y, v.z))
        elif suffix == "tether/state":
            m = msgs.TetherState.FromString(payload)
            rows.setdefault(m.header.tick, {}).update(length=m.length_m, t_b=m.tension_b_n)
        elif suffix == "env/wind":
            m = msgs.WindState.FromString(payload)
            v = (m.velocity.x, m.velocity.y, m.velocity.z)
            profile = WindProfile(v, m.height_m, sc.wind.shear_exponent)
            rows.setdefault(m.header.tick, {})["wind"] = profile

    inproc.run(sc, tap)
    return sc, [rows[k] for k in sorted(rows)]


def replay(seconds: float) -> list[dict]:
    """The quasi-static run's ends, length and wind into the dynamic line (docstring)."""
    sc, ticks = _quasi_static_run(seconds)
    results = [_stats("quasi-static (the run itself)", [r["t_b"] for r in ticks[1:]], 0.0)]
    dynamic = replace(sc.tether, model="dynamic")
    for name, params, hold in (
        ("dynamic, through the reel", dynamic, False),
        ("dynamic, whole line rescaled", replace(dynamic, reel_segment_m=0.0), False),
        ("dynamic, length held", dynamic, True),
    ):
        r0 = ticks[0]
        plant = DynamicTether(
            params,
            r0["a"],
            r0["b"],
            r0["length"],
            r0["wind"],
            va_world=r0["va"],
            vb_world=r0["vb"],
            sea_surface_z_m=r0["sea"],
        )
        t_b = []
        t0 = time.process_time()
        for r in ticks[1:]:
            length = r0["length"] if hold else r["length"]
            s = plant.step(r["a"], r["b"], length, DT, r["sea"], False, r["wind"])
            t_b.append(s.tension_b_n)
        plant.close()
        results.append(_stats(name, t_b, time.process_time() - t0))
    return results


def _tension_states(sc: scenario.Scenario) -> np.ndarray:
    """T_A, T_B and the slack flag of every ``tether/state`` of an in-process run of sc."""
    states: list[tuple[float, float, bool]] = []

    def tap(suffix: str, payload: bytes) -> None:
        if suffix == "tether/state":
            m = msgs.TetherState.FromString(payload)
            states.append((m.tension_a_n, m.tension_b_n, m.slack))

    inproc.run(sc, tap)
    return np.array(states, dtype=float)


def start(seconds: float, build_up_s: float) -> list[dict]:
    """Whole-run against after-5-s peaks of the twin with either plant (docstring)."""
    results = []
    for hs in (1.0, 2.0, 3.0):
        for model in ("quasi-static", "dynamic"):
            for seed in (1, 2, 3):
                sets = [f"tether.model={model}", f"sea.hs_m={hs!r}"]
                sets.append(f"sea.build_up_s={build_up_s!r}")
                sc = scenario.load("sea-state-4").with_overrides(sets)
                x = _tension_states(sc.with_run(duration_s=seconds, seed=seed))
                late = x[round(5.0 / DT) :]
                r = {"hs_m": hs, "model": model, "seed": seed, "build_up_s": build_up_s}
                for name, part in (("run", x), ("after_5_s", late)):
                    r[f"max_b_n_{name}"] = float(part[:, 1].max())
                    r[f"max_a_n_{name}"] = float(part[:, 0].max())
                    r[f"slack_ticks_{name}"] = int(part[:, 2].sum())
                results.append(r)
                print(
                    f"Hs {hs:g} m {model:12s} seed {seed}: T_B max {r['max_b_n_run']:.1f} N "
                    f"(after 5 s {r['max_b_n_after_5_s']:.1f}), T_A max {r['max_a_n_run']:.1f} "
                    f"N ({r['max_a_n_after_5_s']:.1f}), slack ticks {r['slack_ticks_run']} "
                    f"({r['slack_ticks_after_5_s']})",
                    flush=True,
                )
    return results


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--coupling", action="store_true", help="lockstep against implicit")
    parser.add_argument("--replay", action="store_true", help="a quasi-static run, open loop")
    parser.add_argument("--start", action="store_true", help="peaks with and without the start")
    parser.add_argument("--seconds", type=float, default=60.0, help="simulated s")
    parser.add_argument(
        "--build-up", type=float, default=0.0, help="--start: the sea's build-up (s)"
    )
    parser.add_argument(
        "--cutoffs", type=float, nargs="+", default=[2.0], help="low-pass cutoffs (Hz)"
    )
    parser.add_argument("--json", type=Path, help="write the results here")
    args = parser.parse_args()
    if args.coupling:
        results = coupling(args.seconds, args.cutoffs)
    elif args.replay:
        results = replay(args.seconds)
    elif args.start:
        results = start(args.seconds, args.build_up)
    else:
        parser.error("say --coupling, --replay or --start")
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
