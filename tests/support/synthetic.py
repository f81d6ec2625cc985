"""A synthetic lockstep run recorded through the real writer, for tests and benchmarks.

Not a ``twin`` command: the tests and ``bench/bench_recorder.py`` import it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from twin import recording
from twin.contract import msgs
from twin.physics import catenary_elastic


def synthetic_messages(
    duration_s: float, rate_hz: float = 50.0, *, shape_points: int = 24, seed: int = 1
) -> Iterator[tuple[str, bytes]]:
    """(key, payload) of a plausible lockstep run, in the order a recorder receives them.

    Per tick: clock, then what each service publishes (disturbance: usv/state, env/wind;
    winch: winch/state, tether/state with its shape; uav: uav/state; planner:
    planner/reference, winch/command, uav/setpoint), and one ack per service; health once a
    second per service, an event now and then. The physics is simple motion, not the twin's
    models (the shape is a true catenary at the plant length, so the numbers look right).
    """
    from twin.physics import catenary

    rng = np.random.default_rng(seed)
    n = round(duration_s * rate_hz) + 1
    dt = 1.0 / rate_hz
    t = np.arange(n) * dt
    heave = 0.6 * np.sin(2 * np.pi * t / 8.0) + 0.25 * np.sin(2 * np.pi * t / 5.3 + 1.0)
    a = np.stack([0.3 * np.sin(t / 90.0), 0.2 * np.cos(t / 70.0), 0.8 + heave], axis=-1)
    b = np.stack(
        [23.0 + 0.3 * np.sin(t / 11.0), 0.1 * np.sin(t / 13.0), 50.0 + 0.2 * np.sin(t / 7.0)],
        axis=-1,
    )
    d = b - a
    dx = np.hypot(d[:, 0], d[:, 1])
    dy = d[:, 2]
    taut = np.hypot(dx, dy)
    length_ref = taut * 1.02
    length = length_ref + 0.05 * np.sin(t / 3.0)
    pts, low = catenary_elastic.shape(dx, dy, length, n=shape_points)
    st = catenary.solve(dx, dy, length)
    ux, uy = d[:, 0] / dx, d[:, 1] / dx
    wind = np.stack([6.0 + rng.normal(0, 0.8, n), rng.normal(0, 0.5, n), np.zeros(n)], axis=-1)
    services = ("disturbance", "winch", "uav", "planner")
    seqs: dict[tuple[str, str], int] = {}
    v3 = msgs.Vector3

    def hdr(key: str, source: str, k: int) -> msgs.Header:
        s = seqs.get((key, source), 0)
        seqs[(key, source)] = s + 1
        return msgs.Header(seq=s, tick=k, sim_time_s=float(t[k]), source=source)

    every = max(round(rate_hz), 1)
    for k in range(n):
        tk = float(t[k])
        clock = msgs.Clock(
            header=hdr("clock", "supervisor", k),
            tick=k,
            sim_time_s=tk,
            dt_s=dt,
            mode=msgs.CLOCK_MODE_LOCKSTEP,
            stop=k == n - 1,
        )
        yield "clock", clock.SerializeToString()
        ak, bk = a[k], b[k]
        yield (
            "usv/state",
            msgs.UsvState(
                header=hdr("usv/state", "disturbance", k),
                winch_point=v3(x=ak[0], y=ak[1], z=ak[2]),
                heave_m=float(heave[k]),
                sea_surface_z_m=float(heave[k]),
                hs_m=1.8,
                tp_s=8.0,
            ).SerializeToString(),
        )
        wk = wind[k]
        yield (
            "env/wind",
            msgs.WindState(
                header=hdr("env/wind", "disturbance", k),
                velocity=v3(x=wk[0], y=wk[1], z=wk[2]),
                mean_speed=6.0,
                height_m=50.0,
            ).SerializeToString(),
        )
        yield (
            "winch/state",
            msgs.WinchState(
                header=hdr("winch/state", "winch", k),
                length_m=float(length[k]),
                rate_mps=0.05 * math.cos(tk / 3.0) / 3.0,
                tension_n=float(st.tension_a[k]),
                motor_power_w=20.0 + 5.0 * math.sin(tk),
                length_ref_m=float(length_ref[k]),
                mode=msgs.WINCH_MODE_TRACK,
            ).SerializeToString(),
        )
        px, pz = pts[k, :, 0], pts[k, :, 1]
        shape = [
            v3(x=ak[0] + x * ux[k], y=ak[1] + x * uy[k], z=ak[2] + z)
            for x, z in zip(px.tolist(), pz.tolist(), strict=True)
        ]
        lk = low[k]
        low_z = ak[2] + lk[1]
        yield (
            "tether/state",
            msgs.TetherState(
                header=hdr("tether/state", "winch", k),
                dx_m=float(dx[k]),
                dy_m=float(dy[k]),
                length_m=float(length[k]),
                a_m=float(st.a[k]),
                tension_a_n=float(st.tension_a[k]),
                tension_b_n=float(st.tension_b[k]),
                alpha_rad=float(st.alpha[k]),
                beta_rad=float(st.beta[k]),
                clearance_m=float(low_z - heave[k]),
                regime=msgs.TETHER_REGIME_SEMI_SLACK,
                shape=shape,
                lowest_point=v3(x=ak[0] + lk[0] * ux[k], y=ak[1] + lk[0] * uy[k], z=low_z),
            ).SerializeToString(),
        )
        yield (
            "uav/state",
            msgs.UavState(
                header=hdr("uav/state", "uav", k),
                position=v3(x=bk[0], y=bk[1], z=bk[2]),
                thrust_n=60.0,
                electrical_power_w=1000.0 + 30.0 * math.sin(tk / 2.0),
                energy_j=1000.0 * tk,
            ).SerializeToString(),
        )
        p = max(k - 1, 0)  # the planner steps tick k on inputs stamped k - 1
        yield (
            "planner/reference",
            msgs.PlannerReference(
                header=hdr("planner/reference", "planner", k),
                dx_m=float(dx[p]),
                dy_m=float(dy[p]),
                r=float(dx[p] / dy[p]),
                length_ref_m=float(length_ref[p]),
                length_slack_m=float(length_ref[p] * 1.01),
                length_min_m=float(length_ref[p] * 1.005),
                length_taut_m=float(taut[p]),
                tension_a_pred_n=float(st.tension_a[k]),
                tension_b_pred_n=float(st.tension_b[k]),
                heave_tol_up_m=0.6,
                heave_tol_down_m=0.7,
                method=msgs.LENGTH_METHOD_ROBUST,
                tension_limit=0.05,
            ).SerializeToString(),
        )
        yield (
            "winch/command",
            msgs.WinchCommand(
                header=hdr("winch/command", "planner", k),
                mode=msgs.WINCH_MODE_TRACK,
                length_ref_m=float(length_ref[k]),
            ).SerializeToString(),
        )
        yield (
            "uav/setpoint",
            msgs.UavSetpoint(
                header=hdr("uav/setpoint", "planner", k), position=v3(x=23.0, y=0.0, z=50.0)
            ).SerializeToString(),
        )
        if k % 997 == 500:
            yield (
                "events",
                msgs.Event(
                    header=hdr("events", "winch", k),
                    severity=msgs.SEVERITY_WARNING,
                    kind="synthetic",
                    service="winch",
                    text=f"synthetic event at tick {k}",
                ).SerializeToString(),
            )
        for name in services:
            ack = msgs.Ack(header=hdr(f"ack/{name}", name, k), tick=k, service=name)
            yield f"ack/{name}", ack.SerializeToString()
        if k % every == 0:
            for name in services:
                health = msgs.Health(
                    header=hdr(f"health/{name}", name, k),
                    service=name,
                    received=k * 2,
                    published=k * 2,
                    loop_time_mean_ms=0.4,
                )
                yield f"health/{name}", health.SerializeToString()


def write_synthetic(
    path: str | Path,
    duration_s: float,
    rate_hz: float = 50.0,
    *,
    rotate_s: float | None = None,
    foxglove: bool = True,
) -> recording.Recorder:
    """Record :func:`synthetic_messages` through :class:`twin.recording.Recorder` (the
    recorder's own path)."""
    info = recording.run_metadata(
        scenario_name="synthetic",
        seed=1,
        mode="lockstep",
        rate_hz=rate_hz,
        duration_s=duration_s,
        start_epoch_ns=time.time_ns(),
    )
    rec = recording.Recorder(path, info, rotate_s=rotate_s, foxglove=foxglove, scenario_text=None)
    try:
        for suffix, payload in synthetic_messages(duration_s, rate_hz):
            rec.write(suffix, payload)
            if rec.written % 20000 == 0:
                rec.flush()
    finally:
        rec.close("synthetic")
    return rec
