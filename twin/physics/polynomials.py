"""The paper's nondimensional polynomial fits (Tables I-III) and their exact counterparts.

Every fit is a polynomial in the offset ratio ``r = dx / dy`` with ascending coefficients
``c1 + c2 r + c3 r^2 + ...``:

* length fits (Table II) give ``L / dy`` (dimensionless);
* tension fits (Table I) give ``T_B / (lam dy)`` in m/s^2: the paper fitted ``T / lambda`` "for
  normalized lambda = 1" with gravity folded in (``c1 ~ 9.79 ~ g``). Our sweep reproduces the
  published ``T_min`` coefficients to every printed digit with ``g = 9.81``, so a tension is
  ``poly(r) * lam * dy * g / 9.81``;
* angle fits (Table III) give the departure angle at the boat, ``alpha``, in degrees.

The fits are only trustworthy where they were fitted: ``0 < r <= 1.1`` (the paper's data
start at ``r = 0.5 m / 60 m``). Near ``r = 0`` every published length fit drops below the
taut length ``sqrt(1 + r^2)`` (its constant term is below 1), so the valid range of a length
fit starts where it clears the taut length, and for the heave-robust lengths where the fitted
length still keeps at least half of the exact heave tolerance (see ``PAPER_FITS``).
:func:`evaluate` never returns a value outside the valid range silently: it raises
:class:`FitRangeError` or, with ``exact_fallback=True``, returns the exact solution from
:mod:`twin.physics.catenary` there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from twin.physics import catenary

Quantity = Literal["length", "tension", "angle"]
Condition = Literal["taut", "slack", "min", "robust"]

G_FIT = 9.81
"""Gravity (m/s^2) folded into the published tension coefficients."""
R_MAX = 1.1
"""Largest offset ratio dx/dy the paper fitted (reproduced exactly by our refits)."""
R_DATA_MIN = 0.5 / 60.0
"""Smallest offset ratio in the paper's data (dx = 0.5 m at dy = 60 m)."""
_R_RTOL = 1e-12  # dx/dy computed in floating point may overshoot 1.1 by an ulp

_UNITS: dict[Quantity, str] = {
    "length": "L/dy (1)",
    "tension": "T_B/(lam dy) (m/s^2, g = 9.81 folded in)",
    "angle": "alpha (deg)",
}


class FitRangeError(ValueError):
    """A fit was evaluated where it is not valid (outside its r range or below taut)."""


@dataclass(frozen=True)
class Fit:
    """One polynomial fit in r = dx/dy.

    ``coefficients`` are ascending (c1 is the constant term). ``r_range`` is the closed range
    where the fit is valid. ``condition`` names the tether length the fit describes and
    ``limit`` is the heave-robust tension limit (a fraction) when ``condition == "robust"``.
    ``units`` describes the polynomial's value (see the module docstring).
    """

    name: str
    quantity: Quantity
    condition: Condition
    coefficients: tuple[float, ...]
    r_range: tuple[float, float]
    units: str
    limit: float | None = None

    def raw(self, r: object) -> np.ndarray:
        """The bare polynomial value in the fit's units, with no range guard (diagnostics)."""
        return np.polynomial.polynomial.polyval(np.asarray(r, dtype=float), self.coefficients)


def _fit(
    name: str,
    quantity: Quantity,
    condition: Condition,
    coefficients: tuple[float, ...],
    r_min: float = R_DATA_MIN,
    limit: float | None = None,
) -> Fit:
    return Fit(name, quantity, condition, coefficients, (r_min, R_MAX), _UNITS[quantity], limit)


# Lower ends of the length fits (rounded up to 0.001). L_min and L_slack: where the published
# polynomial first exceeds the taut length (crossings at r = 0.01159 and 0.01154). The robust
# lengths cross taut at r = 0.02391, 0.02031, 0.01600, but just above it they are so close to
# taut that flying them keeps almost no downward heave margin: their range starts where the
# fit's length keeps at least half the exact heave tolerance, min(up, down) >= 0.5 x optimum
# (r = 0.0368, 0.0312, 0.0248). tests/test_polynomials.py checks both.
PAPER_FITS: dict[str, Fit] = {
    fit.name: fit
    for fit in (
        _fit("T_min", "tension", "min", (9.7864, 2.0294, 3.3904, -0.9513)),
        _fit("T_slack", "tension", "slack", (9.7886, 2.0226, 3.8953, 0.1676)),
        _fit("T_rob5", "tension", "robust", (9.8038, 2.5078, 3.5501, 0.3644), limit=0.05),
        _fit("T_rob10", "tension", "robust", (9.7940, 2.8427, 3.4364, 0.4404), limit=0.10),
        _fit("T_rob20", "tension", "robust", (9.7838, 3.1106, 3.7257, 0.3463), limit=0.20),
        _fit("L_min", "length", "min", (0.9972, 0.2406, 0.5849, -0.1497), r_min=0.012),
        _fit("L_slack", "length", "slack", (0.9976, 0.2094, 0.3752, -0.0862), r_min=0.012),
        _fit("L_rob5", "length", "robust", (0.9964, 0.1514, 0.4674, -0.1280), 0.037, limit=0.05),
        _fit("L_rob10", "length", "robust", (0.9974, 0.1283, 0.4888, -0.1335), 0.032, limit=0.10),
        _fit("L_rob20", "length", "robust", (0.9982, 0.1127, 0.4906, -0.12831), 0.025, limit=0.20),
        _fit("alpha_min", "angle", "min", (-10.0482, -49.6974, 36.8857, -13.2127)),
        _fit("alpha_taut", "angle", "taut", (90.3299, -62.0733, 16.7069)),
        _fit(
            "alpha_rob5",
            "angle",
            "robust",
            (40.3217, -162.7497, 309.9161, -280.6729, 95.8555),
            limit=0.05,
        ),
        _fit(
            "alpha_rob10", "angle", "robust", (40.5363, -105.5804, 116.5771, -46.5409), limit=0.10
        ),
        _fit("alpha_rob20", "angle", "robust", (41.6537, -84.6802, 79.7592, -28.9605), limit=0.20),
    )
}
"""Tables I-III as published (OCR of the seed paper), keyed by name."""


def valid_range(fit: Fit) -> tuple[float, float]:
    """The closed range of r = dx/dy where ``fit`` may be used."""
    return fit.r_range


def _checked(name: str, value: object, positive: bool) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    bad = ~np.isfinite(arr) | ((arr <= 0) if positive else (arr < 0))
    if np.any(bad):
        limit = "finite and > 0" if positive else "finite and >= 0"
        raise ValueError(f"{name} must be {limit}; got {arr[bad].ravel()[:5]}")
    return arr


def characteristic_length(
    condition: Condition, dx: object, dy: object, limit: float | None = None
) -> np.ndarray:
    """Exact tether length (m) for a condition at offset dx (m) and height dy > 0 (m)."""
    if condition == "taut":
        return catenary.taut_length(dx, dy)
    if condition == "slack":
        return catenary.slack_length(dx, dy)
    if condition == "min":
        return catenary.min_tension_length(dx, dy)
    if limit is None:
        raise ValueError("a robust length needs its tension limit")
    return catenary.robust_length(dx, dy, limit)


def exact(
    fit: Fit,
    r: object,
    dy: object = 1.0,
    lam: float = catenary.LAMBDA_KG_M,
    g: float = catenary.G,
) -> np.ndarray:
    """The exact value of the quantity ``fit`` approximates, in physical units.

    Lengths in m, tensions T_B in N, angles alpha in rad, at ``dx = r dy``. For ``r = 0``
    (the vertical hang) alpha is pi/2: the tether leaves the winch straight up.
    """
    r_a, dy_a = np.broadcast_arrays(_checked("r", r, False), _checked("dy", dy, True))
    dx = r_a * dy_a
    length = characteristic_length(fit.condition, dx, dy_a, fit.limit)
    if fit.quantity == "length":
        return length
    if fit.quantity == "angle" and fit.condition == "taut":
        return np.arctan2(dy_a, dx)
    state = catenary.solve(dx, dy_a, length, lam, g)
    if fit.quantity == "tension":
        return state.tension_b
    # The library returns NaN for alpha of the straight vertical hang (dx = 0, L = dy).
    return np.where(dx == 0.0, 0.5 * np.pi, state.alpha)


def _physical(fit: Fit, value: np.ndarray, dy: np.ndarray, lam: float, g: float) -> np.ndarray:
    if fit.quantity == "length":
        return value * dy
    if fit.quantity == "tension":
        return value * lam * dy * (g / G_FIT)
    return np.radians(value)


def evaluate(
    fit: Fit,
    r: object,
    dy: object = 1.0,
    lam: float = catenary.LAMBDA_KG_M,
    g: float = catenary.G,
    *,
    exact_fallback: bool = False,
) -> np.ndarray:
    """The fit at offset ratio ``r`` and height ``dy`` (m), in physical units (vectorised).

    Returns lengths in m, tensions T_B in N (scaled by ``lam`` in kg/m and ``g`` in m/s^2),
    angles alpha in rad. Where ``r`` is outside ``fit.r_range``, or a length fit would be at
    or below the taut length, raises :class:`FitRangeError`, or with ``exact_fallback=True``
    returns the exact catenary value at those elements.
    """
    r_a, dy_a = np.broadcast_arrays(_checked("r", r, False), _checked("dy", dy, True))
    lo, hi = fit.r_range
    value = _physical(fit, fit.raw(r_a), dy_a, lam, g)
    bad = (r_a < lo) | (r_a > hi * (1.0 + _R_RTOL))
    if fit.quantity == "length":
        bad |= value <= catenary.taut_length(r_a * dy_a, dy_a)
    if not np.any(bad):
        return value
    if not exact_fallback:
        where = np.argwhere(np.atleast_1d(bad))
        shown = ", ".join(f"{v:.6g}" for v in np.atleast_1d(r_a)[np.atleast_1d(bad)][:5])
        raise FitRangeError(
            f"fit {fit.name} is valid for {lo:.6g} <= r <= {hi:.6g} (and only where its length "
            f"exceeds the taut length); got r = {shown} at {len(where)} element(s), first at "
            f"index {tuple(int(i) for i in where[0])}; use exact_fallback=True for the exact "
            "catenary value there"
        )
    out = np.array(value, dtype=float)
    out[bad] = exact(fit, r_a[bad], dy_a[bad], lam, g)
    return out


def refit(r: object, y: object, degree: int, weights: object | None = None) -> tuple[float, ...]:
    """Least-squares polynomial of ``degree`` through (r, y): ascending coefficients.

    ``weights`` multiply the residuals (numpy's convention); by default every sample counts
    once, which is how the paper's published coefficients are reproduced (one sample per
    flying position, so an r that occurs at many positions weighs more).
    """
    r_a = np.ravel(np.asarray(r, dtype=float))
    y_a = np.ravel(np.asarray(y, dtype=float))
    if r_a.shape != y_a.shape or r_a.size <= degree:
        raise ValueError(f"need equal-length r and y with more than {degree} samples")
    w = None if weights is None else np.ravel(np.asarray(weights, dtype=float))
    return tuple(float(c) for c in np.polynomial.polynomial.polyfit(r_a, y_a, degree, w=w))


def r_squared(coefficients: tuple[float, ...], r: object, y: object) -> float:
    """Coefficient of determination of a polynomial on (r, y)."""
    y_a = np.ravel(np.asarray(y, dtype=float))
    resid = y_a - np.polynomial.polynomial.polyval(
        np.ravel(np.asarray(r, dtype=float)), coefficients
    )
    return float(1.0 - np.sum(resid**2) / np.sum((y_a - y_a.mean()) ** 2))


def nondimensional(
    quantity: Quantity,
    value: object,
    dy: object,
    lam: float = catenary.LAMBDA_KG_M,
    g: float = catenary.G,
) -> np.ndarray:
    """A physical value (m, N or rad) in the fits' nondimensional units (inverse scaling)."""
    v = np.asarray(value, dtype=float)
    dy_a = np.asarray(dy, dtype=float)
    if quantity == "length":
        return v / dy_a
    if quantity == "tension":
        return v / (lam * dy_a) * (G_FIT / g)
    return np.degrees(v)
