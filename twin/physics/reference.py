"""The planner's reference: tether length, predicted tension and angles, heave tolerance.

The catenary problem is scale-invariant: at a fixed r = dx/dy every characteristic length is
``dy * l(r)``, every tension ``lam g dy * tau(r)`` and every angle a function of r alone. So the
planner tabulates the exact solver's nondimensional curves once, on a fine r grid, and a
reference costs one interpolation per tick instead of a nested root solve (~30 us each).
Interpolation error is below 1e-6 dy (tested against the exact solver).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from twin.physics import catenary, polynomials
from twin.physics._kernels import jit

METHODS = ("robust", "slack", "min_tension", "fixed")


@dataclass(frozen=True)
class PlannerParams:
    """What the planner commands.

    method: reference length rule, "robust" (the paper's heave-robust length, default),
    "slack", "min_tension" or "fixed" (fixed_length_m); tension_limit: fraction for the
    robust length and the heave tolerance (0.05 = 5 %); offset_ratio: station r = dx/dy (the
    paper's 0.46); height_m: station height of B above the winch point's mean height (dy);
    use_polynomial: take the length from the paper's Table II fit where it is valid (its r
    range, above taut), the exact table elsewhere; predicted tensions and angles are then
    solved at that length each tick; station_filter_s: time constant of the low-pass on the
    boat's position that the UAV's
    station follows (the UAV ignores heave and follows only slow drift); r_table_max: the
    largest r tabulated (beyond it the exact solver runs each tick); min_dy_m: below this
    height of B over A the catenary reference is meaningless (landing): the reference is the
    chord plus slack_margin_m.
    """

    method: str = "robust"
    tension_limit: float = 0.05
    offset_ratio: float = 0.46
    height_m: float = 50.0
    fixed_length_m: float = 60.0
    station_filter_s: float = 30.0
    r_table_max: float = 3.0
    min_dy_m: float = 1.0
    slack_margin_m: float = 1.0
    use_polynomial: bool = False

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.method not in METHODS:
            raise ValueError(f"method={self.method!r} must be one of {list(METHODS)}")
        if self.use_polynomial and polynomial_fit(self) is None:
            raise ValueError(
                f"use_polynomial: the paper has no length fit for method={self.method!r} with "
                f"tension_limit={self.tension_limit} (robust fits: 0.05, 0.1, 0.2)"
            )
        for name, lo, hi in (
            ("tension_limit", 1e-4, 10.0),
            ("offset_ratio", 0.0, 10.0),
            ("height_m", 1.0, 2000.0),
            ("fixed_length_m", 0.5, 1e4),
            ("station_filter_s", 0.0, 1e5),
            ("r_table_max", 0.1, 100.0),
            ("min_dy_m", 0.01, 100.0),
            ("slack_margin_m", 0.0, 100.0),
        ):
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"{name}={value!r} must be in [{lo}, {hi}]")


def polynomial_fit(params: PlannerParams) -> polynomials.Fit | None:
    """The paper's length fit for the planner's method, if it published one."""
    if params.method == "slack":
        return polynomials.PAPER_FITS["L_slack"]
    if params.method == "min_tension":
        return polynomials.PAPER_FITS["L_min"]
    if params.method == "robust":
        for fit in polynomials.PAPER_FITS.values():
            if fit.quantity == "length" and fit.limit == params.tension_limit:
                return fit
    return None


@dataclass(frozen=True)
class Reference:
    """The planner's output for one measured geometry. m, N, rad."""

    dx_m: float
    dy_m: float
    r: float
    length_ref_m: float
    length_slack_m: float
    length_min_m: float
    length_taut_m: float
    tension_a_n: float
    tension_b_n: float
    alpha_rad: float
    beta_rad: float
    heave_tol_up_m: float
    heave_tol_down_m: float
    exact: bool
    """True when computed by the solver this tick (outside the table, or the fixed method)."""
    from_polynomial: bool = False
    """True when the length came from the paper's polynomial fit."""


def _columns(dx, dy, method: str, limit: float, fixed_length_m: float, lam: float, g: float):
    """Exact reference quantities (arrays) for geometries with dx > 0, dy > 0."""
    slack = catenary.slack_length(dx, dy)
    minimum = catenary.min_tension_length(dx, dy, lam, g)
    if method == "robust":
        length = catenary.robust_length(dx, dy, limit, lam, g)
    elif method == "slack":
        length = slack
    elif method == "min_tension":
        length = minimum
    else:
        length = np.maximum(
            np.broadcast_to(fixed_length_m, np.shape(dx)), catenary.taut_length(dx, dy)
        )
    state = catenary.solve(dx, dy, length, lam, g)
    up, down = catenary.heave_tolerance(dx, dy, length, limit, lam, g)
    return {
        "length_ref": length,
        "slack": slack,
        "min": minimum,
        "tension_a": state.tension_a,
        "tension_b": state.tension_b,
        "alpha": state.alpha,
        "beta": state.beta,
        "up": up,
        "down": down,
    }


def table_columns(params: PlannerParams, lam: float, g: float, n: int) -> dict[str, np.ndarray]:
    """The table's columns per unit dy (angles as they are) on ``table_r(params, n)``."""
    if params.method == "fixed":
        return {}
    cols = _columns(table_r(params, n), 1.0, params.method, params.tension_limit, 0.0, lam, g)
    return {k: np.asarray(v, dtype=float) for k, v in cols.items()}


def table_r(params: PlannerParams, n: int) -> np.ndarray:
    """The table's r grid: r = 0 itself is the vertical limit, so the first node is a hair above."""
    return np.linspace(1e-6, params.r_table_max, n)


class ReferenceTable:
    """Nondimensional reference curves of one method, tabulated from the exact solver.

    ``columns``: what :func:`table_columns` returns for these arguments, when it is at hand
    (a cache); computed here otherwise.
    """

    def __init__(
        self,
        params: PlannerParams,
        lam: float = catenary.LAMBDA_KG_M,
        g: float = catenary.G,
        n: int = 3001,
        columns: dict[str, np.ndarray] | None = None,
    ):
        params.validate()
        self.params = params
        self.lam, self.g = lam, g
        self.r = table_r(params, n)
        self._cols = table_columns(params, lam, g, n) if columns is None else columns
        # The columns as rows of one array for the per-tick lookup, and what scales each: dy
        # (lengths, heave, tensions) or 1 (angles).
        self._keys = tuple(self._cols)
        self._rows = np.array([np.asarray(v, dtype=float) for v in self._cols.values()])
        self._scale_dy = np.array([k not in ("alpha", "beta") for k in self._keys])

    def lookup(self, dx_m: float, dy_m: float) -> Reference:
        """The reference for B at (dx, dy) m from A (dx >= 0)."""
        p = self.params
        taut = math.hypot(dx_m, dy_m)
        if dy_m < p.min_dy_m or dx_m <= 0.0:
            length = taut + p.slack_margin_m
            return Reference(
                dx_m,
                dy_m,
                math.inf if dy_m <= 0 else dx_m / dy_m,
                length,
                length,
                length,
                taut,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                True,
            )
        r = dx_m / dy_m
        if p.method == "fixed" or r > p.r_table_max:
            cols = {
                k: float(v)
                for k, v in _columns(
                    dx_m, dy_m, p.method, p.tension_limit, p.fixed_length_m, self.lam, self.g
                ).items()
            }
            exact = True
        else:
            # Lengths, heave and tensions (lam g folded into the table) scale with dy.
            scale = np.where(self._scale_dy, dy_m, 1.0)
            out = np.empty(len(self._keys))
            _interp_rows(r, self.r, self._rows, scale, out)
            cols = dict(zip(self._keys, out.tolist(), strict=True))
            exact = False
        from_polynomial = False
        if p.use_polynomial and not exact:
            fit = polynomial_fit(p)
            lo, hi = fit.r_range
            length = float(fit.raw(r)) * dy_m
            if lo <= r <= hi and length > taut:
                state = catenary.solve(dx_m, dy_m, length, self.lam, self.g)
                cols.update(
                    length_ref=length,
                    tension_a=float(state.tension_a),
                    tension_b=float(state.tension_b),
                    alpha=float(state.alpha),
                    beta=float(state.beta),
                )
                from_polynomial = True
        return Reference(
            from_polynomial=from_polynomial,
            dx_m=dx_m,
            dy_m=dy_m,
            r=r,
            length_ref_m=cols["length_ref"],
            length_slack_m=cols["slack"],
            length_min_m=cols["min"],
            length_taut_m=taut,
            tension_a_n=cols["tension_a"],
            tension_b_n=cols["tension_b"],
            alpha_rad=cols["alpha"],
            beta_rad=cols["beta"],
            heave_tol_up_m=cols["up"],
            heave_tol_down_m=cols["down"],
            exact=exact,
        )


@jit
def _interp_rows(x, xp, rows, scale, out):
    """out[i] = np.interp(x, xp, rows[i]) * scale[i], for xp increasing: numpy's own steps
    (its scalar path: no precomputed slopes, an exact node's value as it is, the other end
    of the interval where the first gives NaN), so its results bit for bit; the interval is
    searched once for every row."""
    n = xp.shape[0]
    if math.isnan(x):
        for i in range(rows.shape[0]):
            out[i] = x * scale[i]
        return
    j = np.searchsorted(xp, x, side="right") - 1  # xp[j] <= x < xp[j + 1]
    for i in range(rows.shape[0]):
        fp = rows[i]
        if x < xp[0]:
            v = fp[0]
        elif x > xp[n - 1]:
            v = fp[n - 1]
        elif j == n - 1 or xp[j] == x:
            v = fp[j]
        else:
            slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
            v = slope * (x - xp[j]) + fp[j]
            if math.isnan(v):
                v = slope * (x - xp[j + 1]) + fp[j + 1]
                if math.isnan(v) and fp[j] == fp[j + 1]:
                    v = fp[j]
        out[i] = v * scale[i]


class LowPass:
    """First-order low-pass of a vector, stepped with the tick (tau = 0: pass-through)."""

    def __init__(self, tau_s: float, initial: tuple[float, ...]) -> None:
        self.tau_s = tau_s
        self.value = tuple(initial)

    def step(self, dt_s: float, sample: tuple[float, ...]) -> tuple[float, ...]:
        """Advance by dt_s (s) toward ``sample``; returns the filtered value."""
        k = 1.0 if self.tau_s <= 0.0 else 1.0 - math.exp(-dt_s / self.tau_s)
        self.value = tuple(v + k * (s - v) for v, s in zip(self.value, sample, strict=True))
        return self.value


def station(
    params: PlannerParams, boat_xyz: tuple[float, float, float]
) -> tuple[float, float, float]:
    """UAV station (world, m) for a (filtered) winch-point position: offset along +x."""
    dy = params.height_m
    return (boat_xyz[0] + params.offset_ratio * dy, boat_xyz[1], boat_xyz[2] + dy)


@functools.lru_cache(maxsize=256)
def nominal_length(
    params: PlannerParams, lam: float = catenary.LAMBDA_KG_M, g: float = catenary.G
) -> float:
    """Exact reference length (m) at the nominal station: the run's initial paid-out length.

    Kept per process (a pure function of its arguments: ~50 ms of root solves, which the
    winch and the UAV each asked for at every mission's start)."""
    dy = params.height_m
    dx = params.offset_ratio * dy
    if params.method == "fixed" or dx <= 0.0:
        return max(params.fixed_length_m, math.hypot(dx, dy)) if params.method == "fixed" else dy
    return float(_columns(dx, dy, params.method, params.tension_limit, 0.0, lam, g)["length_ref"])
