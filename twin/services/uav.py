"""The UAV: a multirotor holding station, loaded by wind drag and the tether's pull."""

from __future__ import annotations

import sys
from collections.abc import Mapping

from google.protobuf.message import Message

from twin.contract import msgs, scenario, topology
from twin.contract.checkpoint import flatten, unflatten
from twin.physics.airframe import Uav as UavModel
from twin.physics.coupling import ForceLowPass
from twin.physics.reference import nominal_length, station
from twin.physics.tether import PlantTether
from twin.service.messages import vec3, xyz
from twin.service.runner import Service, main


class Uav(Service):
    """Steps the point-mass multirotor toward ``uav/setpoint`` (the initial station until one
    arrives), with the wind of ``env/wind`` and the force of ``tether/state`` at B (with the
    dynamic tether, through the coupling low-pass of ``twin.physics.coupling``)."""

    name = "uav"
    inputs = topology.reads(name)
    outputs = topology.provides(name)

    def __init__(self, sc: scenario.Scenario) -> None:
        super().__init__(sc)
        a0 = (0.0, 0.0, sc.tether.freeboard_m)
        self.station = station(sc.planner, a0)
        self.model = UavModel(sc.uav, position=self.station)
        # Start trimmed as the winch starts: the nominal line's pull in the mean wind, and the
        # mean wind's drag (trimmed for the calm line alone, it sagged 0.45 m in the first
        # seconds of a Beaufort 5 run, the line's tension ringing with it).
        length = sc.tether.initial_length_m or nominal_length(sc.planner, sc.tether.lam_kg_m)
        wind = sc.mean_wind()
        line = PlantTether(sc.tether).solve(a0, self.station, length, 0.0, False, wind)
        self.model.trim(line.force_on_uav, wind.velocity)
        self.power_max_w = 0.0
        cutoff = sc.tether.uav_coupling_hz
        self.coupling = ForceLowPass(cutoff, sc.run.dt_s) if cutoff else None

    def stats(self) -> dict[str, float]:
        return {"energy_j": self.model.energy_j, "power_max_w": self.power_max_w}

    def checkpoint(self) -> dict[str, float]:
        coupling = {"coupling": self.coupling.snapshot()} if self.coupling else {}
        return flatten(
            {"model": self.model.snapshot(), "power_max_w": self.power_max_w, **coupling}
        )

    def restore(self, values: Mapping[str, float]) -> None:
        snap = unflatten(values)
        self.model.restore(snap["model"])
        self.power_max_w = snap["power_max_w"]
        if self.coupling:
            self.coupling.restore(snap["coupling"])

    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: Mapping[str, Message]
    ) -> dict[str, Message]:
        if tick > self.first_tick:
            sp = inputs.get("uav/setpoint")
            wind = inputs.get("env/wind")
            tether = inputs.get("tether/state")
            pull = xyz(tether.force_on_uav) if tether else (0.0, 0.0, 0.0)
            if tether and self.coupling:  # only real pulls: it starts settled on the first
                pull = self.coupling(pull)
            state = self.model.step(
                dt_s,
                xyz(sp.position) if sp else self.station,
                xyz(sp.velocity_ff) if sp else (0.0, 0.0, 0.0),
                xyz(wind.velocity) if wind else (0.0, 0.0, 0.0),
                pull,
                sp.yaw_rad if sp else None,
            )
            self.power_max_w = max(self.power_max_w, state.electrical_power_w)
        else:
            state = self.model.state()
        return {
            "uav/state": msgs.UavState(
                position=vec3(state.position),
                velocity=vec3(state.velocity),
                attitude_rpy=vec3((state.roll_rad, state.pitch_rad, state.yaw_rad)),
                thrust_n=state.thrust_n,
                electrical_power_w=state.electrical_power_w,
                energy_j=state.energy_j,
            )
        }


if __name__ == "__main__":
    sys.exit(main(Uav))
