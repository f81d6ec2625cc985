"""Snap loads: a line that went slack and then took up with a tension peak.

An event is a slack-to-taut transition (some segment was slack, the next sample none is)
followed, within ``window_s`` and before the line is slack again, by a tension peak above
``k`` x the record's mean tension. The mean is time-weighted (trapezoid over the record), so
an unevenly sampled record is not biased toward its dense parts.

The rule is written once, in :class:`SnapCounter`, which takes one sample at a time with a
small checkpointable state (the winch counts as it goes, at both ends of the line);
:func:`find_snaps` drives it over a whole record of one end.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

SLACK_N = 0.01
"""Default least tension (N) at or below which a segment is slack (the tether model's)."""
K_DEFAULT = 1.5
"""Default snap threshold: peak above 1.5 x the mean tension."""
WINDOW_S = 2.0
"""Default time after take-up (s) in which the peak belongs to the snap: the line's axial wave
crosses a few hundred metres of tether many times within it, so the first peak is inside, and
a slow build-up (a gust, the winch) much later is not blamed on the snap."""


@dataclass(frozen=True)
class SnapEvent:
    """One snap: take-up time (s), time of the peak (s), peak (N), peak / mean tension."""

    t_taut_s: float
    t_peak_s: float
    peak_n: float
    amplification: float


@dataclass(frozen=True)
class SnapReport:
    """Snaps in a record.

    mean_n: the record's time-weighted mean tension; daf: the record's peak / mean (its dynamic
    amplification factor, snap or not); worst_snap_amplification: the largest event's
    amplification, 0 when there is no event.
    """

    events: tuple[SnapEvent, ...]
    mean_n: float
    daf: float
    worst_snap_amplification: float

    @property
    def count(self) -> int:
        """Number of snap events."""
        return len(self.events)


def slack_from_least_tension(
    least_tension_n: npt.ArrayLike, threshold_n: float = SLACK_N
) -> npt.NDArray[np.bool_]:
    """Slack flags from the least segment tension (N): at or below ``threshold_n``."""
    return np.asarray(least_tension_n, dtype=float) <= threshold_n


def time_mean(t_s: npt.NDArray[np.float64], x: npt.NDArray[np.float64]) -> float:
    """Time-weighted (trapezoid) mean of ``x`` over ``t_s``; the plain mean for one instant."""
    span = float(t_s[-1] - t_s[0]) if t_s.size > 1 else 0.0
    if span <= 0.0:
        return float(np.mean(x))
    return float(np.sum(0.5 * (x[1:] + x[:-1]) * np.diff(t_s)) / span)


@dataclass(frozen=True)
class SnapLoad:
    """One snap at both ends: take-up time (s), peak tensions at A and B within its window
    (N) and when they came (s), and the larger of the two peaks over their end's mean."""

    t_taut_s: float
    peak_a_n: float
    peak_b_n: float
    amplification: float
    t_peak_a_s: float
    t_peak_b_s: float


MAX_TAKE_UPS = 512
"""Take-ups a live counter keeps for the end-of-run judgement; beyond it the mildest are
dropped (a run slack that often has bigger problems than an undercount of its snaps)."""


class SnapCounter:
    """Snap loads at both ends of the line, one sample at a time (the module's rule).

    Per take-up it keeps the peak tension at A and B (and when) up to the window's end or the
    next slack, and it integrates each tension for the time-weighted mean; :meth:`report`
    judges the take-ups against that mean, one event per take-up when either end's peak
    exceeds k x that end's mean. ``max_take_ups``: None keeps every take-up.
    """

    def __init__(
        self,
        k: float = K_DEFAULT,
        window_s: float = WINDOW_S,
        max_take_ups: int | None = MAX_TAKE_UPS,
    ) -> None:
        self.k, self.window_s, self.max_take_ups = k, window_s, max_take_ups
        self.started = False
        self.t0 = self.t_prev = 0.0
        self.prev = (0.0, 0.0)
        self.slack_prev = False
        self.integral = [0.0, 0.0]  # N s, trapezoid
        # [t_taut, peak_a, peak_b, t_peak_a, t_peak_b] of the take-up whose window is open
        self.open: list[float] | None = None
        self.take_ups: list[tuple[float, ...]] = []

    def mean_n(self) -> tuple[float, float]:
        """Time-weighted mean tension at A and B so far (N); the last sample's for one."""
        span = self.t_prev - self.t0
        if not span > 0.0:
            return self.prev
        return (self.integral[0] / span, self.integral[1] / span)

    def _close(self) -> tuple[float, ...] | None:
        if self.open is None:
            return None
        done = tuple(self.open)
        self.open = None
        self.take_ups.append(done)
        if self.max_take_ups is not None and len(self.take_ups) > self.max_take_ups:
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
                self.open = [t_s, tension_a_n, tension_b_n, t_s, t_s]
            elif self.open is not None:
                o = self.open
                if tension_a_n > o[1]:  # strictly: the first of equal peaks is the peak
                    o[1], o[3] = tension_a_n, t_s
                if tension_b_n > o[2]:
                    o[2], o[4] = tension_b_n, t_s
        self.t_prev, self.prev, self.slack_prev = t_s, (tension_a_n, tension_b_n), slack
        return self._judge(closed, self.mean_n()) if closed else None

    def _judge(self, e: tuple[float, ...], mean: tuple[float, float]) -> SnapLoad | None:
        ma, mb = mean
        amps = [p / m for p, m in ((e[1], ma), (e[2], mb)) if m > 0.0 and math.isfinite(m)]
        amp = max(amps, default=0.0)
        return SnapLoad(e[0], e[1], e[2], amp, e[3], e[4]) if amp > self.k else None

    def report(self, mean_n: tuple[float, float] | None = None) -> tuple[SnapLoad, ...]:
        """The snaps of the record so far, against its time-weighted means (or ``mean_n``,
        N at A and B)."""
        mean = self.mean_n() if mean_n is None else mean_n
        pending = [tuple(self.open)] if self.open is not None else []
        found = (self._judge(e, mean) for e in [*self.take_ups, *pending])
        return tuple(s for s in found if s is not None)

    def snapshot(self) -> dict:
        """The counter's state as checkpoint numbers."""
        return {
            "started": self.started,
            "t0": self.t0,
            "t_prev": self.t_prev,
            "prev": self.prev,
            "slack_prev": self.slack_prev,
            "integral": self.integral,
            "open": list(self.open) if self.open is not None else [],
            "take_ups": [v for e in self.take_ups for v in e],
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
        self.take_ups = [tuple(flat[i : i + 5]) for i in range(0, len(flat), 5)]


def find_snaps(
    t_s: npt.ArrayLike,
    tension_n: npt.ArrayLike,
    slack: npt.ArrayLike,
    k: float = K_DEFAULT,
    window_s: float = WINDOW_S,
    mean_n: float | None = None,
) -> SnapReport:
    """Snap events in the record ``(t_s, tension_n, slack)`` of one end (the module's rule,
    :class:`SnapCounter` fed the whole record).

    t_s: strictly increasing times (s); tension_n: tension at one end (N); slack: per sample,
    whether any segment is slack (:func:`slack_from_least_tension`); k: threshold on
    peak / mean; window_s: how long after take-up the peak is looked for; mean_n: the mean
    tension to compare with (default: the record's, :func:`time_mean`).
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(tension_n, dtype=float)
    s = np.asarray(slack, dtype=bool)
    if t.ndim != 1 or t.shape != x.shape or t.shape != s.shape or t.size == 0:
        raise ValueError("find_snaps needs 1-D t_s, tension_n, slack of one non-zero length")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("find_snaps: t_s and tension_n must be finite")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("find_snaps: t_s must be strictly increasing")
    if not (math.isfinite(k) and k > 0.0):
        raise ValueError(f"find_snaps: k must be finite and > 0, got {k!r}")
    if not (math.isfinite(window_s) and window_s >= 0.0):
        raise ValueError(f"find_snaps: window_s must be finite and >= 0, got {window_s!r}")
    mean = time_mean(t, x) if mean_n is None else float(mean_n)
    if not (math.isfinite(mean) and mean > 0.0):
        # No pull on average: nothing to amplify, and every peak would be "infinitely" above.
        return SnapReport((), mean, 0.0, 0.0)
    counter = SnapCounter(k, window_s, max_take_ups=None)
    for ti, xi, si in zip(t.tolist(), x.tolist(), s.tolist(), strict=True):
        counter.add(ti, xi, xi, si)
    events = tuple(
        SnapEvent(e.t_taut_s, e.t_peak_a_s, e.peak_a_n, e.amplification)
        for e in counter.report((mean, mean))
    )
    worst = max((e.amplification for e in events), default=0.0)
    return SnapReport(events, mean, float(np.max(x)) / mean, worst)
