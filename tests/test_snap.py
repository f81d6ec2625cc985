"""Snap loads (twin.physics.snap) and the safety factor (twin.physics.strength).

Truths used: synthetic records with snaps placed by hand (times, peaks), a taut record with
large but snap-less peaks, the trapezoid rule for the mean (numpy's own), and the dynamic
plant's 4 s, 1 m heave at a fixed length (tests/test_tether_dynamic.py: the line near the
winch goes slack and snaps back beyond 5x its static T_A).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.physics import snap, strength

DT = 0.02


def record(
    duration_s: float, events: list[tuple[float, float, float]], base_n: float = 100.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A taut line at base_n with, per (t_slack_s, slack_s, peak_n), a slack spell (tension
    0.5 N) and then a take-up: a half-sine pulse of 0.2 s rising to peak_n."""
    t = np.arange(round(duration_s / DT)) * DT
    x = np.full_like(t, base_n)
    s = np.zeros(t.size, dtype=bool)
    for t0, slack_s, peak in events:
        spell = (t >= t0 - 1e-9) & (t < t0 + slack_s - 1e-9)
        s[spell] = True
        x[spell] = 0.5
        pulse = (t >= t0 + slack_s - 1e-9) & (t < t0 + slack_s + 0.2 - 1e-9)
        phase = (t[pulse] - (t0 + slack_s)) / 0.2
        x[pulse] = base_n + (peak - base_n) * np.sin(np.pi * (phase + 0.1) / 1.2)
    return t, x, s


def test_known_snaps_are_found_with_their_times_and_peaks() -> None:
    t, x, s = record(30.0, [(5.0, 0.4, 450.0), (12.0, 0.2, 320.0), (20.0, 1.0, 600.0)])
    rep = snap.find_snaps(t, x, s, k=2.0)
    mean = np.trapezoid(x, t) / (t[-1] - t[0])
    assert rep.mean_n == pytest.approx(mean, rel=1e-12)
    assert rep.count == 3
    for ev, (t0, slack_s, _) in zip(
        rep.events, [(5.0, 0.4, 0), (12.0, 0.2, 0), (20.0, 1.0, 0)], strict=True
    ):
        assert ev.t_taut_s == pytest.approx(t0 + slack_s, abs=1e-9)
        i = np.flatnonzero((t >= ev.t_taut_s - 1e-9) & (t < ev.t_taut_s + 0.2))
        assert ev.peak_n == x[i].max()
        assert ev.t_peak_s == t[i[np.argmax(x[i])]]
        assert ev.amplification == pytest.approx(ev.peak_n / mean, rel=1e-12)
    peaks = [e.peak_n for e in rep.events]
    assert peaks[0] == pytest.approx(450.0, rel=0.02) and peaks[2] == pytest.approx(600, rel=0.02)
    assert rep.worst_snap_amplification == max(e.amplification for e in rep.events)
    assert rep.daf == pytest.approx(x.max() / mean, rel=1e-12)


def test_k_sorts_snaps_from_mild_take_ups() -> None:
    t, x, s = record(30.0, [(5.0, 0.4, 450.0), (12.0, 0.2, 160.0)])
    mean = snap.time_mean(t, x)
    rep = snap.find_snaps(t, x, s, k=2.0)
    assert [round(e.t_taut_s, 6) for e in rep.events] == [5.4]  # 160 N is below 2 x ~99 N
    assert 160.0 / mean < 2.0 < 450.0 * 0.98 / mean
    assert snap.find_snaps(t, x, s, k=1.5).count == 2
    assert snap.find_snaps(t, x, s, k=10.0).count == 0


def test_a_taut_line_has_no_snaps() -> None:
    """Large peaks (a gust, 5x the mean) but nothing ever slack: no event, and the record's
    amplification is still reported."""
    t = np.arange(0.0, 60.0, DT)
    x = 200.0 + 30.0 * np.sin(2 * np.pi * t / 4.0)
    x[1500:1510] = 1000.0
    rep = snap.find_snaps(t, x, np.zeros(t.size, dtype=bool), k=1.5)
    assert rep.count == 0 and rep.worst_snap_amplification == 0.0
    assert rep.daf == pytest.approx(1000.0 / snap.time_mean(t, x), rel=1e-12)
    assert rep.daf > 4.0


def test_slack_at_the_start_counts_slack_at_the_end_does_not() -> None:
    t, x, s = record(10.0, [(0.0, 0.5, 500.0), (9.5, 0.6, 500.0)])
    assert s[0] and s[-1]
    rep = snap.find_snaps(t, x, s, k=2.0)
    assert [round(e.t_taut_s, 6) for e in rep.events] == [0.5]


def test_the_peak_is_sought_in_the_window_and_before_the_next_slack() -> None:
    t, x, s = record(20.0, [(5.0, 0.4, 150.0)])
    x[np.searchsorted(t, 9.0)] = 900.0  # a peak 3.6 s after take-up: not this snap's
    assert snap.find_snaps(t, x, s, k=2.0, window_s=2.0).count == 0
    assert snap.find_snaps(t, x, s, k=2.0, window_s=4.0).count == 1
    # A second slack spell at 7 s ends the first event's window: the 900 N is the second's.
    t2, x2, s2 = record(20.0, [(5.0, 0.4, 150.0), (7.0, 1.5, 150.0)])
    x2[np.searchsorted(t2, 9.0)] = 900.0
    rep = snap.find_snaps(t2, x2, s2, k=2.0, window_s=10.0)
    assert rep.count == 1 and rep.events[0].t_taut_s == pytest.approx(8.5)


def test_uneven_sampling_weights_the_mean_by_time() -> None:
    t = np.array([0.0, 1.0, 1.001, 1.002, 10.0])
    x = np.array([100.0, 100.0, 1000.0, 100.0, 100.0])
    # The 1000 N lasts ~2 ms of 10 s: the mean is ~100.9 N, not the samples' 280 N.
    assert snap.time_mean(t, x) == pytest.approx(100.0 + 900.0 * 0.001 / 10.0, rel=1e-12)
    s = np.array([False, True, False, False, False])
    assert snap.find_snaps(t, x, s, k=5.0).count == 1
    assert snap.find_snaps(t, x, s, k=5.0, mean_n=300.0).count == 0


def test_slack_from_least_tension_and_bad_input() -> None:
    np.testing.assert_array_equal(
        snap.slack_from_least_tension([0.0, 0.01, 0.02, -1.0]), [True, True, False, True]
    )
    t, x, s = record(5.0, [])
    with pytest.raises(ValueError, match="increasing"):
        snap.find_snaps(t[::-1], x, s)
    with pytest.raises(ValueError, match="length"):
        snap.find_snaps(t, x[:-1], s)
    with pytest.raises(ValueError, match="k"):
        snap.find_snaps(t, x, s, k=0.0)
    zero = snap.find_snaps(t, np.zeros_like(t), s)
    assert zero.count == 0 and zero.daf == 0.0


@settings(max_examples=200, deadline=None)
@given(
    st.lists(st.tuples(st.floats(0.0, 500.0), st.booleans()), min_size=1, max_size=300),
    st.floats(1.0, 5.0),
)
def test_events_follow_take_ups_and_exceed_k(rows: list[tuple[float, bool]], k: float) -> None:
    x = np.array([r[0] for r in rows])
    s = np.array([r[1] for r in rows])
    t = np.arange(x.size) * DT
    rep = snap.find_snaps(t, x, s, k=k)
    take_ups = int(np.sum(s[:-1] & ~s[1:]))
    assert rep.count <= take_ups
    for e in rep.events:
        i = round(e.t_taut_s / DT)
        assert s[i - 1] and not s[i]  # a slack sample, then a taut one
        assert e.amplification > k and e.t_peak_s >= e.t_taut_s
        assert e.t_peak_s - e.t_taut_s <= snap.WINDOW_S + 1e-9
        j = round(e.t_peak_s / DT)
        assert not s[i : j + 1].any()  # the peak is before the next slack spell


# --------------------------------------------------------------------------------------
# The dynamic plant's snap (issue 15), found by the detector
# --------------------------------------------------------------------------------------


def test_the_dynamic_plants_heave_snap_is_found() -> None:
    """The plant of tests/test_tether_dynamic.py: fixed length, A heaving 1 m at 4 s. The
    line goes slack near the winch at the bottom of the heave (about 6.5 s) and takes up
    again: the detector finds that event, its peak the largest T_A before the next slack
    spell within the window, its time after the take-up.

    The record's largest T_A (what that test measures, beyond 5x the static T_A, at about
    10.2 s) is not a slack-to-taut snap by this definition: the line has been taut, its
    least tension about 3 N, for the 3.6 s before it (the heave's resonant build-up). It
    shows in ``daf``, not among the events; the last assertion says so, so a change in the
    plant that makes it one is noticed.
    """
    tdy = pytest.importorskip("twin.physics.tether_dynamic")
    from twin.physics.tether import TetherParams

    a0, b, length = (0.0, 0.0, 0.8), (23.0, 0.0, 50.8), 57.67
    plant = tdy.DynamicTether(TetherParams(model="dynamic"), a0, b, length, None)
    static = plant.step(a0, b, length, DT, 0.0).tension_a_n
    ts, ta, slack = [], [], []
    for k in range(1, int(13.0 / DT)):
        a = (a0[0], a0[1], a0[2] + math.sin(2 * math.pi * k * DT / 4.0))
        s = plant.step(a, b, length, DT, a[2] - a0[2])
        ts.append(k * DT)
        ta.append(s.tension_a_n)
        slack.append(s.slack)
    plant.close()
    t, x, sl = np.array(ts), np.array(ta), np.array(slack)
    assert x.max() > 5.0 * static and sl[(t > 1.0)].any()  # the other test's findings
    rep = snap.find_snaps(t, x, sl)
    mid = [e for e in rep.events if e.t_taut_s > 1.0]  # past the start's transient
    assert mid, rep
    for e in mid:
        i = int(np.searchsorted(t, e.t_taut_s - 1e-9))
        assert sl[i - 1] and not sl[i]
        after = (t >= e.t_taut_s - 1e-9) & (t <= e.t_taut_s + snap.WINDOW_S + 1e-9)
        nxt = np.flatnonzero(sl & (t > e.t_taut_s))
        if nxt.size:
            after &= t < t[nxt[0]]
        assert e.peak_n == x[after].max()
        assert e.peak_n > snap.K_DEFAULT * snap.time_mean(t, x)
    assert rep.daf == pytest.approx(x.max() / snap.time_mean(t, x), rel=1e-12)
    assert max(e.peak_n for e in rep.events) < x.max()


# --------------------------------------------------------------------------------------
# Safety factor
# --------------------------------------------------------------------------------------


def test_safety_factor_at_both_ends() -> None:
    t = np.linspace(0.0, 10.0, 501)
    t_a = 80.0 + 20.0 * np.sin(t)  # peak 100 N
    t_b = 150.0 + 50.0 * np.cos(t)  # peak 200 N at t = 0
    sf = strength.safety_factor(5000.0, np.stack([t_a, t_b]))
    np.testing.assert_allclose(sf, [5000.0 / t_a.max(), 25.0], rtol=1e-12)
    assert t_a.max() == pytest.approx(100.0, rel=1e-4)
    assert strength.safety_factor(5000.0, t_b) == 25.0
    assert math.isinf(strength.safety_factor(5000.0, [0.0, -1.0]))
    with pytest.raises(ValueError, match="breaking_strength_n"):
        strength.safety_factor(0.0, t_a)
    with pytest.raises(ValueError, match="at least one"):
        strength.safety_factor(1.0, [])
