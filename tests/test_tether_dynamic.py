"""The dynamic tether plant (MoorDyn) against the catenary, an eigen-analysis, the quasi-static
drag solver and itself (checkpoints, bad input, the wrapper's None references).

Truths used: the elastic catenary (static limit); the natural periods of the lumped-mass
line linearised about the catenary (numpy/scipy, independent of MoorDyn); the issue-15
snap; the quasi-static drag solution (itself within 1 % of MoorDyn's statics); the
quasi-static plant during a slow pay-out. Cheap meshes where an assertion allows.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
import scipy.linalg

from tests.support.paths import ROOT
from twin.physics import catenary_elastic, moordyn_input
from twin.physics import tether_drag as td
from twin.physics import tether_dynamic as tdy
from twin.physics.tether import SLACK_N, PlantTether, TetherParams
from twin.physics.wind import beaufort_mean_speed, power_law_speed

A = (0.0, 0.0, 0.8)
B = (23.0, 0.0, 50.8)  # the scenario's station: dx 23 m, dy 50 m
L = 57.67
DT = 0.02
STATION_M = 50.8
U_STATION = float(power_law_speed(beaufort_mean_speed(5), STATION_M))


def dyn(**kw) -> TetherParams:
    return TetherParams(model="dynamic", **kw)


def test_params_validate_the_dynamic_fields() -> None:
    for bad, field in (
        (dict(model="lumped"), "model"),
        (dict(segments=1), "segments"),
        (dict(substep_s=0.0), "substep_s"),
        (dict(reel_segment_m=-0.1), "reel_segment_m"),
        (dict(reel_travel_m=0.0), "reel_travel_m"),
    ):
        with pytest.raises(ValueError, match=field):
            TetherParams(**bad).validate()
    sample = PlantTether(TetherParams()).solve(A, B, L, 0.0)  # tight: least tension at A
    assert sample.min_segment_tension_n == sample.tension_a_n and not sample.slack


def test_static_limit_is_the_elastic_catenary() -> None:
    """Calm air, N = 30 (the default reel on top): T_A and T_B within 0.3 % of solve_elastic,
    and MoorDyn holds the initial chain still (it is its equilibrium)."""
    want = catenary_elastic.solve_elastic(23.0, 50.0, L, 2e5)
    plant = tdy.DynamicTether(dyn(), A, B, L, None)
    first = plant.step(A, B, L, DT, 0.0)
    for _ in range(24):
        s = plant.step(A, B, L, DT, 0.0)
    assert s.tension_a_n == pytest.approx(float(want.tension_a), rel=3e-3)
    assert s.tension_b_n == pytest.approx(float(want.tension_b), rel=3e-3)
    assert s.tension_b_n == pytest.approx(first.tension_b_n, rel=1e-5)  # no drift
    assert np.allclose(s.shape[0], A) and np.allclose(s.shape[-1], B)
    assert s.stretch_m == pytest.approx(float(want.stretch), rel=0.01)
    assert s.regime == "semi-slack" and not s.slack and s.min_segment_tension_n > 3.5
    # The pull on B, and T_A without the end node's inertia, balance the weight.
    assert -s.force_on_uav[2] - s.tension_a_n * math.sin(s.alpha_rad) == pytest.approx(
        0.042 * 9.81 * L, rel=1e-4
    )
    plant.close()


def _linear_modes(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigen-analysis of the n-segment lumped-mass line linearised about the continuous
    elastic catenary: periods (s), mode shapes (free nodes x 3) and the mass matrix."""
    w, ea, lam = 0.042 * 9.81, 2e5, 0.042 + 1.225 * math.pi * 0.005**2 / 4
    st = catenary_elastic.solve_elastic(23.0, 50.0, L, ea)
    h, v = float(st.horizontal_tension), float(st.vertical_a)
    s = np.linspace(0.0, L, n + 1)
    xz = np.array([catenary_elastic.elastic_point(si, h, v, ea, w) for si in s])
    nodes = np.column_stack((xz[:, 0], np.zeros(n + 1), xz[:, 1]))
    l0 = L / n
    k = np.zeros((3 * (n + 1), 3 * (n + 1)))
    for i in range(n):
        d = nodes[i + 1] - nodes[i]
        e = d / np.linalg.norm(d)
        t = math.hypot(h, v + w * (i + 0.5) * l0)  # the catenary's, at the segment's middle
        length = l0 * (1.0 + t / ea)
        ke = ea / l0 * np.outer(e, e) + t / length * (np.eye(3) - np.outer(e, e))
        for p, q, sign in ((i, i, 1), (i + 1, i + 1, 1), (i, i + 1, -1), (i + 1, i, -1)):
            k[3 * p : 3 * p + 3, 3 * q : 3 * q + 3] += sign * ke
    free = slice(3, 3 * n)
    m = np.eye(3 * (n - 1)) * lam * l0
    omega2, modes = scipy.linalg.eigh(k[free, free], m)
    return 2 * np.pi / np.sqrt(omega2), modes, m


def _period(signal: np.ndarray, dt: float) -> float:
    """Mean period between upward zero crossings (linear interpolation)."""
    x = signal - signal.mean()
    i = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    times = (i + x[i] / (x[i] - x[i + 1])) * dt
    return float(np.diff(times).mean())


def _free_decay(n: int, a_push, b_push, seconds: float = 30.0) -> np.ndarray:
    """The interior nodes (ticks x 3(n-1)) after a 1 s sin^2 push of A and B (m), from 2 s."""
    plant = tdy.DynamicTether(dyn(reel_segment_m=0.0, shape_points=n + 1), A, B, L, None)
    record = []
    for k in range(int(seconds / DT)):
        t = k * DT
        bump = math.sin(math.pi * t) ** 2 if t < 1.0 else 0.0
        a = tuple(p + bump * d for p, d in zip(A, a_push, strict=True))
        b = tuple(p + bump * d for p, d in zip(B, b_push, strict=True))
        record.append(np.array(plant.step(a, b, L, DT, 0.0).shape)[1:-1].ravel())
    plant.close()
    x = np.array(record[int(2.0 / DT) :])
    return x - x.mean(axis=0)


def test_first_natural_periods_match_the_linearised_line() -> None:
    """Free decays of the plant (no reel, N = 30): a sideways push of B rings the first
    out-of-plane mode, a heave of A the first in-plane one. The periods of their modal
    coordinates equal the eigen-analysis's within 2 %, which gives the issue's 7.15 s and
    4.66 s. (A push of B in its plane rings the third mode, 2.7 s, instead; the swing's
    period grows with its amplitude: +1.3 % at this 0.2 m push, +2 % at 0.5 m.)"""
    n = 30
    periods, modes, mass = _linear_modes(n)
    lateral = np.abs(modes[1::3, :6]).sum(axis=0) > 0.9 * np.abs(modes[:, :6]).sum(axis=0)
    j_out, j_in = int(np.argmax(lateral)), int(np.argmin(lateral))
    assert periods[j_out] == pytest.approx(7.15, rel=0.01)
    assert periods[j_in] == pytest.approx(4.66, rel=0.01)
    swing = _free_decay(n, (0.0, 0.0, 0.0), (0.0, 0.2, 0.0)) @ mass @ modes[:, j_out]
    heave = _free_decay(n, (0.0, 0.0, 0.3), (0.0, 0.0, 0.0)) @ mass @ modes[:, j_in]
    assert _period(swing, DT) == pytest.approx(periods[j_out], rel=0.02)
    assert _period(heave, DT) == pytest.approx(periods[j_in], rel=0.02)


def test_snap_at_4_s_heave_of_1_m() -> None:
    """Fixed length, A heaving 1 m at 4 s (with the sea under it): the line near the winch goes
    slack and snaps back, T_A beyond 5x its static value (issue 15: 30-43 N, 7-10x)."""
    plant = tdy.DynamicTether(dyn(), A, B, L, None)
    static = plant.step(A, B, L, DT, 0.0).tension_a_n
    peak, slack, lowest = 0.0, False, math.inf
    for k in range(1, int(13.0 / DT)):  # it builds up: the peak comes in the third cycle
        a = (A[0], A[1], A[2] + math.sin(2 * math.pi * k * DT / 4.0))
        s = plant.step(a, B, L, DT, a[2] - A[2])
        peak = max(peak, s.tension_a_n)
        slack |= s.slack
        lowest = min(lowest, s.min_segment_tension_n)
    plant.close()
    assert slack and lowest <= SLACK_N
    assert peak > 5.0 * static


def test_50_hz_ticks_are_interpolated_like_finer_ones() -> None:
    """A heaving 1 m at 5 s with the sea (near the first mode, up to 3x the static T_A):
    ticks of 20 ms give the T_A of 5 ms ticks, A and the sea moving linearly inside each
    (first harmonic within 3 %, every sample within 5 % of the peak)."""
    params = dyn(segments=15, reel_segment_m=1.0, reel_travel_m=1.0)

    def run(dt: float) -> np.ndarray:
        plant = tdy.DynamicTether(params, A, B, L, None)
        every, out = round(DT / dt), []
        for k in range(1, round(8.0 / dt) + 1):
            a = (A[0], A[1], A[2] + math.sin(2 * math.pi * k * dt / 5.0))
            s = plant.step(a, B, L, dt, a[2] - A[2], with_shape=False)
            if k % every == 0:
                out.append(s.tension_a_n)
        plant.close()
        return np.array(out)

    fine, coarse = run(0.005), run(DT)
    t = np.arange(1, len(fine) + 1)[-250:] * DT

    def h1(x: np.ndarray) -> float:
        x = x[-250:]  # the last 5 s: one heave period
        w = 2 * math.pi / 5.0
        return 2.0 * math.hypot(np.mean(x * np.cos(w * t)), np.mean(x * np.sin(w * t)))

    assert fine.max() > 2.5 * fine[0]
    assert h1(coarse) == pytest.approx(h1(fine), rel=0.03)
    assert np.abs(coarse - fine).max() < 0.05 * fine.max()


def test_settles_to_the_quasi_static_drag_solution() -> None:
    """Calm start, then a steady Beaufort 5 crosswind fed to the nodes: after 14 s the line
    is where the quasi-static drag solver puts it (T_A, T_B and the pull on B within 1 %)."""
    air = td.WindProfile((0.0, U_STATION, 0.0), STATION_M)
    params = dyn(reel_segment_m=2.0, reel_travel_m=1.0)
    plant = tdy.DynamicTether(params, A, B, L, None)
    tail = []
    for k in range(int(14.0 / DT)):
        s = plant.step(A, B, L, DT, 0.0, with_shape=False, wind=air)
        if k * DT >= 12.0:
            tail.append((s.tension_a_n, s.tension_b_n, *s.force_on_uav))
    plant.close()
    got = np.mean(tail, axis=0)
    want = PlantTether(TetherParams()).solve(A, B, L, 0.0, False, air)
    assert got[0] == pytest.approx(want.tension_a_n, rel=0.01)
    assert got[1] == pytest.approx(want.tension_b_n, rel=0.01)
    assert np.linalg.norm(got[2:] - want.force_on_uav) < 0.01 * want.tension_b_n
    assert got[3] == pytest.approx(12.7, rel=0.02)  # pushed sideways (issue 15)
    # Built in the wind, the plant starts on the quasi-static drag shape.
    windy = tdy.DynamicTether(params, A, B, L, air)
    start = windy.step(A, B, L, DT, 0.0, wind=air)
    windy.close()
    assert start.tension_b_n == pytest.approx(want.tension_b_n, rel=0.02)
    assert max(y for _, y, _ in start.shape) > 6.0  # bowed downwind (6.7 m), not calm


def test_reel_keeps_short_segments_over_its_travel() -> None:
    """Over a mesh's length range every reel segment is 0.3-0.5 m and the main line's mesh
    does not change; a length beyond it re-lays the line about the present length, its reel
    back in the middle of its travel; a pay-out beyond that in one tick is refused."""
    for length in (50.0, 57.67, 70.0):
        lay = moordyn_input.layout(dyn(), length)
        assert lay.reel_max_m / lay.reel_segments == pytest.approx(0.5)
        assert lay.reel_min_m / lay.reel_segments == pytest.approx(0.3)
        assert lay.main_m + lay.reel_initial_m == pytest.approx(length)
        assert lay.reel_max_m - lay.reel_initial_m == pytest.approx(2.5)
        assert (lay.length_lo_m, lay.length_hi_m) == pytest.approx((length - 2.5, length + 2.5))
    plant = tdy.DynamicTether(dyn(reel_travel_m=0.5, segments=10), A, B, L, None)
    main = plant.segment_lengths_m()[-10:]
    for length in (L - 0.5, L + 0.5):
        plant.step(A, B, length, DT, 0.0)
        seg = plant.segment_lengths_m()
        assert seg[:-10].max() <= 0.5 + 1e-12 and seg[:-10].min() >= 0.3 - 1e-12
        assert np.array_equal(seg[-10:], main)
    assert plant.relays == 0
    plant.step(A, B, L + 0.6, DT, 0.0)
    seg = plant.segment_lengths_m()
    assert plant.relays == 1 and seg.sum() == pytest.approx(L + 0.6)
    assert np.allclose(seg[:-10], 0.4 + 0.1 / len(seg[:-10]))  # laid at L + 0.5, then 0.1 m
    assert seg[-1] == pytest.approx((L + 0.5 - plant.layout.reel_initial_m) / 10)
    with pytest.raises(ValueError, match="more than the reel's travel"):
        plant.step(A, B, L + 1.7, DT, 0.0)
    assert plant.relays == 1 and plant.segment_lengths_m().sum() == pytest.approx(L + 0.6)
    plant.close()


def _pay_out(params: TetherParams, seconds: float, profile) -> np.ndarray:
    """|T - T_qs| at A and B each tick while the length follows ``profile(t)``."""
    plant = tdy.DynamicTether(params, A, B, L, None)
    qs = PlantTether(TetherParams())
    errors = []
    for k in range(1, int(seconds / DT) + 1):
        length = profile(k * DT)
        s = plant.step(A, B, length, DT, 0.0, with_shape=False)
        q = qs.solve(A, B, length, 0.0, False)
        errors.append((abs(s.tension_a_n - q.tension_a_n), abs(s.tension_b_n - q.tension_b_n)))
    plant.close()
    return np.array(errors)


def test_slow_pay_out_follows_the_quasi_static_tension() -> None:
    """Paying out 0.6 m in 12 s (a smooth cosine ramp): T_A and T_B stay within 2 % of the
    quasi-static ones at every tick."""
    errors = _pay_out(
        dyn(reel_travel_m=0.7, segments=15),
        12.0,
        lambda t: L + 0.3 * (1.0 - math.cos(math.pi * t / 12.0)),
    )
    assert errors[:, 0].max() < 0.02 * 4.05 and errors[:, 1].max() < 0.02 * 24.6


def test_reeling_in_through_the_reel_adds_no_spike() -> None:
    """Reeling in 0.45 m in 0.9 s (a cosine ramp: up to 0.8 m/s, 2.7 m/s^2), then holding:
    through the reel T_B stays within 15 % of the quasi-static one (the line's own inertia
    and axial ringing); rescaling every segment of one line instead (no reel) errs 2x more."""

    def profile(t: float) -> float:
        return L - 0.225 * (1.0 - math.cos(math.pi * min(t, 0.9) / 0.9))

    reel = _pay_out(dyn(reel_travel_m=0.7, segments=15), 1.6, profile).max(axis=0)
    rescaled = _pay_out(dyn(reel_segment_m=0.0, segments=15), 1.6, profile).max(axis=0)
    assert reel[1] < 0.15 * 24.6
    assert rescaled[1] > 2.0 * reel[1] and rescaled[0] > reel[0]


def test_restored_plant_continues_bit_for_bit() -> None:
    """snapshot -> JSON -> restore into a plant built elsewhere: the next steps are equal, with
    the sea heaving the boat and the line's frame, and re-lays before and after the snapshot
    (2 m/s of pay-out through a reel of 0.5 m of travel)."""
    air = td.WindProfile((4.0, 3.0, 0.0), STATION_M)
    params = dyn(reel_segment_m=1.0, reel_travel_m=0.5, segments=12)

    def motion(k: int):
        t = k * DT
        sea_z = 0.5 * math.sin(1.5 * t)
        a = (0.0, 0.1 * math.sin(t), 0.8 + sea_z)
        return a, (23.0, 0.0, 50.8 + 0.1 * math.cos(t)), L + 2.0 * t, DT, sea_z

    first = tdy.DynamicTether(params, A, B, L, air)
    for k in range(1, 31):
        first.step(*motion(k), wind=air)
    snap = json.loads(json.dumps(first.snapshot()))
    second = tdy.DynamicTether(params, (1.0, 0.0, 0.0), (20.0, 0.0, 40.0), 55.0, None)
    second.restore(snap)
    relaid = first.relays
    for k in range(31, 61):
        s1 = first.step(*motion(k), wind=air)
        s2 = second.step(*motion(k), wind=air)
        assert s1 == s2
    assert relaid >= 2 and second.relays == first.relays >= relaid + 2
    with pytest.raises(ValueError, match="snapshot"):
        second.restore({"version": 2, "moordyn": "%%"})
    assert second.step(*motion(61), wind=air) == first.step(*motion(61), wind=air)
    first.close()
    second.close()


def test_bad_input_is_refused_and_the_state_kept() -> None:
    params = dyn(reel_segment_m=1.0, reel_travel_m=1.0, segments=12)
    plant, twin = (tdy.DynamicTether(params, A, B, L, None) for _ in range(2))
    a1 = (0.0, 0.0, 0.9)
    plant.step(a1, B, L, DT, 0.0)
    twin.step(a1, B, L, DT, 0.0)
    for bad in (
        dict(a_world=(math.nan, 0.0, 0.8)),
        dict(b_world=(23.0, math.inf, 50.8)),
        dict(length_m=0.0),
        dict(length_m=0.2),
        dict(length_m=-3.0),
        dict(length_m=math.nan),
        dict(dt_s=0.0),
    ):
        args = dict(a_world=A, b_world=B, length_m=L, dt_s=DT, sea_surface_z_m=0.0) | bad
        with pytest.raises(ValueError, match=next(iter(bad))):
            plant.step(**args)
    assert plant.step(A, B, L, DT, 0.0) == twin.step(A, B, L, DT, 0.0)
    with pytest.raises(ValueError, match="length_m"):
        tdy.DynamicTether(params, A, B, 0.0, None)
    with pytest.raises(ValueError, match="a_world"):
        tdy.DynamicTether(params, (0.0, math.nan, 0.0), B, L, None)
    plant.close()
    twin.close()


def test_the_wrappers_none_references_are_given_back() -> None:
    """MoorDyn 2.7.2's setters drop a reference to None each call: after ~18,000 calls
    Python 3.11 aborts. 25,000 length-changing steps (50,000 setter calls) in a subprocess
    exit 0 with None's reference count where it was."""
    code = """
import math, sys
from twin.physics.tether import TetherParams
from twin.physics.tether_dynamic import DynamicTether
p = TetherParams(
    model="dynamic", reel_segment_m=5.0, reel_travel_m=1.0, segments=2, substep_s=0.02
)
plant = DynamicTether(p, (0.0, 0.0, 0.8), (23.0, 0.0, 50.8), 57.67, None)
before = sys.getrefcount(None)
for k in range(25000):
    plant.step((0.0, 0.0, 0.8), (23.0, 0.0, 50.8), 57.67 + 0.5 * math.sin(k / 50), 0.02, 0.0,
               with_shape=False)
drift = sys.getrefcount(None) - before
plant.close()
assert abs(drift) < 1000, drift
print("ok", drift)
"""
    run = subprocess.run(  # from the root: this checkout's twin
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.startswith("ok")


def test_a_line_started_with_moving_ends_does_not_jerk() -> None:
    """A heaving up at 0.5 m/s (and surging 0.3 m/s) when the line is built: started moving as
    the static line does, it follows the quasi-static tensions within 3 % from the first
    tick; started at rest, the same motion snaps it (the twin's boat is never at rest)."""
    va = np.array((0.3, 0.0, 0.5))
    qs = PlantTether(dyn())
    worst = {}
    for start, kw in (
        ("moving", {"va_world": tuple(va), "vb_world": (0.0, 0.0, 0.0)}),
        ("rest", {}),
    ):
        plant = tdy.DynamicTether(dyn(), A, B, L, None, **kw)
        errors = []
        for k in range(1, 11):
            a = tuple(np.array(A) + va * DT * k)
            s, q = plant.step(a, B, L, DT, 0.0, False), qs.solve(a, B, L, 0.0, False)
            errors.append(abs(s.tension_b_n / q.tension_b_n - 1.0))
            errors.append(abs(s.tension_a_n / q.tension_a_n - 1.0))
        plant.close()
        worst[start] = max(errors)
    assert worst["moving"] < 0.03, worst
    assert worst["rest"] > 0.3, worst  # what the moving start removes


def _tether_states(sets: tuple[str, ...], duration_s: float) -> list:
    """Every ``tether/state`` of an in-process sea-state-4 run (the winch service's plant)."""
    from twin.contract import msgs, scenario
    from twin.coordinator import inproc

    sc = scenario.load("sea-state-4").with_overrides(sets).with_run(duration_s=duration_s)
    out = []

    def tap(suffix: str, payload: bytes) -> None:
        if suffix == "tether/state":
            out.append(msgs.TetherState.FromString(payload))

    inproc.run(sc, tap)
    return out


@pytest.fixture(scope="module")
def twin_runs() -> dict[str, list]:
    """``tether/state`` of 10 s in-process sea-state-4 runs, read by two tests: the
    quasi-static plant, the dynamic one, and the dynamic one with the UAV fed the raw pull."""
    return {
        name: _tether_states(sets, 10.0)
        for name, sets in (
            ("quasi-static", ()),
            ("dynamic", ("tether.model=dynamic",)),
            ("raw pull", ("tether.model=dynamic", "tether.coupling_cutoff_hz=0")),
        )
    }


def test_the_twin_steps_the_dynamic_plant_in_the_winch_service(twin_runs) -> None:
    """``--set tether.model=dynamic``: the closed loop with the boat, the UAV and the drum.
    The mean tension is the quasi-static one; the line starts on it without a snap (the boat
    already moves); every state says its least tension and slack flag."""
    dynamic, quasi = twin_runs["dynamic"], twin_runs["quasi-static"]
    assert len(dynamic) == len(quasi) == 501
    t_b = np.array([m.tension_b_n for m in dynamic])
    q_b = np.array([m.tension_b_n for m in quasi])
    assert abs(t_b.mean() / q_b.mean() - 1.0) < 0.02
    # No snap at the start (a line started at the nominal ends, or at rest while the boat
    # moves, peaked at 514 N and 105 N there).
    assert t_b[:25].max() < 1.2 * q_b[:25].max()
    for m in dynamic:
        # EA x strain of the least-strained segment (the end tensions add damping, weight)
        assert 0.0 <= m.min_segment_tension_n <= max(m.tension_a_n, m.tension_b_n)
        assert m.slack == (m.min_segment_tension_n <= SLACK_N)
    assert not any(m.slack for m in quasi)


def _above_1_hz(x: np.ndarray) -> float:
    """The fraction of x's variance at frequencies above 1 Hz (50 Hz samples)."""
    power = np.abs(np.fft.rfft(x - x.mean())) ** 2
    return float(power[np.fft.rfftfreq(len(x), DT) > 1.0].sum() / power.sum())


def test_the_uavs_coupling_filter_keeps_the_closed_loop_stable(twin_runs) -> None:
    """The UAV and the dynamic line exchange their state a tick late each way: fed the raw
    pull, the loop locks into a 6-7 Hz oscillation (measured: 99 % of T_B's variance above
    1 Hz, 9x the quasi-static spread); through the default 2 Hz coupling low-pass the spread
    stays near the quasi-static one and the sea's band carries most of it."""
    settled = slice(150, None)  # after the first 3 s: the start's pay-out transient

    def t_b(name: str) -> np.ndarray:
        return np.array([m.tension_b_n for m in twin_runs[name]])[settled]

    quasi_spread = t_b("quasi-static").std()
    spread = {
        n: (_above_1_hz(t_b(n)), t_b(n).std() / quasi_spread) for n in ("dynamic", "raw pull")
    }
    assert spread["dynamic"][0] < 0.5 and spread["dynamic"][1] < 2.0, spread
    assert spread["raw pull"][0] > 0.8 and spread["raw pull"][1] > 4.0, spread  # what it removes
