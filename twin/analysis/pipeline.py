"""The whole analysis: :func:`analyse` runs the sweep, the grid method, the refits and the
heave analysis and gathers them, with the JSON-able summary, in an :class:`Analysis`."""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from twin.analysis.fits import (
    _claims,
    coefficient_error_ulp,
    compare_fit,
    fit_data,
    grid_effect,
    refit_all,
    subset_search,
    taut_crossing,
)
from twin.analysis.results import Analysis, Report
from twin.analysis.sweep import (
    GRID_LENGTHS,
    GRID_SPAN,
    LIMITS,
    PAPER_CLAIM_DX,
    SECTION_DY,
    Optima,
    continuous_optima,
    fit_margin,
    flying_space,
    grid_method,
    grid_top,
    heave_at_robust,
    optimum_ratio,
    rob,
)
from twin.physics import catenary
from twin.physics import polynomials as poly


def _speed(dx: np.ndarray, dy: np.ndarray) -> dict[str, float]:
    """Time of the L_rob5 polynomial against the exact robust length on 1,000 positions."""
    sel = (dx > 0) & (dx / dy >= 0.05) & (dx / dy <= poly.R_MAX)
    x, y = dx[sel][:1000], dy[sel][:1000]
    fit = poly.PAPER_FITS["L_rob5"]
    t0 = time.perf_counter()
    poly.evaluate(fit, x / y, y)
    t1 = time.perf_counter()
    catenary.robust_length(x, y, 0.05)
    t2 = time.perf_counter()
    return {
        "positions": int(x.size),
        "polynomial_s": t1 - t0,
        "exact_s": t2 - t1,
        "ratio": (t2 - t1) / (t1 - t0),
    }


class _Laps:
    """Wall time (s) of consecutive stages of a run."""

    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.times[name] = now - self._last
        self._last = now


def _fit_table(
    dx: np.ndarray, dy: np.ndarray, cont: Optima, grid: Optima, fits: dict[str, tuple[float, ...]]
) -> dict[str, dict[str, Any]]:
    """Per published row: :func:`compare_fit` plus the grid method's refit and its error."""
    table = {}
    for name, fit in poly.PAPER_FITS.items():
        entry = compare_fit(fit, fits[name], *fit_data(dx, dy, cont, fit))
        r, y = fit_data(dx, dy, grid, fit)
        grid_fit = poly.refit(r, y, len(fit.coefficients) - 1)
        entry["grid_method"] = list(grid_fit)
        entry["grid_method_error_ulp"] = coefficient_error_ulp(grid_fit, fit.coefficients)
        table[name] = entry
    return table


def _heave_summary(
    dx: np.ndarray,
    dy: np.ndarray,
    heave: dict[str, tuple[np.ndarray, np.ndarray]],
    section_dx: np.ndarray,
    section_heave: dict[str, tuple[np.ndarray, np.ndarray]],
) -> dict[str, Any]:
    """Optimum r per limit, where the sweep and the dy = 55 m section peak, the dx = 20 m
    claim, and the margin kept by the published robust-length fits."""
    r = dx / dy
    claim_dx, claim_dy = np.array([PAPER_CLAIM_DX]), np.array([SECTION_DY])
    claim = continuous_optima(claim_dx, claim_dy)
    claim_heave = heave_at_robust(claim_dx, claim_dy, claim)
    return {
        "optimum": {rob(p): optimum_ratio(p) for p in LIMITS},
        "sweep_argmax_r": {
            k: float(r[np.unravel_index(np.argmax(up), up.shape)]) for k, (up, _) in heave.items()
        },
        "section_argmax_dx_m": {
            k: float(section_dx[np.argmax(up)]) for k, (up, _) in section_heave.items()
        },
        "max_up_minus_down_m": float(max(np.max(np.abs(up - down)) for up, down in heave.values())),
        "claim_dx20_dy55_m": {k: float(up[0]) for k, (up, _) in claim_heave.items()},
        "claim_dx20_tension_rise": {
            rob(p): float(claim.tension_b[rob(p)][0] / claim.tension_b["min"][0] - 1.0)
            for p in LIMITS
        },
        "paper_fit_margin": {
            name: fit_margin(fit)
            for name, fit in poly.PAPER_FITS.items()
            if fit.quantity == "length" and fit.condition == "robust"
        },
    }


def analyse(step: float = 0.5, max_m: float = 60.0, report: Report | None = None) -> Analysis:
    """Run the sweep, the grid method, the refits and the heave analysis."""
    say = report or (lambda _what, _done: None)
    laps = _Laps()
    dx, dy = flying_space(step, max_m)
    r = dx / dy
    say("continuous optima (catenary library)", 0.0)
    cont = continuous_optima(dx, dy)
    laps.lap("continuous_optima_s")
    say("heave tolerance at the robust lengths", 0.15)
    heave = heave_at_robust(dx, dy, cont)
    laps.lap("heave_s")
    grid = grid_method(
        dx,
        dy,
        cont.length["min"],
        on_block=lambda f: say(f"paper's {GRID_LENGTHS}-length grid", 0.25 + 0.45 * f),
    )
    laps.lap("grid_method_s")
    say("refits and comparison with Tables I-III", 0.7)
    fits = refit_all(dx, dy, cont)
    table = _fit_table(dx, dy, cont, grid.optima, fits)
    search = subset_search(dx, dy, cont, grid.optima)
    laps.lap("fits_s")
    say("heave-optimal offset ratio", 0.8)
    section_dx = dx[0]
    section_dy = np.full_like(section_dx, SECTION_DY)
    section = continuous_optima(section_dx, section_dy)
    section_heave = heave_at_robust(section_dx, section_dy, section)
    heave_summary = _heave_summary(dx, dy, heave, section_dx, section_heave)
    laps.lap("heave_optimum_s")
    fig4 = grid_top(44.0, SECTION_DY, catenary.min_tension_length(44.0, SECTION_DY))
    t_min_c1 = table["T_min"]["ours"][0]
    summary: dict[str, Any] = {
        "method": "slack, minimum-tension and heave-robust lengths are continuous optima "
        "from twin.physics.catenary (root finding to rounding), not grid points; the paper's "
        f"{GRID_LENGTHS}-length grid method is computed alongside for comparison",
        "sweep": {
            "step_m": step,
            "max_m": max_m,
            "positions": int(dx.size),
            "positions_dx_gt_0": int(np.sum(dx > 0)),
            "fitted_positions_r_le_1p1": int(np.sum((dx > 0) & (r <= poly.R_MAX * (1 + 1e-12)))),
            "lam_kg_m": catenary.LAMBDA_KG_M,
            "g_m_s2": catenary.G,
            "excluded": "dy = 0 (no slack or robust length, r undefined); dx = 0 swept as the "
            "vertical hang but not fitted",
        },
        "fits": table,
        "subset_search": search,
        "normalisation": {
            "T_over_lam_dy_c1": t_min_c1,
            "T_over_lam_g_dy_c1": t_min_c1 / catenary.G,
            "paper_c1": poly.PAPER_FITS["T_min"].coefficients[0],
            # c1 scales with g: the g range whose c1 rounds to the printed 9.7864.
            "g_range_matching_print": [
                catenary.G * (9.78635 / t_min_c1),
                catenary.G * (9.78645 / t_min_c1),
            ],
        },
        "fit_taut_crossings": {
            name: taut_crossing(fit)
            for name, fit in poly.PAPER_FITS.items()
            if fit.quantity == "length"
        },
        "grid": {
            "lengths": GRID_LENGTHS,
            "span_rule": f"L_max = taut + {GRID_SPAN:g} (L_min - taut)",
            "fig4_range_m": [float(np.hypot(44.0, SECTION_DY)), float(fig4)],
            "paper_fig4_range_m": [70.4, 92.5],
            "unresolved_positions": int(np.sum(grid.unresolved)),
            "unresolved_min_r": float(np.min(r[grid.unresolved]))
            if grid.unresolved.any()
            else None,
            "effect": grid_effect(dx, dy, cont, grid),
        },
        "heave": heave_summary,
        "speed": _speed(dx, dy),
        "timings": laps.times,
    }
    # The claims read the rest of the summary: judged on a draft, then the one frozen result.
    draft = Analysis(dx, dy, cont, grid, heave, section_dx, section, section_heave, fits, summary)
    return replace(draft, summary={**summary, "claims": _claims(draft)})
