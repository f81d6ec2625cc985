"""What the models' compiled ticks share: numba's ``jit`` and CPython's own float functions.

A model's tick is one numba function on plain floats (``jit``: no fast-math, so the same
IEEE operations in the same order as the Python they replaced; cached on disk beside the
module, or numba's user-wide cache, or compiled in memory where neither is writable).
Where CPython's ``math`` does not call libm, or numba lacks the function, it is here as
CPython computes it, so the compiled ticks give CPython's results bit for bit:
``hypot`` (CPython's ``vector_norm``, not libm's hypot) and ``remainder``.
"""

from __future__ import annotations

import math

import numba
import numpy as np


def jit(fn):
    """``fn`` compiled at its first call: nopython, no fast-math, cached on disk (beside its
    module, else in numba's user-wide cache), or in memory only where neither is writable."""
    try:
        return numba.njit(cache=True)(fn)
    except RuntimeError:  # numba found no writable cache directory: compile each process
        return numba.njit(fn)


_T27 = 134217729.0  # 2^27 + 1: Veltkamp's split of a double into two 26-bit halves


@jit
def _split(x):
    """(hi, lo), hi + lo = x exactly, each with at most 26 significant bits."""
    t = x * _T27
    hi = t - (t - x)
    return hi, x - hi


@jit
def _norm(a, b, c, max_):
    """CPython 3.11's vector_norm of (a, b, c) >= 0, max_ their largest, finite and > 0:
    squares split exactly, summed with compensation, the square root corrected once."""
    _, max_e = math.frexp(max_)
    if max_e < -1023:  # ldexp(1.0, -max_e) would overflow: divide by max_ instead
        csum, frac1 = 1.0, 0.0
        for v in (a, b, c):
            x = v / max_
            x = x * x
            old = csum
            csum += x
            frac1 += (old - csum) + x
        return max_ * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    for v in (a, b, c):
        hi, lo = _split(v * scale)  # lossless scaling
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    hi, lo = _split(h)
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


@jit
def hypot(x, y, z=0.0):
    """math.hypot(x, y, z) of CPython 3.11, bit for bit (a zero component adds nothing)."""
    max_ = 0.0
    for v in (abs(x), abs(y), abs(z)):
        if v > max_:  # a NaN is never the largest
            max_ = v
    if math.isinf(max_):
        return max_
    if math.isnan(x) or math.isnan(y) or math.isnan(z):
        return math.nan
    if max_ == 0.0:
        return max_
    return _norm(abs(x), abs(y), abs(z), max_)


@jit
def remainder(x, y):
    """math.remainder(x, y) for finite x and y != 0, as CPython computes it (via fmod)."""
    ax, ay = abs(x), abs(y)
    m = np.fmod(ax, ay)
    # Compare m with its complement, not with 0.5 * ay, which may not be representable.
    c = ay - m
    if m < c:
        r = m
    elif m > c:
        r = -c
    else:  # halfway: the even multiple
        r = m - 2.0 * np.fmod(0.5 * (ax - m), ay)
    return math.copysign(1.0, x) * r
