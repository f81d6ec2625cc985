"""The plant tether in 3-D: frames, forces, regimes, against the catenary library."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.physics import catenary, catenary_elastic
from twin.physics.tether import PlantTether, TetherParams, regime
from twin.physics.tether_drag import WindProfile

WG = 0.042 * 9.81


def test_matches_elastic_catenary_in_any_direction() -> None:
    a = (1.0, -2.0, 0.8)
    for heading in (0.0, 0.7, 2.5):
        b = (a[0] + 23.0 * math.cos(heading), a[1] + 23.0 * math.sin(heading), a[2] + 50.0)
        s = PlantTether(TetherParams()).solve(a, b, 58.0, 0.0)
        want = catenary_elastic.solve_elastic(23.0, 50.0, 58.0, 2e5)
        assert s.tension_b_n == pytest.approx(float(want.tension_b), rel=1e-9)
        assert s.alpha_rad == pytest.approx(float(want.alpha), abs=1e-9)
        # End points in world frame, and the pull on B points back toward A and down.
        assert s.shape[0] == pytest.approx(a) and s.shape[-1] == pytest.approx(b, abs=1e-6)
        fx, fy, fz = s.force_on_uav
        assert math.hypot(fx, fy, fz) == pytest.approx(s.tension_b_n, rel=1e-12)
        assert fx * math.cos(heading) + fy * math.sin(heading) < 0 and fz < 0
        # Vertical force balance of the whole tether: V_B - V_A = w L.
        assert -fz - s.tension_a_n * math.sin(s.alpha_rad) == pytest.approx(WG * 58.0, rel=1e-9)


def test_warm_start_follows_the_geometry() -> None:
    t = PlantTether(TetherParams())
    for k in range(200):
        s = t.solve((0.0, 0.0, 0.8 + 0.01 * k), (23.0, 0.0, 50.8), 58.0, 0.0)
    cold = catenary_elastic.solve_elastic(23.0, 50.0 - 1.99, 58.0, 2e5)
    assert s.tension_b_n == pytest.approx(float(cold.tension_b), rel=1e-9)


def test_regimes() -> None:
    t = PlantTether(TetherParams(freeboard_m=0.8))
    a, b = (0.0, 0.0, 0.8), (23.0, 0.0, 50.8)
    taut = math.hypot(23.0, 50.0)
    assert t.solve(a, b, taut * 0.995, 0.0).regime == "taut"
    assert (
        t.solve(a, b, float(catenary.robust_length(23.0, 50.0, 0.05)), 0.0).regime == "semi-slack"
    )
    assert t.solve(a, b, float(catenary.slack_length(23.0, 50.0)) + 0.3, 0.0).regime == "slack"
    fouled = t.solve(a, b, float(catenary.slack_length(23.0, 50.0)) + 4.0, 0.0)
    assert fouled.regime == "fouled" and fouled.clearance_m <= 0
    assert fouled.lowest_point[2] < 0.0
    assert regime(0.1, 50.0, 49.0, 1.0) == "taut"
    assert regime(-0.1, 50.0, 60.0, -0.1) == "fouled"


def test_bad_params() -> None:
    with pytest.raises(ValueError, match="ea_n"):
        TetherParams(ea_n=0.0).validate()
    with pytest.raises(ValueError, match="shape_points"):
        TetherParams(shape_points=1).validate()


def test_per_tick_shape_and_stretch_match_the_vectorised_library() -> None:
    # The plant's plain-float path and catenary's numpy path share one set of equations.
    a = (0.0, 0.0, 0.8)
    for dx, dy, length in ((23.0, 50.0, 58.0), (23.0, 50.0, 54.9), (40.0, 10.0, 60.0)):
        s = PlantTether(TetherParams(shape_points=24)).solve(a, (dx, 0.0, 0.8 + dy), length, 0.0)
        points, lowest = catenary_elastic.shape(dx, dy, length, n=24, ea=2e5)
        np.testing.assert_allclose([(x, z - 0.8) for x, _, z in s.shape], points, atol=1e-10)
        assert s.lowest_point[0] == pytest.approx(float(lowest[0]), abs=1e-10)
        assert s.lowest_point[2] - 0.8 == pytest.approx(float(lowest[1]), abs=1e-10)
        want = catenary_elastic.solve_elastic(dx, dy, length, 2e5)
        assert s.stretch_m == pytest.approx(float(want.stretch), rel=1e-9)


@pytest.mark.parametrize("length_m", [55.0, 58.0, 70.0])  # lowest point at A, and inside
def test_min_tension_is_the_least_along_the_line(length_m: float) -> None:
    """The least tension over 2,000 points of the elastic catenary, T = sqrt(H^2 + V(s)^2),
    and the wind's RK4 nodes: never above an end's; a taut-ish line is never slack."""
    p = TetherParams()
    a, b = (0.0, 0.0, 0.8), (23.0, 0.0, 50.8)
    s = PlantTether(p).solve(a, b, length_m, 0.0)
    w = p.lam_kg_m * catenary.G
    h = s.a_m * w
    v_a = s.tension_a_n * math.sin(s.alpha_rad)
    arc = np.linspace(0.0, length_m, 2001)
    assert s.min_segment_tension_n == pytest.approx(np.hypot(h, v_a + w * arc).min(), rel=1e-6)
    assert (s.alpha_rad < 0.0) == (s.min_segment_tension_n < s.tension_a_n - 1e-9)
    assert not s.slack
    wind = WindProfile((9.35, 0.0, 0.0), 50.8, 0.11)
    d = PlantTether(p).solve(a, b, length_m, 0.0, wind=wind)
    assert 0.0 < d.min_segment_tension_n <= min(d.tension_a_n, d.tension_b_n) + 1e-9
