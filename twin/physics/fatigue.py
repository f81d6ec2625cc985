"""Fatigue of the line: rainflow counting (ASTM E1049-85) and Miner's rule on a T-N curve.

Counting: the history is reduced to its reversals (exact values; plateaus collapse to their
first sample), closed cycles are extracted by ``fatpack``'s four-point rainflow, and the
residue's successive ranges count as half cycles. That is the count of ASTM E1049-85 section
5.4.4 (the three-point method with its half cycles): McInnes & Meehan, "Equivalence of
four-point and three-point rainflow cycle counting algorithms", Int. J. Fatigue 30 (2008).
``fatpack.find_reversals`` is not used: it bins the history into load classes first.

Damage: a T-N curve ``N(dT) = N_ref (dT / dT_ref)^(-m)`` gives the cycles to failure at a
tension range dT (N); Miner's rule sums ``D = sum n_i / N(dT_i)``; failure at ``D = 1``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import fatpack
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def reversals(series: npt.ArrayLike) -> tuple[FloatArray, npt.NDArray[np.intp]]:
    """Reversals (peaks and valleys, with the first and last point) of a 1-D history.

    Returns the values and their indices in ``series``. A run of equal samples counts once, at
    its first sample; a history with fewer than two distinct successive values has one
    "reversal" (its first point) and no range.
    """
    y = np.asarray(series, dtype=float)
    if y.ndim != 1:
        raise ValueError("rainflow needs a 1-D history")
    if not np.all(np.isfinite(y)):
        raise ValueError("rainflow needs a finite history")
    if y.size == 0:
        return y, np.zeros(0, dtype=np.intp)
    keep = np.flatnonzero(np.r_[True, np.diff(y) != 0.0])
    z = y[keep]
    if z.size < 3:
        return z, keep
    d = np.diff(z)
    # Signs, not the product d[i] d[i+1] < 0: that underflows to -0.0 for tiny steps.
    turn = np.flatnonzero(np.signbit(d[:-1]) != np.signbit(d[1:])) + 1
    idx = np.r_[0, turn, z.size - 1]
    return z[idx], keep[idx]


@dataclass(frozen=True)
class Cycles:
    """Rainflow cycles: range (N), mean (N), count (1 full, 0.5 half) per cycle."""

    ranges: FloatArray
    means: FloatArray
    counts: FloatArray

    @property
    def total(self) -> float:
        """Number of cycles (half cycles count 0.5)."""
        return float(np.sum(self.counts))


def _closed_cycles(rev: FloatArray) -> tuple[FloatArray, FloatArray]:
    """fatpack's four-point pass: (n, 2) closed cycles' (from, to) points, and the residue."""
    if rev.size < 4:
        return np.zeros((0, 2)), rev
    closed, residue = fatpack.find_rainflow_cycles(rev)
    return np.asarray(closed, dtype=float).reshape(-1, 2), np.asarray(residue, dtype=float)


def rainflow(series: npt.ArrayLike, residue: Literal["half", "repeat"] = "half") -> Cycles:
    """Rainflow cycles of a tension history (N).

    residue="half": ASTM E1049's count, the open cycles left at the end are half cycles.
    residue="repeat": the history is taken to repeat (a mission flown again and again), so
    the residue closes on itself (fatpack's residue-doubling) and every count is a full one;
    this counts the history's largest range once per repetition, not half.
    """
    rev, _ = reversals(series)
    closed, res = _closed_cycles(rev)
    if residue == "half":
        a, b = res[:-1], res[1:]
        parts = [(closed[:, 0], closed[:, 1], 1.0), (a, b, 0.5)]
    elif residue == "repeat":
        again = fatpack.concatenate_reversals(res, res) if res.size >= 2 else np.zeros(0)
        closed_res, _ = _closed_cycles(np.asarray(again, dtype=float))
        parts = [(closed[:, 0], closed[:, 1], 1.0), (closed_res[:, 0], closed_res[:, 1], 1.0)]
    else:
        raise ValueError(f"rainflow residue must be 'half' or 'repeat', got {residue!r}")
    frm = np.concatenate([p[0] for p in parts])
    to = np.concatenate([p[1] for p in parts])
    counts = np.concatenate([np.full(p[0].shape, p[2]) for p in parts])
    return Cycles(np.abs(to - frm), 0.5 * (to + frm), counts)


@dataclass(frozen=True)
class TNCurve:
    """``N(dT) = cycles_at_ref (dT / ref_range_n)^(-m)``; ranges below ``cutoff_range_n`` (N)
    do no damage (an endurance limit; 0: none)."""

    ref_range_n: float
    cycles_at_ref: float
    m: float
    cutoff_range_n: float = 0.0

    def __post_init__(self) -> None:
        for name in ("ref_range_n", "cycles_at_ref", "m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"TNCurve.{name} must be finite and > 0, got {v!r}")
        if not (math.isfinite(self.cutoff_range_n) and self.cutoff_range_n >= 0.0):
            raise ValueError(f"TNCurve.cutoff_range_n must be >= 0, got {self.cutoff_range_n!r}")

    @classmethod
    def from_breaking_ratio(
        cls, k: float, m: float, breaking_strength_n: float, cutoff_range_n: float = 0.0
    ) -> TNCurve:
        """The rope form ``N R^m = K``, R = range / breaking strength (API RP 2SK, DNV-OS-E301).

        At R = 1 the curve gives K cycles, so the reference range is the breaking strength.
        """
        return cls(breaking_strength_n, k, m, cutoff_range_n)

    @classmethod
    def from_sn(
        cls, log10_a: float, m: float, area_m2: float, cutoff_range_n: float = 0.0
    ) -> TNCurve:
        """An S-N curve ``log10 N = log10_a - m log10(dS / 1 MPa)`` on a load-bearing area (m^2).

        The stress range is dT / area; at dS = 1 MPa (dT = 1e6 area N) N = 10^log10_a.
        """
        if not (math.isfinite(area_m2) and area_m2 > 0.0):
            raise ValueError(f"TNCurve.from_sn area_m2 must be > 0, got {area_m2!r}")
        return cls(1.0e6 * area_m2, 10.0**log10_a, m, cutoff_range_n)

    def cycles_to_failure(self, range_n: npt.ArrayLike) -> FloatArray:
        """Cycles to failure at each tension range (N); inf at or below the cutoff, and at 0."""
        r = np.asarray(range_n, dtype=float)
        with np.errstate(divide="ignore", over="ignore"):
            n = self.cycles_at_ref * (r / self.ref_range_n) ** (-self.m)
        return np.where((r <= self.cutoff_range_n) | (r <= 0.0), math.inf, n)


def miner_damage(cycles: Cycles, curve: TNCurve) -> float:
    """Miner's sum ``D = sum n_i / N(dT_i)`` (dimensionless; 1 is failure)."""
    return float(np.sum(cycles.counts / curve.cycles_to_failure(cycles.ranges)))


@dataclass(frozen=True)
class FatigueReport:
    """Fatigue of one end: Miner's damage over the record, per hour, the life (h) it implies
    (inf when there is no damage), and the cycles."""

    damage: float
    damage_per_hour: float
    life_h: float
    cycles: Cycles


def fatigue(
    tension_n: npt.ArrayLike,
    duration_s: float,
    curve: TNCurve,
    residue: Literal["half", "repeat"] = "half",
) -> FatigueReport:
    """Rainflow + Miner on a tension history (N) that lasted ``duration_s`` (s)."""
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"fatigue duration_s must be finite and > 0, got {duration_s!r}")
    cycles = rainflow(tension_n, residue)
    damage = miner_damage(cycles, curve)
    per_hour = damage * 3600.0 / duration_s
    life = 1.0 / per_hour if per_hour > 0.0 else math.inf
    return FatigueReport(damage, per_hour, life, cycles)
