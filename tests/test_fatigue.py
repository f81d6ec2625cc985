"""Rainflow counting and Miner's rule (twin.physics.fatigue).

Truths used: the ASTM E1049-85 worked example (section 5.4.4, its history -2, 1, -3, 5, -1,
3, -4, 4, -2 and its cycle table); two independent three-point implementations on random
histories: the ``rainflow`` package (ASTM 5.4.4) and a plain-Python transcription of the
standard's steps below (the module uses fatpack's four-point method instead); Miner's sum
by hand on histories whose cycles are known; the T-N forms' definitions.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict

import numpy as np
import pytest
import rainflow as rainflow_pkg
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.physics import fatigue

ASTM_HISTORY = [-2.0, 1.0, -3.0, 5.0, -1.0, 3.0, -4.0, 4.0, -2.0]
# ASTM E1049-85 (2017) table for the example of Fig. 6 (range: cycles). Traced by hand:
# -1/3 closes a full cycle of 4 when -4 arrives; every other range is a half cycle, each
# with the start point: 3 (-2/1), 4 (1/-3), 8 (-3/5), 9 (5/-4), 8 (-4/4), 6 (4/-2).
ASTM_TABLE = {3.0: 0.5, 4.0: 1.5, 6.0: 0.5, 8.0: 1.0, 9.0: 0.5}


def table(cycles: fatigue.Cycles) -> dict[float, float]:
    """Cycles per range (zero ranges dropped: they do no damage and the methods differ)."""
    out: dict[float, float] = defaultdict(float)
    for r, n in zip(cycles.ranges.tolist(), cycles.counts.tolist(), strict=True):
        if r > 0.0:
            out[r] += n
    return dict(out)


def reference_rainflow(series: list[float]) -> dict[float, float]:
    """ASTM E1049-85 section 5.4.4, step by step, in plain Python."""
    peaks: list[float] = []
    for x in series:  # peaks and valleys, with the end points, plateaus once
        if peaks and x == peaks[-1]:
            continue
        # Directions compared, not multiplied: a product of tiny steps underflows to 0.
        if len(peaks) >= 2 and (peaks[-1] > peaks[-2]) == (x > peaks[-1]):
            peaks[-1] = x  # still rising (falling): the last point was no reversal
        else:
            peaks.append(x)
    out: dict[float, float] = defaultdict(float)
    stack: list[float] = []
    start = 0  # index in stack of the starting point S
    for p in peaks:  # (1) read the next peak or valley
        stack.append(p)
        while len(stack) - start >= 3:  # (2) three points not discarded
            x = abs(stack[-1] - stack[-2])
            y = abs(stack[-2] - stack[-3])
            if x < y:  # (3a)
                break
            if len(stack) - start == 3:  # (4) Y contains S -> (5): a half, move S on
                out[y] += 0.5
                start += 1
            else:  # (4) a full cycle, discard Y's peak and valley
                out[y] += 1.0
                del stack[-3:-1]
    for a, b in zip(stack[start:-1], stack[start + 1 :], strict=True):  # (6)
        out[abs(b - a)] += 0.5
    return {r: n for r, n in out.items() if r > 0.0}


def package_rainflow(series: list[float]) -> dict[float, float]:
    return {r: n for r, n in rainflow_pkg.count_cycles(series) if r > 0.0}


def test_the_astm_e1049_example() -> None:
    c = fatigue.rainflow(ASTM_HISTORY)
    assert table(c) == ASTM_TABLE
    assert c.total == 4.0
    # The full cycle is the -1/3 loop, mean 1.
    full = c.counts == 1.0
    np.testing.assert_array_equal(c.ranges[full], [4.0])
    np.testing.assert_array_equal(c.means[full], [1.0])
    # The two independent implementations agree with the standard too.
    assert reference_rainflow(ASTM_HISTORY) == ASTM_TABLE
    assert package_rainflow(ASTM_HISTORY) == ASTM_TABLE


def test_sampled_history_counts_like_its_reversals() -> None:
    """The example drawn as a smooth signal (half-cosines between the reversals, as in the
    standard's figure) with plateaus: the same table."""
    s = np.linspace(0.0, 1.0, 50, endpoint=False)
    parts = [a + (b - a) * (1 - np.cos(np.pi * s)) / 2 for a, b in itertools.pairwise(ASTM_HISTORY)]
    y = np.concatenate([*parts, [ASTM_HISTORY[-1]] * 5])
    assert table(fatigue.rainflow(y)) == ASTM_TABLE
    rev, idx = fatigue.reversals(y)
    np.testing.assert_array_equal(rev, ASTM_HISTORY)
    np.testing.assert_array_equal(y[idx], rev)


def test_reversals_of_degenerate_histories() -> None:
    assert fatigue.rainflow([]).total == 0.0
    assert fatigue.rainflow([3.0]).total == 0.0
    assert fatigue.rainflow([3.0, 3.0, 3.0]).total == 0.0
    assert table(fatigue.rainflow([1.0, 2.0, 5.0])) == {4.0: 0.5}  # one rise, a half cycle
    rev, idx = fatigue.reversals([0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 2.0])
    np.testing.assert_array_equal(rev, [0.0, 1.0, 0.0, 2.0])
    np.testing.assert_array_equal(idx, [0, 1, 4, 6])  # a plateau counts at its first sample
    for bad in ([[1.0, 2.0]], [1.0, math.nan]):
        with pytest.raises(ValueError, match="rainflow"):
            fatigue.rainflow(bad)
    with pytest.raises(ValueError, match="residue"):
        fatigue.rainflow([1.0, 2.0], residue="drop")  # type: ignore[arg-type]


@settings(max_examples=400, deadline=None)
@given(st.lists(st.integers(-6, 6), max_size=60))
def test_random_integer_histories_against_two_implementations(xs: list[int]) -> None:
    """Small integers: many equal ranges and plateaus, where the methods' ties matter."""
    y = [float(x) for x in xs]
    got = table(fatigue.rainflow(y))
    assert got == reference_rainflow(y)
    assert got == package_rainflow(y)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1e4, 1e4, allow_nan=False), max_size=200))
def test_random_float_histories_against_the_reference(xs: list[float]) -> None:
    assert table(fatigue.rainflow(xs)) == reference_rainflow(xs)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(-10_000_000, 10_000_000), max_size=200))
def test_random_float_histories_against_the_package(ks: list[int]) -> None:
    """On a 1/1024 grid: the package finds reversals by d[i] d[i+1] < 0, which underflows to
    -0.0 for steps below ~1e-160 (0, 2.5e-214, 0 has no reversal for it; the standard's
    steps and this module see the peak)."""
    xs = [k / 1024.0 for k in ks]
    assert table(fatigue.rainflow(xs)) == package_rainflow(xs)


def test_tiny_steps_are_reversals() -> None:
    tiny = 2.470477032061299e-214
    assert table(fatigue.rainflow([0.0, tiny, 0.0])) == {tiny: 1.0}


def test_long_random_history_against_the_package() -> None:
    """A 100 000-sample tension-like history (mean 200 N, a wave and noise)."""
    rng = np.random.default_rng(1049)
    t = np.arange(100_000) * 0.02
    y = 200.0 + 40.0 * np.sin(2 * np.pi * t / 7.0) + rng.normal(0.0, 8.0, t.size)
    c = fatigue.rainflow(y)
    want = package_rainflow(y.tolist())
    assert table(c) == want
    assert c.total == pytest.approx(sum(want.values()))


@settings(max_examples=100, deadline=None)
@given(
    st.lists(st.integers(-800, 800), min_size=2, max_size=80),
    st.integers(-6, 6),
    st.integers(-1000, 1000),
)
def test_ranges_scale_and_ignore_an_offset(xs: list[int], scale_exp: int, offset: int) -> None:
    """Counting is invariant to the tension's level and linear in its scale, so the damage of
    a history times s is s^m times its damage. (Eighths, powers of 2 and integer offsets:
    exact in floating point, so the reversals cannot differ by rounding.)"""
    y = np.asarray(xs) / 8.0
    scale = 2.0**scale_exp
    base = fatigue.rainflow(y)
    moved = fatigue.rainflow(scale * y + offset)
    order_b, order_m = (
        np.lexsort((base.counts, base.ranges)),
        np.lexsort((moved.counts, moved.ranges)),
    )
    np.testing.assert_allclose(
        moved.ranges[order_m], scale * base.ranges[order_b], rtol=1e-9, atol=1e-9
    )
    np.testing.assert_array_equal(moved.counts[order_m], base.counts[order_b])
    curve = fatigue.TNCurve(100.0, 1e6, 4.0)
    d0 = fatigue.miner_damage(base, curve)
    assert fatigue.miner_damage(moved, curve) == pytest.approx(scale**4 * d0, rel=1e-6, abs=1e-300)


def test_repeated_history_closes_its_residue() -> None:
    """The example flown 400 times: per flight, the ASTM count tends to the 'repeat' count
    of one flight (the residue of the whole is one flight's, so the difference is 1/400)."""
    h = np.asarray(ASTM_HISTORY)  # starts and ends at -2, so it joins itself
    n = 400
    big = np.concatenate([*[h[:-1]] * n, h[-1:]])
    once = table(fatigue.rainflow(h, residue="repeat"))
    assert set(once.values()) == {1.0}
    many = table(fatigue.rainflow(big))
    for r in set(once) | set(many):
        assert many.get(r, 0.0) / n == pytest.approx(once.get(r, 0.0), abs=1.01 / n)
    # A repeating mission is at least as damaging per flight as one ASTM-counted flight.
    curve = fatigue.TNCurve(10.0, 1e5, 3.0)
    rep = fatigue.miner_damage(fatigue.rainflow(h, residue="repeat"), curve)
    assert rep >= fatigue.miner_damage(fatigue.rainflow(h), curve)


# --------------------------------------------------------------------------------------
# T-N curves and Miner's rule
# --------------------------------------------------------------------------------------


def test_tn_curve_forms() -> None:
    c = fatigue.TNCurve(1000.0, 2.0e6, 3.0)
    assert float(c.cycles_to_failure(1000.0)) == pytest.approx(2.0e6)
    assert float(c.cycles_to_failure(500.0)) == pytest.approx(2.0e6 * 8.0)  # half: 2^3 more
    assert math.isinf(float(c.cycles_to_failure(0.0)))
    # The rope form N R^m = K with R = range / MBS (API RP 2SK's six-strand: m 4.09, K 231).
    mbs = 50_000.0
    rope = fatigue.TNCurve.from_breaking_ratio(231.0, 4.09, mbs)
    for dt in (500.0, 2000.0, 9000.0):
        assert float(rope.cycles_to_failure(dt)) == pytest.approx(231.0 * (dt / mbs) ** -4.09)
    # S-N on an area: log10 N = log10 a - m log10(dT / A / 1 MPa).
    area = 3.0e-6
    sn = fatigue.TNCurve.from_sn(12.0, 3.0, area)
    for dt in (30.0, 300.0):
        want = 10 ** (12.0 - 3.0 * math.log10(dt / area / 1e6))
        assert float(sn.cycles_to_failure(dt)) == pytest.approx(want, rel=1e-12)
    cut = fatigue.TNCurve(1000.0, 2.0e6, 3.0, cutoff_range_n=100.0)
    np.testing.assert_array_equal(np.isinf(cut.cycles_to_failure([50.0, 100.0, 101.0])), [1, 1, 0])
    for bad in (dict(m=0.0), dict(cycles_at_ref=-1.0), dict(ref_range_n=math.inf)):
        kw = dict(ref_range_n=1.0, cycles_at_ref=1.0, m=3.0) | bad
        with pytest.raises(ValueError, match="TNCurve"):
            fatigue.TNCurve(**kw)


def test_miner_by_hand_on_a_triangle_wave() -> None:
    """0, 10, 0, 10, ... with 500 peaks: all ranges 10, 1000 half cycles = 500 cycles; on
    N(dT) = 1e4 (dT / 10)^-3 that is D = 500 / 1e4 = 0.05, over 1000 s: 0.18 /h, 5.56 h."""
    y = np.tile([0.0, 10.0], 500)
    y = np.append(y, 0.0)
    curve = fatigue.TNCurve(10.0, 1.0e4, 3.0)
    rep = fatigue.fatigue(y, 1000.0, curve)
    assert rep.cycles.total == 500.0
    assert rep.damage == pytest.approx(0.05, rel=1e-12)
    assert rep.damage_per_hour == pytest.approx(0.05 * 3.6, rel=1e-12)
    assert rep.life_h == pytest.approx(1.0 / 0.18, rel=1e-12)


def test_miner_sums_over_a_spectrum() -> None:
    """Ten blocks 140, (100, 120) x 10, 60: each small wave closes a 20 N cycle against the
    next trough (the last against the 60), leaving 60, 140, 60, ...: twenty half cycles of
    80 N. So 100 cycles of 20 N and 10 of 80 N; on N = 1e6 (dT / 10)^-4,
    D = (100 x 2^4 + 10 x 8^4) / 1e6 = 0.04256."""
    small = np.tile([100.0, 120.0], 10)
    y = np.concatenate([[60.0], *[np.r_[140.0, small, 60.0] for _ in range(10)]])
    c = fatigue.rainflow(y)
    assert table(c) == {20.0: 100.0, 80.0: 10.0}
    curve = fatigue.TNCurve(10.0, 1.0e6, 4.0)
    assert fatigue.miner_damage(c, curve) == pytest.approx(0.04256, rel=1e-12)


def test_a_constant_tension_lives_forever() -> None:
    rep = fatigue.fatigue(np.full(1000, 150.0), 60.0, fatigue.TNCurve(10.0, 1e6, 3.0))
    assert rep.damage == 0.0 and rep.damage_per_hour == 0.0 and math.isinf(rep.life_h)
    below = fatigue.fatigue(
        np.tile([0.0, 5.0], 100), 60.0, fatigue.TNCurve(10.0, 1e6, 3.0, cutoff_range_n=5.0)
    )
    assert below.damage == 0.0 and math.isinf(below.life_h)
    with pytest.raises(ValueError, match="duration_s"):
        fatigue.fatigue([1.0, 2.0], 0.0, fatigue.TNCurve(10.0, 1e6, 3.0))
