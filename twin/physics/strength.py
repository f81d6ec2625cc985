"""Static strength of the line: safety factor = breaking strength / peak tension."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt


def safety_factor(
    breaking_strength_n: float, tension_n: npt.ArrayLike, axis: int = -1
) -> npt.NDArray[np.float64] | float:
    """Breaking strength (N) over the peak of the tension history ``tension_n`` (N).

    The peak is taken along ``axis`` (e.g. time), so a (2, n) history of the ends A and B gives
    the two factors. inf where the line never pulls (peak <= 0).
    """
    bs = float(breaking_strength_n)
    if not (math.isfinite(bs) and bs > 0.0):
        raise ValueError(f"breaking_strength_n must be finite and > 0, got {breaking_strength_n!r}")
    t = np.asarray(tension_n, dtype=float)
    if t.size == 0:
        raise ValueError("safety_factor needs at least one tension sample")
    if not np.all(np.isfinite(t)):
        raise ValueError("tension_n must be finite")
    peak = np.max(t, axis=axis)
    with np.errstate(divide="ignore"):
        sf = np.where(peak > 0.0, bs / np.where(peak > 0.0, peak, 1.0), math.inf)
    return float(sf) if sf.ndim == 0 else sf
