"""The line's loads counted as they happen: rainflow with Miner's sum, and snap loads.

A run's tension history is never kept whole: a restarted service resumes from a checkpoint
published every 0.5 s, and 30,000 samples a side would be a megabyte each time. So both
counts are incremental, with a small state, and give what the batch functions give on the
whole history (tested):

- :class:`RainflowCounter` is fatpack's four-point pass fed one reversal at a time (the pass
  is sequential by nature), with Miner's sum of the closed cycles kept as they close; the
  residue (a few dozen reversals) stays. :meth:`RainflowCounter.damage` equals
  ``fatigue.miner_damage(fatigue.rainflow(history), curve)``.
- :class:`SnapCounter` keeps, for each take-up (slack, then no segment slack), the peak
  tension at A and B up to the window's end or the next slack, and the time-integral of
  each tension. :meth:`SnapCounter.report` judges the take-ups against the record's
  time-weighted mean as :func:`twin.physics.snap.find_snaps` does, one event per take-up
  when either end's peak exceeds k x that end's mean.

``[tether.fatigue]`` (:class:`FatigueParams`) picks the T-N curve.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass

from twin.physics.fatigue import TNCurve
from twin.physics.snap import K_DEFAULT, WINDOW_S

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


@dataclass(frozen=True)
class SnapLoad:
    """One snap: take-up time (s), peak tensions at A and B within its window (N), and the
    larger of the two peaks over their end's mean tension."""

    t_taut_s: float
    peak_a_n: float
    peak_b_n: float
    amplification: float


MAX_TAKE_UPS = 512
"""Take-ups kept for the end-of-run judgement; beyond it the mildest are dropped (a run
slack that often has bigger problems than an undercount of its snaps)."""


class SnapCounter:
    """Snap loads at both ends of the line, one sample at a time (module docstring)."""

    def __init__(self, k: float = K_DEFAULT, window_s: float = WINDOW_S) -> None:
        self.k, self.window_s = k, window_s
        self.started = False
        self.t0 = self.t_prev = 0.0
        self.prev = (0.0, 0.0)
        self.slack_prev = False
        self.integral = [0.0, 0.0]  # N s, trapezoid
        self.open: list[float] | None = None  # [t_taut, peak_a, peak_b] of a take-up
        self.take_ups: list[tuple[float, float, float]] = []

    def mean_n(self) -> tuple[float, float]:
        """Time-weighted mean tension at A and B so far (N); the last sample's for one."""
        span = self.t_prev - self.t0
        if not span > 0.0:
            return self.prev
        return (self.integral[0] / span, self.integral[1] / span)

    def _close(self) -> tuple[float, float, float] | None:
        if self.open is None:
            return None
        done = (self.open[0], self.open[1], self.open[2])
        self.open = None
        self.take_ups.append(done)
        if len(self.take_ups) > MAX_TAKE_UPS:
            ma, mb = self.mean_n()
            worst = min(self.take_ups, key=lambda e: max(e[1] / ma, e[2] / mb))
            self.take_ups.remove(worst)
        return done

    def add(
        self, t_s: float, tension_a_n: float, tension_b_n: float, slack: bool
    ) -> SnapLoad | None:
        """One sample: time (s), tensions (N), whether a segment is slack. Returns a take-up
        whose window has just closed if it is a snap against the mean so far (for an event:
        the run's verdict is :meth:`report`'s, on the whole run's mean)."""
        closed = None
        if not self.started:
            self.started, self.t0 = True, t_s
        else:
            dt = t_s - self.t_prev
            self.integral[0] += 0.5 * (tension_a_n + self.prev[0]) * dt
            self.integral[1] += 0.5 * (tension_b_n + self.prev[1]) * dt
            if self.open is not None and (slack or t_s > self.open[0] + self.window_s):
                closed = self._close()
            if self.slack_prev and not slack:
                self.open = [t_s, tension_a_n, tension_b_n]
            elif self.open is not None:
                self.open[1] = max(self.open[1], tension_a_n)
                self.open[2] = max(self.open[2], tension_b_n)
        self.t_prev, self.prev, self.slack_prev = t_s, (tension_a_n, tension_b_n), slack
        return self._judge(closed, self.mean_n()) if closed else None

    def _judge(self, e: tuple[float, float, float], mean: tuple[float, float]) -> SnapLoad | None:
        ma, mb = mean
        amps = [p / m for p, m in ((e[1], ma), (e[2], mb)) if m > 0.0 and math.isfinite(m)]
        amp = max(amps, default=0.0)
        return SnapLoad(e[0], e[1], e[2], amp) if amp > self.k else None

    def report(self) -> tuple[SnapLoad, ...]:
        """The snaps of the record so far, against its time-weighted means."""
        mean = self.mean_n()
        pending = [tuple(self.open)] if self.open is not None else []
        found = (self._judge(e, mean) for e in [*self.take_ups, *pending])
        return tuple(s for s in found if s is not None)

    def snapshot(self) -> dict:
        """The counter's state as checkpoint numbers."""
        flat = [v for e in self.take_ups for v in e]
        return {
            "started": self.started,
            "t0": self.t0,
            "t_prev": self.t_prev,
            "prev": self.prev,
            "slack_prev": self.slack_prev,
            "integral": self.integral,
            "open": list(self.open) if self.open is not None else [],
            "take_ups": flat,
        }

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`."""
        self.started = bool(snap["started"])
        self.t0, self.t_prev = float(snap["t0"]), float(snap["t_prev"])
        self.prev = (float(snap["prev"][0]), float(snap["prev"][1]))
        self.slack_prev = bool(snap["slack_prev"])
        self.integral = [float(v) for v in snap["integral"]]
        self.open = [float(v) for v in snap["open"]] or None
        flat = [float(v) for v in snap["take_ups"]]
        self.take_ups = [(flat[i], flat[i + 1], flat[i + 2]) for i in range(0, len(flat), 3)]
