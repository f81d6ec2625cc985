"""The tether drag's RK4 kernel (``twin.physics.tether_drag``), compiled.

Plain floats in, a filled table out, compiled by numba (``_kernels.jit``, cached on disk):
~15x faster per shot than CPython, with the same IEEE operations in the same order (no
fast-math), so the results are the Python function's (``integrate.py_func``) bit for bit.
"""

from __future__ import annotations

import math

from twin.physics._kernels import jit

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
