"""The newest telemetry the bridge holds, and what it counted."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

# -- the bridge ----------------------------------------------------------------------------


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass
class Telemetry:
    """Newest valid values from the autopilot, world frame (wall times are monotonic)."""

    position: tuple[float, float, float] | None = None
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    local_at: float = -math.inf
    global_at: float = -math.inf
    global_position: tuple[float, float, float] | None = None
    global_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    power_w: float = 0.0
    power_at: float | None = None
    battery_power: dict[int, tuple[float, float]] = field(default_factory=dict)
    battery_energy_j: dict[int, float] = field(default_factory=dict)
    energy_j: float = 0.0
    power_max_w: float = 0.0
    landed: bool = False


@dataclass
class BridgeCounters:
    mavlink_messages: int = 0
    bad_data: int = 0
    rejected_fields: int = 0
    ignored: int = 0
    setpoints_received: int = 0
    setpoints_sent: int = 0
    setpoints_unsent: int = 0
    published: int = 0
    stale_periods: int = 0
    last_error: str = ""
