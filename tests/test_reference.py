"""The planner's tabulated reference against the exact solver, and its fallbacks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.physics import catenary
from twin.physics.reference import PlannerParams, ReferenceTable, nominal_length, station


@pytest.fixture(scope="module")
def robust() -> ReferenceTable:
    return ReferenceTable(PlannerParams())


@pytest.mark.parametrize("dx,dy", [(23.0, 50.0), (5.0, 55.0), (40.0, 30.0), (0.5, 10.0)])
def test_table_matches_exact_solver(robust: ReferenceTable, dx: float, dy: float) -> None:
    ref = robust.lookup(dx, dy)
    exact = float(catenary.robust_length(dx, dy, 0.05))
    assert not ref.exact
    assert ref.length_ref_m == pytest.approx(exact, abs=1e-6 * dy)
    assert ref.length_slack_m == pytest.approx(float(catenary.slack_length(dx, dy)), abs=1e-6 * dy)
    assert ref.length_min_m == pytest.approx(
        float(catenary.min_tension_length(dx, dy)), abs=1e-6 * dy
    )
    state = catenary.solve(dx, dy, exact)
    assert ref.tension_b_n == pytest.approx(float(state.tension_b), rel=1e-5)
    assert ref.alpha_rad == pytest.approx(float(state.alpha), abs=1e-5)
    up, down = catenary.heave_tolerance(dx, dy, exact, 0.05)
    assert ref.heave_tol_up_m == pytest.approx(float(up), abs=1e-5 * dy)
    assert ref.heave_tol_down_m == pytest.approx(float(down), abs=1e-5 * dy)
    assert ref.length_taut_m < ref.length_ref_m < ref.length_slack_m


def test_outside_table_uses_exact_solver(robust: ReferenceTable) -> None:
    ref = robust.lookup(50.0, 10.0)  # r = 5 > r_table_max
    assert ref.exact
    assert ref.length_ref_m == pytest.approx(float(catenary.robust_length(50.0, 10.0, 0.05)))


def test_low_uav_gets_the_chord_plus_margin(robust: ReferenceTable) -> None:
    ref = robust.lookup(3.0, 0.2)
    assert ref.length_ref_m == pytest.approx(math.hypot(3.0, 0.2) + 1.0)


@pytest.mark.parametrize("method", ["slack", "min_tension"])
def test_other_methods(method: str) -> None:
    table = ReferenceTable(PlannerParams(method=method), n=801)
    ref = table.lookup(23.0, 50.0)
    want = catenary.slack_length if method == "slack" else catenary.min_tension_length
    assert ref.length_ref_m == pytest.approx(float(want(23.0, 50.0)), rel=1e-5)


def test_fixed_length_is_exact_and_never_below_taut() -> None:
    table = ReferenceTable(PlannerParams(method="fixed", fixed_length_m=56.0))
    ref = table.lookup(23.0, 50.0)
    assert ref.exact and ref.length_ref_m == 56.0
    short = table.lookup(40.0, 50.0)  # the fixed length is below taut here
    assert short.length_ref_m == pytest.approx(math.hypot(40.0, 50.0))


def test_polynomial_mode_uses_the_fit_where_valid() -> None:
    table = ReferenceTable(PlannerParams(use_polynomial=True), n=801)
    ref = table.lookup(23.0, 50.0)
    assert ref.from_polynomial
    r = 0.46
    assert ref.length_ref_m == pytest.approx(
        50.0 * (0.9964 + 0.1514 * r + 0.4674 * r**2 - 0.1280 * r**3)
    )
    assert ref.tension_b_n == pytest.approx(
        float(catenary.solve(23.0, 50.0, ref.length_ref_m).tension_b)
    )
    near_vertical = table.lookup(0.5, 50.0)  # r = 0.01: below the fit's valid range
    assert not near_vertical.from_polynomial
    assert near_vertical.length_ref_m > near_vertical.length_taut_m
    with pytest.raises(ValueError, match="use_polynomial"):
        PlannerParams(use_polynomial=True, tension_limit=0.07).validate()


def test_station_and_nominal_length() -> None:
    p = PlannerParams()
    assert station(p, (1.0, 2.0, 0.8)) == pytest.approx((1.0 + 23.0, 2.0, 50.8))
    assert nominal_length(p) == pytest.approx(float(catenary.robust_length(23.0, 50.0, 0.05)))


@pytest.mark.parametrize(
    "field,value", [("method", "best"), ("tension_limit", 0.0), ("height_m", np.nan)]
)
def test_bad_params_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ValueError, match=field):
        PlannerParams(**{field: value}).validate()


def test_the_planners_table_cache_is_bit_for_bit(tmp_path, monkeypatch) -> None:
    """A cached table equals a computed one exactly; a damaged entry is computed anew; a
    cache that cannot be written costs only the computation."""
    from twin.service import cache
    from twin.services.planner import _reference_table as per_process

    _reference_table = per_process.__wrapped__  # the disk cache alone, not the process's
    params = PlannerParams(tension_limit=0.1)
    monkeypatch.setenv("TETHERTWIN_CACHE_DIR", str(tmp_path / "c"))
    built = _reference_table(params, 0.042, n=201)
    [entry] = (tmp_path / "c").glob("reference-*.npz")
    hit = _reference_table(params, 0.042, n=201)
    direct = ReferenceTable(params, 0.042, n=201)
    for table in (built, hit):
        assert table._cols.keys() == direct._cols.keys()
        for k, v in direct._cols.items():
            assert np.array_equal(table._cols[k], v), k
    assert hit.lookup(23.0, 50.0) == direct.lookup(23.0, 50.0)
    entry.write_bytes(entry.read_bytes()[:100])  # truncated, as by a full disk
    again = _reference_table(params, 0.042, n=201)
    assert np.array_equal(again._cols["length_ref"], direct._cols["length_ref"])
    assert entry.stat().st_size > 1000  # rewritten whole
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    monkeypatch.setenv("TETHERTWIN_CACHE_DIR", str(blocked / "c"))
    assert np.array_equal(_reference_table(params, 0.042, n=201)._cols["up"], direct._cols["up"])
    # Another limit is another entry, never the cached one.
    assert cache.cache_key((params, 0.042), ()) != cache.cache_key((PlannerParams(), 0.042), ())


def test_the_table_lookups_compiled_interpolation_is_numpys_bit_for_bit() -> None:
    """The lookup's one compiled pass over the table's columns gives np.interp's values of
    each, exactly: inside, at and beyond the nodes, on non-finite table values."""
    from twin.physics.reference import _interp_rows

    rng = np.random.default_rng(1)
    xp = np.linspace(1e-6, 1.2, 3001)
    rows = rng.normal(size=(9, xp.size)).cumsum(axis=1)
    rows[3, 100:200], rows[3, 150] = np.inf, np.nan
    scale = np.where(np.arange(9) % 2 == 0, 2.5, 1.0)
    xs = [*rng.uniform(-0.1, 1.3, 3000), *xp[::97], xp[0], xp[-1], -0.0, 1.2000000000000002]
    out = np.empty(9)
    for x in map(float, xs):
        _interp_rows(x, xp, rows, scale, out)
        want = [float(np.interp(x, xp, rows[i])) * float(scale[i]) for i in range(9)]
        for got, ref in zip(out.tolist(), want, strict=True):
            assert got == ref or (math.isnan(got) and math.isnan(ref)), x
