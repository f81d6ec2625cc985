"""The run summary, assembled from the services' last health reports and the events.

Each service keeps its own running figures (``Service.stats``) and reports them in
``health/<name>``: the supervisor never has to watch the high-rate keys, which keeps it off
the lockstep critical path. :func:`report` joins them into what ``twin launch`` prints and
``--summary-json`` writes.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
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

    def snapshot(self) -> dict[str, float]:
        """The running sums, for a checkpoint."""
        return {"count": self.n, "total": self.total, "total_sq": self.total_sq, "max": self.max}

    def restore(self, snap: Mapping[str, float]) -> None:
        """Take up a :meth:`snapshot`."""
        self.n = int(snap["count"])
        self.total, self.total_sq, self.max = snap["total"], snap["total_sq"], snap["max"]


@dataclass
class Fault:
    """A service lost during a run and what the supervisor did (the summary's ``faults``).

    tick, sim_time_s: the newest tick granted when the loss was seen; wall_s: wall time
    since the launch; action: "restarted", "continued", "stopped the run", ...; restarts:
    of this service so far; resumed_tick / checkpoint_tick: where a restart took over and
    the checkpoint it resumed from (-1: none); recovered_after_s: wall time from the loss
    to the new process's liveliness token.
    """

    service: str
    tick: int
    sim_time_s: float
    wall_s: float
    action: str
    restarts: int = 0
    resumed_tick: int | None = None
    checkpoint_tick: int | None = None
    recovered_after_s: float | None = None


_COUNTERS = ("received", "published", "dropped", "rejected", "stale", "cpu_time_s")


@dataclass
class RunRecord:
    """What the supervisor collects during a run.

    ``health`` holds each service's newest report; ``retired`` the last reports of its
    earlier processes (before restarts), whose counters the summary adds in; ``injected``
    the drills the supervisor carried out (at_s, kind, target).
    """

    dt_s: float
    ticks: int = 0
    health: dict[str, msgs.Health] = field(default_factory=dict)
    retired: dict[str, list[msgs.Health]] = field(default_factory=dict)
    events: dict[str, int] = field(default_factory=dict)
    faults: list[Fault] = field(default_factory=list)
    injected: list[dict[str, object]] = field(default_factory=list)

    def add_event(self, kind: str) -> int:
        """Count an event of ``kind``; returns how many of that kind so far."""
        self.events[kind] = self.events.get(kind, 0) + 1
        return self.events[kind]

    def retire(self, service: str) -> None:
        """Keep the newest report of a process about to be replaced."""
        h = self.health.pop(service, None)
        if h is not None:
            self.retired.setdefault(service, []).append(h)

    def counters(self, service: str) -> dict[str, float]:
        """A service's counters over all its processes; loop times of the newest."""
        now = self.health.get(service)
        reports = [*self.retired.get(service, ()), *([now] if now is not None else [])]
        totals = {k: sum(getattr(h, k) for h in reports) for k in _COUNTERS}
        h = reports[-1]
        return totals | {
            "loop_time_mean_ms": h.loop_time_mean_ms,
            "loop_time_max_ms": max(r.loop_time_max_ms for r in reports),
        }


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
            name: record.counters(name) for name in sorted({*record.health, *record.retired})
        },
        "faults": [dataclasses.asdict(f) for f in record.faults],
        "injected": record.injected,
    }
