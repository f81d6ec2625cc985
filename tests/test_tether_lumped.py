"""The quasi-static plant never gives up: the chain where the shot fails (issue 22).

Truths: the exact elastic catenary in calm air, the shot (``tether_drag``) where it converges,
the chain's own limit of many segments, its force balance, and MoorDyn's static equilibrium
(bench/bench_tether.py --fold) in the fold band.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.contract import scenario
from twin.coordinator import inproc
from twin.physics import catenary_elastic, tether_drag, tether_lumped
from twin.physics.reference import nominal_length, station
from twin.physics.tether import REGIMES, PlantTether, TetherParams
from twin.physics.tether_drag import WindProfile

PLANT = PlantTether(TetherParams())
LINE = PLANT.line
STATION_M = 50.8
# Frozen at the tick the shot failed (issue 22): a Beaufort 6 headwind blows the slack-length
# line (r = 0.6) back over the boat.
FOLD_A = (0.005698183270512755, 0.0007005797013076315, 0.9303150001932885)
FOLD_B = (29.95589482107991, 0.030599273987055416, 50.787192639392615)
FOLD_L = 61.830664650402056
FOLD_WIND = WindProfile((-11.66791467973049, 0.8417813550451271, -0.84149242199596), 50.8)


def _station():
    sc = scenario.load("sea-state-4")
    a = (0.0, 0.0, sc.tether.freeboard_m)
    return a, station(sc.planner, a), nominal_length(sc.planner, sc.tether.lam_kg_m)


def test_in_the_fold_band_the_chain_is_the_continuous_line() -> None:
    """Blown back over the boat, T_A is 0.58 N: the shot's 16 RK4 steps err by 25 % there
    (why the plant keeps the chain below SHOT_AGAIN_N); 256 steps, from the chain's T_A, are
    the continuous line, which the chain's 100 segments give to 1 %."""
    chain = tether_lumped.solve(FOLD_A, FOLD_B, FOLD_L, LINE, FOLD_WIND)
    assert chain.converged and chain.residual_n <= tether_lumped.TOL_N
    # Blown back: the line leaves A toward the stern and rises behind the boat.
    assert chain.tension_a[0] < 0.0 and chain.nodes[:, 0].min() < -1.0
    fine = replace(LINE, steps=256)
    shot = tether_drag.solve(FOLD_A, FOLD_B, FOLD_L, fine, FOLD_WIND, chain.tension_a)
    assert math.isclose(math.hypot(*chain.tension_a), math.hypot(*shot.tension_a), rel_tol=0.015)
    assert math.isclose(math.hypot(*chain.tension_b), math.hypot(*shot.tension_b), rel_tol=1e-3)
    least = min(math.hypot(*t) for t in shot.tensions)
    assert math.isclose(chain.min_tension_n, least, rel_tol=0.02)
    coarse = tether_drag.solve(FOLD_A, FOLD_B, FOLD_L, LINE, FOLD_WIND)
    assert abs(math.hypot(*coarse.tension_a) / math.hypot(*shot.tension_a) - 1.0) > 0.1


def test_the_chain_balances_each_end() -> None:
    """The supports hold the whole line: T_B - T_A is its weight and drag (N), so the end
    loads are booked once, at the right end."""
    chain = tether_lumped.solve(FOLD_A, FOLD_B, FOLD_L, LINE, FOLD_WIND)
    problem = tether_lumped._Chain(
        FOLD_L / tether_lumped.SEGMENTS, LINE, np.array(FOLD_WIND.velocity), 50.8, 0.12
    )
    seg = problem.loads(chain.nodes)[4]
    total = 2.0 * seg.sum(axis=0)  # every segment's weight and drag
    np.testing.assert_allclose(
        np.subtract(chain.tension_b, chain.tension_a), -total, rtol=0, atol=1e-6
    )


def test_calm_chain_is_the_elastic_catenary() -> None:
    a, b, length = _station()
    chain = tether_lumped.solve(a, b, length, LINE, WindProfile((0.0, 0.0, 0.0), STATION_M))
    dx, dy = math.hypot(b[0] - a[0], b[1] - a[1]), b[2] - a[2]
    exact = catenary_elastic.solve_elastic(dx, dy, length, LINE.ea_n, 1.0, LINE.w)
    t_a = math.hypot(float(exact.horizontal_tension), float(exact.vertical_a))
    assert math.isclose(math.hypot(*chain.tension_a), t_a, rel_tol=5e-4)
    assert math.isclose(chain.tension_a[0], float(exact.horizontal_tension), rel_tol=5e-4)


@pytest.mark.parametrize("velocity", [(8.0, 0.0, 0.0), (0.0, 8.0, 0.0), (-5.0, 0.0, 0.0)])
def test_where_the_shot_converges_the_chain_agrees_with_it(velocity) -> None:
    a, b, length = _station()
    wind = WindProfile(velocity, STATION_M)
    shot = tether_drag.solve(a, b, length, LINE, wind)
    chain = tether_lumped.solve(a, b, length, LINE, wind)
    for ours, theirs in ((chain.tension_a, shot.tension_a), (chain.tension_b, shot.tension_b)):
        assert math.isclose(math.hypot(*ours), math.hypot(*theirs), rel_tol=1e-3)


def test_the_fold_band_converges_with_segments() -> None:
    """T_A (0.58 N) within 1 % of the limit of many segments at the default count."""
    t_a = {
        n: math.hypot(
            *tether_lumped.solve(FOLD_A, FOLD_B, FOLD_L, LINE, FOLD_WIND, None, n).tension_a
        )
        for n in (tether_lumped.SEGMENTS, 4 * tether_lumped.SEGMENTS)
    }
    coarse, fine = t_a[tether_lumped.SEGMENTS], t_a[4 * tether_lumped.SEGMENTS]
    assert abs(coarse / fine - 1.0) < 0.01


def test_the_plant_takes_over_and_back() -> None:
    """The plant answers through the fold band with the chain, warm from tick to tick, and
    the shot takes over again once the line is taut: each sample finite, the chain counted."""
    plant = PlantTether(TetherParams())
    samples = []
    # From the calm station's line into the headwind cell and out again.
    for k in range(12):
        f = min(k, 12 - k) / 6.0
        wind = WindProfile(tuple(f * c for c in FOLD_WIND.velocity), 50.8)
        samples.append(plant.solve(FOLD_A, FOLD_B, FOLD_L, 0.0, True, wind))
    assert plant.chain_solves > 0 and plant.unsettled == 0
    assert plant._chain is None  # the shot again at the end
    for s in samples:
        assert s.regime in REGIMES and math.isfinite(s.tension_a_n + s.tension_b_n)
        assert len(s.shape) == plant.params.shape_points


def test_a_plant_restored_mid_fold_continues_identically() -> None:
    first = PlantTether(TetherParams())
    first.solve(FOLD_A, FOLD_B, FOLD_L, 0.0, False, FOLD_WIND)
    assert first._chain is not None
    second = PlantTether(TetherParams())
    second.restore(first.snapshot())
    moved = (FOLD_B[0] + 0.02, FOLD_B[1], FOLD_B[2] - 0.01)
    assert first.solve(FOLD_A, moved, FOLD_L + 0.01, 0.0, True, FOLD_WIND) == second.solve(
        FOLD_A, moved, FOLD_L + 0.01, 0.0, True, FOLD_WIND
    )


@settings(max_examples=25, deadline=None)
@given(
    bx=st.floats(0.0, 50.0),
    bz=st.floats(5.0, 70.0),
    excess=st.floats(-0.002, 0.4),
    speed=st.floats(0.0, 20.0),  # Beaufort 0-8
    heading=st.floats(0.0, 2 * math.pi),
    up=st.floats(-0.1, 0.1),
)
def test_the_plant_never_raises(bx, bz, excess, speed, heading, up) -> None:
    """Ends within reach, lengths from taut to very slack, any wind up to Beaufort 8."""
    a = (0.0, 0.0, 0.8)
    b = (bx, 0.0, bz)
    chord = math.dist(a, b)
    wind = WindProfile(
        (speed * math.cos(heading), speed * math.sin(heading), up * speed), STATION_M
    )
    sample = PlantTether(TetherParams()).solve(a, b, chord * (1.0 + excess), 0.0, True, wind)
    assert sample.regime in REGIMES
    values = (sample.tension_a_n, sample.tension_b_n, sample.clearance_m, *sample.force_on_uav)
    assert all(math.isfinite(v) for v in values)
    assert sample.min_segment_tension_n >= 0.0


def test_the_headwind_mission_the_plant_stopped_now_flies() -> None:
    """Issue 22's first case: `twin launch` exited 1 at 1.4 s of sim time."""
    sc = scenario.load("sea-state-4").with_overrides(
        [
            f"wind.direction_rad={math.pi}",
            "planner.offset_ratio=0.6",
            "planner.method=slack",
            "run.duration_s=3",
        ]
    )
    summary = inproc.run(sc).summary
    assert summary["ticks"] == 150
    assert summary["time_tether_chain_s"] > 0.5  # the chain stood in for the shot
    assert summary["time_tether_unsettled_s"] == 0.0
