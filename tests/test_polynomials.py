"""The published polynomial fits (Tables I-III): data, accuracy against exact, range guard."""

from __future__ import annotations

import numpy as np
import pytest

from twin.physics import catenary
from twin.physics import polynomials as poly

DY = 55.0


def _dense(fit: poly.Fit, n: int = 1500) -> np.ndarray:
    return np.linspace(*fit.r_range, n)


def test_tables_hold_the_published_rows() -> None:
    assert len(poly.PAPER_FITS) == 15
    degrees = {name: len(f.coefficients) - 1 for name, f in poly.PAPER_FITS.items()}
    assert degrees["alpha_taut"] == 2 and degrees["alpha_rob5"] == 4
    assert all(d == 3 for n, d in degrees.items() if n not in ("alpha_taut", "alpha_rob5"))
    assert poly.PAPER_FITS["T_min"].coefficients == (9.7864, 2.0294, 3.3904, -0.9513)
    assert poly.PAPER_FITS["L_rob20"].coefficients[-1] == -0.12831
    assert {f.limit for f in poly.PAPER_FITS.values() if f.condition == "robust"} == {
        0.05,
        0.10,
        0.20,
    }


# Largest error of the published fit against the exact catenary over its valid range, as
# measured (dense r) plus ~15 % headroom: length |dL|/dy, tension |dT|/T, alpha in degrees.
# The worst points are the ends of the range (r -> 0 and r = 1.1).
PUBLISHED_ACCURACY = {
    "L_min": (2.0e-3, 4.0e-4),
    "L_slack": (1.8e-3, 3.5e-4),
    "T_min": (2.0e-3, 3.5e-4),
    "T_slack": (1.8e-3, 3.8e-4),
    "alpha_taut": (0.34, 0.08),
}


@pytest.mark.parametrize("name", list(PUBLISHED_ACCURACY))
def test_published_fit_matches_exact_over_valid_range(name: str) -> None:
    fit = poly.PAPER_FITS[name]
    r = _dense(fit)
    got, want = poly.evaluate(fit, r, DY), poly.exact(fit, r, DY)
    if fit.quantity == "length":
        err = np.abs(got - want) / DY
    elif fit.quantity == "tension":
        err = np.abs(got / want - 1.0)
    else:
        err = np.degrees(np.abs(got - want))
    max_tol, rms_tol = PUBLISHED_ACCURACY[name]
    assert err.max() <= max_tol
    assert np.sqrt(np.mean(err**2)) <= rms_tol


def test_physical_units_scale_with_dy_lam_and_g() -> None:
    t = poly.PAPER_FITS["T_min"]
    base = poly.evaluate(t, 0.5, DY)
    assert base == pytest.approx(t.raw(0.5) * catenary.LAMBDA_KG_M * DY)
    assert poly.evaluate(t, 0.5, DY, lam=0.084, g=2 * 9.81) == pytest.approx(4 * base)
    assert poly.evaluate(poly.PAPER_FITS["L_min"], 0.5, 2 * DY) == pytest.approx(
        2 * poly.evaluate(poly.PAPER_FITS["L_min"], 0.5, DY)
    )
    alpha = poly.evaluate(poly.PAPER_FITS["alpha_taut"], 0.5)
    assert alpha == pytest.approx(np.radians(90.3299 - 62.0733 * 0.5 + 16.7069 * 0.25))
    assert poly.nondimensional("tension", base, DY) == pytest.approx(t.raw(0.5))


@pytest.mark.parametrize("name", [n for n, f in poly.PAPER_FITS.items() if f.quantity == "length"])
def test_length_fit_is_above_taut_over_its_range(name: str) -> None:
    fit = poly.PAPER_FITS[name]
    r = np.linspace(*fit.r_range, 4000)
    assert np.all(fit.raw(r) > np.hypot(r, 1.0))


@pytest.mark.parametrize("name", ["L_min", "L_slack"])
def test_min_and_slack_ranges_start_where_the_fit_clears_taut(name: str) -> None:
    lo = poly.PAPER_FITS[name].r_range[0]
    r_below = np.linspace(1e-6, lo - 1e-3, 200)  # stored start is rounded up to 0.001
    assert np.any(poly.PAPER_FITS[name].raw(r_below) <= np.hypot(r_below, 1.0))


def _margin_kept(fit: poly.Fit, r: np.ndarray) -> np.ndarray:
    """min(up, down) heave tolerance at the fit's length over the exact optimum's."""
    best = catenary.heave_tolerance(r, 1.0, catenary.robust_length(r, 1.0, fit.limit), fit.limit)
    up, down = catenary.heave_tolerance(r, 1.0, fit.raw(r), fit.limit)
    return np.minimum(up, down) / best[0]


@pytest.mark.parametrize("name", ["L_rob5", "L_rob10", "L_rob20"])
def test_robust_ranges_start_where_the_fit_keeps_half_the_heave_margin(name: str) -> None:
    fit = poly.PAPER_FITS[name]
    lo, hi = fit.r_range
    assert np.all(_margin_kept(fit, np.linspace(lo, hi, 300)) >= 0.5)
    assert _margin_kept(fit, np.array([lo - 1e-3]))[0] < 0.5


def test_rob_length_fit_below_taut_is_refused() -> None:
    fit = poly.PAPER_FITS["L_rob5"]
    assert fit.raw(0.01) < np.hypot(0.01, 1.0)  # the published polynomial is below taut here
    with pytest.raises(poly.FitRangeError, match=r"L_rob5.*0\.037 <= r <= 1\.1.*r = 0\.01"):
        poly.evaluate(fit, 0.01, DY)
    with pytest.raises(ValueError, match="L_rob5"):
        poly.evaluate(fit, [0.5, 1.2], DY)


def test_exact_fallback_fills_only_out_of_range_elements() -> None:
    fit = poly.PAPER_FITS["L_rob5"]
    r = np.array([0.0, 0.01, 0.5, 1.3])
    got = poly.evaluate(fit, r, DY, exact_fallback=True)
    exact = catenary.robust_length(r * DY, DY, 0.05)
    assert got[[0, 1, 3]] == pytest.approx(exact[[0, 1, 3]], rel=1e-12)
    assert got[2] == pytest.approx(fit.raw(0.5) * DY, rel=1e-15)
    assert np.all(got >= catenary.taut_length(r * DY, DY))
    # Tension and angle fits fall back too (r = 0 is the vertical hang).
    t0 = poly.evaluate(poly.PAPER_FITS["T_min"], 0.0, DY, exact_fallback=True)
    assert t0 == pytest.approx(catenary.LAMBDA_KG_M * catenary.G * DY)
    a = poly.evaluate(poly.PAPER_FITS["alpha_taut"], 2.0, DY, exact_fallback=True)
    assert a == pytest.approx(np.arctan2(1.0, 2.0))


def test_r_of_exactly_one_point_one_is_in_range() -> None:
    # 11/10 in floating point: dx/dy from a real grid must not be refused at the edge.
    poly.evaluate(poly.PAPER_FITS["L_min"], np.array([11.0]) / 10.0, 10.0)


@pytest.mark.parametrize(("r", "dy"), [(-0.1, DY), (np.nan, DY), (0.5, 0.0), (0.5, -1.0)])
def test_bad_input_is_refused(r: float, dy: float) -> None:
    with pytest.raises(ValueError, match="must be finite"):
        poly.evaluate(poly.PAPER_FITS["T_min"], r, dy)


def test_refit_recovers_a_known_polynomial() -> None:
    r = np.linspace(0.0, 1.1, 300)
    truth = (1.0, -2.0, 0.5, 0.25)
    y = np.polynomial.polynomial.polyval(r, truth)
    assert poly.refit(r, y, 3) == pytest.approx(truth, abs=1e-12)
    assert poly.r_squared(truth, r, y) == pytest.approx(1.0)
    weights = np.where(r < 0.5, 1.0, 0.0)
    noisy = y + np.where(r < 0.5, 0.0, 1.0)  # ignored by zero weight
    assert poly.refit(r, noisy, 3, weights) == pytest.approx(truth, abs=1e-9)
    with pytest.raises(ValueError, match="more than 3"):
        poly.refit(r[:3], y[:3], 3)
