"""The paper's flying-space analysis (Sec. III-IV): sweep, grid method, refits, heave, figures.

``twin analyze`` sweeps the UAV position over dx in [0, 60] m and dy in (0, 60] m (0.5 m
steps) and, per position, finds the slack, minimum-tension and heave-robust (5, 10, 20 %)
tether lengths as *continuous optima* from :mod:`twin.physics.catenary` (root finding to
rounding, not grid points), with the tension T_B at the UAV and the angles alpha (boat) and
beta (UAV) at each. Alongside, it repeats the paper's *grid method* (480 lengths from taut to
a maximum that captures the minimum-tension length, Sec. III.A) to show how much the grid
moves each result. It collapses the data onto r = dx/dy, refits the paper's polynomials
(Tables I-III), compares them with the published ones, finds the offset ratio that maximises
heave tolerance, checks the paper's claims and draws Figs. 4-9.

Positions: dy = 0 (UAV level with the winch) is left out: it has no slack or heave-robust
length and no r. dx = 0 (UAV straight above) is the vertical hang: every characteristic length
is dy, T_B = lam g dy, alpha = 90 deg and there is no heave tolerance. It is swept and plotted
but not fitted, as in the paper, whose 14,400 positions are dx, dy in {0.5, ..., 60} m.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from twin.physics import catenary
from twin.physics import polynomials as poly

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

LIMITS: tuple[float, ...] = (0.05, 0.10, 0.20)
"""Heave-robust tension limits (fractions over the slack-length tension)."""
GRID_LENGTHS = 480
"""Tether lengths per position in the paper's grid method."""
GRID_SPAN = 1.9424
"""Grid top: L_max = taut + GRID_SPAN (L_min - taut). The paper does not state its rule; this
span reproduces its one example (Fig. 4: dy = 55 m, dx = 44 m -> 70.4-92.5 m)."""
SECTION_DY = 55.0
"""Flying height (m) of the paper's single-height figures (4-9a)."""
PAPER_R_OPT = 0.46
"""The paper's recommended offset ratio dx/dy for the 5 % limit (Sec. IV.B, VI)."""
PAPER_CLAIM_DX = 20.0
PAPER_CLAIM_HEAVE = 0.75
"""Sec. IV.F: dx = 20 m at dy = 55 m gives ~0.75 m heave tolerance each way."""
_CHUNK_ELEMENTS = 1 << 19  # grid nodes per solver call: bounded memory, still vectorised
_DENSE_SAMPLES = 1101  # samples of r for curve comparisons


def rob(limit: float) -> str:
    """Condition key of a heave-robust length, e.g. ``rob5`` for 0.05."""
    return f"rob{round(limit * 100)}"


CONDITIONS: tuple[str, ...] = ("slack", "min", *(rob(p) for p in LIMITS))
"""Characteristic lengths found per position (the taut length is added alongside)."""


# --- positions and tether states --------------------------------------------------------


def flying_space(step: float, max_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Position grid (dx, dy) in m, shape (ny, nx): dx in [0, max], dy in [step, max]."""
    n = round(max_m / step)
    if step <= 0 or n < 2 or not math.isclose(n * step, max_m, rel_tol=1e-9):
        raise ValueError(f"--max ({max_m}) must be a whole number (>= 2) of --step ({step})")
    axis = step * np.arange(n + 1)
    return np.meshgrid(axis, axis[1:])


@dataclass(frozen=True)
class Optima:
    """Characteristic tether lengths per position and the tether state at each.

    Dicts keyed by condition (``taut``, ``slack``, ``min``, ``rob5``, ...): ``length`` in m,
    ``tension_b`` (at the UAV) in N, ``alpha`` (at the boat) and ``beta`` (at the UAV) in rad.
    """

    length: dict[str, np.ndarray]
    tension_b: dict[str, np.ndarray]
    alpha: dict[str, np.ndarray]
    beta: dict[str, np.ndarray]


def _states(dx: np.ndarray, dy: np.ndarray, lengths: dict[str, np.ndarray]) -> Optima:
    """Solve the tether at each characteristic length; NaN lengths give NaN states."""
    t_b, alpha, beta = {}, {}, {}
    for key, length in lengths.items():
        ok = np.isfinite(length)
        t_b[key], alpha[key], beta[key] = (np.full(dx.shape, np.nan) for _ in range(3))
        s = catenary.solve(dx[ok], dy[ok], length[ok])
        t_b[key][ok] = s.tension_b
        # The library gives NaN for alpha of the straight vertical hang (dx = 0, L = dy).
        alpha[key][ok] = np.where(dx[ok] == 0.0, 0.5 * np.pi, s.alpha)
        beta[key][ok] = s.beta
    return Optima(dict(lengths), t_b, alpha, beta)


def continuous_optima(dx: np.ndarray, dy: np.ndarray) -> Optima:
    """Taut, slack, minimum-tension and heave-robust lengths as continuous optima (library)."""
    lengths = {
        "taut": catenary.taut_length(dx, dy),
        "slack": catenary.slack_length(dx, dy),
        "min": catenary.min_tension_length(dx, dy),
    }
    for p in LIMITS:
        lengths[rob(p)] = catenary.robust_length(dx, dy, p)
    return _states(dx, dy, lengths)


# --- the paper's grid method ------------------------------------------------------------


@dataclass(frozen=True)
class GridResult:
    """The paper's grid method: ``optima`` on 480-length grids from taut to ``l_max`` (m).

    ``unresolved`` marks positions whose slack length lies within half a grid step of taut,
    where the grid slack is the taut node (infinite tension): slack and robust are NaN there.
    """

    optima: Optima
    l_max: np.ndarray
    unresolved: np.ndarray


def grid_top(dx: object, dy: object, l_min: object, span: float = GRID_SPAN) -> np.ndarray:
    """Longest grid length (m): taut + span (L_min - taut), span > 1 to capture L_min."""
    taut = catenary.taut_length(dx, dy)
    return taut + span * (np.asarray(l_min) - taut)


def slack_height(dx: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Height dy (m) at which a tether of this length is slack (eqs. 13-14), dx > 0.

    L = a sinh(dx/a) gives z = dx/a; then dy = a (cosh z - 1) = dx (z/2) sinhc(z/2)^2.
    """
    z = catenary.inverse_ln_sinhc(np.log(length / dx))
    return dx * 0.5 * z * np.exp(2.0 * catenary.ln_sinhc(0.5 * z))


def _grid_block(
    x: np.ndarray, y: np.ndarray, l_max: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """Grid indices of (min, slack, robust per limit) for 1-D positions with dx > 0."""
    taut = np.hypot(x, y)
    k = np.arange(n)
    lengths = taut[:, None] + ((l_max - taut) / (n - 1))[:, None] * k
    xs, ys = np.broadcast_to(x[:, None], lengths.shape), np.broadcast_to(y[:, None], lengths.shape)
    s = catenary.solve(xs, ys, lengths)
    i_min = np.argmin(s.tension_b, axis=1)
    i_slack = np.argmin(np.abs(s.alpha), axis=1)
    t_slack = s.tension_b[np.arange(len(x)), i_slack]
    # Shooting (Sec. II.B): heave up to slack, then the same heave down; tension there.
    up = ys - slack_height(xs, lengths)
    y_down = ys + up
    below_slack = (k <= i_slack[:, None]) & (up >= 0.0)
    t_down = np.where(below_slack, np.inf, np.nan)  # inf: the heaved tether would be taut
    feasible = below_slack & (catenary.excess_sq(xs, y_down, lengths) >= 0.0)
    t_down[feasible] = catenary.solve(xs[feasible], y_down[feasible], lengths[feasible]).tension_b
    i_rob = {}
    for p in LIMITS:
        # From the slack length downwards, the first length whose heaved tension is past limit.
        over = t_down >= (1.0 + p) * t_slack[:, None]
        i_rob[rob(p)] = n - 1 - np.argmax(over[:, ::-1], axis=1)
    return i_min, i_slack, i_rob


def grid_method(
    dx: np.ndarray,
    dy: np.ndarray,
    l_min: np.ndarray,
    n: int = GRID_LENGTHS,
    span: float = GRID_SPAN,
    on_block: Callable[[float], None] | None = None,
) -> GridResult:
    """The paper's grid method at every position: lengths are grid nodes, not optima.

    Slack: the node with |alpha| smallest. Minimum tension: the node with least T_B. Robust:
    the longest node at or below the grid slack whose shooting heave (up to slack, the same
    down) raises T_B to at least (1 + limit) T_slack. ``on_block`` gets the fraction done.
    """
    shape = dx.shape
    l_max = np.where(dx > 0, grid_top(dx, dy, l_min, span), dy)
    idx = {key: np.zeros(shape, dtype=np.intp) for key in CONDITIONS}
    pos = np.flatnonzero(dx > 0)
    per_block = max(1, _CHUNK_ELEMENTS // n)
    for start in range(0, pos.size, per_block):
        sel = pos[start : start + per_block]
        i_min, i_slack, i_rob = _grid_block(dx.flat[sel], dy.flat[sel], l_max.flat[sel], n)
        idx["min"].flat[sel] = i_min
        idx["slack"].flat[sel] = i_slack
        for key, i in i_rob.items():
            idx[key].flat[sel] = i
        if on_block is not None:
            on_block(min(1.0, (start + per_block) / pos.size))
    taut = catenary.taut_length(dx, dy)
    h = (l_max - taut) / (n - 1)
    unresolved = (dx > 0) & (idx["slack"] == 0)
    lengths = {"taut": taut}
    for key, i in idx.items():
        length = np.where(dx > 0, taut + i * h, dy)
        lengths[key] = np.where(unresolved & (key != "min"), np.nan, length)
    return GridResult(_states(dx, dy, lengths), l_max, unresolved)


# --- heave tolerance --------------------------------------------------------------------


def heave_at_robust(dx: np.ndarray, dy: np.ndarray, optima: Optima) -> dict[str, np.ndarray]:
    """Heave tolerance (m) at each robust length, up and down equal: {rob5: (up, down)...}.

    dx = 0 (vertical hang, already taut-straight) tolerates no heave.
    """
    out = {}
    ok = dx > 0
    for p in LIMITS:
        up, down = np.zeros(dx.shape), np.zeros(dx.shape)
        if ok.any():
            up[ok], down[ok] = catenary.heave_tolerance(
                dx[ok], dy[ok], optima.length[rob(p)][ok], p
            )
        out[rob(p)] = (up, down)
    return out


def _tolerance_per_dy(r: np.ndarray, limit: float) -> np.ndarray:
    length = catenary.robust_length(r, 1.0, limit)
    return catenary.heave_tolerance(r, 1.0, length, limit)[0]


def optimum_ratio(limit: float) -> dict[str, float]:
    """Offset ratio r maximising the heave tolerance at the robust length (continuous).

    Two vectorised passes (coarse, then fine around the best) and a parabola through the
    top three samples. Also returns the r interval where the tolerance stays within 0.1 %
    of its maximum: the peak is flat, so offsets within it are practically equivalent.
    """
    coarse = np.linspace(0.05, 2.0, 391)
    tol = _tolerance_per_dy(coarse, limit)
    i = int(np.argmax(tol))
    fine = np.linspace(coarse[max(i - 1, 0)], coarse[min(i + 1, coarse.size - 1)], 201)
    tol_f = _tolerance_per_dy(fine, limit)
    j = int(np.clip(np.argmax(tol_f), 1, fine.size - 2))
    y0, y1, y2 = tol_f[j - 1 : j + 2]
    shift = 0.5 * (y0 - y2) / (y0 - 2.0 * y1 + y2)
    r_opt = float(fine[j] + shift * (fine[1] - fine[0]))
    t_opt = float(_tolerance_per_dy(np.array([r_opt]), limit)[0])
    flat = coarse[tol >= 0.999 * t_opt]
    return {
        "r": r_opt,
        "tolerance_per_dy": t_opt,
        "flat_0p1pct_r": (float(flat.min()), float(flat.max())),
    }


def fit_margin(fit: poly.Fit, samples_n: int = 400) -> dict[str, float]:
    """Heave margin kept when flying a robust-length fit instead of the exact length.

    min(up, down) tolerance at the fit's length as a fraction of the tolerance at the exact
    robust length: the worst over the fit's valid range (and where), and at r = 0.46.
    """
    r = np.append(np.linspace(*fit.r_range, samples_n), PAPER_R_OPT)
    exact_length = catenary.robust_length(r, 1.0, fit.limit)
    best = catenary.heave_tolerance(r, 1.0, exact_length, fit.limit)[0]
    up, down = catenary.heave_tolerance(r, 1.0, poly.evaluate(fit, r), fit.limit)
    kept = np.minimum(up, down) / best
    return {
        "min_fraction_kept": float(kept.min()),
        "at_r": float(r[np.argmin(kept)]),
        "at_paper_r_opt": float(kept[-1]),
    }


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


# --- the whole analysis -----------------------------------------------------------------


@dataclass(frozen=True)
class Analysis:
    """Everything the report and the figures need; ``summary`` is the JSON-able part."""

    dx: np.ndarray
    dy: np.ndarray
    continuous: Optima
    grid: GridResult
    heave: dict[str, tuple[np.ndarray, np.ndarray]]
    section_dx: np.ndarray
    section: Optima
    section_heave: dict[str, tuple[np.ndarray, np.ndarray]]
    fits: dict[str, tuple[float, ...]]
    summary: dict[str, Any]


Report = Callable[[str, float], None]
"""Progress callback: (what is running, fraction of the whole run done)."""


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
    result = Analysis(dx, dy, cont, grid, heave, section_dx, section, section_heave, fits, summary)
    summary["claims"] = _claims(result)
    return result


# --- figures (matplotlib's object API: no pyplot state, Agg canvas) ---------------------

_COLOURS = {
    "taut": "tab:cyan",
    "slack": "tab:red",
    "min": "tab:green",
    "rob5": "tab:orange",
    "rob10": "tab:purple",
    "rob20": "tab:brown",
}
_LABELS = {
    "taut": "taut",
    "slack": "slack",
    "min": "min tension",
    **{rob(p): f"robust {round(p * 100)} %" for p in LIMITS},
}
_PLOT_R_MAX = 1.5  # nondimensional panels show r up to here; the fits stop at 1.1


def _figure(ncols: int, width: float = 6.0, height: float = 4.5) -> tuple[Figure, list[Axes]]:
    # matplotlib is imported here, not at module level, to keep `twin` start-up fast.
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    return fig, fig.subplots(1, ncols, squeeze=False)[0]


def figure_shapes(path: Path) -> None:
    """Fig. 4: the 480 grid shapes for dy = 55 m, dx = 44 m with taut/slack/min/max."""
    from matplotlib.collections import LineCollection

    dx, dy = 44.0, SECTION_DY
    l_min = float(catenary.min_tension_length(dx, dy))
    lengths = np.linspace(float(np.hypot(dx, dy)), float(grid_top(dx, dy, l_min)), GRID_LENGTHS)
    points, _ = catenary.shape(dx, dy, lengths, 80)
    fig, (ax,) = _figure(1, 6.5, 6.0)
    ax.add_collection(LineCollection(points, colors="0.8", linewidths=0.3))
    marked = {
        "taut": (lengths[0], "tab:cyan"),
        "slack": (float(catenary.slack_length(dx, dy)), "tab:red"),
        "min tension": (l_min, "tab:green"),
        "max grid length": (lengths[-1], "tab:blue"),
    }
    for label, (length, colour) in marked.items():
        pts, _ = catenary.shape(dx, dy, length, 200)
        ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=1.6, label=f"{label} ({length:.1f} m)")
    ax.axhline(0.0, color="k", lw=0.6, ls=":", label="winch level (A)")
    ax.set(xlabel="x (m)", ylabel="z (m)", aspect="equal")
    ax.set_title(f"Fig. 4: {GRID_LENGTHS} grid lengths {lengths[0]:.1f}-{lengths[-1]:.1f} m")
    ax.legend(fontsize=8, loc="upper left")
    fig.savefig(path, dpi=120)


def figure_tension_vs_length(path: Path) -> None:
    """Fig. 5: T_B vs tether length at dy = 55 m, dx = 5, 30, 55 m, slack and min marked."""
    fig, axes = _figure(3, 4.5, 4.0)
    for ax, dx in zip(axes, (5.0, 30.0, 55.0), strict=True):
        l_min = float(catenary.min_tension_length(dx, SECTION_DY))
        top = float(grid_top(dx, SECTION_DY, l_min))
        lengths = np.linspace(float(np.hypot(dx, SECTION_DY)), top, GRID_LENGTHS)[1:]
        t_b = catenary.solve(dx, SECTION_DY, lengths).tension_b
        ax.plot(lengths, t_b, color="k", lw=1.0)
        for key, length in (
            ("slack", float(catenary.slack_length(dx, SECTION_DY))),
            ("min", l_min),
        ):
            t = float(catenary.solve(dx, SECTION_DY, length).tension_b)
            ax.plot(length, t, "o", color=_COLOURS[key], label=f"{_LABELS[key]} {length:.2f} m")
        t_lo = float(catenary.solve(dx, SECTION_DY, l_min).tension_b)
        ax.set(xlabel="tether length L (m)", ylabel="T_B (N)", ylim=(0.97 * t_lo, 1.6 * t_lo))
        ax.set_title(f"dx = {dx:g} m, dy = {SECTION_DY:g} m")
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)


def figure_heave(a: Analysis, path: Path) -> None:
    """Fig. 6: heave tolerance up (+) and down (-) vs dx at dy = 55 m and vs r (combined)."""
    fig, (ax1, ax2) = _figure(2)
    r = a.dx / a.dy
    sel = (a.dx > 0) & (r <= _PLOT_R_MAX)
    for p in LIMITS:
        key = rob(p)
        up, down = a.section_heave[key]
        ax1.plot(a.section_dx, up, color=_COLOURS[key], label=_LABELS[key])
        ax1.plot(a.section_dx, -down, color=_COLOURS[key])
        up_all, down_all = a.heave[key]
        ax2.plot(r[sel], (up_all / a.dy)[sel], ".", ms=1, color=_COLOURS[key], rasterized=True)
        ax2.plot(r[sel], -(down_all / a.dy)[sel], ".", ms=1, color=_COLOURS[key], rasterized=True)
        r_opt = a.summary["heave"]["optimum"][key]["r"]
        ax2.axvline(r_opt, color=_COLOURS[key], lw=0.8, ls="--", label=f"{key} optimum {r_opt:.3f}")
    ax1.plot(
        [PAPER_CLAIM_DX] * 2,
        [PAPER_CLAIM_HEAVE, -PAPER_CLAIM_HEAVE],
        "kx",
        label=f"paper: ~{PAPER_CLAIM_HEAVE} m at dx = {PAPER_CLAIM_DX:g} m",
    )
    ax1.axvline(25.0, color="0.5", lw=0.8, ls=":", label="paper: 5 % peak ~25 m")
    ax2.axvline(PAPER_R_OPT, color="k", lw=0.8, ls=":", label=f"paper optimum {PAPER_R_OPT}")
    ax1.axhline(0.0, color="k", lw=0.5)
    ax2.axhline(0.0, color="k", lw=0.5)
    ax1.set(xlabel="dx (m)", ylabel="heave tolerance (m): up +, down -")
    ax1.set_title(f"Fig. 6a: dy = {SECTION_DY:g} m")
    ax2.set(xlabel="r = dx/dy", ylabel="heave tolerance / dy", xlim=(0, _PLOT_R_MAX))
    ax2.set_title("Fig. 6b: all positions (collapse)")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.savefig(path, dpi=120)


def _section_value(a: Analysis, quantity: poly.Quantity, key: str) -> np.ndarray:
    o = a.section
    if quantity == "length":
        return o.length[key]
    if quantity == "tension":
        return o.tension_b[key]
    return np.degrees(o.alpha[key])


def _paper_fit(quantity: poly.Quantity, key: str) -> poly.Fit | None:
    """The published fit of ``quantity`` at condition ``key``, if the paper has one."""
    return next(
        (f for f in poly.PAPER_FITS.values() if f.quantity == quantity and condition_key(f) == key),
        None,
    )


def figure_vs_offset(a: Analysis, quantity: poly.Quantity, number: int, path: Path) -> None:
    """Figs. 7-9: T_B, L or alpha vs dx at dy = 55 m, and nondimensional with both fits."""
    keys = [k for k in ("taut", *CONDITIONS) if not (quantity == "tension" and k == "taut")]
    fig, (ax1, ax2) = _figure(2)
    dense = np.linspace(poly.R_DATA_MIN, poly.R_MAX, 400)
    units = {"length": ("L (m)", "L / dy"), "tension": ("T_B (N)", "T_B / (lam dy) (m/s^2)")}
    y1, y2 = units.get(quantity, ("alpha (deg)", "alpha (deg)"))
    for key in keys:
        colour = _COLOURS[key]
        # alpha of the vertical hang (dx = 0) is a degenerate 90 deg, not the r -> 0 limit.
        x = a.section_dx > 0 if quantity == "angle" else np.ones(a.section_dx.shape, bool)
        ax1.plot(
            a.section_dx[x],
            _section_value(a, quantity, key)[x],
            color=colour,
            label=_LABELS[key],
        )
        r, y = samples(a.dx, a.dy, a.continuous, quantity, key, _PLOT_R_MAX)
        ax2.plot(r, y, ".", ms=1, color=colour, rasterized=True)
        fit = _paper_fit(quantity, key)
        if fit is not None:
            ours = replace(fit, coefficients=a.fits[fit.name])
            ax2.plot(dense, ours.raw(dense), color=colour, lw=1.2, label=f"{fit.name} ours")
            ax2.plot(dense, fit.raw(dense), color="k", lw=0.8, ls="--")
    ax2.plot([], [], color="k", lw=0.8, ls="--", label="paper's fits")
    ax2.axvline(poly.R_MAX, color="0.5", lw=0.6, ls=":")
    title = {"tension": "tension at the UAV", "length": "tether length", "angle": "alpha at boat"}
    ax1.set(xlabel="dx (m)", ylabel=y1)
    ax1.set_title(f"Fig. {number}a: {title[quantity]}, dy = {SECTION_DY:g} m")
    ax2.set(xlabel="r = dx/dy", ylabel=y2, xlim=(0, _PLOT_R_MAX))
    ax2.set_title(f"Fig. {number}b: all positions (dots) and fits to r = {poly.R_MAX}")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=120)


FIGURES: dict[str, str] = {
    "fig4_shapes.png": "Fig. 4: tether shapes on the 480-length grid, dy = 55 m, dx = 44 m",
    "fig5_tension_vs_length.png": "Fig. 5: T_B vs length, dy = 55 m, dx = 5, 30, 55 m",
    "fig6_heave_tolerance.png": "Fig. 6: heave tolerance vs dx (dy = 55 m) and vs r",
    "fig7_tension.png": "Fig. 7: T_B vs offset, dy = 55 m and nondimensional with fits",
    "fig8_length.png": "Fig. 8: tether length vs offset, dy = 55 m and nondimensional with fits",
    "fig9_alpha.png": "Fig. 9: alpha vs offset, dy = 55 m and nondimensional with fits",
}


def draw_figures(a: Analysis, out: Path, report: Report | None = None) -> list[Path]:
    """Write Figs. 4-9 as PNG into ``out``; ``report`` gets the fraction of figures done."""
    say = report or (lambda _what, _done: None)
    names = list(FIGURES)
    draw: list[Callable[[Path], None]] = [
        figure_shapes,
        figure_tension_vs_length,
        lambda p: figure_heave(a, p),
        lambda p: figure_vs_offset(a, "tension", 7, p),
        lambda p: figure_vs_offset(a, "length", 8, p),
        lambda p: figure_vs_offset(a, "angle", 9, p),
    ]
    paths = []
    for i, (name, fn) in enumerate(zip(names, draw, strict=True)):
        say(f"figure {name}", i / len(names))
        fn(out / name)
        paths.append(out / name)
    say("figures done", 1.0)
    return paths


# --- report -------------------------------------------------------------------------------


def _coeffs(values: list[float], paper: tuple[float, ...]) -> str:
    return " ".join(f"{v:.{printed_decimals(p)}f}" for v, p in zip(values, paper, strict=True))


def fit_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the coefficient table: fit, paper, ours, curve differences, R^2."""
    rows = []
    for name, e in summary["fits"].items():
        paper = poly.PAPER_FITS[name].coefficients
        rows.append(
            [
                name,
                _coeffs(list(paper), paper),
                _coeffs(e["ours"], paper),
                f"{e['error_ulp']:.2f}" + (" (exact)" if e["reproduced_to_print"] else ""),
                f"{e['curve_max']:.2e} / {e['curve_rms']:.2e}",
                f"{e['curve_max_at_55']:.4f} / {e['curve_rms_at_55']:.4f} {e['unit_at_55']}",
                f"{e['r2_paper']:.6f} / {e['r2_ours']:.6f}",
                f"{e['paper_vs_exact_max']:.2e}",
            ]
        )
    return rows


FIT_HEADER = [
    "fit",
    "paper c1..",
    "ours c1..",
    "max |dc| (last printed digit)",
    "curve diff max / RMS (nondim)",
    "curve diff max / RMS at dy = 55 m",
    "R^2 paper / ours",
    "paper fit vs exact, max (nondim)",
]


def optimum_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the optimum-r table, one per tension limit."""
    h = summary["heave"]
    rows = []
    for key, o in h["optimum"].items():
        rows.append(
            [
                key,
                f"{o['r']:.4f}",
                f"{o['flat_0p1pct_r'][0]:.3f}-{o['flat_0p1pct_r'][1]:.3f}",
                f"{o['tolerance_per_dy']:.5f}",
                f"{o['tolerance_per_dy'] * SECTION_DY:.3f}",
                f"{h['sweep_argmax_r'][key]:.4f}",
                f"{h['section_argmax_dx_m'][key]:g}",
                f"{h['claim_dx20_dy55_m'][key]:.3f}",
            ]
        )
    return rows


OPTIMUM_HEADER = [
    "limit",
    "r_opt (continuous)",
    "r within 0.1 % of peak",
    "tolerance / dy",
    "tolerance at dy = 55 m (m)",
    "best r among sweep positions",
    "best dx at dy = 55 m (sweep step)",
    "tolerance at dx = 20, dy = 55 (m)",
]


def grid_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the grid-vs-continuous table."""
    return [
        [
            key,
            f"{e['max_dL_m']:.4f}",
            f"{e['max_dL_over_dy']:.2e}",
            f"{100 * e['max_rel_dT']:.3f}",
            f"{e['max_dalpha_deg']:.3f}",
            f"{e['max_dL_m_all_positions']:.4f}",
        ]
        for key, e in summary["grid"]["effect"].items()
    ]


GRID_HEADER = [
    "length",
    "max |dL| (m), r <= 1.1",
    "max |dL|/dy",
    "max |dT_B|/T_B (%)",
    "max |d alpha| (deg)",
    "max |dL| (m), all resolved",
]


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def markdown(summary: dict[str, Any]) -> str:
    """The report as Markdown (coefficients, reproduction, optimum r, grid, claims)."""
    sw, grid, norm = summary["sweep"], summary["grid"], summary["normalisation"]
    search = summary["subset_search"]
    names = list(poly.PAPER_FITS)
    search_rows = [
        [label, *(f"{scores[n]:.1f}" for n in names)]
        for label, scores in search["candidates"].items()
    ]
    scan = search["r_max_scan"]
    scan_rows = [[n, f"{scan[n]['best_r_max']:.2f}", f"{scan[n]['error_ulp']:.2f}"] for n in names]
    claim_rows = [[c["claim"], c["paper"], c["ours"]] for c in summary["claims"]]
    t = summary["timings"]
    parts = [
        "# Flying-space analysis (paper Sec. III-IV)",
        "",
        f"Sweep: dx in [0, {sw['max_m']:g}] m, dy in [{sw['step_m']:g}, {sw['max_m']:g}] m, "
        f"step {sw['step_m']:g} m: {sw['positions']} positions, {sw['positions_dx_gt_0']} with "
        f"dx > 0 (the paper's set), {sw['fitted_positions_r_le_1p1']} fitted (r <= 1.1). "
        f"Excluded: {sw['excluded']}. lambda = {sw['lam_kg_m']} kg/m, g = {sw['g_m_s2']} m/s^2.",
        "",
        f"Method: {summary['method']}.",
        "",
        f"Run time: {t.get('total_s', sum(t.values())):.1f} s in total ("
        + ", ".join(f"{k.removesuffix('_s')} {v:.1f} s" for k, v in t.items() if k != "total_s")
        + ").",
        "",
        "## Polynomial fits: paper vs ours",
        "",
        "Ours: one sample per flying position with dx > 0 and r <= 1.1, continuous optima. "
        "Curve differences are ours minus the paper's over r in [1/120, 1.1]; at dy = 55 m "
        "they are in m (length), N (tension, lambda = 0.042 kg/m) or deg (alpha). "
        "'exact' marks coefficients that round to the published digits.",
        "",
        _md_table(FIT_HEADER, fit_rows(summary)),
        "",
        "## Which subset and weighting reproduces the published coefficients",
        "",
        "Largest coefficient error in units of the last printed digit (<= 0.5: reproduced). "
        f"Best overall: **{search['best']}**.",
        "",
        _md_table(["subset", *names], search_rows),
        "",
        "Scan of r_max (0.90-1.30, one sample per position, continuous optima):",
        "",
        _md_table(["fit", "best r_max", "error there (last digit)"], scan_rows),
        "",
        "## Tension normalisation",
        "",
        f"T_B/(lambda dy) gives c1 = {norm['T_over_lam_dy_c1']:.5f} (paper "
        f"{norm['paper_c1']}); T_B/(lambda g dy) gives {norm['T_over_lam_g_dy_c1']:.5f}. "
        f"The paper's T/lambda has g folded in; its printed c1 pins g to "
        f"{norm['g_range_matching_print'][0]:.4f}-{norm['g_range_matching_print'][1]:.4f} m/s^2.",
        "",
        "## Heave-optimal offset ratio",
        "",
        _md_table(OPTIMUM_HEADER, optimum_rows(summary)),
        "",
        "Check: at every robust length |up - down| <= "
        f"{summary['heave']['max_up_minus_down_m']:.1e} m.",
        "",
        "Heave margin kept when flying the published L_rob fit instead of the exact length "
        "(min(up, down) over the exact tolerance; the fits' ranges start where it is 0.5):",
        "",
        _md_table(
            ["fit", "valid r", "worst fraction kept", "at r", f"kept at r = {PAPER_R_OPT}"],
            [
                [
                    name,
                    "{:.3f}-{:.1f}".format(*poly.PAPER_FITS[name].r_range),
                    f"{m['min_fraction_kept']:.3f}",
                    f"{m['at_r']:.3f}",
                    f"{m['at_paper_r_opt']:.3f}",
                ]
                for name, m in summary["heave"]["paper_fit_margin"].items()
            ],
        ),
        "",
        "## Grid method vs continuous optimum",
        "",
        f"{grid['lengths']} lengths per position, {grid['span_rule']}; Fig. 4 position: "
        f"{grid['fig4_range_m'][0]:.1f}-{grid['fig4_range_m'][1]:.1f} m (paper "
        f"{grid['paper_fig4_range_m'][0]}-{grid['paper_fig4_range_m'][1]} m). The grid cannot "
        f"resolve the slack length at {grid['unresolved_positions']} positions (slack within half "
        f"a step of taut; all at r >= {grid['unresolved_min_r']}).",
        "",
        _md_table(GRID_HEADER, grid_rows(summary)),
        "",
        "## The paper's claims",
        "",
        _md_table(["claim", "paper", "ours"], claim_rows),
        "",
        f"Speed: the L_rob5 polynomial is {summary['speed']['ratio']:.0f}x faster than the exact "
        f"robust length on {summary['speed']['positions']} positions (paper: 2300x against a "
        "lookup table).",
        "",
        "## Figures",
        "",
        *(f"- `{name}`: {what}" for name, what in FIGURES.items()),
        "",
    ]
    return "\n".join(parts)


def print_tables(summary: dict[str, Any], console: Console) -> None:
    """The coefficient, optimum-r, grid and claims tables on the terminal (rich)."""
    console.print(f"[bold]Method:[/bold] {summary['method']}.")
    fits = fit_rows(summary)
    for title, header, rows in (
        ("Polynomial fits: coefficients", FIT_HEADER[:4], [row[:4] for row in fits]),
        (
            "Polynomial fits: differences",
            [FIT_HEADER[0], *FIT_HEADER[4:]],
            [[row[0], *row[4:]] for row in fits],
        ),
        ("Heave-optimal offset ratio", OPTIMUM_HEADER, optimum_rows(summary)),
        ("Grid method vs continuous optimum", GRID_HEADER, grid_rows(summary)),
        (
            "The paper's claims",
            ["claim", "paper", "ours"],
            [[c["claim"], c["paper"], c["ours"]] for c in summary["claims"]],
        ),
    ):
        table = Table(title=title, show_lines=False)
        for column in header:
            table.add_column(column, overflow="fold")
        for row in rows:
            table.add_row(*row)
        console.print(table)


# --- command line -------------------------------------------------------------------------


def add_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``twin analyze`` on an argparse subparsers object; returns its parser."""
    parser = subparsers.add_parser(
        "analyze",
        help="the paper's flying-space sweep, polynomial refits, heave optimum and figures",
        description=(
            "Sweep the UAV position (dx in [0, MAX] m, dy in (0, MAX] m, STEP apart) and find, "
            "per position, the slack, minimum-tension and heave-robust (5, 10, 20 %) tether "
            "lengths as continuous optima, and again with the paper's 480-length grid. Refit "
            "the paper's Tables I-III, compare with the published coefficients, find the "
            "offset ratio dx/dy that maximises heave tolerance, check the paper's claims and "
            "draw Figs. 4-9. Writes DIR/report.md and the PNG figures; --json adds a "
            "machine-readable summary."
        ),
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default="out/analysis",
        help="output directory (default out/analysis)",
    )
    parser.add_argument("--json", metavar="PATH", help="also write the summary as JSON here")
    parser.add_argument(
        "--step", metavar="M", type=float, default=0.5, help="position step, m (default 0.5)"
    )
    parser.add_argument(
        "--max", metavar="M", type=float, default=60.0, help="largest dx and dy, m (default 60)"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no tables")
    parser.set_defaults(func=main)
    return parser


def main(args: argparse.Namespace) -> int:
    """Run ``twin analyze``; returns the exit code (2 for bad arguments)."""
    try:
        flying_space(args.step, args.max)
    except ValueError as exc:
        print(f"twin analyze: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    share = 1.0 if args.no_figures else 0.8
    t0 = time.perf_counter()
    columns = (TextColumn("{task.description:<42}"), BarColumn(), TimeElapsedColumn())
    with Progress(*columns, console=Console(stderr=True), disable=args.quiet) as progress:
        task = progress.add_task("sweep", total=1.0)

        def say(what: str, done: float, base: float = 0.0, weight: float = share) -> None:
            progress.update(task, description=what, completed=base + weight * done)

        result = analyse(args.step, args.max, report=say)
        figures = (
            []
            if args.no_figures
            else draw_figures(result, out, report=lambda w, d: say(w, d, share, 1.0 - share))
        )
    summary = result.summary
    summary["timings"]["total_s"] = time.perf_counter() - t0
    summary["figures"] = [str(p) for p in figures]
    (out / "report.md").write_text(markdown(summary))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(summary, indent=2, allow_nan=False))
    if not args.quiet:
        console = Console()
        print_tables(summary, console)
        console.print(
            f"wrote {out / 'report.md'}"
            + (f", {len(figures)} figures" if figures else "")
            + (f", {args.json}" if args.json else "")
            + f" in {summary['timings']['total_s']:.1f} s"
        )
    return 0
