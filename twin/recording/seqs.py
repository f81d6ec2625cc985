"""Sequence accounting (``header.seq``): per publisher, per key, and as sets of ranges.

- :class:`SeqStats`: one publisher's messages, gaps and repeats as they arrive (the writer
  and the scan of a file);
- :class:`KeyCounts`: one key as the recorder saw it (its ``tethertwin.recorder`` figures);
- :class:`SeqRanges`: the sequence numbers met from one publisher on one key, as disjoint
  ranges, and :class:`SeqBook`, those of every (key, source): what tells a duplicate (a
  message in two segments, or met live and from a publisher's cache) from a new one.
"""

from __future__ import annotations

import bisect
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
