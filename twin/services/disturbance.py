"""The sea and the air: boat heave and drift at the winch point, wind at the UAV's height."""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping

import numpy as np
from google.protobuf.message import Message

from twin.contract import msgs, scenario, topology
from twin.contract.checkpoint import flatten, unflatten
from twin.physics.sea import BoatDrift, BoatHeave, WaveField, build_up
from twin.physics.wind import WindModel
from twin.service.messages import vec3
from twin.service.runner import Service, main


class Disturbance(Service):
    """Publishes ``usv/state`` (winch point A) and ``env/wind`` (at the station height).

    Heave: the sea surface at the boat (random-phase JONSWAP components, seeded; built up
    from calm over ``[sea] build_up_s``, a function of time, so a restart resumes it). Drift: a
    bounded second-order Gauss-Markov process. Wind: sheared mean, Dryden turbulence and
    1-cos gusts, evaluated at the planner's station height above the sea.
    """

    name = "disturbance"
    outputs = topology.provides(name)

    def __init__(self, sc: scenario.Scenario) -> None:
        super().__init__(sc)
        # Independent streams: changing the wind must not change the sea, and so on.
        sea_seed, drift_seed, wind_seed = np.random.SeedSequence(sc.run.seed).spawn(3)
        self.waves = WaveField(sc.sea, np.random.default_rng(sea_seed))
        self.heave = BoatHeave(self.waves)
        self.drift = BoatDrift(sc.drift, np.random.default_rng(drift_seed))
        self.wind = WindModel(sc.wind, np.random.default_rng(wind_seed))
        self.wind_height_m = sc.station_height_m
        self.heave_max_m = 0.0
        self.wind_max_mps = 0.0

    def stats(self) -> dict[str, float]:
        return {"heave_max_m": self.heave_max_m, "wind_max_mps": self.wind_max_mps}

    def checkpoint(self) -> dict[str, float]:
        # The waves need nothing: a fixed sum of seeded components, a function of time.
        return flatten(
            {"drift": self.drift.snapshot(), "wind": self.wind.snapshot(), **self.stats()}
        )

    def restore(self, values: Mapping[str, float]) -> None:
        snap = unflatten(values)
        self.drift.restore(snap["drift"])
        self.wind.restore(snap["wind"])
        self.heave_max_m, self.wind_max_mps = snap["heave_max_m"], snap["wind_max_mps"]

    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: Mapping[str, Message]
    ) -> dict[str, Message]:
        if tick > self.first_tick:
            (px, py), (vx, vy) = self.drift.step(dt_s)
        else:  # the initial step: the drift as it stands (at rest at the origin at tick 0)
            (px, py), (vx, vy) = self.drift.position.tolist(), self.drift.velocity.tolist()
        surface = float(self.heave.heave(t_s, px, py))
        rate = float(self.heave.heave_rate(t_s, px, py))
        if t_s < (build_up_s := self.scenario.sea.build_up_s):  # after it the factor is 1
            grow, grow_rate = build_up(t_s, build_up_s)
            surface, rate = float(grow) * surface, float(grow) * rate + float(grow_rate) * surface
        freeboard = self.scenario.tether.freeboard_m
        usv = msgs.UsvState(
            winch_point=vec3((px, py, freeboard + surface)),
            winch_velocity=vec3((vx, vy, rate)),
            heave_m=surface,
            sea_surface_z_m=surface,
            hs_m=self.scenario.sea.hs_m,
            tp_s=self.scenario.sea.tp_s,
        )
        velocity, mean, gust = self.wind.step(dt_s, self.wind_height_m)
        self.heave_max_m = max(self.heave_max_m, abs(surface))
        self.wind_max_mps = max(self.wind_max_mps, math.hypot(*velocity))
        wind = msgs.WindState(
            velocity=vec3(velocity),
            mean_speed=mean,
            height_m=self.wind_height_m,
            gust=gust,
        )
        if not math.isfinite(surface):
            raise ArithmeticError(f"heave is {surface} at t={t_s}")
        return {"usv/state": usv, "env/wind": wind}


if __name__ == "__main__":
    sys.exit(main(Disturbance))
