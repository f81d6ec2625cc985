"""The tether drag's RK4 kernel (``twin.physics.tether_drag``), compiled.

Plain floats in, a filled table out, compiled by numba (``_kernels.jit``, cached on disk):
~15x faster per shot than CPython, with the same IEEE operations in the same order (no
fast-math), so the results are the Python function's (``integrate.py_func``) bit for bit.
"""

from __future__ import annotations

import math

from twin.physics._kernels import hypot, jit

MIN_HEIGHT_M = 1.0
"""Below this height the power law uses this height (as ``wind.power_law_speed``); a
compile-time constant to numba."""


@jit
def _rhs(z, tx, ty, tz, ea, k, w, wx, wy, wz, zs, ex, low):
    """(dr/ds, dT/ds, d(stretch)/ds) as 7 floats at height z (m), tension (tx, ty, tz) N.

    ea, k, w: the :class:`DragLine`'s; (wx, wy, wz): the wind (m/s) at the station height
    zs (m); ex: the shear exponent; low: MIN_HEIGHT_M / zs.
    """
    tn = math.sqrt(tx * tx + ty * ty + tz * tz)
    e = 1.0 + tn / ea
    kx, ky, kz = tx / tn, ty / tn, tz / tn
    f = (z / zs if z > MIN_HEIGHT_M else low) ** ex
    ux, uy, uz = f * wx, f * wy, f * wz
    ut = ux * kx + uy * ky + uz * kz
    nx, ny, nz = ux - ut * kx, uy - ut * ky, uz - ut * kz
    c = k * e * math.sqrt(nx * nx + ny * ny + nz * nz)
    return e * kx, e * ky, e * kz, -c * nx, -c * ny, w - c * nz, tn / ea


@jit
def integrate(x, y, z, tx, ty, tz, h, ea, k, w, wx, wy, wz, zs, ex, low, out):
    """RK4 from (x, y, z) with tension (tx, ty, tz), steps of h (m) of unstretched length:
    fills out (steps + 1, 9) with each node's position, dr/ds and T; returns the stretch (m).
    """
    h2, h6 = 0.5 * h, h / 6.0
    st = 0.0
    for i in range(out.shape[0] - 1):
        ax, ay, az, fx, fy, fz, s1 = _rhs(z, tx, ty, tz, ea, k, w, wx, wy, wz, zs, ex, low)
        out[i, 0], out[i, 1], out[i, 2] = x, y, z
        out[i, 3], out[i, 4], out[i, 5] = ax, ay, az
        out[i, 6], out[i, 7], out[i, 8] = tx, ty, tz
        bx, by, bz, gx, gy, gz, s2 = _rhs(
            z + h2 * az, tx + h2 * fx, ty + h2 * fy, tz + h2 * fz, ea, k, w, wx, wy, wz, zs, ex, low
        )
        cx, cy, cz, px, py, pz, s3 = _rhs(
            z + h2 * bz, tx + h2 * gx, ty + h2 * gy, tz + h2 * gz, ea, k, w, wx, wy, wz, zs, ex, low
        )
        dx, dy, dz, qx, qy, qz, s4 = _rhs(
            z + h * cz, tx + h * px, ty + h * py, tz + h * pz, ea, k, w, wx, wy, wz, zs, ex, low
        )
        x += h6 * (ax + 2.0 * (bx + cx) + dx)
        y += h6 * (ay + 2.0 * (by + cy) + dy)
        z += h6 * (az + 2.0 * (bz + cz) + dz)
        tx += h6 * (fx + 2.0 * (gx + px) + qx)
        ty += h6 * (fy + 2.0 * (gy + py) + qy)
        tz += h6 * (fz + 2.0 * (gz + pz) + qz)
        st += h6 * (s1 + 2.0 * (s2 + s3) + s4)
    n = out.shape[0] - 1
    ax, ay, az = _rhs(z, tx, ty, tz, ea, k, w, wx, wy, wz, zs, ex, low)[:3]
    out[n, 0], out[n, 1], out[n, 2] = x, y, z
    out[n, 3], out[n, 4], out[n, 5] = ax, ay, az
    out[n, 6], out[n, 7], out[n, 8] = tx, ty, tz
    return st


TOL_M = 1e-8
"""End-point miss (m) at which Newton stops: 4e-5 N of axial tension at EA / L = 3.5 kN/m."""
MAX_ITER = 40
MAX_HALVINGS = 12
CONVERGED, FIRST_SHOT_FAILED, SHOT_FAILED, NOT_CONVERGED = 0, 1, 2, 3
""":func:`newton`'s outcomes: the first shot's failure is the caller's to handle (a new
start); a failed shot of the Jacobian, or no convergence, ends the solve."""


@jit
def _shot(x, y, z, tx, ty, tz, h, ea, k, w, wx, wy, wz, zs, ex, low, out):
    """:func:`integrate`, or NaN where it failed: a zero tension on the way, or an end (or
    stretch) not finite (a tension blown up)."""
    try:
        st = integrate(x, y, z, tx, ty, tz, h, ea, k, w, wx, wy, wz, zs, ex, low, out)
    except Exception:  # ZeroDivisionError: numba raises it as CPython would
        return math.nan
    n = out.shape[0] - 1
    if not math.isfinite(out[n, 0] + out[n, 1] + out[n, 2] + st):
        return math.nan
    return st


@jit
def _miss(out, bx, by, bz, two):
    """Distance (m) of the table's end from B; ``two`` an argument, as CPython's ``x**2``
    is libm's pow (LLVM would fold a literal 2.0 into x * x, not always the same)."""
    n = out.shape[0] - 1
    return math.sqrt((out[n, 0] - bx) ** two + (out[n, 1] - by) ** two + (out[n, 2] - bz) ** two)


@jit
def newton(
    ax,
    ay,
    az,
    bx,
    by,
    bz,
    length,
    steps,
    ea,
    k,
    w,
    wx,
    wy,
    wz,
    zs,
    ex,
    low,
    two,
    t,
    jac,
    has_jac,
    out,
    trial,
):
    """Damped chord Newton on T_A (N) for the line from A to B (m) of unstretched length (m):
    the end of the shot from A on B to TOL_M.

    t (3,): T_A in, the solution's out; jac (9,): d(end)/d(T_A) row-major (m/N), used if
    has_jac, out as the solution's; out (steps + 1, 9): the converged shot's table; trial:
    scratch of its shape. Returns (outcome, stretch m, whether jac holds a Jacobian). Each
    step as ``tether_drag``'s Python did it, operation for operation: sums from 0.0 as
    CPython's ``sum``, Cramer's rule, Broyden's update; a Jacobian by forward differences
    where there is none, refreshed when an old one leads nowhere or progresses slowly.
    """
    h = length / steps
    n = out.shape[0] - 1
    t0, t1, t2 = t[0], t[1], t[2]
    st = _shot(ax, ay, az, t0, t1, t2, h, ea, k, w, wx, wy, wz, zs, ex, low, out)
    if math.isnan(st):
        return FIRST_SHOT_FAILED, st, has_jac
    size, fresh = _miss(out, bx, by, bz, two), False
    for _ in range(MAX_ITER):
        if size <= TOL_M:
            t[0], t[1], t[2] = t0, t1, t2
            return CONVERGED, st, has_jac
        e0, e1, e2 = out[n, 0], out[n, 1], out[n, 2]
        if not has_jac:
            d = 1e-7 * (math.sqrt(0.0 + t0 * t0 + t1 * t1 + t2 * t2) + w * length)
            for j in range(3):
                m0 = t0 + (d if j == 0 else 0.0)
                m1 = t1 + (d if j == 1 else 0.0)
                m2 = t2 + (d if j == 2 else 0.0)
                s2 = _shot(ax, ay, az, m0, m1, m2, h, ea, k, w, wx, wy, wz, zs, ex, low, trial)
                if math.isnan(s2):
                    return SHOT_FAILED, s2, False
                jac[j] = (trial[n, 0] - e0) / d
                jac[3 + j] = (trial[n, 1] - e1) / d
                jac[6 + j] = (trial[n, 2] - e2) / d
            has_jac, fresh = True, True
        # The step: jac x = end - B by Cramer's rule.
        r0, r1, r2 = e0 - bx, e1 - by, e2 - bz
        a, b, c, d, e, f, g, hh, i = (
            jac[0],
            jac[1],
            jac[2],
            jac[3],
            jac[4],
            jac[5],
            jac[6],
            jac[7],
            jac[8],
        )
        c0, c1, c2 = e * i - f * hh, f * g - d * i, d * hh - e * g
        det = a * c0 + b * c1 + c * c2
        x0 = (0.0 + c0 * r0 + (c * hh - b * i) * r1 + (b * f - c * e) * r2) / det
        x1 = (0.0 + c1 * r0 + (a * i - c * g) * r1 + (c * d - a * f) * r2) / det
        x2 = (0.0 + c2 * r0 + (b * g - a * hh) * r1 + (a * e - b * d) * r2) / det
        # Halved until the miss shrinks.
        scale, found = 1.0, False
        for _ in range(MAX_HALVINGS):
            q0, q1, q2 = t0 - scale * x0, t1 - scale * x1, t2 - scale * x2
            s2 = _shot(ax, ay, az, q0, q1, q2, h, ea, k, w, wx, wy, wz, zs, ex, low, trial)
            if not math.isnan(s2):
                size2 = _miss(trial, bx, by, bz, two)
                if size2 < size:
                    found = True
                    break
            scale *= 0.5
        if not found:
            if fresh:
                break
            has_jac = False  # an old Jacobian led nowhere: refresh it and try again
            continue
        # Slow progress on an old Jacobian: refresh it for the next step; else update it.
        if size2 > 0.25 * size and not fresh:
            has_jac = False
        else:
            d0, d1, d2 = q0 - t0, q1 - t1, q2 - t2
            dd = d0 * d0 + d1 * d1 + d2 * d2
            if dd != 0.0:
                f0 = trial[n, 0] - e0 - (0.0 + jac[0] * d0 + jac[1] * d1 + jac[2] * d2)
                f1 = trial[n, 1] - e1 - (0.0 + jac[3] * d0 + jac[4] * d1 + jac[5] * d2)
                f2 = trial[n, 2] - e2 - (0.0 + jac[6] * d0 + jac[7] * d1 + jac[8] * d2)
                for j, dj in enumerate((d0, d1, d2)):
                    jac[j] = jac[j] + f0 * dj / dd
                    jac[3 + j] = jac[3 + j] + f1 * dj / dd
                    jac[6 + j] = jac[6 + j] + f2 * dj / dd
        t0, t1, t2, st, size, fresh = q0, q1, q2, s2, size2, False
        out[:, :] = trial
    return NOT_CONVERGED, st, has_jac


@jit
def hermite(table, step, s, two):
    """Position (m) at unstretched arc length s (m) of a shot's table (node spacing step m):
    cubic Hermite between its RK4 nodes; ``two`` as in :func:`_miss` (CPython's ``x**2``)."""
    n = table.shape[0] - 1
    i = min(max(int(s / step), 0), n - 1)
    u = s / step - i
    h00, h10 = (1.0 + 2.0 * u) * (1.0 - u) ** two, u * (1.0 - u) ** two
    h01, h11 = u * u * (3.0 - 2.0 * u), u * u * (u - 1.0)
    x = h00 * table[i, 0] + h10 * step * table[i, 3] + h01 * table[i + 1, 0]
    y = h00 * table[i, 1] + h10 * step * table[i, 4] + h01 * table[i + 1, 1]
    z = h00 * table[i, 2] + h10 * step * table[i, 5] + h01 * table[i + 1, 2]
    x += h11 * step * table[i + 1, 3]
    y += h11 * step * table[i + 1, 4]
    z += h11 * step * table[i + 1, 5]
    return x, y, z


@jit
def _cubic_min(table, step, j):
    """Arc length (m) of the minimum of z's Hermite cubic inside interval j, NaN if none."""
    z0, z1 = table[j, 2], table[j + 1, 2]
    m0, m1 = table[j, 5] * step, table[j + 1, 5] * step
    # z(u) = h00 z0 + h10 m0 + h01 z1 + h11 m1; z'(u) = qa u^2 + qb u + qc.
    qa = 6.0 * z0 + 3.0 * m0 - 6.0 * z1 + 3.0 * m1
    qb = -6.0 * z0 - 4.0 * m0 + 6.0 * z1 - 2.0 * m1
    qc = m0
    r0 = r1 = math.nan
    if abs(qa) < 1e-300 and qb != 0:
        r0 = -qc / qb
    elif qa:
        disc = qb * qb - 4.0 * qa * qc
        if disc >= 0.0:
            sq = math.sqrt(disc)
            r0, r1 = (-qb - sq) / (2.0 * qa), (-qb + sq) / (2.0 * qa)
    for u in (r0, r1):  # the first root inside where z' rises
        if 0.0 < u < 1.0 and 2.0 * qa * u + qb > 0.0:
            return (j + u) * step
    return math.nan


@jit
def lowest_arc(table, step, two):
    """Unstretched arc length (m) of the table's lowest point: the lowest node, or the minimum
    of the Hermite cubic on an interval beside it where that is lower."""
    i = 0
    for k in range(1, table.shape[0]):
        if table[k, 2] < table[i, 2]:  # the first of equal lows, as min() takes
            i = k
    best_s, best_z = i * step, table[i, 2]
    for j in (i - 1, i):
        if not 0 <= j < table.shape[0] - 1:
            continue
        s = _cubic_min(table, step, j)
        if not math.isnan(s):
            z = hermite(table, step, s, two)[2]
            if z < best_z:
                best_s, best_z = s, z
    return best_s


@jit
def shape(table, step, length, two, out):
    """out (n, 3): n points (m) at equal unstretched arc length from A to B, the ends the
    table's own nodes."""
    n = out.shape[0]
    at = length / (n - 1)
    last = table.shape[0] - 1
    out[0, 0], out[0, 1], out[0, 2] = table[0, 0], table[0, 1], table[0, 2]
    for i in range(1, n - 1):
        out[i, 0], out[i, 1], out[i, 2] = hermite(table, step, i * at, two)
    out[n - 1, 0], out[n - 1, 1], out[n - 1, 2] = table[last, 0], table[last, 1], table[last, 2]


@jit
def min_tension(table):
    """The least tension (N) at the table's nodes, |T| as CPython's ``math.hypot``."""
    least = math.inf
    for i in range(table.shape[0]):
        t = hypot(table[i, 6], table[i, 7], table[i, 8])
        if t < least:
            least = t
    return least
