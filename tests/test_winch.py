"""Tests of twin.physics.drum: tracking, limits at every step, modes, power, validation.

Truths used: minimum-time motion under speed and acceleration limits, the drum's torque
balance, the kinematics of a sinusoidal heave, and mechanical power T * v.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.physics.drum import Winch, WinchMode, WinchParams, WinchStep

DT = 0.002  # = max_substep_s, so every returned step is one controller/plant step


def _run(w: Winch, n: int, ref: float, tension: float, mode: str = "track") -> list[WinchStep]:
    return [w.step(DT, ref, 0.0, tension, mode) for _ in range(n)]


def test_step_response_settles_to_the_reference() -> None:
    p = WinchParams()
    w = Winch(p, initial_length_m=40.0)
    out = _run(w, 5000, 45.0, 30.0)  # 10 s
    length = np.array([s.length_m for s in out])
    t = DT * np.arange(1, len(out) + 1)
    outside = np.nonzero(np.abs(length - 45.0) > 0.01)[0]
    t_settle = t[outside[-1] + 1]
    # No controller can beat the bang-bang time under speed and accel limits.
    t_min = 5.0 / p.max_speed_mps + p.max_speed_mps / p.max_accel_mps2
    assert t_min <= t_settle <= t_min + 1.5
    assert length.max() - 45.0 < 0.01  # overshoot under 1 cm
    assert abs(length[-1] - 45.0) < 1e-4
    assert abs(out[-1].rate_mps) < 1e-4


def test_limits_hold_at_every_step() -> None:
    p = WinchParams()
    w = Winch(p, initial_length_m=30.0)
    rng = np.random.default_rng(0)
    prev_rate = 0.0
    hit_speed = hit_accel = hit_torque = False
    # Tension up to 155 N (7.75 N m): holdable, but with too little torque left to reel in
    # at full acceleration, so the torque limit binds. Beyond 160 N the line is pulled out
    # and no winch could keep the speed and accel limits (see the overload test).
    for k in range(15_000):  # 30 s of random reference jumps and tension changes
        if k % 500 == 0:
            ref = float(rng.uniform(5.0, 75.0))
            tension = float(rng.uniform(0.0, 155.0))
            ff = float(rng.uniform(-1.0, 1.0))
        s = w.step(DT, ref, ff, tension)
        accel_fd = (s.rate_mps - prev_rate) / DT
        prev_rate = s.rate_mps
        assert abs(s.rate_mps) <= p.max_speed_mps + 1e-9
        assert abs(s.accel_mps2) <= p.max_accel_mps2 + 1e-9
        assert abs(accel_fd) <= p.max_accel_mps2 + 1e-6
        assert abs(s.motor_torque_nm) <= p.max_torque_nm + 1e-12
        assert p.min_length_m <= s.length_m <= p.capacity_m
        assert not s.overloaded  # within what the motor holds: the limits mean what they say
        hit_speed |= abs(s.rate_mps) > 0.99 * p.max_speed_mps
        hit_accel |= abs(s.accel_mps2) > 0.99 * p.max_accel_mps2
        hit_torque |= abs(s.motor_torque_nm) > 0.99 * p.max_torque_nm
    assert hit_speed and hit_accel and hit_torque  # the limits were really exercised


def test_torque_limit_and_drum_balance_under_overload() -> None:
    # 200 N on a 0.05 m drum is 10 N m, more than the 8 N m motor: line is pulled out.
    p = WinchParams()
    w = Winch(p, initial_length_m=40.0)
    s = w.step(DT, 40.0, 0.0, 200.0)
    assert s.saturated
    assert s.motor_torque_nm == pytest.approx(-p.max_torque_nm)
    # J * a / r = T r - tau_max - friction (friction ~0 at rest).
    expected = (200.0 * p.drum_radius_m - p.max_torque_nm) * p.drum_radius_m / p.inertia_kgm2
    assert s.accel_mps2 == pytest.approx(expected, rel=0.02)
    assert s.overloaded
    out = _run(w, 500, 40.0, 200.0)
    assert out[-1].length_m > 40.0
    # Back-driven, the line runs past the speed limit: said, not hidden.
    assert max(abs(o.rate_mps) for o in out) > p.max_speed_mps and all(o.overloaded for o in out)


def test_the_service_says_when_the_line_back_drives_the_drum() -> None:
    """Issue 22: a Beaufort 7 headwind at r = 0.3 pulls T_A past the motor's 160 N; the line
    ran at 4-5 m/s against max_speed_mps 2, unsaid. Now a winch-overload event per spell and
    its time in the summary (and so in campaign rows)."""
    from twin.contract import scenario
    from twin.coordinator import inproc

    sc = scenario.load("sea-state-4").with_overrides(
        [
            "wind.beaufort=7",
            f"wind.direction_rad={math.pi}",
            "planner.offset_ratio=0.3",
            "run.duration_s=8",
        ]
    )
    summary = inproc.run(sc).summary
    assert summary["winch_rate_max_mps"] > sc.winch.max_speed_mps
    assert summary["tension_a_max_n"] > sc.winch.max_torque_nm / sc.winch.drum_radius_m
    assert summary["time_winch_overload_s"] > 0.0
    assert (
        1 <= summary["events"]["winch-overload"] <= summary["time_winch_overload_s"] / sc.run.dt_s
    )
    calm = inproc.run(scenario.load("sea-state-4").with_overrides(["run.duration_s=8"])).summary
    assert calm["time_winch_overload_s"] == 0.0 and "winch-overload" not in calm["events"]
    assert calm["time_tether_chain_s"] == 0.0  # the packaged scenario's line: the shot's


def _track_sine(p: WinchParams, seconds: float = 40.0) -> np.ndarray:
    """Track 50 + 1.25 sin(2 pi 0.1 t) with rate feed-forward; return the error history."""
    w = Winch(p, initial_length_m=50.0)
    dt = 0.02
    a, wn = 1.25, 2 * math.pi * 0.1
    err = []
    for k in range(int(seconds / dt)):
        t = (k + 1) * dt
        ref = 50.0 + a * math.sin(wn * t)
        s = w.step(dt, ref, a * wn * math.cos(wn * t), 25.0 + 10.0 * math.sin(0.7 * t))
        err.append(s.length_m - ref)
    return np.array(err)[int(10.0 / dt) :]  # after the start-up transient


def test_default_tracks_sea_state_4_heave_and_slow_set_cannot() -> None:
    # The heave needs 1.25 * 2 pi * 0.1 = 0.785 m/s of line speed; the slow set has 0.3.
    assert 1.25 * 2 * math.pi * 0.1 > WinchParams.slow().max_speed_mps
    fast = _track_sine(WinchParams())
    slow = _track_sine(WinchParams.slow())
    assert np.max(np.abs(fast)) < 0.02
    assert np.max(np.abs(slow)) > 0.5
    assert np.sqrt(np.mean(slow**2)) > 10 * np.sqrt(np.mean(fast**2))


def test_default_follows_a_fast_sea_state_4_heave() -> None:
    # Hs 2.5 m, 5 s: ~1.25 m amplitude at 1.26 rad/s needs 1.57 m/s, 1.97 m/s^2.
    w = Winch(initial_length_m=50.0)
    dt, a, wn = 0.02, 1.25, 2 * math.pi / 5.0
    worst = 0.0
    for k in range(1500):
        t = (k + 1) * dt
        ref = 50.0 + a * math.sin(wn * t)
        s = w.step(dt, ref, a * wn * math.cos(wn * t), 30.0)
        if t > 10.0:
            worst = max(worst, abs(s.length_m - ref))
    assert worst < 0.05


def test_hold_keeps_the_length_present_on_entry() -> None:
    w = Winch(initial_length_m=20.0)
    _run(w, 1000, 24.0, 20.0)  # moving out at 2 m/s when hold is commanded
    entry = w.length_m
    out = [
        w.step(DT, 70.0, 1.5, 20.0 + 60.0 * (k % 700 > 350), WinchMode.HOLD) for k in range(4000)
    ]
    length = np.array([s.length_m for s in out])
    assert out[0].length_ref_m == pytest.approx(entry)
    assert abs(length[-1] - entry) < 1e-3
    # It has to stop from 2 m/s within the accel limit: at most v^2 / (2 a_max) = 0.5 m.
    assert np.max(np.abs(length - entry)) < 0.55


def test_reel_in_at_speed_limit_to_minimum_length() -> None:
    p = WinchParams()
    w = Winch(p, initial_length_m=30.0)
    out = _run(w, 15_000, 50.0, 40.0, "reel_in")
    rate = np.array([s.rate_mps for s in out])
    length = np.array([s.length_m for s in out])
    assert np.all(length >= p.min_length_m)
    assert length[-1] == pytest.approx(p.min_length_m, abs=1e-3)
    assert rate[2000] == pytest.approx(-p.max_speed_mps)  # cruising at the limit
    # Reeling in against tension: the motor supplies at least T * v / efficiency.
    s = out[2000]
    assert s.electrical_power_w >= 40.0 * p.max_speed_mps / p.efficiency


def test_length_stays_between_min_and_capacity() -> None:
    p = WinchParams()
    w = Winch(p, initial_length_m=78.0)
    out = _run(w, 3000, 500.0, 50.0)
    assert max(s.length_m for s in out) <= p.capacity_m
    assert out[-1].length_m == pytest.approx(p.capacity_m, abs=1e-3)
    w = Winch(p, initial_length_m=2.0)
    out = _run(w, 3000, -10.0, 0.0)
    assert min(s.length_m for s in out) >= p.min_length_m
    # Overload pulling line out past the capacity: the line end stops at the drum.
    w = Winch(p, initial_length_m=79.0)
    out = _run(w, 3000, 79.0, 400.0)
    assert max(s.length_m for s in out) <= p.capacity_m


def test_holding_power_is_copper_loss_of_the_holding_torque() -> None:
    p = WinchParams()
    w = Winch(p, initial_length_m=50.0)
    s = _run(w, 500, 50.0, 60.0, "hold")[-1]
    tau = 60.0 * p.drum_radius_m  # static torque balance, no friction at rest
    assert s.motor_torque_nm == pytest.approx(-tau, rel=1e-6)
    assert s.electrical_power_w == pytest.approx(p.copper_loss_w_per_nm2 * tau**2, rel=1e-6)
    assert w.energy_j > 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"drum_radius_m": 0.0}, "drum_radius_m"),
        ({"max_speed_mps": -1.0}, "max_speed_mps"),
        ({"max_accel_mps2": float("inf")}, "max_accel_mps2"),
        ({"max_torque_nm": 0.0}, "max_torque_nm"),
        ({"efficiency": 1.5}, "efficiency"),
        ({"capacity_m": 0.6}, "capacity_m"),
        ({"inertia_kgm2": -1.0}, "inertia_kgm2"),
        ({"speed_kp_per_s": 40.0, "max_substep_s": 0.1}, "max_substep_s"),
    ],
)
def test_bad_parameters_name_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=rf"WinchParams\.{field}="):
        WinchParams(**kwargs).validate()
    with pytest.raises(ValueError, match=field):
        Winch(WinchParams(**kwargs))


def test_bad_step_inputs_are_rejected() -> None:
    w = Winch()
    with pytest.raises(ValueError, match="tension_n"):
        w.step(0.01, 50.0, 0.0, -1.0)
    with pytest.raises(ValueError, match="dt"):
        w.step(0.0, 50.0, 0.0, 10.0)
    with pytest.raises(ValueError, match="mode"):
        w.step(0.01, 50.0, 0.0, 10.0, "spin")
    with pytest.raises(ValueError, match="initial_length_m"):
        Winch(initial_length_m=0.1)


def test_one_step_is_its_substeps_taken_one_at_a_time() -> None:
    # 0.02 s is ten substeps of DT; stepping DT at a time must give the same state bit for
    # bit (the state goes back to the attributes exactly), through the limits and end stop.
    one, many = Winch(initial_length_m=3.0), Winch(initial_length_m=3.0)
    for k in range(400):
        ref, ff, tension = (0.2 if k < 200 else 30.0), 0.3 * math.sin(0.1 * k), 20.0 + k % 7
        a = one.step(10 * DT, ref, ff, tension)
        for _ in range(10):
            b = many.step(DT, ref, ff, tension)
        assert (a.length_m, a.rate_mps, a.accel_mps2, a.motor_torque_nm) == (
            b.length_m,
            b.rate_mps,
            b.accel_mps2,
            b.motor_torque_nm,
        )
        assert one._integral_mps2 == many._integral_mps2
    assert one.energy_j == pytest.approx(many.energy_j, rel=1e-12)


# The drum's state after _compiled_run, as the Python model before it was compiled
# computed it (commit fb662ff), in float.hex: the compiled substeps give the same bits.
_BEFORE_COMPILED = (
    "0x1.79b054041d7dep+5",
    "-0x1.0000000000000p+1",
    "0x0.0p+0",
    "-0x1.a147ae147ae14p+0",
    "0x1.e74546479c52cp+7",
    "-0x1.6dab91f8042d8p-1",
    "0x1.7cae1ee7f21f3p+13",
)


def _compiled_run() -> list[float]:
    """400 steps of 20 ms: tracking a heave with tension kicks, then holding, then
    reeling in against the speed limit."""
    w = Winch(WinchParams(), initial_length_m=50.0)
    power = 0.0
    for k in range(400):
        mode = WinchMode.TRACK if k < 250 else WinchMode.HOLD if k < 320 else WinchMode.REEL_IN
        ref, ff = 50.0 + 3.0 * math.sin(0.05 * k), 0.4 * math.cos(0.05 * k)
        st = w.step(0.02, ref, ff, 30.0 + 200.0 * (k % 97 == 0), mode)
        power += st.electrical_power_w
    return [
        w.length_m,
        w.rate_mps,
        w.accel_mps2,
        w.motor_torque_nm,
        w.energy_j,
        w._integral_mps2,
        power,
    ]


def test_compiled_step_gives_the_python_models_bits() -> None:
    assert [v.hex() for v in _compiled_run()] == list(_BEFORE_COMPILED)
