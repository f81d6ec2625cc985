"""Wind on the tether: the drag solver against the catenary, MoorDyn and its own balances.

Truths used: in calm air the line is the elastic catenary; the whole line is in equilibrium
(T_B - T_A = w L e_z - the integrated drag); MoorDyn 2.7's static equilibrium in the same
steady flow; the figures of issue 15 (Beaufort 5 at the scenario's station).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.contract import msgs, scenario
from twin.physics import catenary_elastic
from twin.physics import tether_drag as td
from twin.physics.tether import PlantTether, TetherParams
from twin.physics.wind import beaufort_mean_speed, power_law_speed

A = (0.0, 0.0, 0.8)
B = (23.0, 0.0, 50.8)  # the scenario's station: dx 23 m, dy 50 m
L = 57.67
STATION_M = 50.8
U_STATION = float(power_law_speed(beaufort_mean_speed(5), STATION_M))  # 9.35 at 10 m
LINE = td.DragLine(0.042 * 9.81, 2e5, 0.5 * 1.225 * 1.2 * 0.005)


def wind(direction: tuple[float, float, float], speed: float = U_STATION) -> td.WindProfile:
    return td.WindProfile(tuple(speed * c for c in direction), STATION_M)


TOWARD_UAV, TOWARD_BOAT, CROSS = (1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)


def test_no_wind_is_todays_catenary_exactly() -> None:
    want = catenary_elastic.solve_elastic(23.0, 50.0, L, 2e5)
    for air in (None, wind(TOWARD_UAV, 0.0)):
        s = PlantTether(TetherParams()).solve(A, B, L, 0.0, True, air)
        assert s.tension_a_n == pytest.approx(float(want.tension_a), rel=1e-12)
        assert s.tension_b_n == pytest.approx(float(want.tension_b), rel=1e-12)
        assert s.alpha_rad == pytest.approx(float(want.alpha), abs=1e-12)
        assert all(y == 0.0 for _, y, _ in s.shape)  # in the vertical plane
    # Drag off: the wind does nothing.
    off = PlantTether(TetherParams(drag=False)).solve(A, B, L, 0.0, True, wind(CROSS))
    assert off.tension_b_n == pytest.approx(float(want.tension_b), rel=1e-12)


def test_the_line_solver_in_calm_air_converges_to_the_catenary() -> None:
    want = catenary_elastic.solve_elastic(23.0, 50.0, L, 2e5)
    errors = []
    for steps in (8, 16, 32):
        line = td.DragLine(LINE.w, LINE.ea_n, LINE.k, steps)
        sol = td.solve(A, B, L, line, wind(CROSS, 0.0), guess=(5.0, 1.0, 2.0))
        errors.append(abs(math.hypot(*sol.tension_a) / float(want.tension_a) - 1.0))
        assert sol.stretch_m == pytest.approx(float(want.stretch), rel=1e-3)
    assert errors[1] < 2e-5  # the default: 16 steps
    assert errors[0] / errors[2] > 50  # RK4: ~16x per halving of the step


def test_issue_15_figures_at_beaufort_5() -> None:
    tether = PlantTether(TetherParams())
    calm = tether.solve(A, B, L, 0.0)
    toward_uav = PlantTether(TetherParams()).solve(A, B, L, 0.0, True, wind(TOWARD_UAV))
    assert (calm.tension_a_n, calm.tension_b_n) == pytest.approx((4.0, 24.6), abs=0.06)
    assert toward_uav.tension_a_n == pytest.approx(17.7, rel=0.01)
    assert toward_uav.tension_b_n == pytest.approx(38.2, rel=0.01)
    toward_boat = PlantTether(TetherParams()).solve(A, B, L, 0.0, True, wind(TOWARD_BOAT))
    assert -toward_boat.force_on_uav[0] == pytest.approx(13.5, rel=0.01)
    assert -calm.force_on_uav[0] == pytest.approx(4.0, abs=0.01)
    cross = PlantTether(TetherParams(shape_points=200)).solve(A, B, L, 0.0, True, wind(CROSS))
    assert cross.force_on_uav[1] == pytest.approx(12.7, rel=0.01)  # pushed downwind
    assert max(y for _, y, _ in cross.shape) == pytest.approx(6.7, rel=0.01)  # the bow
    assert cross.shape[0] == pytest.approx(A) and cross.shape[-1] == pytest.approx(B, abs=1e-7)


@pytest.mark.parametrize("direction", [TOWARD_UAV, TOWARD_BOAT, CROSS, (0.6, -0.6, 0.2)])
def test_the_whole_line_is_in_equilibrium(direction) -> None:
    """T_B - T_A = w L e_z - integral of the drag, the drag from the vectorised loads
    (Simpson's rule on the nodes: 64 steps make its own error small)."""
    line = td.DragLine(LINE.w, LINE.ea_n, LINE.k, 64)
    sol = td.solve(A, B, L, line, wind(direction))
    t = np.array(sol.tensions)
    tangent = t / np.linalg.norm(t, axis=1, keepdims=True)
    z = np.array(sol.nodes)[:, 2]
    u = td.profile_factor(z, STATION_M, 0.12)[:, None] * np.array(wind(direction).velocity)
    drag = td.normal_drag(tangent, u, line.k, 1.0 + np.linalg.norm(t, axis=1) / line.ea_n)
    weights = np.ones(len(z))
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    total_drag = (weights[:, None] * drag).sum(axis=0) * sol.step_m / 3.0
    balance = t[-1] - t[0] - np.array([0.0, 0.0, line.w * L]) + total_drag
    assert np.abs(balance).max() < 1e-3 * np.linalg.norm(total_drag)
    assert np.dot(total_drag, wind(direction).velocity) > 0.0  # drag goes with the wind


def test_profile_is_the_disturbance_services_power_law() -> None:
    z = np.array([0.3, 1.0, 5.0, 10.0, 50.8, 80.0])
    ratio = power_law_speed(9.35, z) / power_law_speed(9.35, STATION_M)
    np.testing.assert_allclose(td.profile_factor(z, STATION_M, 0.12), ratio, rtol=1e-14)


def test_the_wind_lifts_the_line_and_changes_its_regime() -> None:
    """The drag on the rising line has an upward part: a line that fouls in calm air
    clears the sea in the wind; blown back, it dips behind the boat (x < 0)."""
    regimes = {
        (length, d): PlantTether(TetherParams()).solve(
            A, B, length, 0.0, True, wind(d) if d else None
        )
        for length in (60.0, 62.0, 64.0)
        for d in (None, TOWARD_BOAT, TOWARD_UAV)
    }
    assert [regimes[62.0, d].regime for d in (None, TOWARD_BOAT, TOWARD_UAV)] == [
        "fouled",
        "slack",
        "semi-slack",
    ]
    assert regimes[64.0, TOWARD_BOAT].regime == "fouled"
    assert regimes[64.0, TOWARD_BOAT].clearance_m > regimes[64.0, None].clearance_m
    back = regimes[60.0, TOWARD_BOAT]
    assert back.regime == "slack" and back.alpha_rad < 0 and back.lowest_point[0] < 0.0
    assert regimes[60.0, TOWARD_UAV].alpha_rad > 0.0


def test_lowest_point_and_clearance_are_the_shapes() -> None:
    tether = PlantTether(TetherParams(shape_points=400))
    s = tether.solve(A, B, 60.0, 0.0, True, wind(TOWARD_BOAT))
    z_min = min(z for _, _, z in s.shape)
    assert z_min - 1e-3 < s.lowest_point[2] <= z_min + 1e-9
    assert s.clearance_m == s.lowest_point[2]  # the sea at its mean level
    low_sea = PlantTether(TetherParams()).solve(A, B, 60.0, -0.2, True, wind(TOWARD_BOAT))
    assert low_sea.clearance_m == pytest.approx(s.clearance_m + 0.2, abs=1e-9)


def test_warm_start_follows_a_moving_geometry_and_wind() -> None:
    tether = PlantTether(TetherParams())
    for k in range(60):
        b = (23.0 + 0.02 * k, 0.3 * math.sin(0.1 * k), 50.8 - 0.01 * k)
        air = wind((math.cos(0.05 * k), math.sin(0.05 * k), 0.0), U_STATION * (1 + 0.01 * k))
        warm = tether.solve(A, b, L, 0.0, False, air)
    cold = PlantTether(TetherParams()).solve(A, b, L, 0.0, False, air)
    assert warm.tension_b_n == pytest.approx(cold.tension_b_n, rel=1e-6)
    assert warm.force_on_uav == pytest.approx(cold.force_on_uav, rel=1e-6, abs=1e-6)


def test_bad_drag_params_name_the_field() -> None:
    with pytest.raises(ValueError, match="cd"):
        TetherParams(cd=-1.0).validate()
    with pytest.raises(ValueError, match="diameter_m"):
        TetherParams(diameter_m=0.5).validate()
    with pytest.raises(scenario.ScenarioError, match=r"tether\.drag"):
        scenario.loads('[tether]\ndrag = "yes"\n')


def test_the_winch_service_puts_the_tether_in_the_wind() -> None:
    """At tick 0 the scenario's mean wind; then env/wind; a calm message: the catenary."""
    from twin.services.winch import Winch

    sc = scenario.load("sea-state-4")
    winch = Winch(sc)
    first = winch.step(0, 0.0, 0.02, {})["tether/state"]
    calm = msgs.WindState(velocity=msgs.Vector3(), mean_speed=0.0, height_m=STATION_M)
    second = winch.step(1, 0.02, 0.02, {"env/wind": calm})["tether/state"]
    plain = PlantTether(sc.tether).solve(winch.a, winch.b, winch.model.length_m, 0.0)
    assert second.tension_a_n == pytest.approx(plain.tension_a_n, rel=1e-12)
    assert first.tension_a_n > 3.0 * second.tension_a_n  # Beaufort 5 toward the UAV
    assert winch.checkpoint()["wind.n"] == 3.0


@pytest.mark.parametrize("direction", [CROSS])  # toward the UAV: bench_tether.py --moordyn
def test_against_moordyn_static_equilibrium(direction) -> None:
    """Within 1 % of MoorDyn's equilibrium (30 segments) in the same steady sheared wind."""
    pytest.importorskip("moordyn")
    from tests.support import moordyn_static

    air = wind(direction)
    ours = td.solve(A, B, L, LINE, air)
    ref = moordyn_static.static(A, B, L, air.velocity, STATION_M, segments=30)
    for mine, theirs in ((ours.tension_a, ref.tension_a), (ours.tension_b, ref.tension_b)):
        assert np.linalg.norm(np.subtract(mine, theirs)) < 0.01 * np.linalg.norm(theirs)
    # The shape: MoorDyn's nodes are at equal unstretched arc lengths, like ours.
    s = np.linspace(0.0, L, len(ref.nodes))
    mine = np.array([td.hermite(ours, si) for si in s])
    assert np.abs(mine - ref.nodes).max() < 0.05  # m, of a 6-7 m bow


def test_the_compiled_kernel_is_the_python_kernel_bit_for_bit() -> None:
    """numba's RK4 kernel (every run's) equals the plain-Python one exactly, over winds,
    heights below the shear's floor and tensions (no fast-math, same operations)."""
    import types

    from twin.physics import _drag_kernel as k

    fast = k.integrate
    rhs = getattr(k._rhs, "py_func", k._rhs)  # the Python function under the compiled one
    python = types.FunctionType(k.integrate.__code__, {**vars(k), "_rhs": rhs})
    rng = np.random.default_rng(7)
    for _ in range(20):
        start = (*rng.uniform(-3, 3, 2), rng.uniform(-0.5, 2.0))  # some below MIN_HEIGHT_M
        t_a = (*rng.uniform(-5, 15, 2), rng.uniform(-2, 10))
        wind = rng.uniform(-15, 15, 3)
        args = (*start, *t_a, 60.0 / 16, 2e5, 0.0037, 0.41, *wind, 50.8, 0.12, 1 / 50.8)
        out_fast, out_py = np.empty((17, 9)), np.empty((17, 9))
        assert fast(*map(float, args), out_fast) == python(*map(float, args), out_py)
        assert np.array_equal(out_fast, out_py)


def test_a_headwind_line_the_shot_from_a_misses_is_solved_from_b() -> None:
    """Blown back over the boat (a Beaufort 5 headwind on the slack length at r = 0.6), the
    line leaves A at under 1 N: the shot from A does not converge, the one from B does. The
    result is the same line from A to B, and where both converge the two ends give one
    answer."""
    a, b, length = (0.0, 0.0, 0.8), (30.0, 0.0, 50.8), 61.988994136903315
    headwind = td.WindProfile((-11.363582161350994, 0.0, 0.0), 50.8, 0.12)
    with pytest.raises(ArithmeticError):
        td._solve_from_a(a, b, length, LINE, headwind, None, None)
    sol = td.solve(a, b, length, LINE, headwind)
    assert np.allclose(sol.nodes[0], a, atol=1e-7) and np.allclose(sol.nodes[-1], b, atol=1e-7)
    assert math.hypot(*sol.tension_a) < 1.0 < math.hypot(*sol.tension_b)
    assert sol.tension_a[0] < 0.0  # it leaves the winch backward, away from the UAV
    # The flipped tensions run from A to B: the last is T_B, each along the line's rate.
    assert sol.tensions[-1] == sol.tension_b
    rates, tensions = np.array(sol.rates), np.array(sol.tensions)
    cos = (rates * tensions).sum(axis=1) / np.linalg.norm(rates, axis=1)
    assert np.allclose(cos, np.linalg.norm(tensions, axis=1), rtol=1e-9)
    half = td.WindProfile(tuple(0.5 * c for c in headwind.velocity), 50.8, 0.12)
    fwd = td._solve_from_a(a, b, length, LINE, half, None, None)
    rev = td._reversed(td._solve_from_a(b, a, length, LINE, half, None, None))
    # To the 16 RK4 steps' own error (1e-5 relative on the tensions), integrated either way.
    assert np.allclose(fwd.tension_a, rev.tension_a, rtol=1e-4, atol=1e-4)
    assert np.allclose(fwd.tension_b, rev.tension_b, rtol=1e-4, atol=1e-4)
    assert np.allclose(fwd.nodes, rev.nodes, atol=1e-3)


# sha256 of _newton_results() computed by the Python Newton before issue 23 (commit 42c6410):
# cold and warm solves, the latter from perturbed guesses with and without Jacobians.
_PYTHON_NEWTON_SHA256 = "7427d34e0af9ba516bc177266d8c4fb22021ec3769e6b2d8efc947056363f1ae"


def _newton_results() -> str:
    import hashlib

    rng = np.random.default_rng(23)
    h = hashlib.sha256()
    for _ in range(40):
        a = (*rng.uniform(-2, 2, 2), rng.uniform(-1, 2))
        hgt = rng.uniform(10, 60)
        b = (a[0] + rng.uniform(-0.8, 0.8) * hgt, a[1] + rng.uniform(-5, 5), a[2] + hgt)
        length = math.dist(a, b) * rng.uniform(1.0005, 1.3)
        air = td.WindProfile(
            tuple(float(c) for c in (*rng.uniform(-15, 15, 2), rng.uniform(-3, 3))), 50.8
        )
        scale, noise = rng.choice([0.0, 1e-3, 0.05, 0.5]), rng.normal(size=12)
        results: list[td.DragSolution | None] = []
        try:
            cold = td.solve(a, b, length, LINE, air)
            results.append(cold)
            guess = tuple(
                float(c * (1 + scale * n)) for c, n in zip(cold.tension_a, noise[:3], strict=True)
            )
            # A line solved from B has no Jacobian: () stays ().
            jac = tuple(
                float(j * (1 + scale * n)) for j, n in zip(cold.jacobian, noise[3:], strict=False)
            )
            for j in (None, jac or None):
                try:
                    results.append(td.solve(a, b, length * (1 + 0.01 * scale), LINE, air, guess, j))
                except ArithmeticError:
                    results.append(None)
        except ArithmeticError:
            results.append(None)
        for s in results:
            if s is None:
                h.update(b"failed")
                continue
            flat = [*s.tension_a, *s.tension_b, s.stretch_m, *s.jacobian]
            flat += [c for v in s.nodes + s.rates + s.tensions for c in v]
            flat += [td.lowest_arc_m(s), *td.hermite(s, 0.37 * length)]
            h.update(" ".join(float(x).hex() for x in flat).encode())
    return h.hexdigest()


def test_the_compiled_newton_gives_the_python_newtons_results_bit_for_bit() -> None:
    """The drag solve's Newton and its interpolation, compiled (issue 23), reproduce what the
    Python functions they replaced gave, bit for bit, over cold and warm solves."""
    assert _newton_results() == _PYTHON_NEWTON_SHA256
