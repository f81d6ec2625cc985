"""The run summary: what happened to the tether, the winch and the UAV, and to the messages.

:class:`RunStats` is fed the decoded messages of a run (live by the launcher, or from a
recording) and reduces them to the figures people compare runs by.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

from google.protobuf.message import Message

from twin import msgs


@dataclass
class MessageCounts:
    """Per key as the summariser saw it: messages, and sequence gaps/repeats."""

    messages: int = 0
    gaps: int = 0
    repeats: int = 0
    last_seq: int = -1


@dataclass
class RunStats:
    """Accumulates a run's figures. Units: s, N, m, J."""

    dt_s: float
    ticks: int = 0
    time_fouled_s: float = 0.0
    time_taut_s: float = 0.0
    time_slack_s: float = 0.0
    tension_b_max_n: float = 0.0
    tension_b_sum_n: float = 0.0
    tether_samples: int = 0
    tracking_error_max_m: float = 0.0
    tracking_error_sq_sum: float = 0.0
    tracking_samples: int = 0
    heave_tol_sum_m: float = 0.0
    heave_tol_samples: int = 0
    heave_max_m: float = 0.0
    uav_energy_j: float = 0.0
    uav_power_max_w: float = 0.0
    winch_energy_j: float = 0.0
    events: dict[str, int] = field(default_factory=dict)
    keys: dict[str, MessageCounts] = field(default_factory=dict)
    health: dict[str, dict[str, float]] = field(default_factory=dict)
    _length_ref: float = math.nan

    def add(self, suffix: str, msg: Message) -> None:
        """Account for one message received on ``suffix``."""
        counts = self.keys.setdefault(suffix, MessageCounts())
        counts.messages += 1
        seq = msg.header.seq
        if counts.last_seq >= 0:
            if seq <= counts.last_seq:
                counts.repeats += 1
            else:
                counts.gaps += seq - counts.last_seq - 1
        counts.last_seq = max(counts.last_seq, seq)
        if isinstance(msg, msgs.TetherState):
            self._tether(msg)
        elif isinstance(msg, msgs.WinchState):
            self._winch(msg)
        elif isinstance(msg, msgs.PlannerReference):
            self._length_ref = msg.length_ref_m
            self.heave_tol_sum_m += min(msg.heave_tol_up_m, msg.heave_tol_down_m)
            self.heave_tol_samples += 1
        elif isinstance(msg, msgs.UavState):
            self.uav_energy_j = msg.energy_j
            self.uav_power_max_w = max(self.uav_power_max_w, msg.electrical_power_w)
        elif isinstance(msg, msgs.UsvState):
            self.heave_max_m = max(self.heave_max_m, abs(msg.heave_m))
        elif isinstance(msg, msgs.Event):
            self.events[msg.kind] = self.events.get(msg.kind, 0) + 1
        elif isinstance(msg, msgs.Health):
            self.health[msg.service] = {
                "received": msg.received,
                "published": msg.published,
                "dropped": msg.dropped,
                "rejected": msg.rejected,
                "stale": msg.stale,
                "loop_time_mean_ms": msg.loop_time_mean_ms,
                "loop_time_max_ms": msg.loop_time_max_ms,
                "cpu_time_s": msg.cpu_time_s,
            }
        elif isinstance(msg, msgs.Clock):
            self.ticks += 1

    def _tether(self, msg: msgs.TetherState) -> None:
        regime = msg.regime
        if regime == msgs.TETHER_REGIME_FOULED:
            self.time_fouled_s += self.dt_s
        elif regime == msgs.TETHER_REGIME_TAUT:
            self.time_taut_s += self.dt_s
        elif regime == msgs.TETHER_REGIME_SLACK:
            self.time_slack_s += self.dt_s
        self.tension_b_max_n = max(self.tension_b_max_n, msg.tension_b_n)
        self.tension_b_sum_n += msg.tension_b_n
        self.tether_samples += 1

    def _winch(self, msg: msgs.WinchState) -> None:
        self.winch_energy_j += msg.motor_power_w * self.dt_s
        if math.isfinite(self._length_ref):
            err = abs(msg.length_m - self._length_ref)
            self.tracking_error_max_m = max(self.tracking_error_max_m, err)
            self.tracking_error_sq_sum += err * err
            self.tracking_samples += 1

    def report(self) -> dict[str, object]:
        """The summary as plain data (what ``--summary-json`` writes)."""
        mean_tol = self.heave_tol_sum_m / max(self.heave_tol_samples, 1)
        return {
            "sim_time_s": self.ticks * self.dt_s,
            "ticks": self.ticks,
            "time_fouled_s": round(self.time_fouled_s, 6),
            "time_taut_s": round(self.time_taut_s, 6),
            "time_slack_s": round(self.time_slack_s, 6),
            "tension_b_max_n": self.tension_b_max_n,
            "tension_b_mean_n": self.tension_b_sum_n / max(self.tether_samples, 1),
            "length_error_max_m": self.tracking_error_max_m,
            "length_error_rms_m": math.sqrt(
                self.tracking_error_sq_sum / max(self.tracking_samples, 1)
            ),
            "heave_max_m": self.heave_max_m,
            "heave_tolerance_mean_m": mean_tol,
            # The length error in units of the reference's heave margin: 1.0 = margin used up.
            "heave_tolerance_used": self.tracking_error_max_m / mean_tol if mean_tol > 0 else None,
            "uav_energy_wh": self.uav_energy_j / 3600.0,
            "uav_power_max_w": self.uav_power_max_w,
            "winch_energy_wh": self.winch_energy_j / 3600.0,
            "events": dict(sorted(self.events.items())),
            "keys": {k: asdict(v) for k, v in sorted(self.keys.items())},
            "services": dict(sorted(self.health.items())),
        }
