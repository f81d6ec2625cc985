"""Parameter checks shared by the physics models: errors name the owner and the field."""

from __future__ import annotations

import math

import numpy as np


def check_range(owner: str, name: str, value: float, lo: float, hi: float) -> None:
    """Raise ValueError naming ``owner.name`` unless lo <= value <= hi (and finite)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{owner}.{name}={value!r} is outside the allowed range [{lo}, {hi}]")


def check_int(owner: str, name: str, value: int, lo: int, hi: int) -> None:
    """Raise ValueError naming ``owner.name`` unless value is an int in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not lo <= value <= hi:
        raise ValueError(f"{owner}.{name}={value!r} must be an integer in [{lo}, {hi}]")
