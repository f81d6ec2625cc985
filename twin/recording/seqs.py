"""Sequence accounting (``header.seq``): per publisher, per key, and as sets of ranges.

- :class:`SeqStats`: one publisher's messages, gaps and repeats as they arrive (the writer
  and the scan of a file);
- :class:`KeyCounts`: one key as the recorder saw it (its ``tethertwin.recorder`` figures);
- :class:`SeqRanges`: the sequence numbers met from one publisher on one key, as disjoint
  ranges, and :class:`SeqBook`, those of every (key, source): what tells a duplicate (a
  message in two segments, or met live and from a publisher's cache) from a new one;
- :class:`EarlySources`: which sources' first sequence numbers went out before the recording
  began (not a loss).
"""

from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass
class SeqStats:
    """Sequence accounting of one publisher on one key (``header.seq``)."""

    messages: int = 0
    gaps: int = 0
    repeats: int = 0
    first_seq: int = -1
    last_seq: int = -1

    def see(self, seq: int) -> int:
        """Count ``seq``; returns how many messages its gap says were lost (0 if none).

        A seq below the first one is a late older sample (one only a publisher's cache
        held, recovered after newer live ones), not a repeat: the range starts there.
        """
        self.messages += 1
        lost = 0
        if self.last_seq < 0:
            self.first_seq = seq
        elif seq < self.first_seq:
            lost = self.first_seq - seq - 1
            self.gaps += lost
            self.first_seq = seq
            return lost
        elif seq <= self.last_seq:
            self.repeats += 1
        else:
            lost = seq - self.last_seq - 1
            self.gaps += lost
        self.last_seq = max(self.last_seq, seq)
        return lost


@dataclass
class KeyCounts:
    """One key as the recorder saw it: messages, headerless ones, sequences per source."""

    received: int = 0
    written: int = 0
    no_header: int = 0
    bad_time: int = 0
    sources: dict[str, SeqStats] = field(default_factory=dict)

    @property
    def dropped(self) -> int:
        """Messages lost in transit: the sequence gaps of all publishers on this key."""
        return sum(s.gaps for s in self.sources.values())

    def as_dict(self) -> dict[str, Any]:
        """Plain data for metadata and JSON."""
        return {
            "received": self.received,
            "written": self.written,
            "dropped": self.dropped,
            "no_header": self.no_header,
            "bad_time": self.bad_time,
            "sources": {k: asdict(v) for k, v in sorted(self.sources.items())},
        }


class SeqRanges:
    """The sequence numbers seen from one publisher on one key, as disjoint sorted ranges."""

    def __init__(self) -> None:
        self.ranges: list[list[int]] = []

    def add(self, seq: int) -> bool:
        """Count ``seq``; False if it was seen before (a duplicate)."""
        r = self.ranges
        if r and r[-1][1] + 1 == seq:  # the usual case: the next one
            r[-1][1] = seq
            return True
        if r and r[-1][0] <= seq <= r[-1][1]:  # the usual duplicate: a recent one
            return False
        i = bisect.bisect_right(r, [seq, math.inf])
        if i and r[i - 1][1] >= seq:
            return False
        join_left = bool(i) and r[i - 1][1] + 1 == seq
        join_right = i < len(r) and r[i][0] - 1 == seq
        if join_left and join_right:
            r[i - 1][1] = r[i][1]
            del r[i]
        elif join_left:
            r[i - 1][1] = seq
        elif join_right:
            r[i][0] = seq
        else:
            r.insert(i, [seq, seq])
        return True

    @property
    def count(self) -> int:
        """How many distinct sequence numbers were seen."""
        return sum(b - a + 1 for a, b in self.ranges)

    @property
    def interior_gaps(self) -> int:
        """How many are missing between the first and the last seen."""
        r = self.ranges
        return (r[-1][1] - r[0][0] + 1 - self.count) if r else 0

    def missing(self) -> list[tuple[int, int]]:
        """The ranges not seen, from seq 0 up to the last one seen (inclusive bounds)."""
        out, nxt = [], 0
        for a, b in self.ranges:
            if a > nxt:
                out.append((nxt, a - 1))
            nxt = b + 1
        return out


class SeqBook(dict[tuple[str, str], SeqRanges]):
    """The :class:`SeqRanges` of every (key, source) met."""

    def add(self, key: str, source: str, seq: int) -> bool:
        """Count ``seq`` from ``source`` on ``key``; False if it was met before."""
        r = self.get((key, source))
        if r is None:
            r = self[(key, source)] = SeqRanges()
        return r.add(seq)


#: Intervals of a source's later messages its cadence is taken from (their median: one
#: irregular step, a device's schedule restarting at the first clock, does not decide it).
JUDGE_N = 5
#: Of a source's interval, what its first message may come later than one interval after
#: the subscription and still be judged early: a busy machine's scheduling delays a publisher
#: and the recorder by tens of ms, and without it a predecessor sent that little before the
#: subscription made a false loss.
SLACK = 0.1


class EarlySources:
    """Sources whose first sequence numbers went out before the recording began.

    A plain publisher keeps no cache, so what it published before the recorder subscribed
    (a device's health from its start, before the run's first clock) is in no file. That is
    no loss, and the source's own cadence shows it: when its first message taken (seq N > 0)
    came sooner after the subscription than one of its intervals (the median of its next
    JUDGE_N, per seq; SLACK more for scheduling jitter), seq N - 1 went out before the
    subscription, and every seq before it sooner still. Times are when the router took a
    message in (its stamp, Unix s), so a sample the recorder took late (held until its
    sender's token was known, or behind a busy machine's scheduling) is judged by when it
    was sent; unstamped, when the recorder took it, never before it came: a late take only
    makes a verdict less likely. Messages sent together make the interval 0, no verdict. A
    message lost after the subscription makes the first one come at least an interval after
    it, and it stays a loss (unless it went out within the slack of the subscription, a few
    hundredths of an interval, where no rule can tell).

    ``started`` is when the subscription came up (Unix s); None judges nothing (a
    continued recording: what it lacks may be what no recorder was up for).
    """

    def __init__(self, started: float | None) -> None:
        self.started = started
        #: (key, source) -> its (seq, take time) so far, from its first message on
        self.pending: dict[tuple[str, str], list[tuple[int, float]]] = {}

    def first(self, key: str, source: str, seq: int, now: float) -> None:
        """A source's first message on ``key``: judged later, unless its seq is 0."""
        if self.started is not None and seq > 0:
            self.pending[(key, source)] = [(seq, now)]

    def later(self, key: str, source: str, seq: int, now: float) -> dict[str, str] | None:
        """A later message of a source: its verdict once JUDGE_N intervals are in (see
        :meth:`_verdict`), else None."""
        seen = self.pending.get((key, source))
        if seen is None or seq <= seen[-1][0]:
            return None
        seen.append((seq, now))
        return self._verdict(key, source) if len(seen) > JUDGE_N else None

    def rest(self) -> list[dict[str, str]]:
        """The verdicts of every source still pending (the recording ends)."""
        return [v for k in list(self.pending) if (v := self._verdict(*k)) is not None]

    def _verdict(self, key: str, source: str) -> dict[str, str] | None:
        """The ``tethertwin.before_recording`` record of a source whose seqs before its first
        one went out before the recording began, or None (then they are missing)."""
        seen = self.pending.pop((key, source))
        steps = sorted((t1 - t0) / (s1 - s0) for (s0, t0), (s1, t1) in itertools.pairwise(seen))
        if not steps:
            return None
        interval = steps[(len(steps) - 1) // 2]  # the lower median: never the larger
        first, t_first = seen[0]
        after = t_first - self.started
        if after >= interval * (1 + SLACK):
            return None
        return {
            "key": key,
            "source": source,
            "first_seq": str(first),
            "after_s": f"{after:.3f}",
            "interval_s": f"{interval:.3f}",
        }
