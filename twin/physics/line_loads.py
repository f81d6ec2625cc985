"""The line's fatigue counted as it happens: rainflow with Miner's sum, and its T-N curve.

A run's tension history is never kept whole: a restarted service resumes from a checkpoint
published every 0.5 s, and 30,000 samples a side would be a megabyte each time. So the count
is incremental, with a small state: :class:`RainflowCounter` is fatpack's four-point pass fed
one reversal at a time (the pass is sequential by nature), with Miner's sum of the closed
cycles kept as they close; the residue (a few dozen reversals) stays.
:meth:`RainflowCounter.damage` equals ``fatigue.miner_damage(fatigue.rainflow(history),
curve)``, fatpack's count of the whole history (tested on every prefix). Snap loads are
counted the same way, in :class:`twin.physics.snap.SnapCounter`.

``[tether.fatigue]`` (:class:`FatigueParams`) picks the T-N curve.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass

from twin.physics.fatigue import TNCurve

FORMS = ("rope", "tn", "sn")


@dataclass(frozen=True)
class FatigueParams:
    """The T-N curve of the line (scenario table ``[tether.fatigue]``; off by default).

    form "rope": ``N R^m = K``, R the tension range over ``tether.breaking_strength_n``
    (which must then be given; API RP 2SK's form); "tn": ``N = cycles_at_ref (dT /
    ref_range_n)^-m``; "sn": ``log10 N = log10_a - m log10(dS / 1 MPa)`` on ``area_m2`` (m^2)
    of the strength member. cutoff_range_n: ranges at or below it do no damage (N; 0:
    none). The default curve (m 5.2, K 25,000) is an assumed fibre rope's: give the real
    line's.
    """

    enabled: bool = False
    form: str = "rope"
    m: float = 5.2
    k: float = 25000.0
    ref_range_n: float = 1000.0
    cycles_at_ref: float = 1.0e6
    log10_a: float = 12.0
    area_m2: float = 3.0e-6
    cutoff_range_n: float = 0.0

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.form not in FORMS:
            raise ValueError(f"form={self.form!r} must be one of {', '.join(FORMS)}")
        for name, lo, hi in (
            ("m", 0.5, 30.0),
            ("k", 1e-6, 1e30),
            ("ref_range_n", 1e-6, 1e9),
            ("cycles_at_ref", 1.0, 1e30),
            ("log10_a", 0.0, 40.0),
            ("area_m2", 1e-12, 1.0),
            ("cutoff_range_n", 0.0, 1e9),
        ):
            v = getattr(self, name)
            if not (lo <= v <= hi):  # also NaN
                raise ValueError(f"{name}={v!r} must be in [{lo}, {hi}]")

    def curve(self, breaking_strength_n: float | None) -> TNCurve:
        """The :class:`TNCurve`; the rope form needs the breaking strength (N)."""
        if self.form == "rope":
            if breaking_strength_n is None:
                raise ValueError('form "rope" needs tether.breaking_strength_n')
            return TNCurve.from_breaking_ratio(
                self.k, self.m, breaking_strength_n, self.cutoff_range_n
            )
        if self.form == "sn":
            return TNCurve.from_sn(self.log10_a, self.m, self.area_m2, self.cutoff_range_n)
        return TNCurve(self.ref_range_n, self.cycles_at_ref, self.m, self.cutoff_range_n)


class RainflowCounter:
    """Rainflow (ASTM E1049, fatpack's four-point pass) and Miner's sum, one sample at a time.

    ``add`` takes the samples of a tension history (N); :meth:`damage` is Miner's sum of the
    history so far with its residue as half cycles, as ``fatigue.rainflow(..., "half")``.
    """

    def __init__(self, curve: TNCurve) -> None:
        self.curve = curve
        self.stack: list[float] = []  # reversals not yet closed into a cycle
        self.last: float | None = None  # the newest distinct sample: a reversal or not yet
        self.rising = 0  # +1 / -1: the direction from the stack's top to ``last``; 0: none
        self.closed_damage = 0.0

    def _damage(self, frm: float, to: float, count: float) -> float:
        n = float(self.curve.cycles_to_failure(abs(to - frm)))
        return count / n  # 0 for an infinite life

    def _push(self, value: float) -> None:
        s = self.stack
        s.append(value)
        while len(s) >= 4:
            s0, s1, s2, s3 = s[-4:]
            d2 = abs(s2 - s1)
            if d2 <= abs(s1 - s0) and d2 <= abs(s3 - s2):
                self.closed_damage += self._damage(s1, s2, 1.0)
                del s[-3:-1]
            else:
                break

    def add(self, x: float) -> None:
        """One sample (N)."""
        if self.last is None:
            self.last = x
            self._push(x)  # the history's first point is a reversal
            return
        if x == self.last:
            return  # a plateau counts once
        direction = 1 if x > self.last else -1
        if self.rising and direction != self.rising:
            self._push(self.last)  # ``last`` turned out to be a peak or a valley
        self.rising = direction
        self.last = x

    def damage(self) -> float:
        """Miner's sum so far (the residue, with the newest point, as half cycles)."""
        if self.last is None:
            return 0.0
        tail = RainflowCounter(self.curve)
        tail.stack = list(self.stack)
        if self.rising:  # the newest point ends the history: a reversal
            tail._push(self.last)
        res = tail.stack
        half = sum(self._damage(a, b, 0.5) for a, b in itertools.pairwise(res))
        return self.closed_damage + tail.closed_damage + half

    def snapshot(self) -> dict:
        """The counter's state as checkpoint numbers."""
        return {
            "stack": list(self.stack),
            "last": self.last if self.last is not None else 0.0,
            "has_last": self.last is not None,
            "rising": self.rising,
            "closed_damage": self.closed_damage,
        }

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`."""
        self.stack = [float(v) for v in snap["stack"]]
        self.last = float(snap["last"]) if snap["has_last"] else None
        self.rising = int(snap["rising"])
        self.closed_damage = float(snap["closed_damage"])
