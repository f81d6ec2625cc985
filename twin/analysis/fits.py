"""Polynomial refits on the nondimensional data: samples, refits, comparison with the
paper's Tables I-III, the subset search, the grid method's effect, the paper's claims and
where the length fits cross the taut length."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from twin.analysis.results import Analysis
from twin.analysis.sweep import (
    CONDITIONS,
    GRID_SPAN,
    LIMITS,
    PAPER_CLAIM_HEAVE,
    PAPER_R_OPT,
    SECTION_DY,
    GridResult,
    Optima,
    rob,
)
from twin.physics import catenary
from twin.physics import polynomials as poly

_DENSE_SAMPLES = 1101  # samples of r for curve comparisons


# --- nondimensional data and fits ---------------------------------------------------------


def condition_key(fit: poly.Fit) -> str:
    """The sweep's key for the tether length a fit describes (``min``, ``rob5``, ...)."""
    return fit.condition if fit.limit is None else rob(fit.limit)


def samples(
    dx: np.ndarray,
    dy: np.ndarray,
    optima: Optima,
    quantity: poly.Quantity,
    key: str,
    r_max: float = poly.R_MAX,
) -> tuple[np.ndarray, np.ndarray]:
    """(r, y) of a quantity at condition ``key`` in the fits' units, for dx > 0, r <= r_max.

    One sample per flying position: the weighting that reproduces the published fits.
    """
    value = {"length": optima.length, "tension": optima.tension_b, "angle": optima.alpha}[quantity][
        key
    ]
    r = dx / dy
    sel = (dx > 0) & (r <= r_max * (1.0 + 1e-12)) & np.isfinite(value)
    return r[sel], poly.nondimensional(quantity, value[sel], dy[sel])


def fit_data(
    dx: np.ndarray, dy: np.ndarray, optima: Optima, fit: poly.Fit, r_max: float = poly.R_MAX
) -> tuple[np.ndarray, np.ndarray]:
    """(r, y) samples of the quantity ``fit`` describes (see :func:`samples`)."""
    return samples(dx, dy, optima, fit.quantity, condition_key(fit), r_max)


def printed_decimals(value: float) -> int:
    """Decimals printed in the paper's tables: 4, or more where the OCR shows more."""
    text = repr(value)
    return max(4, len(text.split(".")[1]) if "." in text else 0)


def coefficient_error_ulp(ours: tuple[float, ...], paper: tuple[float, ...]) -> float:
    """Largest |ours - paper| over the coefficients, in units of the last printed digit.

    <= 0.5 means our coefficients round to the published ones (reproduced to print).
    """
    return max(abs(a - b) * 10.0 ** printed_decimals(b) for a, b in zip(ours, paper, strict=True))


def _physical_scale(fit: poly.Fit, dy: float) -> tuple[float, str]:
    """Factor from the fit's units to physical units at height dy, and the unit name."""
    if fit.quantity == "length":
        return dy, "m"
    if fit.quantity == "tension":
        return catenary.LAMBDA_KG_M * dy * catenary.G / poly.G_FIT, "N"
    return 1.0, "deg"


def compare_fit(
    paper: poly.Fit, ours: tuple[float, ...], r: np.ndarray, y: np.ndarray
) -> dict[str, Any]:
    """Our refit beside the published fit: curve differences, R^2 and errors vs exact data.

    Curves are compared on a dense r over the fitted range [R_DATA_MIN, 1.1], nondimensional
    and scaled to dy = 55 m (m, N or deg). ``paper_vs_exact`` is over the fit's valid range.
    """
    mine = replace(paper, coefficients=ours)
    dense = np.linspace(poly.R_DATA_MIN, poly.R_MAX, _DENSE_SAMPLES)
    diff = mine.raw(dense) - paper.raw(dense)
    scale, unit = _physical_scale(paper, SECTION_DY)
    lo, hi = paper.r_range
    valid = (r >= lo) & (r <= hi * (1.0 + 1e-12))
    resid = paper.raw(r[valid]) - y[valid]
    return {
        "quantity": paper.quantity,
        "units": paper.units,
        "paper": list(paper.coefficients),
        "ours": list(ours),
        "error_ulp": coefficient_error_ulp(ours, paper.coefficients),
        "reproduced_to_print": coefficient_error_ulp(ours, paper.coefficients) <= 0.5,
        "curve_max": float(np.max(np.abs(diff))),
        "curve_rms": float(np.sqrt(np.mean(diff**2))),
        "curve_max_at_55": float(np.max(np.abs(diff)) * scale),
        "curve_rms_at_55": float(np.sqrt(np.mean(diff**2)) * scale),
        "unit_at_55": unit,
        "r2_ours": poly.r_squared(ours, r, y),
        "r2_paper": poly.r_squared(paper.coefficients, r, y),
        "paper_vs_exact_max": float(np.max(np.abs(resid))),
        "paper_vs_exact_rms": float(np.sqrt(np.mean(resid**2))),
        "valid_range": list(paper.r_range),
    }


def refit_all(dx: np.ndarray, dy: np.ndarray, optima: Optima) -> dict[str, tuple[float, ...]]:
    """Our refit of every published row over the paper's subset (positions, r <= 1.1)."""
    out = {}
    for name, fit in poly.PAPER_FITS.items():
        r, y = fit_data(dx, dy, optima, fit)
        out[name] = poly.refit(r, y, len(fit.coefficients) - 1)
    return out


def subset_search(dx: np.ndarray, dy: np.ndarray, optima: Optima, grid: Optima) -> dict[str, Any]:
    """Which data subset and weighting reproduces the published coefficients best.

    Each candidate is scored per row by :func:`coefficient_error_ulp`; the r_max scan refits
    one sample per position for r_max = 0.90, 0.91, ..., 1.30 and reports the best per row.
    """
    candidates: dict[str, Callable[[poly.Fit], tuple[np.ndarray, np.ndarray]]] = {
        "positions, r <= 1.1 (one sample per position)": lambda f: fit_data(dx, dy, optima, f),
        "distinct r values, r <= 1.1": lambda f: _distinct(*fit_data(dx, dy, optima, f)),
        "positions, r < 1.1": lambda f: fit_data(dx, dy, optima, f, 1.1 * (1 - 1e-9)),
        "positions, r <= 1.0": lambda f: fit_data(dx, dy, optima, f, 1.0),
        "positions, r <= 1.2": lambda f: fit_data(dx, dy, optima, f, 1.2),
        "grid-method data, r <= 1.1": lambda f: fit_data(dx, dy, grid, f),
    }
    scores: dict[str, dict[str, float]] = {}
    for label, data in candidates.items():
        scores[label] = {}
        for name, fit in poly.PAPER_FITS.items():
            r, y = data(fit)
            coeffs = poly.refit(r, y, len(fit.coefficients) - 1)
            scores[label][name] = coefficient_error_ulp(coeffs, fit.coefficients)
    scan: dict[str, dict[str, float]] = {}
    r_maxes = np.round(np.arange(0.90, 1.3001, 0.01), 2)
    for name, fit in poly.PAPER_FITS.items():
        r, y = fit_data(dx, dy, optima, fit, float(r_maxes[-1]))
        degree = len(fit.coefficients) - 1
        errs = []
        for m in r_maxes:
            sel = r <= m * (1 + 1e-12)
            errs.append(coefficient_error_ulp(poly.refit(r[sel], y[sel], degree), fit.coefficients))
        best = int(np.argmin(errs))
        scan[name] = {"best_r_max": float(r_maxes[best]), "error_ulp": float(errs[best])}
    # Best: most rows reproduced to print, then the smallest median error.
    best_label = min(
        scores,
        key=lambda k: (
            -sum(e <= 0.5 for e in scores[k].values()),
            np.median(list(scores[k].values())),
        ),
    )
    return {"candidates": scores, "best": best_label, "r_max_scan": scan}


def _distinct(r: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One sample per distinct r (the data collapse, so any representative will do)."""
    r_u, first = np.unique(r, return_index=True)
    return r_u, y[first]


# --- grid discretisation and the paper's claims ------------------------------------------


def grid_effect(
    dx: np.ndarray, dy: np.ndarray, cont: Optima, grid: GridResult
) -> dict[str, dict[str, float]]:
    """How far the grid method moves each result from the continuous optimum.

    Over fitted positions (dx > 0, r <= 1.1) where the grid resolves the slack length:
    largest |dL| (m), |dT_B|/T_B and |d alpha| (deg); and the same |dL| over all positions.
    """
    r = dx / dy
    out = {}
    for key in CONDITIONS:
        g_len = grid.optima.length[key]
        ok = (dx > 0) & np.isfinite(g_len)
        fit = ok & (r <= poly.R_MAX * (1 + 1e-12))
        d_len = np.abs(g_len - cont.length[key])
        d_t = np.abs(grid.optima.tension_b[key] / cont.tension_b[key] - 1.0)
        d_a = np.degrees(np.abs(grid.optima.alpha[key] - cont.alpha[key]))
        out[key] = {
            "max_dL_m": float(np.max(d_len[fit])),
            "max_dL_over_dy": float(np.max((d_len / dy)[fit])),
            "max_rel_dT": float(np.max(d_t[fit])),
            "max_dalpha_deg": float(np.max(d_a[fit])),
            "max_dL_m_all_positions": float(np.max(d_len[ok])),
        }
    return out


def _claims(a: Analysis) -> list[dict[str, str]]:
    """Each quantitative claim of the paper beside our number."""
    heave = a.summary["heave"]
    r = a.dx / a.dy
    fitted = (a.dx > 0) & (r <= poly.R_MAX * (1 + 1e-12))
    half = (a.dx > 0) & (r < 0.5)
    c = a.continuous
    t_rise = max(
        float(np.max((c.tension_b[k] / c.tension_b["min"] - 1.0)[half]))
        for k in ("slack", *(rob(p) for p in LIMITS))
    )
    rob_alpha = np.degrees(np.concatenate([c.alpha[rob(p)][half] for p in LIMITS]))
    robust = [rob(p) for p in LIMITS]

    def beta_gap(keys: list[str], sel: np.ndarray) -> float:
        gaps = (np.degrees(np.abs(c.beta[k] - c.beta["slack"]))[sel] for k in keys)
        return max(float(np.max(gap)) for gap in gaps)

    d_beta = {
        "robust vs slack, r < 0.5": beta_gap(robust, half),
        "min vs slack, r < 0.5": beta_gap(["min"], half),
        "robust vs slack, r <= 1.1": beta_gap(robust, fitted),
        "min vs slack, r <= 1.1": beta_gap(["min"], fitted),
    }
    at20 = heave["claim_dx20_dy55_m"]
    t20 = heave["claim_dx20_tension_rise"]
    fig4 = a.summary["grid"]["fig4_range_m"]
    r2_l = min(a.summary["fits"][n]["r2_paper"] for n in a.summary["fits"] if n[0] in "LT")
    r2_a = min(a.summary["fits"][n]["r2_paper"] for n in a.summary["fits"] if n[0] == "a")
    below = a.summary["fit_taut_crossings"]
    return [
        {
            "claim": "optimum offset ratio for 5 % (Sec. IV.B, VI)",
            "paper": f"{PAPER_R_OPT}",
            "ours": f"{heave['optimum']['rob5']['r']:.3f} (within 0.1 % of the peak for r in "
            f"{heave['optimum']['rob5']['flat_0p1pct_r'][0]:.2f}-"
            f"{heave['optimum']['rob5']['flat_0p1pct_r'][1]:.2f})",
        },
        {
            "claim": "5 % tolerance peak at dy = 55 m (Fig. 6a)",
            "paper": "around dx = 25 m",
            "ours": f"dx = {heave['optimum']['rob5']['r'] * SECTION_DY:.1f} m "
            f"({heave['optimum']['rob5']['tolerance_per_dy'] * SECTION_DY:.3f} m)",
        },
        {
            "claim": "heave tolerance at dx = 20 m, dy = 55 m (Sec. IV.F)",
            "paper": f"~{PAPER_CLAIM_HEAVE} m each way",
            "ours": ", ".join(f"{k}: {v:.3f} m" for k, v in at20.items()),
        },
        {
            "claim": "tension rise over T_min at dx = 20 m, dy = 55 m (Sec. IV.F)",
            "paper": "< 10 %",
            "ours": ", ".join(f"{k}: {100 * v:.1f} %" for k, v in t20.items()),
        },
        {
            "claim": "slack/robust T_B within 10 % of T_min for r < 0.5 (Sec. IV.C)",
            "paper": "nominally within 10 %",
            "ours": f"up to {100 * t_rise:.1f} %",
        },
        {
            "claim": "robust alpha for r < 0.5 (Sec. IV.E)",
            "paper": "between 40 and 10 deg",
            "ours": f"{rob_alpha.min():.1f} to {rob_alpha.max():.1f} deg",
        },
        {
            "claim": "beta: min/slack/robust differ negligibly (Sec. IV.E)",
            "paper": "negligible",
            "ours": "; ".join(f"{k}: up to {v:.2f} deg" for k, v in d_beta.items()),
        },
        {
            "claim": "R^2 of the published T and L fits (Tables I, II)",
            "paper": "1",
            "ours": f">= {r2_l:.6f} against exact data",
        },
        {
            "claim": "R^2 of the published alpha fits (Table III)",
            "paper": ".99-1",
            "ours": f">= {r2_a:.4f} against exact data",
        },
        {
            "claim": "L_rob fit below the taut length (ARCHITECTURE.md)",
            "paper": "r < ~0.05",
            "ours": ", ".join(f"{k}: r < {v:.4f}" for k, v in below.items()),
        },
        {
            "claim": "Fig. 4 grid for dy = 55, dx = 44",
            "paper": "70.4-92.5 m",
            "ours": f"{fig4[0]:.1f}-{fig4[1]:.1f} m (L_max = taut + {GRID_SPAN:g} (L_min - taut))",
        },
        {
            "claim": "minimum-tension length longer than slack (Sec. IV.A)",
            "paper": "yes",
            "ours": "yes at every position with dx > 0"
            if bool(np.all((c.length["min"] > c.length["slack"])[a.dx > 0]))
            else "no",
        },
    ]


def taut_crossing(fit: poly.Fit) -> float:
    """Largest r (in (0, 0.2)) below which a length fit is at or below the taut length."""
    r = np.linspace(1e-6, 0.2, 200001)
    below = r[fit.raw(r) <= np.hypot(r, 1.0)]
    return float(below.max()) if below.size else 0.0
