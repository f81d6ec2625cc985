"""Running figures a service reports in its health (mean, max, RMS), checkpointed with it."""

from __future__ import annotations

import math
from collections.abc import Mapping


class RunningStats:
    """Running mean, max and RMS of a quantity."""

    def __init__(self) -> None:
        self.n = 0
        self.total = 0.0
        self.total_sq = 0.0
        self.max = 0.0

    def add(self, value: float) -> None:
        """Account for one sample."""
        self.n += 1
        self.total += value
        self.total_sq += value * value
        self.max = max(self.max, value)

    @property
    def mean(self) -> float:
        """Mean of the samples (0 before the first)."""
        return self.total / self.n if self.n else 0.0

    @property
    def rms(self) -> float:
        """Root mean square of the samples."""
        return math.sqrt(self.total_sq / self.n) if self.n else 0.0

    def snapshot(self) -> dict[str, float]:
        """The running sums, for a checkpoint."""
        return {"count": self.n, "total": self.total, "total_sq": self.total_sq, "max": self.max}

    def restore(self, snap: Mapping[str, float]) -> None:
        """Take up a :meth:`snapshot`."""
        self.n = int(snap["count"])
        self.total, self.total_sq, self.max = snap["total"], snap["total_sq"], snap["max"]
