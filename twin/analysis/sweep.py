"""The flying-space sweep: positions, tether states, continuous optima, the paper's grid
method, heave tolerance and the heave-optimal offset ratio.

Positions: dy = 0 (UAV level with the winch) is left out: it has no slack or heave-robust
length and no r. dx = 0 (UAV straight above) is the vertical hang: every characteristic length
is dy, T_B = lam g dy, alpha = 90 deg and there is no heave tolerance. It is swept and plotted
but not fitted, as in the paper, whose 14,400 positions are dx, dy in {0.5, ..., 60} m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from twin.physics import catenary
from twin.physics import polynomials as poly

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
