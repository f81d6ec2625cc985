"""The UAV: a multirotor holding station, loaded by wind drag and the tether's pull."""

from __future__ import annotations

import sys
from collections.abc import Mapping

from google.protobuf.message import Message

from twin.contract import msgs, scenario, topology
from twin.contract.checkpoint import flatten, unflatten
from twin.physics.airframe import Uav as UavModel
from twin.physics.coupling import ForceLowPass
from twin.physics.power_line import PowerLine, PowerTick, thrust_limit_n
from twin.physics.reference import nominal_length, station
from twin.physics.tether import PlantTether
from twin.service.messages import vec3, xyz
from twin.service.runner import Service, main


class Uav(Service):
    """Steps the point-mass multirotor toward ``uav/setpoint`` (the initial station until one
    arrives), with the wind of ``env/wind`` and the force of ``tether/state`` at B (with the
    dynamic tether, through the coupling low-pass of ``twin.physics.coupling``).

    With ``[tether.power] enabled`` the UAV is fed over the line (``twin.physics.power_line``)
    along the deployed length ``tether/state`` reports: it steps unlimited first; if its
    mean demand over the tick is more than the line delivers, the step is taken again with
    the thrust limited, at once, to what the line delivers (the rotor power's fraction to the 2/3),
    a brownout (``power-brownout`` as one starts). It publishes ``power/state``."""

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
        on = sc.tether_power.enabled
        self.line = PowerLine(sc.tether_power, sc.winch.capacity_m) if on else None
        self.deployed_m = length  # the tether's length, as last reported
        self.brownout = self.hot = False

    def stats(self) -> dict[str, float]:
        own = {"energy_j": self.model.energy_j, "power_max_w": self.power_max_w}
        if (line := self.line) is None:
            return own
        return own | {
            "v_uav_min_v": line.v_uav_min_v,
            "time_brownout_s": line.time_brownout_s,
            "time_over_temperature_s": line.time_over_temperature_s,
            "line_loss_energy_j": line.line_loss_j,
            "supply_energy_j": line.supply_j,
            "converter_loss_energy_j": line.converter_loss_j,
            "line_uav_energy_j": line.delivered_j,
            "conductor_temp_max_c": line.temp_max_c,
            "lam_kg_m": self.scenario.tether.lam_kg_m,
        }

    def checkpoint(self) -> dict[str, float]:
        coupling = {"coupling": self.coupling.snapshot()} if self.coupling else {}
        line = {} if self.line is None else {"line": self._line_snapshot()}
        return flatten(
            {"model": self.model.snapshot(), "power_max_w": self.power_max_w, **coupling, **line}
        )

    def _line_snapshot(self) -> dict:
        return {
            **self.line.snapshot(),
            "deployed_m": self.deployed_m,
            "brownout": self.brownout,
            "hot": self.hot,
        }

    def restore(self, values: Mapping[str, float]) -> None:
        snap = unflatten(values)
        self.model.restore(snap["model"])
        self.power_max_w = snap["power_max_w"]
        if self.coupling:
            self.coupling.restore(snap["coupling"])
        if self.line is not None and "line" in snap:
            line = snap["line"]
            self.line.restore(line)
            self.deployed_m = line["deployed_m"]
            self.brownout, self.hot = bool(line["brownout"]), bool(line["hot"])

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
            args = (
                dt_s,
                xyz(sp.position) if sp else self.station,
                xyz(sp.velocity_ff) if sp else (0.0, 0.0, 0.0),
                xyz(wind.velocity) if wind else (0.0, 0.0, 0.0),
                pull,
                sp.yaw_rad if sp else None,
            )
            if tether:
                self.deployed_m = tether.length_m
            state, tick_power = self._step_model(args)
            self.power_max_w = max(self.power_max_w, state.electrical_power_w)
        else:
            state, tick_power = self.model.state(), None
        out = {
            "uav/state": msgs.UavState(
                position=vec3(state.position),
                velocity=vec3(state.velocity),
                attitude_rpy=vec3((state.roll_rad, state.pitch_rad, state.yaw_rad)),
                thrust_n=state.thrust_n,
                electrical_power_w=state.electrical_power_w,
                energy_j=state.energy_j,
            )
        }
        if self.line is not None:
            out["power/state"] = self._power_state(tick_power)
        return out

    def _step_model(self, args: tuple) -> tuple:
        """The model's step, limited by the line (class docstring); the line's tick or None."""
        if self.line is None:
            return self.model.step(*args), None
        dt_s = args[0]
        before = self.model.snapshot()
        e0 = self.model.energy_j
        state = self.model.step(*args)
        wanted = (state.energy_j - e0) / dt_s  # the tick's mean demand (W)
        deliverable = self.line.deliverable_w(self.deployed_m)
        if wanted > deliverable:
            self.model.restore(before)
            cap = thrust_limit_n(deliverable, self.scenario.uav)
            state = self.model.step(*args, max_thrust_n=cap)
        demand = (state.energy_j - e0) / dt_s
        line = self.line.step(demand, self.deployed_m, dt_s, wanted_w=wanted)
        self._power_events(line)
        return state, line

    def _power_events(self, line: PowerTick) -> None:
        """An event as a brownout or an over-temperature spell starts."""
        if line.brownout and not self.brownout:
            self.event(
                "power-brownout",
                f"the line delivers {line.p_delivered_w:.0f} W of the {line.wanted_w:.0f} W "
                f"the UAV asks for: {line.v_uav_v:.0f} V at the converter, thrust limited",
                msgs.SEVERITY_ERROR,
            )
        if line.over_temperature and not self.hot:
            self.event(
                "power-over-temperature",
                f"the conductors at {line.conductor_temp_c:.1f} C, above their rated "
                f"{self.scenario.tether_power.rated_temp_c:.0f} C ({line.current_a:.2f} A)",
                msgs.SEVERITY_ERROR,
            )
        self.brownout, self.hot = line.brownout, line.over_temperature

    def _power_state(self, line: PowerTick | None) -> msgs.PowerState:
        """``power/state``: the tick's line, or at the initial step its state with no draw."""
        if line is None:  # the initial step: nothing drawn yet
            length = self.line.energised_length_m(self.deployed_m)
            line = PowerTick(
                demand_w=0.0,
                wanted_w=0.0,
                energised_length_m=length,
                loop_resistance_ohm=length * self.line.loop_ohm_per_m(),
                current_a=0.0,
                v_uav_v=self.scenario.tether_power.supply_v,
                loss_w=0.0,
                p_supply_w=0.0,
                p_input_w=0.0,
                p_delivered_w=0.0,
                fraction=1.0,
                brownout=False,
                conductor_temp_c=self.scenario.tether_power.ambient_c + self.line.rise_k,
                over_temperature=False,
            )
        b = self.line
        return msgs.PowerState(
            demand_w=line.demand_w,
            wanted_w=line.wanted_w,
            supply_v=self.scenario.tether_power.supply_v,
            v_uav_v=line.v_uav_v,
            current_a=line.current_a,
            p_supply_w=line.p_supply_w,
            p_input_w=line.p_input_w,
            p_delivered_w=line.p_delivered_w,
            line_loss_w=line.loss_w,
            fraction=line.fraction,
            brownout=line.brownout,
            energised_length_m=line.energised_length_m,
            loop_resistance_ohm=line.loop_resistance_ohm,
            conductor_temp_c=line.conductor_temp_c,
            over_temperature=line.over_temperature,
            supply_energy_j=b.supply_j,
            uav_energy_j=b.delivered_j,
            converter_loss_j=b.converter_loss_j,
            line_loss_j=b.line_loss_j,
        )


if __name__ == "__main__":
    sys.exit(main(Uav))
