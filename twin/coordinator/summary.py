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

from twin.contract import msgs


@dataclass
class Fault:
    """A service lost during a run and what the supervisor did (the summary's ``faults``).

    tick, sim_time_s: the newest tick granted when the loss was seen; wall_s: wall time
    since the launch; reason: why it was declared lost ("killed by SIGKILL", "stopped
    (state T) for 2.0 s", ...); action: "restarted", "came back", "continued", "stopped
    the run", ...; restarts: of this service so far; resumed_tick / checkpoint_tick: where a
    restart took over and the checkpoint it resumed from (-1: none); recovered_after_s:
    wall time from the loss to the new process's (or the returning provider's) liveliness
    token, None while it is not back.
    """

    service: str
    tick: int
    sim_time_s: float
    wall_s: float
    action: str
    reason: str = ""
    restarts: int = 0
    resumed_tick: int | None = None
    checkpoint_tick: int | None = None
    recovered_after_s: float | None = None

    @property
    def recovered(self) -> bool:
        """The service is back (restarted, or the provider returned)."""
        return self.recovered_after_s is not None


_COUNTERS = ("received", "published", "dropped", "rejected", "stale", "cpu_time_s")
MAX_EVENT_KINDS = 64
"""Distinct event kinds counted by name; more (a forger inventing kinds) go under OTHER_KINDS."""
OTHER_KINDS = "(other kinds)"
_KIND_CHARS = 48  # a kind is a short word: longer ones are cut, so a forger cannot bloat it


@dataclass
class RunRecord:
    """What the supervisor collects during a run.

    ``health`` holds each service's newest report; ``retired`` the last reports of its
    earlier processes (before restarts), whose counters the summary adds in; ``untaken``
    those of them whose running figures the next process did not take up (an external
    provider that came back starts afresh: its figures are combined, :func:`combined`);
    ``injected``
    the drills the supervisor carried out (at_s, kind, target); ``rejected`` the
    supervision messages it refused, by reason (a payload naming another service than its
    key, an ack beyond the grant, ...).
    """

    dt_s: float
    ticks: int = 0
    health: dict[str, msgs.Health] = field(default_factory=dict)
    retired: dict[str, list[msgs.Health]] = field(default_factory=dict)
    untaken: dict[str, list[msgs.Health]] = field(default_factory=dict)
    events: dict[str, int] = field(default_factory=dict)
    faults: list[Fault] = field(default_factory=list)
    injected: list[dict[str, object]] = field(default_factory=list)
    rejected: dict[str, int] = field(default_factory=dict)

    def add_event(self, kind: str) -> int:
        """Count an event of ``kind``; returns how many of that kind so far."""
        kind = kind[:_KIND_CHARS]
        if kind not in self.events and len(self.events) >= MAX_EVENT_KINDS:
            kind = OTHER_KINDS
        self.events[kind] = self.events.get(kind, 0) + 1
        return self.events[kind]

    def reject(self, why: str) -> int:
        """Count a refused supervision message; returns how many for that reason so far."""
        self.rejected[why] = self.rejected.get(why, 0) + 1
        return self.rejected[why]

    def retire(self, service: str, taken_up: bool = True) -> None:
        """Keep the newest report of a process about to be replaced; ``taken_up``: the next
        process resumes its running figures (a restart from its checkpoint)."""
        h = self.health.pop(service, None)
        if h is not None:
            self.retired.setdefault(service, []).append(h)
            if not taken_up:
                self.untaken.setdefault(service, []).append(h)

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


def combined(name: str, reports: list[msgs.Health]) -> float:
    """One running figure over processes that each started afresh (0.0 without reports).

    By its name: a maximum (``*max*``) is the largest, a minimum (``*_min_*``) the least; a
    time, an energy, a count or a damage (``time_*``, ``*energy*``, ``*count*``,
    ``*damage*``) the sum; a mean or an RMS the average weighted by each process's
    ``published`` count (its share of the ticks).
    """
    values = [(float(h.stats.get(name, 0.0)), max(int(h.published), 1)) for h in reports]
    if not values:
        return 0.0
    if len(values) == 1:
        # Exactly the process's figure: sqrt(v^2 w / w) can differ from v in its last bit,
        # and w (what it published, events included) varies with a busy machine's timing.
        return values[0][0]
    if "max" in name:
        return max(v for v, _ in values)
    if "_min_" in name:
        return min(v for v, _ in values)
    if name.startswith("time_") or any(w in name for w in ("energy", "count", "damage")):
        return sum(v for v, _ in values)
    weight = sum(w for _, w in values)
    if "rms" in name:
        return math.sqrt(sum(v * v * w for v, w in values) / weight)
    return sum(v * w for v, w in values) / weight


def _stat(record: RunRecord, service: str, name: str) -> float:
    now = record.health.get(service)
    return combined(name, [*record.untaken.get(service, ()), *([now] if now else [])])


def _first(record: RunRecord, service: str, name: str) -> float | None:
    """The earliest of a sim time each process reports (negative: never), or None."""
    now = record.health.get(service)
    reports = [*record.untaken.get(service, ()), *([now] if now else [])]
    times = [float(h.stats[name]) for h in reports if h.stats.get(name, -1.0) >= 0.0]
    return min(times, default=None)


def _reported(record: RunRecord, service: str, name: str) -> bool:
    """Whether ``service`` reports the figure ``name`` (the power model's, for instance, only
    when it is on)."""
    now = record.health.get(service)
    return now is not None and name in now.stats


def _per_hour(damage: float, sim_time_s: float) -> float:
    return damage * 3600.0 / sim_time_s if sim_time_s > 0.0 else 0.0


def _life_h(per_hour: float) -> float | None:
    """Hours to Miner's 1 at ``per_hour``; None (JSON null) for no damage: an infinite life."""
    return 1.0 / per_hour if per_hour > 0.0 else None


def design(record: RunRecord) -> dict[str, object]:
    """The tether designer's figures (issue 26): power over the line, safety factors, snap
    loads, fatigue; None where the scenario does not ask for them."""
    sim_time_s = record.ticks * record.dt_s
    power = _reported(record, "uav", "supply_energy_j")
    out: dict[str, object] = {
        "min_v_uav_v": _stat(record, "uav", "v_uav_min_v") if power else None,
        "brownout_s": _stat(record, "uav", "time_brownout_s") if power else None,
        "over_temperature_s": _stat(record, "uav", "time_over_temperature_s") if power else None,
        "line_loss_wh": _stat(record, "uav", "line_loss_energy_j") / 3600.0 if power else None,
        "supply_wh": _stat(record, "uav", "supply_energy_j") / 3600.0 if power else None,
        "converter_loss_wh": (
            _stat(record, "uav", "converter_loss_energy_j") / 3600.0 if power else None
        ),
        "line_uav_wh": _stat(record, "uav", "line_uav_energy_j") / 3600.0 if power else None,
        "max_conductor_temp_c": _stat(record, "uav", "conductor_temp_max_c") if power else None,
        "lam_kg_m": _stat(record, "uav", "lam_kg_m") if power else None,
        "snap_count": int(_stat(record, "winch", "snap_count")),
        "worst_snap_amplification": _stat(record, "winch", "snap_amplification_max"),
    }
    bs = _stat(record, "winch", "breaking_strength_n")
    for end in ("a", "b"):
        peak = _stat(record, "winch", f"tension_{end}_max_n")
        given = _reported(record, "winch", "breaking_strength_n")
        out[f"safety_factor_{end}"] = (bs / peak if peak > 0.0 else None) if given else None
    for end in ("a", "b"):
        fatigue = _reported(record, "winch", f"fatigue_damage_{end}")
        per_hour = _per_hour(_stat(record, "winch", f"fatigue_damage_{end}"), sim_time_s)
        out[f"fatigue_damage_per_hour_{end}"] = per_hour if fatigue else None
        out[f"fatigue_life_h_{end}"] = _life_h(per_hour) if fatigue else None
    return out


def report(record: RunRecord) -> dict[str, object]:
    """The summary as plain data. Units: s, N, m, Wh, W, V, C."""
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
        "tension_a_max_n": _stat(record, "winch", "tension_a_max_n"),
        "time_segment_slack_s": _stat(record, "winch", "time_segment_slack_s"),
        "length_error_max_m": err_max,
        "length_error_rms_m": _stat(record, "winch", "length_error_rms_m"),
        "heave_max_m": _stat(record, "disturbance", "heave_max_m"),
        "heave_tolerance_mean_m": tol,
        # The length error in units of the reference's heave margin: 1.0 = margin used up.
        # Under a millimetre there is no margin (the slack length's is zero up to rounding).
        "heave_tolerance_used": err_max / tol if tol > 1e-3 else None,
        "uav_energy_wh": _stat(record, "uav", "energy_j") / 3600.0,
        "uav_power_max_w": _stat(record, "uav", "power_max_w"),
        "winch_energy_wh": _stat(record, "winch", "energy_j") / 3600.0,
        "winch_rate_max_mps": _stat(record, "winch", "rate_max_mps"),
        "winch_torque_max_nm": _stat(record, "winch", "torque_max_nm"),
        "time_winch_overload_s": _stat(record, "winch", "time_overload_s"),
        "time_tether_chain_s": _stat(record, "winch", "time_tether_chain_s"),
        "time_tether_unsettled_s": _stat(record, "winch", "time_tether_unsettled_s"),
        "outside_model_from_s": _first(record, "winch", "outside_model_from_s"),
        **design(record),
        "events": dict(sorted(record.events.items())),
        "services": {
            name: record.counters(name) for name in sorted({*record.health, *record.retired})
        },
        "faults": [dataclasses.asdict(f) for f in record.faults],
        "injected": record.injected,
        "supervisor_rejected": dict(sorted(record.rejected.items())),
    }


# -- outcome and exit code ------------------------------------------------------------------

EXIT_COMPLETE = 0
"""The clock reached the end with every service, and the recording (if any) is complete."""
EXIT_FAILED = 1
"""The run failed to start or ended early (Ctrl-C, ``on_loss = "stop"``, ...)."""
EXIT_DEGRADED = 3
"""The clock reached the end, but a service (or the recorder) was lost and not recovered."""
EXIT_RECORDING_INCOMPLETE = 4
"""Everything else went well, but the recording misses messages or is damaged."""

_STATUS = {
    EXIT_COMPLETE: "complete",
    EXIT_FAILED: "failed",
    EXIT_DEGRADED: "degraded",
    EXIT_RECORDING_INCOMPLETE: "recording-incomplete",
}


def recording_complete(check: Mapping[str, object]) -> bool:
    """A recording check (``twin.recording.audit``) with nothing missing, no gap, no damage."""
    return bool(check["complete"]) and check["missing"] == 0 and check["gaps"] == 0


def _recording_reason(check: Mapping[str, object]) -> str:
    """What is wrong with the recording: the audit's reason names the gap or the file."""
    return f"recording {check['path']} incomplete: {check['reason']}"


def outcome(
    *,
    failure: str | None,
    faults: list[Fault],
    recording: Mapping[str, object] | None,
) -> dict[str, object]:
    """The run's status, exit code and reasons; the most severe wins (1 > 3 > 4 > 0).

    failure: why the run failed to start or ended early (None: the clock reached the end);
    faults: every loss, each either recovered or not; recording: the recording check, or
    None when the run was not recorded.
    """
    reasons: list[tuple[int, str]] = []
    if failure is not None:
        reasons.append((EXIT_FAILED, failure))
    for f in faults:
        if not f.recovered:
            reasons.append((EXIT_DEGRADED, f"{f.service} lost ({f.reason}): {f.action}"))
    if recording is not None and not recording_complete(recording):
        reasons.append((EXIT_RECORDING_INCOMPLETE, _recording_reason(recording)))
    # The codes' severity is not their numeric order: 1 > 3 > 4 > 0.
    severity = [EXIT_COMPLETE, EXIT_RECORDING_INCOMPLETE, EXIT_DEGRADED, EXIT_FAILED]
    code = max((c for c, _ in reasons), key=severity.index, default=EXIT_COMPLETE)
    ordered = sorted(reasons, key=lambda r: -severity.index(r[0]))
    return {"status": _STATUS[code], "exit_code": code, "reasons": [r for _, r in ordered]}
