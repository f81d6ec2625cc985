"""The catenary library against independent truths: mpmath, identities, limits, bad input."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.mp_catenary import solve_mp
from twin.physics import catenary as cat
from twin.physics import catenary_elastic as cel

WG = 0.042 * 9.81
FIELDS = ("a", "x0", "tension_a", "tension_b", "alpha", "beta")


def _cases() -> list[tuple[float, float, float]]:
    """The whole flying space plus its hard corners, as exact binary inputs."""
    rng = np.random.default_rng(1)
    cases = []
    for _ in range(60):  # ordinary states
        dx, dy = rng.uniform(0.5, 60.0), rng.uniform(-20.0, 60.0)
        cases.append((dx, dy, math.hypot(dx, dy) * rng.uniform(1.001, 1.8)))
    for _ in range(15):  # near taut: L within 1e-9 m (and closer) of taut
        dx, dy = rng.uniform(0.5, 60.0), rng.uniform(0.5, 60.0)
        cases.append((dx, dy, math.hypot(dx, dy) + 10.0 ** rng.uniform(-13, -9)))
    for dx in (1e-3, 1e-6, 1e-9, 1e-12):  # near vertical
        cases.append((dx, 50.0, 60.0))
    for dy in (1e-6, 1e-12, 0.0, -1e-9):  # level span
        cases.append((30.0, dy, 40.0))
    for length in (500.0, 5e3, 1e5):  # very long tethers
        cases.append((20.0, 50.0, length))
    cases.append((44.0, 55.0, 80.0))  # the paper's Fig. 4 position
    return cases


@pytest.mark.parametrize("dx,dy,length", _cases())
def test_solve_matches_mpmath(dx: float, dy: float, length: float) -> None:
    ours = cat.solve(dx, dy, length)
    ref = solve_mp(dx, dy, length)
    for name in FIELDS:
        got, want = mp.mpf(float(getattr(ours, name))), ref[name]
        # Angles and x0 pass through zero: relative to their natural scale there.
        scale = {"alpha": 1.0, "beta": 1.0, "x0": dx}.get(name, 0.0)
        err = abs(got - want) / max(abs(want), mp.mpf(scale) * mp.mpf("1e-3"), mp.mpf("1e-300"))
        assert err <= 1e-12, f"{name}: ours {got}, mpmath {want}, rel err {float(err):.2e}"


def test_identities_over_flying_space() -> None:
    dx, dy = np.meshgrid(np.arange(0.5, 60.01, 2.5), np.arange(-10.0, 60.01, 2.5))
    length = np.hypot(dx, dy) * 1.2
    s = cat.solve(dx, dy, length)
    np.testing.assert_allclose(s.tension_b - s.tension_a, WG * dy, rtol=0, atol=1e-10)
    np.testing.assert_allclose(s.vertical_b - s.vertical_a, WG * length, rtol=1e-12)
    np.testing.assert_allclose(
        np.hypot(s.horizontal_tension, s.vertical_b), s.tension_b, rtol=1e-12
    )
    assert s.a.shape == dx.shape and not s.taut.any()


def test_vertical_hang_is_two_strands() -> None:
    s = cat.solve(0.0, 50.0, 60.0)
    assert s.a == 0.0 and s.horizontal_tension == 0.0
    assert s.tension_a == pytest.approx(WG * (60.0 - 50.0) / 2, rel=1e-15)
    assert s.tension_b == pytest.approx(WG * (60.0 + 50.0) / 2, rel=1e-15)
    assert s.alpha == pytest.approx(-math.pi / 2) and s.beta == pytest.approx(math.pi / 2)
    near = cat.solve(1e-9, 50.0, 60.0)  # the limit is continuous
    assert near.tension_b == pytest.approx(float(s.tension_b), rel=1e-9)


def test_straight_vertical_tether() -> None:
    up = cat.solve(0.0, 55.0, 55.0)
    assert up.alpha == up.beta == pytest.approx(math.pi / 2)
    assert up.tension_a == 0.0 and up.tension_b == pytest.approx(WG * 55.0)
    down = cat.solve(0.0, -5.0, 5.0)
    assert down.alpha == down.beta == pytest.approx(-math.pi / 2)
    assert np.all(np.isfinite(cel.shape(0.0, 55.0, 55.0, 3)[1]))


def test_taut_limit_and_near_taut() -> None:
    dx, dy = 44.0, 55.0
    taut = cat.solve(dx, dy, cat.taut_length(dx, dy))
    assert bool(taut.taut) and np.isinf(taut.a) and np.isinf(taut.tension_b)
    assert taut.alpha == pytest.approx(math.atan2(dy, dx))
    tensions = [float(cat.solve(dx, dy, math.hypot(dx, dy) + d).tension_b) for d in (1e-3, 1e-6)]
    assert 1e2 < tensions[0] < tensions[1] < 1e8  # grows like 1/sqrt(L - taut)
    assert tensions[1] / tensions[0] == pytest.approx(math.sqrt(1e3), rel=0.03)


def test_level_span_symmetry() -> None:
    s = cat.solve(30.0, 0.0, 40.0)
    assert s.tension_a == pytest.approx(float(s.tension_b), rel=1e-15)
    assert s.x0 == pytest.approx(15.0, rel=1e-14)
    assert s.alpha == pytest.approx(-float(s.beta), rel=1e-14)


def test_no_overflow_for_huge_parameters() -> None:
    s = cat.solve([1e-200, 60.0, 60.0], [50.0, 50.0, 1e-200], [60.0, 78.1025, 1e6])
    assert np.all(np.isfinite(s.tension_b)) and np.all(np.isfinite(s.alpha))


@pytest.mark.parametrize(
    "kwargs,argument",
    [
        ({"dx": 10.0, "dy": 10.0, "length": 14.0}, "length"),
        ({"dx": float("nan"), "dy": 10.0, "length": 20.0}, "dx"),
        ({"dx": 10.0, "dy": float("inf"), "length": 20.0}, "dy"),
        ({"dx": -1.0, "dy": 10.0, "length": 20.0}, "dx"),
        ({"dx": 10.0, "dy": 10.0, "length": 20.0, "lam": 0.0}, "lam"),
        ({"dx": 10.0, "dy": 10.0, "length": 20.0, "lam": -0.042}, "lam"),
        ({"dx": 10.0, "dy": 10.0, "length": 20.0, "g": 0.0}, "g"),
    ],
)
def test_bad_input_names_the_argument(kwargs: dict, argument: str) -> None:
    with pytest.raises(ValueError, match=argument) as info:
        cat.solve(**kwargs)
    assert info.value.argument == argument


def test_vectorised_bad_input_reports_indices() -> None:
    length = np.array([[80.0, 60.0], [10.0, 90.0]])
    with pytest.raises(cat.CatenaryInputError) as info:
        cat.solve(44.0, 55.0, length)
    err = info.value
    assert err.argument == "length" and "taut" in err.limit
    assert [tuple(i) for i in err.indices] == [(0, 1), (1, 0)]
    assert "(0, 1)" in str(err) and "(1, 0)" in str(err)


def test_slack_length_has_horizontal_departure() -> None:
    dx, dy = np.meshgrid(np.arange(0.5, 60.01, 5.5), np.arange(0.5, 60.01, 5.5))
    slack = cat.slack_length(dx, dy)
    s = cat.solve(dx, dy, slack)
    np.testing.assert_allclose(s.alpha, 0.0, atol=1e-12)
    np.testing.assert_allclose(s.x0, 0.0, atol=1e-9 * dx.max())
    assert cat.slack_length(0.0, 50.0) == 50.0
    with pytest.raises(ValueError, match="dy"):
        cat.slack_length(10.0, -1.0)


def test_slack_length_mpmath() -> None:
    # Vertex at A: dy = a (cosh(dx/a) - 1) and L = a sinh(dx/a) (eq. 13), solved in mpmath.
    for dx, dy in ((20.0, 55.0), (0.5, 60.0), (60.0, 0.5)):
        with mp.workdps(40):
            # z = dx/a: (cosh z - 1)/z = dy/dx, increasing in z; bisection-safe bracket.
            ratio = mp.mpf(dy) / dx
            z = mp.findroot(
                lambda z, r=ratio: (mp.cosh(z) - 1) / z - r,
                (mp.mpf("1e-30"), mp.mpf(50)),
                solver="bisect",
                tol=mp.mpf("1e-35"),
                maxsteps=400,
            )
            want = dx * mp.sinh(z) / z
        assert float(cat.slack_length(dx, dy)) == pytest.approx(float(want), rel=1e-13)


def test_min_tension_length_is_the_minimum() -> None:
    dx = np.array([5.0, 20.0, 30.0, 44.0, 55.0, 60.0])
    dy = np.array([55.0, 55.0, 55.0, 55.0, 55.0, 0.5])
    l_min = cat.min_tension_length(dx, dy)
    t_min = cat.solve(dx, dy, l_min).tension_b
    for rel in (1e-4, 1e-3, 1e-2):
        for sign in (-1.0, 1.0):
            assert np.all(cat.solve(dx, dy, l_min * (1 + sign * rel)).tension_b > t_min)
    # Level span: u tanh u = 1 at the optimum.
    u = 60.0 / (2 * cat.solve(60.0, 0.0, cat.min_tension_length(60.0, 0.0)).a)
    assert float(u * np.tanh(u)) == pytest.approx(1.0, rel=1e-13)
    assert cat.min_tension_length(0.0, 50.0) == 50.0


def test_min_tension_length_mpmath() -> None:
    dx, dy = 20.0, 55.0

    def t_b(length: mp.mpf) -> mp.mpf:
        r = solve_mp(dx, dy, float(length), dps=40)
        return r["tension_b"]

    with mp.workdps(40):
        ours = float(cat.min_tension_length(dx, dy))
        # dT_B/dL = 0 by a central difference in high precision.
        h = mp.mpf("1e-6")
        for length, sign in ((ours * (1 - 1e-7), -1), (ours * (1 + 1e-7), 1)):
            slope = (t_b(mp.mpf(length) + h) - t_b(mp.mpf(length) - h)) / (2 * h)
            assert mp.sign(slope) == sign


def test_level_span_critical_u_mpmath() -> None:
    # The level span's minimum-tension catenary: u tanh(u) = 1, solved in high precision.
    with mp.workdps(40):
        want = mp.findroot(lambda u: u * mp.tanh(u) - 1, 1.2)
    assert abs(cat._U_CRIT - float(want)) <= 2e-16 * float(want)


def test_robust_length_balances_heave() -> None:
    dx = np.array([5.0, 20.0, 25.0, 44.0])
    for limit in (0.05, 0.1, 0.2):
        l_rob = cat.robust_length(dx, 55.0, limit)
        assert np.all(cat.taut_length(dx, 55.0) < l_rob)
        assert np.all(l_rob < cat.slack_length(dx, 55.0))
        up, down = cat.heave_tolerance(dx, 55.0, l_rob, limit)
        np.testing.assert_allclose(up, down, rtol=1e-9)
        assert np.all(up > 0)
        # Down heave really reaches (1 + limit) x the slack tension; up heave reaches slack.
        t_slack = cat.solve(dx, 55.0, cat.slack_length(dx, 55.0)).tension_b
        t_down = cat.solve(dx, 55.0 + down, l_rob).tension_b
        np.testing.assert_allclose(t_down, (1 + limit) * t_slack, rtol=1e-9)
        np.testing.assert_allclose(cat.solve(dx, 55.0 - up, l_rob).alpha, 0.0, atol=1e-9)
    # A looser tension limit tolerates more heave, with a shorter robust length.
    assert np.all(cat.robust_length(dx, 55.0, 0.2) < cat.robust_length(dx, 55.0, 0.05))


def test_heave_tolerance_signs() -> None:
    up, down = cat.heave_tolerance(20.0, 55.0, cat.slack_length(20.0, 55.0) + 1.0, 0.05)
    assert up < 0 < down  # already slack: no upward margin
    up, down = cat.heave_tolerance(20.0, 55.0, cat.taut_length(20.0, 55.0) + 0.01, 0.05)
    assert down == 0.0 < up  # already past the tension limit
    with pytest.raises(ValueError, match="limit"):
        cat.heave_tolerance(20.0, 55.0, 60.0, 0.0)


def test_elastic_converges_to_rigid() -> None:
    rigid = cat.solve(44.0, 55.0, 80.0)
    diffs = []
    for ea in (1e5, 1e7, 1e9):
        el = cel.solve_elastic(44.0, 55.0, 80.0, ea)
        diffs.append(abs(float(el.tension_b / rigid.tension_b) - 1))
        assert el.stretch > 0
    assert diffs[2] < 1e-6 and diffs[0] / diffs[1] == pytest.approx(100, rel=0.05)


def test_elastic_is_finite_at_and_past_taut() -> None:
    dx, dy, ea = 44.0, 55.0, 2e5
    chord = math.hypot(dx, dy)
    tensions = []
    for length in (chord * 1.001, chord, chord * 0.999, chord * 0.99):
        s = cel.solve_elastic(dx, dy, length, ea)
        assert np.isfinite(s.tension_b) and s.tension_b > 0
        tensions.append(float(s.tension_b))
    assert tensions == sorted(tensions)
    s = cel.solve_elastic(dx, dy, chord * 0.99, ea)
    assert bool(s.taut)
    # Stretched almost straight: mean tension ~ EA * strain, and the stretched length ~ chord.
    assert (s.tension_a + s.tension_b) / 2 == pytest.approx(ea * (1 / 0.99 - 1), rel=0.02)
    assert float(chord * 0.99 + s.stretch) == pytest.approx(chord, rel=1e-5)
    # The identities hold for the elastic catenary too.
    assert float(s.vertical_b - s.vertical_a) == pytest.approx(WG * chord * 0.99, rel=1e-12)


def test_shape_lies_on_the_catenary() -> None:
    points, lowest = cel.shape(44.0, 55.0, 80.0, 200)
    s = cat.solve(44.0, 55.0, 80.0)
    x, z = points[:, 0], points[:, 1]
    np.testing.assert_allclose(points[0], [0, 0], atol=1e-12)
    np.testing.assert_allclose(points[-1], [44.0, 55.0], atol=1e-9)
    a, x0 = float(s.a), float(s.x0)
    np.testing.assert_allclose(z, a * (np.cosh((x - x0) / a) - np.cosh(x0 / a)), atol=1e-9)
    assert np.sum(np.hypot(np.diff(x), np.diff(z))) == pytest.approx(80.0, rel=1e-4)
    assert lowest[0] == pytest.approx(x0) and lowest[1] <= z.min() + 1e-12
    assert lowest[1] < 0  # this tether dips below the winch point
    batch, low = cel.shape([20.0, 44.0], 55.0, [60.0, 80.0], 10)
    assert batch.shape == (2, 10, 2) and low.shape == (2, 2)


def test_shape_vertical_and_taut() -> None:
    points, lowest = cel.shape(0.0, 50.0, 60.0, 7)
    np.testing.assert_allclose(lowest, [0.0, -5.0], atol=1e-12)
    np.testing.assert_allclose(points[:, 0], 0.0, atol=1e-12)
    points, lowest = cel.shape(3.0, 4.0, 5.0, 3)
    np.testing.assert_allclose(points, [[0, 0], [1.5, 2.0], [3.0, 4.0]])
    with pytest.raises(ValueError, match="n"):
        cel.shape(3.0, 4.0, 6.0, 1)


@settings(max_examples=200, deadline=None)
@given(
    dx=st.floats(0.0, 1e3),
    dy=st.floats(-1e3, 1e3),
    slack=st.floats(1e-9, 10.0),
)
def test_property_finite_and_consistent(dx: float, dy: float, slack: float) -> None:
    length = math.hypot(dx, dy) * (1 + slack) + 1e-9
    s = cat.solve(dx, dy, length)
    assert np.isfinite(s.tension_a) and np.isfinite(s.tension_b) and s.tension_a >= 0
    assert float(s.tension_b - s.tension_a) == pytest.approx(WG * dy, abs=1e-9 * length)
    assert -math.pi / 2 <= s.alpha <= s.beta <= math.pi / 2
