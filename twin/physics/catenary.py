"""Static catenary of a tether between the winch point A and the UAV attachment B.

Geometry and sign conventions (the paper, eqs. 2-14, as settled in ARCHITECTURE.md):

* ``dx >= 0`` horizontal offset of B from A, ``dy`` height of B over A (may be negative),
  ``length`` the tether length L, all in metres; ``lam`` linear density (kg/m), ``g`` (m/s^2).
* catenary parameter ``a = H / (lam g)`` from ``sqrt(L^2 - dy^2) = 2 a sinh(dx / 2a)`` (eq. 4).
  With ``u = dx / 2a`` and ``w = atanh(dy / L)``: vertex abscissa ``x0 = dx/2 - a w``,
  ``T_A = H cosh(w - u)``, ``T_B = H cosh(w + u)``.
* ``alpha`` is the angle above horizontal of the tether leaving A toward B, ``beta`` the angle
  above horizontal of the tether arriving at B (tangent in the A -> B direction):
  ``alpha = atan(sinh(w - u))``, ``beta = atan(sinh(w + u))``. ``alpha < 0`` means the tether
  dips below A, toward the water.

Everything is vectorised: arguments broadcast against each other, results are arrays of the
broadcast shape. Bad elements raise :class:`CatenaryInputError` (a ``ValueError``) naming the
argument, the limit and where the bad elements are, never a silent NaN.

Numerics (why the code looks the way it does):

* ``L^2 - dx^2 - dy^2`` is formed in double-double arithmetic, so tethers within 1e-9 m of taut
  keep full relative accuracy in ``a`` (the plain difference would lose ~7 digits).
* ``sinh(u)/u = rho`` is inverted on ``ln(sinh(u)/u) = ln(rho)``, which is convex in ``u`` and
  never overflows; a tabulated first guess (good to ~1e-9) and one Newton step give full
  precision (``inverse_ln_sinhc(t, newton_steps=1)``).
* Tensions use ``T = (lam g / 2) (L coth(u) +- dy)``, which is exact algebra on the forms above
  and stays finite for the vertical hang (``dx -> 0``, ``u -> inf``) and for huge ``a``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twin.physics.constants import G

LAMBDA_KG_M = 0.042
"""The paper's tether linear density (kg/m)."""

_LN2 = float(np.log(2.0))
# ln(sinh u / u) = sum c_k u^(2k), c_k = 2^(2k) B_2k / (2k (2k)!), highest power first.
_LNSINHC_SERIES = np.array(
    [
        -1.1402575602296091433e-11,
        1.250435917600499603e-10,
        -1.3884130493737299423e-9,
        1.5661391322766984143e-8,
        -1.8036702340053310071e-7,
        2.1377799155576933355e-6,
        -0.000026455026455026455026,
        0.00035273368606701940035,
        -0.0055555555555555555556,
        0.16666666666666666667,
    ]
)
_LNSINHC_DSERIES = _LNSINHC_SERIES * np.arange(2 * len(_LNSINHC_SERIES), 0, -2)
_SERIES_MAX_U = 0.5
_SPLIT = 134217729.0  # 2^27 + 1, Veltkamp splitting constant for float64


class CatenaryInputError(ValueError):
    """Bad input to a catenary function.

    ``argument`` names the offending argument, ``limit`` states what it must satisfy,
    ``indices`` lists the multi-indices (in the broadcast shape) of the bad elements.
    """

    def __init__(self, argument: str, limit: str, indices: np.ndarray, values: np.ndarray):
        self.argument = argument
        self.limit = limit
        self.indices = indices
        self.values = values
        where = ", ".join(str(tuple(int(i) for i in ix)) for ix in indices[:5])
        more = f" (and {len(indices) - 5} more)" if len(indices) > 5 else ""
        shown = ", ".join(f"{v:.10g}" for v in values[:5])
        super().__init__(
            f"{argument} must be {limit}: {len(indices)} bad element(s) at {where}{more}; "
            f"values {shown}"
        )


def _check(bad: np.ndarray, argument: str, limit: str, values: np.ndarray) -> None:
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))
        raise CatenaryInputError(argument, limit, idx, np.atleast_1d(values)[np.atleast_1d(bad)])


def _finite(name: str, value: object) -> np.ndarray:
    """``value`` as a float array, rejecting NaN and inf with the argument's name."""
    arr = np.asarray(value, dtype=float)
    _check(~np.isfinite(arr), name, "finite (not NaN or inf)", arr)
    return arr


def _weight(lam: object, g: object) -> np.ndarray:
    """lam * g (N/m), validated."""
    lam_a, g_a = _finite("lam", lam), _finite("g", g)
    _check(lam_a <= 0, "lam", "> 0 kg/m", lam_a)
    _check(g_a <= 0, "g", "> 0 m/s^2", g_a)
    return lam_a * g_a


def _geometry(dx: object, dy: object, length: object | None = None) -> list[np.ndarray]:
    """Validated, broadcast (dx, dy[, length]) arrays."""
    arrays = [_finite("dx", dx), _finite("dy", dy)]
    if length is not None:
        arrays.append(_finite("length", length))
    _check(arrays[0] < 0, "dx", ">= 0 m", arrays[0])
    return [np.asarray(a) for a in np.broadcast_arrays(*arrays)]


def _sq_dd(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """a*a as an unevaluated sum hi + lo, exact (Dekker)."""
    hi = a * a
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    lo = ((ah * ah - hi) + 2.0 * ah * al) + al * al
    return hi, lo


def _two_sum(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


def excess_sq(dx: np.ndarray, dy: np.ndarray, length: np.ndarray) -> np.ndarray:
    """L^2 - dx^2 - dy^2 (m^2), accurate to a few ulps of the result even near taut.

    The plain difference is used where it is already accurate to ~1e-13 (the common case);
    double-double arithmetic only where the tether is within 1 % of taut.
    """
    dx, dy, length = np.broadcast_arrays(dx, dy, length)
    l2 = length * length
    e = l2 - (dx * dx + dy * dy)
    near = np.abs(e) < 1e-2 * l2
    if near.any():
        x, y, ln = dx[near], dy[near], length[near]
        lh, ll = _sq_dd(ln)
        xh, xl = _sq_dd(x)
        yh, yl = _sq_dd(y)
        s1, t1 = _two_sum(lh, -xh)
        s2, t2 = _two_sum(s1, -yh)
        e = np.array(e)
        e[near] = s2 + (t1 + t2 + (ll - xl - yl))
    return e


def _ln_sinhc_parts(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ln(sinh u / u), its derivative coth u - 1/u) for u >= 0: series below 0.5, logs above."""
    small = u < _SERIES_MAX_U
    ul = np.maximum(u, _SERIES_MAX_U)
    e = np.exp(-2.0 * ul)
    f = ul - _LN2 - np.log(ul) + np.log1p(-e)
    df = (1.0 + e) / (1.0 - e) - 1.0 / ul
    if small.any():
        # The series only where it is needed: most tethers are far from taut.
        us = u[small]
        u2 = us * us
        f[small] = np.polyval(_LNSINHC_SERIES, u2) * u2
        df[small] = np.polyval(_LNSINHC_DSERIES, u2) * us
    return f, df


def ln_sinhc(u: object) -> np.ndarray:
    """ln(sinh(u)/u) for u >= 0, accurate in relative terms for all u, never overflows."""
    return _ln_sinhc_parts(np.atleast_1d(np.asarray(u, dtype=float)))[0].reshape(np.shape(u))


# First guess for inverting ln(sinh u / u) = t: q = u / sqrt(6 t) tabulated on a uniform grid
# of sqrt(t) in [0, sqrt(_T_TABLE_MAX)]. q is smooth there, so linear interpolation is good to
# ~1e-9 and one Newton step brings u to full precision; beyond, u - ln(2u) = t is the asymptote.
_T_TABLE_MAX = 40.0
_N_TABLE = 1 << 16


def _first_guess_table() -> tuple[np.ndarray, float]:
    s_grid = np.linspace(0.0, np.sqrt(_T_TABLE_MAX), _N_TABLE)[1:]
    t = s_grid * s_grid
    # Start from an upper bound of the root (sinh(u)/u >= 1 + u^2/6 and, for large u,
    # u = 2 ln(2 rho) + 2); Newton on the convex F then decreases monotonically onto it,
    # quadratically: within an ulp after 5 steps everywhere, so 8 (every process imports this).
    u = np.minimum(np.sqrt(6.0 * np.expm1(t)), 2.0 * (t + _LN2) + 2.0)
    for _ in range(8):
        f, df = _ln_sinhc_parts(u)
        u = u - (f - t) / df
    q = np.concatenate([[1.0], u / np.sqrt(6.0 * t)])
    return q, (_N_TABLE - 1) / np.sqrt(_T_TABLE_MAX)


_Q_TABLE, _INV_DS = _first_guess_table()
_SQRT6 = float(np.sqrt(6.0))


def inverse_ln_sinhc(t: object, newton_steps: int = 1) -> np.ndarray:
    """u >= 0 with ln(sinh(u)/u) = t, for t >= 0 (t = inf gives u = inf)."""
    shape = np.shape(t)
    t = np.asarray(t, dtype=float).ravel()
    finite = np.isfinite(t)
    tf = np.where(finite, t, 1.0)
    s = np.sqrt(tf)
    x = np.minimum(s * _INV_DS, _N_TABLE - 1.0001)
    i = x.astype(np.intp)
    frac = x - i
    q0 = _Q_TABLE[i]
    u = (q0 + frac * (_Q_TABLE[i + 1] - q0)) * (_SQRT6 * s)
    big = tf > _T_TABLE_MAX
    if big.any():
        tb = tf[big]
        u[big] = tb + _LN2 + np.log(tb + _LN2 + np.log(2.0 * tb))
    for _ in range(newton_steps):
        # Newton on a convex, increasing function converges quadratically from this guess.
        f, df = _ln_sinhc_parts(u)
        u = u - (f - tf) / np.where(tf > 0.0, df, 1.0)
    u = np.where(tf > 0.0, u, 0.0)
    return np.where(finite, u, np.inf).reshape(shape)


@dataclass(frozen=True)
class CatenaryState:
    """A static tether state; every field an array of the broadcast input shape.

    Lengths in m, tensions in N, angles in rad (``alpha`` at A, ``beta`` at B, see module doc).
    ``a`` is the catenary parameter (m): ``inf`` for a taut rigid tether, ``0`` for the vertical
    hang (``dx == 0``). ``x0`` is the vertex abscissa measured from A. ``horizontal_tension`` is
    ``H = lam g a``; ``vertical_a``/``vertical_b`` are the vertical tension components along
    the A -> B tangent at each end (``vertical_b - vertical_a = lam g L``).
    ``stretch`` is the elastic elongation (0 for the rigid model).
    """

    dx: np.ndarray
    dy: np.ndarray
    length: np.ndarray
    a: np.ndarray
    x0: np.ndarray
    tension_a: np.ndarray
    tension_b: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    horizontal_tension: np.ndarray
    vertical_a: np.ndarray
    vertical_b: np.ndarray
    taut: np.ndarray
    stretch: np.ndarray


def taut_length(dx: object, dy: object) -> np.ndarray:
    """Straight-line distance between A and B (m)."""
    return np.hypot(np.asarray(dx, dtype=float), np.asarray(dy, dtype=float))


def _gd(x: np.ndarray) -> np.ndarray:
    """Gudermannian atan(sinh x), without overflow."""
    return 2.0 * np.arctan(np.tanh(0.5 * x))


_BLOCK = 8192  # elements per pass: temporaries stay in cache, ~2x faster on large arrays


def _blockwise(core, *arrays: np.ndarray) -> list[np.ndarray]:
    """Apply ``core`` (1-D arrays in, tuple of 1-D arrays out) block by block.

    Arrays of size 1 are passed as they are (broadcast inside ``core``); the rest are
    broadcast to the common shape, flattened and sliced.
    """
    shape = np.broadcast_shapes(*(np.shape(a) for a in arrays))
    flat = [a.ravel() if a.size == 1 else np.broadcast_to(a, shape).ravel() for a in arrays]
    n = int(np.prod(shape))

    def part(i: int, j: int) -> list[np.ndarray]:
        return [f if f.size == 1 else f[i:j] for f in flat]

    if n <= _BLOCK:
        outs = [np.broadcast_to(o, (n,)) for o in core(*part(0, n))]
    else:
        first = core(*part(0, _BLOCK))
        outs = [np.empty(n, dtype=o.dtype) for o in first]
        for out, o in zip(outs, first, strict=True):
            out[:_BLOCK] = o
        for i in range(_BLOCK, n, _BLOCK):
            for out, o in zip(outs, core(*part(i, i + _BLOCK)), strict=True):
                out[i : i + _BLOCK] = o
    return [np.array(o).reshape(shape) for o in outs]


def _solve_core(dx: np.ndarray, dy: np.ndarray, length: np.ndarray, e: np.ndarray, wg):
    """Rigid catenary on 1-D arrays, ``e = max(L^2 - dx^2 - dy^2, 0)`` given (no validation)."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        vertical = dx == 0.0
        delta = e / (dx * (np.sqrt(e + dx * dx) + dx))  # sinh(u)/u - 1
        u = inverse_ln_sinhc(np.log1p(np.where(vertical, np.inf, delta)))
        taut = (e == 0.0) & ~vertical
        # coth(u) - 1 without cancellation: 2 / expm1(2u).
        coth_m1 = 2.0 / np.expm1(2.0 * u)
        tension_a = 0.5 * wg * ((length - dy) + length * coth_m1)
        tension_b = 0.5 * wg * ((length + dy) + length * coth_m1)
        a = np.where(vertical, 0.0, dx / (2.0 * u))
        # atanh(dy/L), written to keep precision when |dy| -> L.
        w = np.where(length > 0, 0.5 * np.log1p(2.0 * dy / (length - dy)), 0.0)
        x0 = np.where(vertical, 0.0, a * (u - w))
        alpha = _gd(w - u)
        beta = _gd(w + u)
        straight_up = vertical & (e == 0.0)
        if straight_up.any():
            # Straight vertical tether: w and u are both infinite; it points from A to B.
            chord = np.where(dy >= 0, 0.5 * np.pi, -0.5 * np.pi)
            alpha = np.where(straight_up, chord, alpha)
            beta = np.where(straight_up, chord, beta)
        if taut.any():
            # The taut limit (dx > 0): infinite a and tensions, straight-line angles.
            chord = np.arctan2(dy, dx)
            alpha = np.where(taut, chord, alpha)
            beta = np.where(taut, chord, beta)
            x0 = np.where(taut, np.where(dy > 0, -np.inf, np.inf), x0)
        return a, x0, tension_a, tension_b, alpha, beta, taut


def _state(dx, dy, length, wg, a, x0, t_a, t_b, alpha, beta, taut, stretch=None) -> CatenaryState:
    return CatenaryState(
        dx=dx,
        dy=dy,
        length=length,
        a=a,
        x0=x0,
        tension_a=t_a,
        tension_b=t_b,
        alpha=alpha,
        beta=beta,
        horizontal_tension=wg * a,
        vertical_a=t_a * np.sin(alpha),
        vertical_b=t_b * np.sin(beta),
        taut=taut,
        stretch=np.zeros_like(a) if stretch is None else stretch,
    )


def _checked_excess(dx: np.ndarray, dy: np.ndarray, length: np.ndarray) -> np.ndarray:
    e = excess_sq(dx, dy, length)
    _check(
        (e < -_TAUT_RTOL * length * length) | (length < 0),
        "length",
        ">= the taut length sqrt(dx^2 + dy^2) (rigid tether; solve_elastic goes past taut)",
        length,
    )
    return np.maximum(e, 0.0)


_TAUT_RTOL = 8.0 * np.finfo(float).eps  # L^2 this close below dx^2 + dy^2 counts as taut


def solve(
    dx: object, dy: object, length: object, lam: object = LAMBDA_KG_M, g: object = G
) -> CatenaryState:
    """Rigid static catenary through A and B with the given length.

    Raises :class:`CatenaryInputError` for NaN/inf, ``dx < 0``, ``lam <= 0``, ``g <= 0`` or a
    length below the taut length ``sqrt(dx^2 + dy^2)``. A length equal to the taut length is
    the taut limit: ``taut`` is True and ``a``/tensions are ``inf`` (for ``dx > 0``). For
    ``dx == 0`` the tether hangs vertically in two straight strands (``a == 0``).
    """
    wg = _weight(lam, g)
    dx, dy, length = _geometry(dx, dy, length)
    e = _checked_excess(dx, dy, length)
    outs = _blockwise(_solve_core, dx, dy, length, e, wg)
    return _state(dx, dy, length, np.broadcast_to(wg, dx.shape), *outs)


# --- characteristic lengths -------------------------------------------------------------

_U_CRIT = 1.1996786402577337
"""Root of u tanh(u) = 1: the minimum-tension catenary of a level span (dy = 0); tested against
mpmath. A literal, so that importing this module does not import scipy (a service starts ~1 s of
CPU sooner)."""


def _ln_cosh(u: np.ndarray) -> np.ndarray:
    return np.abs(u) - _LN2 + np.log1p(np.exp(-2.0 * np.abs(u)))


def _root(f, lo: np.ndarray, hi: np.ndarray, args: tuple = ()) -> np.ndarray:
    """Vectorised bracketed root (Chandrupatla), to a few ulps; raises if a bracket is bad."""
    from scipy.optimize import elementwise  # here: scipy costs ~1 s of CPU to import

    res = elementwise.find_root(f, (lo, hi), args=args)
    if not np.all(res.success):
        raise ArithmeticError(f"root finding failed for {np.sum(~res.success)} element(s)")
    return res.x


def _slack_from_length(dx: np.ndarray, length: np.ndarray) -> np.ndarray:
    """Height dy at which a tether of this length has its vertex at A (alpha = 0), dx > 0.

    Eq. 13: L = a sinh(dx/a); then dy = a (cosh(dx/a) - 1) = dx (z/2) exp(2 F(z/2)), z = dx/a.
    """
    z = inverse_ln_sinhc(np.log(length / dx))
    return dx * 0.5 * z * np.exp(2.0 * ln_sinhc(0.5 * z))


def _slack_core(dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray]:
    """Slack length for dx > 0, dy > 0: solve ln y + 2 F(y) = ln(dy/dx) for y = dx/2a."""
    big_l = np.log(dy / dx)

    def f(eta, big_l):
        y = np.exp(eta)
        return eta + 2.0 * ln_sinhc(y) - big_l

    # Brackets from 0 <= F(y) <= min(y, y^2/6): root y in [lower, dy/dx].
    lower = np.where(
        big_l >= 4.0, np.log(np.maximum(big_l, 4.0) / 4.0), big_l - 2.0 * np.exp(big_l)
    )
    eta = _root(f, lower, big_l + 1e-12 * np.abs(big_l) + 1e-300, args=(big_l,))
    z = 2.0 * np.exp(eta)
    return (dx * np.exp(ln_sinhc(z)),)


def slack_length(dx: object, dy: object) -> np.ndarray:
    """Tether length (m) whose lower end leaves A horizontally (alpha = 0, vertex at A).

    Longer tethers dip below the winch point toward the water. Needs dy > 0 (B above A);
    for dx == 0 it is the taut length dy.
    """
    dx, dy = _geometry(dx, dy)
    _check(dy <= 0, "dy", "> 0 m (the slack length needs B above A)", dy)
    vertical = dx == 0.0
    dxs = np.where(vertical, 1.0, dx)
    (length,) = _blockwise(_slack_core, dxs, dy)
    return np.where(vertical, dy, length)


def _min_tension_core(dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray]:
    """u = dx/2a at the minimum of T_B over L: r^2 = u^3 / (sinh^3 u (u sinh u - cosh u))."""
    two_ln_r = 2.0 * (np.log(dx) - np.log(np.abs(dy)))

    def m(u, two_ln_r):
        return -3.0 * ln_sinhc(u) - _ln_cosh(u) - np.log(u * np.tanh(u) - 1.0) - two_ln_r

    lo = np.full_like(dx, _U_CRIT * (1.0 + 1e-14))
    hi = np.full_like(dx, 400.0)
    at_crit = m(lo, two_ln_r) <= 0.0  # dy -> 0: the level-span optimum
    u = np.full_like(dx, _U_CRIT)
    if (~at_crit).any():
        u[~at_crit] = _root(m, lo[~at_crit], hi[~at_crit], args=(two_ln_r[~at_crit],))
    return (np.hypot(dx * np.exp(ln_sinhc(u)), dy),)


def min_tension_length(
    dx: object, dy: object, lam: object = LAMBDA_KG_M, g: object = G
) -> np.ndarray:
    """Tether length (m) minimising the tension at the UAV, T_B (the continuous optimum).

    Found from dT_B/dL = 0 in closed form in u = dx/2a, so it is exact to rounding (a
    minimiser over L would only reach sqrt(eps)). Independent of lam and g, which are
    validated for symmetry with the other functions.
    """
    _weight(lam, g)
    dx, dy = _geometry(dx, dy)
    vertical = dx == 0.0
    level = dy == 0.0
    (length,) = _blockwise(_min_tension_core, np.where(vertical, 1.0, dx), np.where(level, 1.0, dy))
    level_length = dx * np.exp(ln_sinhc(np.full_like(dx, _U_CRIT)))
    return np.where(vertical, np.abs(dy), np.where(level, level_length, length))


def _tension_b_core(dx: np.ndarray, dy: np.ndarray, length: np.ndarray, wg) -> np.ndarray:
    """T_B (N) without validation; a length at or below taut gives the taut limit (inf)."""
    e = np.maximum(excess_sq(dx, dy, length), 0.0)
    return _solve_core(dx, dy, length, e, wg)[3]


_HUGE_N = 1e300  # stands in for the infinite taut tension inside root brackets


def _down_heave(dx, dy, length, target_n, wg):
    """Downward heave d >= 0 of A at which T_B reaches target_n, the length held (m)."""
    d_max = np.sqrt(np.maximum(excess_sq(dx, np.zeros_like(dx), length), 0.0)) - dy

    wg = np.broadcast_to(wg, dx.shape)

    def f(d, dx, dy, length, target_n, wg):
        t = _tension_b_core(dx, dy + d, length, wg)
        return np.minimum(t, _HUGE_N) - target_n

    over = f(np.zeros_like(dx), dx, dy, length, target_n, wg) >= 0.0
    d = np.zeros_like(dx)
    ok = ~over & (d_max > 0.0)
    if ok.any():
        d[ok] = _root(
            f,
            np.zeros_like(dx[ok]),
            d_max[ok],
            args=(dx[ok], dy[ok], length[ok], target_n[ok], wg[ok]),
        )
    return d


def _slack_tension(dx, dy, wg):
    length = slack_length(dx, dy)
    return _tension_b_core(dx, dy, length, wg), length


def heave_tolerance(
    dx: object,
    dy: object,
    length: object,
    limit: object,
    lam: object = LAMBDA_KG_M,
    g: object = G,
) -> tuple[np.ndarray, np.ndarray]:
    """Heave of the winch point A the tether tolerates with its length held: (up, down) in m.

    ``up``: rise of A until the tether reaches the slack condition (alpha = 0); negative when
    the tether is already longer than slack. ``down``: fall of A until T_B reaches
    ``(1 + limit)`` times the slack-length tension at the nominal position; 0 when the
    tension is already past it. ``limit`` is a fraction (0.05 for 5 %). Needs dx > 0, dy > 0.
    """
    wg = _weight(lam, g)
    limit = _finite("limit", limit)
    _check(limit <= 0, "limit", "> 0 (a fraction: 0.05 for 5 %)", limit)
    dx, dy, length, limit = (
        np.asarray(a) for a in np.broadcast_arrays(*_geometry(dx, dy, length), limit)
    )
    _check(dx <= 0, "dx", "> 0 m for heave tolerance", dx)
    _check(dy <= 0, "dy", "> 0 m for heave tolerance", dy)
    _checked_excess(dx, dy, length)
    t_slack, _ = _slack_tension(dx, dy, wg)
    up = np.asarray(dy - _slack_from_length(dx, length))
    down = _down_heave(dx, dy, length, (1.0 + limit) * t_slack, wg)
    return up, down


def robust_length(
    dx: object, dy: object, limit: object, lam: object = LAMBDA_KG_M, g: object = G
) -> np.ndarray:
    """Heave-robust tether length L_rob (m): equal heave tolerance up and down.

    Up to the slack condition, down to ``(1 + limit)`` times the slack tension at the nominal
    position (the paper's Sec. II.B shooting method, solved as a root, not on a grid).
    Lies between the taut and the slack length. dx == 0 gives the taut length.
    """
    wg = _weight(lam, g)
    limit = _finite("limit", limit)
    _check(limit <= 0, "limit", "> 0 (a fraction: 0.05 for 5 %)", limit)
    dx, dy, limit = (np.asarray(a) for a in np.broadcast_arrays(*_geometry(dx, dy), limit))
    _check(dy <= 0, "dy", "> 0 m (B above A)", dy)
    vertical = dx == 0.0
    dxs = np.where(vertical, 1.0, dx)
    t_slack, l_slack = _slack_tension(dxs, dy, wg)
    target = (1.0 + limit) * t_slack
    wg_full = np.broadcast_to(wg, dxs.shape)

    def balance(length, dx, dy, target, wg):
        return (dy - _slack_from_length(dx, length)) - _down_heave(dx, dy, length, target, wg)

    lo = np.hypot(dxs, dy)
    length = (
        _root(balance, lo, np.maximum(l_slack, lo), args=(dxs, dy, target, wg_full))
        if dxs.size
        else lo
    )
    return np.where(vertical, dy, length)
