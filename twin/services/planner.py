"""The catenary reference planner: tether length for the winch, station for the UAV."""

from __future__ import annotations

import functools
import sys
from collections.abc import Mapping

from google.protobuf.message import Message

from twin.contract import msgs, scenario, topology
from twin.contract.checkpoint import flatten, unflatten
from twin.physics import catenary, reference
from twin.physics.reference import (
    LowPass,
    PlannerParams,
    ReferenceTable,
    station,
    table_columns,
)
from twin.service.cache import cache_key, cached_arrays
from twin.service.messages import vec3, xyz
from twin.service.runner import Service, main
from twin.service.stats import RunningStats

_METHODS = {
    "robust": msgs.LENGTH_METHOD_ROBUST,
    "slack": msgs.LENGTH_METHOD_SLACK,
    "min_tension": msgs.LENGTH_METHOD_MIN_TENSION,
    "fixed": msgs.LENGTH_METHOD_FIXED,
}


@functools.lru_cache(maxsize=32)
def _reference_table(params: PlannerParams, lam_kg_m: float, n: int = 3001) -> ReferenceTable:
    """The planner's table, its columns from the disk cache when this machine built it before;
    one per process and parameters (a campaign worker runs many missions on it, read only)."""
    key = cache_key((params, lam_kg_m, catenary.G, n), (catenary, reference))
    columns = cached_arrays(
        "reference", key, lambda: table_columns(params, lam_kg_m, catenary.G, n)
    )
    return ReferenceTable(params, lam_kg_m, catenary.G, n, columns=columns)


class Planner(Service):
    """From the measured A (``usv/state``) and B (``uav/state``): dx, dy, r and the reference.

    The length follows the instantaneous geometry (the winch is meant to absorb heave); the
    UAV's station follows only the boat's low-passed position, at the recommended offset.
    """

    name = "planner"
    inputs = topology.reads(name)
    outputs = topology.provides(name)

    def __init__(self, sc: scenario.Scenario) -> None:
        super().__init__(sc)
        p = sc.planner
        self.table = _reference_table(p, sc.tether.lam_kg_m)
        self.a = (0.0, 0.0, sc.tether.freeboard_m)
        self.b = station(p, self.a)
        self.boat_filter = LowPass(p.station_filter_s, self.a)
        self.previous_length: float | None = None
        self.heave_tol = RunningStats()

    def stats(self) -> dict[str, float]:
        return {"heave_tol_mean_m": self.heave_tol.mean}

    def checkpoint(self) -> dict[str, float]:
        return flatten(
            {
                "a": self.a,
                "b": self.b,
                "boat": self.boat_filter.value,
                # None only before the first step, and checkpoints follow steps.
                "previous_length_m": self.previous_length or 0.0,
                "heave_tol": self.heave_tol.snapshot(),
            }
        )

    def restore(self, values: Mapping[str, float]) -> None:
        snap = unflatten(values)
        self.a, self.b = tuple(snap["a"]), tuple(snap["b"])
        self.boat_filter.value = tuple(snap["boat"])
        self.previous_length = snap["previous_length_m"]
        self.heave_tol.restore(snap["heave_tol"])

    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: Mapping[str, Message]
    ) -> dict[str, Message]:
        usv, uav = inputs.get("usv/state"), inputs.get("uav/state")
        # Before any input (the initial step): where the boat and UAV were last seen.
        a = self.a = xyz(usv.winch_point) if usv else self.a
        b = self.b = xyz(uav.position) if uav else self.b
        dx = ((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2) ** 0.5
        ref = self.table.lookup(dx, b[2] - a[2])
        rate = (
            0.0
            if self.previous_length is None or tick == self.first_tick
            else (ref.length_ref_m - self.previous_length) / dt_s
        )
        # A rate the drum can follow: a jump of the reference (the first inputs after the
        # initial step, which saw none) is the position loop's to close; differenced, it
        # was a rate of 70 m/s that the winch rightly rejected as out of range.
        v_max = self.scenario.winch.max_speed_mps
        rate = min(max(rate, -v_max), v_max)
        self.previous_length = ref.length_ref_m
        self.heave_tol.add(min(ref.heave_tol_up_m, ref.heave_tol_down_m))
        p = self.scenario.planner
        reference = msgs.PlannerReference(
            dx_m=ref.dx_m,
            dy_m=ref.dy_m,
            r=ref.r,
            length_ref_m=ref.length_ref_m,
            length_slack_m=ref.length_slack_m,
            length_min_m=ref.length_min_m,
            length_taut_m=ref.length_taut_m,
            tension_a_pred_n=ref.tension_a_n,
            tension_b_pred_n=ref.tension_b_n,
            alpha_pred_rad=ref.alpha_rad,
            beta_pred_rad=ref.beta_rad,
            heave_tol_up_m=ref.heave_tol_up_m,
            heave_tol_down_m=ref.heave_tol_down_m,
            method=_METHODS[p.method],
            tension_limit=p.tension_limit,
            from_polynomial=ref.from_polynomial,
        )
        command = msgs.WinchCommand(
            mode=msgs.WINCH_MODE_TRACK, length_ref_m=ref.length_ref_m, rate_ff_mps=rate
        )
        first = tick == self.first_tick
        boat = self.boat_filter.value if first else self.boat_filter.step(dt_s, a)
        setpoint = msgs.UavSetpoint(position=vec3(station(p, boat)), velocity_ff=vec3((0, 0, 0)))
        # Published in this order: what the winch and the UAV wait for first.
        return {"winch/command": command, "uav/setpoint": setpoint, "planner/reference": reference}


if __name__ == "__main__":
    sys.exit(main(Planner))
