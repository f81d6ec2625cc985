"""The run summary, assembled from the services' last health reports and the events.

Each service keeps its own running figures (``Service.stats``) and reports them in
``health/<name>``: the supervisor never has to watch the high-rate keys, which keeps it off
the lockstep critical path. :func:`report` joins them into what ``twin launch`` prints and
``--summary-json`` writes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from twin import msgs


class Mean:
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


@dataclass
class RunRecord:
    """What the supervisor collects during a run."""

    dt_s: float
    ticks: int = 0
    health: dict[str, msgs.Health] = field(default_factory=dict)
    events: dict[str, int] = field(default_factory=dict)

    def add_event(self, kind: str) -> int:
        """Count an event of ``kind``; returns how many of that kind so far."""
        self.events[kind] = self.events.get(kind, 0) + 1
        return self.events[kind]


def _stat(record: RunRecord, service: str, name: str) -> float:
    h = record.health.get(service)
    return float(h.stats.get(name, 0.0)) if h is not None else 0.0


def report(record: RunRecord) -> dict[str, object]:
    """The summary as plain data. Units: s, N, m, Wh, W."""
    tol = _stat(record, "planner", "heave_tol_mean_m")
    err_max = _stat(record, "winch", "length_error_max_m")
    return {
        "sim_time_s": record.ticks * record.dt_s,
        "ticks": record.ticks,
        "time_fouled_s": _stat(record, "winch", "time_fouled_s"),
        "time_taut_s": _stat(record, "winch", "time_taut_s"),
        "time_slack_s": _stat(record, "winch", "time_slack_s"),
        "tension_b_max_n": _stat(record, "winch", "tension_b_max_n"),
        "tension_b_mean_n": _stat(record, "winch", "tension_b_mean_n"),
        "length_error_max_m": err_max,
        "length_error_rms_m": _stat(record, "winch", "length_error_rms_m"),
        "heave_max_m": _stat(record, "disturbance", "heave_max_m"),
        "heave_tolerance_mean_m": tol,
        # The length error in units of the reference's heave margin: 1.0 = margin used up.
        "heave_tolerance_used": err_max / tol if tol > 0 else None,
        "uav_energy_wh": _stat(record, "uav", "energy_j") / 3600.0,
        "uav_power_max_w": _stat(record, "uav", "power_max_w"),
        "winch_energy_wh": _stat(record, "winch", "energy_j") / 3600.0,
        "events": dict(sorted(record.events.items())),
        "services": {
            name: {
                "received": h.received,
                "published": h.published,
                "dropped": h.dropped,
                "rejected": h.rejected,
                "stale": h.stale,
                "loop_time_mean_ms": h.loop_time_mean_ms,
                "loop_time_max_ms": h.loop_time_max_ms,
                "cpu_time_s": h.cpu_time_s,
            }
            for name, h in sorted(record.health.items())
        },
    }
