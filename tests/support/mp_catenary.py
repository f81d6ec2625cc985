"""High-precision truth: the paper's equations (2), (4), (7), (9) evaluated with mpmath.

Independent of twin.physics.catenary: it root-finds eq. (4) for ``a`` directly and takes
tensions and angles from the slope of eq. (2) at each end.
"""

from __future__ import annotations

import mpmath as mp

LAM = mp.mpf("0.042")
G = mp.mpf("9.81")


def solve_mp(dx: float, dy: float, length: float, dps: int = 60) -> dict[str, mp.mpf]:
    """a, x0, tensions (N) and angles (rad) for exact binary inputs (dx > 0, L > taut)."""
    with mp.workdps(dps):
        dx, dy, length = mp.mpf(dx), mp.mpf(dy), mp.mpf(length)
        rho = mp.sqrt(length**2 - dy**2) / dx
        # sinh(u)/u = rho, u = dx/2a; bracket [0+, generous] and bisect-safe solver.
        f = lambda u: mp.log(mp.sinh(u) / u) - mp.log(rho)  # noqa: E731
        hi = mp.mpf(1)
        while f(hi) < 0:
            hi *= 2
        lo = hi / 2
        while f(lo) > 0:
            lo /= 2
        u = mp.findroot(f, (lo, hi), solver="anderson")
        a = dx / (2 * u)
        x0 = dx / 2 - a / 2 * mp.log((length + dy) / (length - dy))  # eq. (7), x_A = 0
        h = LAM * G * a
        slope_a = mp.sinh(-x0 / a)
        slope_b = mp.sinh((dx - x0) / a)
        return {
            "a": a,
            "x0": x0,
            "tension_a": h * mp.sqrt(1 + slope_a**2),
            "tension_b": h * mp.sqrt(1 + slope_b**2),
            "alpha": mp.atan(slope_a),
            "beta": mp.atan(slope_b),
        }
