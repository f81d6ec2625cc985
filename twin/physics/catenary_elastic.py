"""The elastic catenary (axial stiffness EA) and the line's shape: the inextensible solver's
equations with the line's stretch, vectorised or on plain floats (:data:`SCALAR`) for
per-tick paths. Frame and conventions as :mod:`twin.physics.catenary`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.physics.catenary import (
    LAMBDA_KG_M,
    CatenaryInputError,
    CatenaryState,
    _check,
    _finite,
    _geometry,
    _weight,
    solve,
)
from twin.physics.constants import G

# --- elastic tether -------------------------------------------------------------------


@dataclass(frozen=True)
class _Ops:
    """The few functions the elastic equations need, for arrays or for plain floats.

    One set of equations serves the vectorised solver and the per-tick scalar one (where
    numpy's per-call overhead would cost ~20x).
    """

    hypot: object
    asinh: object
    select: object
    maximum: object


_NP = _Ops(np.hypot, np.arcsinh, np.where, np.maximum)
_MATH = _Ops(math.hypot, math.asinh, lambda c, a, b: a if c else b, max)
SCALAR = _MATH
"""Pass as ``ops`` to evaluate on plain floats (per-tick paths)."""


def _asinh_diff(q, p, hq, hp, ops: _Ops = _NP):
    """asinh(q) - asinh(p) without cancellation when q and p are close and of one sign.

    hq, hp = hypot(1, q), hypot(1, p): every caller needs them too, so it passes them.
    """
    den = q * hp + p * hq
    same = ops.asinh((q - p) * (q + p) / ops.select(den != 0.0, den, 1.0))
    return ops.select(p * q > 0.0, same, ops.asinh(q) - ops.asinh(p))


def _sqrt_diff(q, p, hq, hp):
    """sqrt(1 + q^2) - sqrt(1 + p^2), divided by (q - p): (q + p) / (hq + hp), with
    hq, hp = hypot(1, q), hypot(1, p)."""
    return (q + p) / (hq + hp)


def _elastic_point(s, h, v, w, ea, ops: _Ops = _NP):
    """Position (x, z) relative to A at unstretched arc length s (Irvine's elastic catenary)."""
    p = v / h
    q = (v + w * s) / h
    hq, hp = ops.hypot(1.0, q), ops.hypot(1.0, p)
    x = h * s / ea + (h / w) * _asinh_diff(q, p, hq, hp, ops)
    z = (v * s + 0.5 * w * s * s) / ea + s * _sqrt_diff(q, p, hq, hp)
    return x, z


def _elastic_newton(h, v, dx, dy, length, ea, w, ops: _Ops):
    """One Newton step on (H, V_A): residuals of the end point and their Jacobian."""
    big_w = w * length
    p, q = v / h, (v + big_w) / h
    hp, hq = ops.hypot(1.0, p), ops.hypot(1.0, q)
    d_asinh = _asinh_diff(q, p, hq, hp, ops)
    f1 = h * length / ea + (h / w) * d_asinh - dx
    f2 = (v * length + 0.5 * big_w * length) / ea + length * _sqrt_diff(q, p, hq, hp) - dy
    j11 = length / ea + (d_asinh - q / hq + p / hp) / w
    j12 = (1.0 / hq - 1.0 / hp) / w
    j22 = (q / hq - p / hp) / w + length / ea
    det = j11 * j22 - j12 * j12
    dh = (f1 * j22 - f2 * j12) / det
    dv = (j11 * f2 - j12 * f1) / det
    # Keep H positive: never shrink it by more than 10x in one step.
    h_new = ops.maximum(h - dh, 0.1 * h)
    v_new = v - dv
    converged = (abs(h_new - h) <= 1e-14 * h + 1e-300) & (abs(dv) <= 1e-14 * (abs(v) + big_w))
    return h_new, v_new, converged


_MAX_NEWTON = 100


def _elastic_core(dx, dy, length, ea, w, h0, v0):
    """Newton on (H, V_A) for the elastic catenary ending at (dx, dy); 1-D arrays."""
    h, v = h0.copy(), v0.copy()
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        for _ in range(_MAX_NEWTON):
            h, v, converged = _elastic_newton(h, v, dx, dy, length, ea, w, _NP)
            if np.all(converged):
                break
    return h, v


def elastic_hv(
    dx: float, dy: float, length: float, ea: float, w: float, h0: float, v0: float
) -> tuple[float, float]:
    """(H, V_A) in N of the elastic catenary, plain floats, from a guess (h0, v0) in N.

    The per-tick path of the winch plant (~20 us with a warm start); no validation: the
    caller passes dx > 0, length > 0, ea > 0 and w = lam g > 0. Raises ArithmeticError if
    Newton does not converge.
    """
    h, v = max(h0, 1e-9 * w * length), v0
    for _ in range(_MAX_NEWTON):
        h, v, converged = _elastic_newton(h, v, dx, dy, length, ea, w, _MATH)
        if converged:
            return h, v
    raise ArithmeticError(f"elastic catenary did not converge at dx={dx}, dy={dy}, L={length}")


def elastic_point(s: float, h: float, v: float, ea: float, w: float) -> tuple[float, float]:
    """(x, z) in m relative to A at unstretched arc length s (m), plain floats."""
    return _elastic_point(s, h, v, w, ea, _MATH)


def elastic_points(
    h: float, v: float, length: float, ea: float, w: float, n: int
) -> list[tuple[float, float]]:
    """n points (x, z) relative to A, equally spaced in unstretched arc length (plain floats)."""
    step = length / (n - 1)
    return [_elastic_point(i * step, h, v, w, ea, _MATH) for i in range(n)]


def elastic_stretch(h, v, length, ea, w, ops: _Ops = _NP):
    """Elongation (m) = (1/EA) * integral of the tension over the unstretched length.

    Arrays, or plain floats with ``ops=SCALAR``.
    """
    vb = v + w * length
    t_a, t_b = ops.hypot(h, v), ops.hypot(h, vb)
    q, p = vb / h, v / h
    d_asinh = _asinh_diff(q, p, ops.hypot(1.0, q), ops.hypot(1.0, p), ops)
    return (vb * t_b - v * t_a + h * h * d_asinh) / (2.0 * w) / ea


def solve_elastic(
    dx: object,
    dy: object,
    length: object,
    ea: object,
    lam: object = LAMBDA_KG_M,
    g: object = G,
    guess: tuple[object, object] | None = None,
) -> CatenaryState:
    """Elastic static catenary: ``length`` unstretched (m), axial stiffness ``ea`` (N).

    Finite tension at and past the taut length (the tether stretches); converges to
    :func:`solve` as ``ea -> inf``. ``taut`` is True where the chord is at least the
    unstretched length. ``stretch`` is the elongation (m). ``a = H / (lam g)`` and ``x0`` is
    the abscissa of the vertex (zero-slope point, possibly outside the span). A horizontal
    offset below 1 um is treated as 1 um (the vertical limit is degenerate in H).
    ``guess`` = (H, V_A) in N, e.g. the previous time step's, skips the rigid first guess.
    """
    wg = _weight(lam, g)
    ea_a = _finite("ea", ea)
    _check(ea_a <= 0, "ea", "> 0 N", ea_a)
    dx, dy, length = _geometry(dx, dy, length)
    _check(length <= 0, "length", "> 0 m", length)
    dx, dy, length, ea_b, w = (
        np.asarray(a, dtype=float) for a in np.broadcast_arrays(dx, dy, length, ea_a, wg)
    )
    dxs = np.maximum(dx, 1e-6)
    chord = np.hypot(dxs, dy)
    if guess is not None:
        h0, v0 = (np.broadcast_to(np.asarray(x, dtype=float), dx.shape) for x in guess)
        h0 = np.maximum(h0, 1e-9 * w * length)
    else:
        # First guess: the rigid catenary a little longer than the chord, or a stretched line.
        rigid = solve(dxs, dy, np.maximum(length, chord * (1.0 + 1e-4)), lam, g)
        t_line = ea_b * np.maximum(chord / length - 1.0, 0.0)
        h0 = np.maximum(rigid.horizontal_tension, t_line * dxs / chord)
        v0 = np.where(
            t_line * dxs / chord > rigid.horizontal_tension,
            t_line * dy / chord - 0.5 * w * length,
            rigid.vertical_a,
        )
    h, v = (
        arr.reshape(dx.shape)
        for arr in _elastic_core(
            dxs.ravel(), dy.ravel(), length.ravel(), ea_b.ravel(), w.ravel(), h0.ravel(), v0.ravel()
        )
    )
    vb = v + w * length
    t_a, t_b = np.hypot(h, v), np.hypot(h, vb)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        x_vertex, _ = _elastic_point(-v / w, h, v, w, ea_b)
    # Elongation = (1/EA) * integral of T over the unstretched length.
    stretch = elastic_stretch(h, v, length, ea_b, w)
    return CatenaryState(
        dx=dx,
        dy=dy,
        length=length,
        a=h / w,
        x0=x_vertex,
        tension_a=t_a,
        tension_b=t_b,
        alpha=np.arctan2(v, h),
        beta=np.arctan2(vb, h),
        horizontal_tension=h,
        vertical_a=v,
        vertical_b=vb,
        taut=chord >= length,
        stretch=stretch,
    )


def shape(
    dx: object,
    dy: object,
    length: object,
    n: int = 50,
    lam: object = LAMBDA_KG_M,
    g: object = G,
    ea: object | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Points along the tether and its lowest point, in the vertical plane through A and B.

    Returns ``(points, lowest)``: ``points`` has shape ``(..., n, 2)`` holding (x, z) in m
    relative to A (x toward B, z up), equally spaced in unstretched arc length from A to B;
    ``lowest`` has shape ``(..., 2)``. Rigid model unless ``ea`` (N) is given.
    """
    if n < 2:
        raise CatenaryInputError("n", ">= 2 points", np.array([[0]]), np.array([float(n)]))
    state = (
        solve(dx, dy, length, lam, g) if ea is None else solve_elastic(dx, dy, length, ea, lam, g)
    )
    w = _weight(lam, g) * np.ones_like(state.dx)
    ea_b = np.full_like(state.dx, np.inf) if ea is None else np.broadcast_to(ea, state.dx.shape)
    straight = ~np.isfinite(state.horizontal_tension)
    # The vertical hang has H = 0: a tiny H gives its two-strand limit without special cases.
    h = np.where(straight, 1.0, np.maximum(state.horizontal_tension, 1e-280))
    v = np.where(straight, 0.0, state.vertical_a)
    frac = np.linspace(0.0, 1.0, n)
    s = state.length[..., None] * frac
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        x, z = _elastic_point(s, h[..., None], v[..., None], w[..., None], ea_b[..., None])
        xl, zl = _elastic_point(np.clip(-v / w, 0.0, state.length), h, v, w, ea_b)
    x = np.where(straight[..., None], frac * state.dx[..., None], x)
    z = np.where(straight[..., None], frac * state.dy[..., None], z)
    low_straight = np.where(state.dy >= 0, 0.0, 1.0)
    xl = np.where(straight, low_straight * state.dx, xl)
    zl = np.where(straight, low_straight * state.dy, zl)
    return np.stack([x, z], axis=-1), np.stack([xl, zl], axis=-1)
