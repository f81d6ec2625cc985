"""Snap loads: a line that went slack and then took up with a tension peak.

An event is a slack-to-taut transition (some segment was slack, the next sample none is)
followed, within ``window_s`` and before the line is slack again, by a tension peak above
``k`` x the record's mean tension. The mean is time-weighted (trapezoid over the record), so
an unevenly sampled record is not biased toward its dense parts. Pure numpy.
"""

from __future__ import annotations

import math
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


def find_snaps(
    t_s: npt.ArrayLike,
    tension_n: npt.ArrayLike,
    slack: npt.ArrayLike,
    k: float = K_DEFAULT,
    window_s: float = WINDOW_S,
    mean_n: float | None = None,
) -> SnapReport:
    """Snap events in the record ``(t_s, tension_n, slack)`` (module docstring for the rule).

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
    take_ups = np.flatnonzero(s[:-1] & ~s[1:]) + 1
    # The record's end stands in for a slack spell after the last take-up.
    slack_starts = np.r_[np.flatnonzero(~s[:-1] & s[1:]) + 1, t.size]
    stop_slack = slack_starts[np.searchsorted(slack_starts, take_ups, side="right")]
    stop_time = np.searchsorted(t, t[take_ups] + window_s, side="right")
    stops = np.minimum(stop_slack, stop_time)
    events = []
    for i, j in zip(take_ups.tolist(), stops.tolist(), strict=True):
        ipk = i + int(np.argmax(x[i:j]))
        if x[ipk] > k * mean:
            events.append(
                SnapEvent(float(t[i]), float(t[ipk]), float(x[ipk]), float(x[ipk] / mean))
            )
    worst = max((e.amplification for e in events), default=0.0)
    return SnapReport(tuple(events), mean, float(np.max(x)) / mean, worst)
