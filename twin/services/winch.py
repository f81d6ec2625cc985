"""The winch on the boat and the tether it pays out: drum dynamics and the elastic catenary."""

from __future__ import annotations

import base64
import sys
from collections.abc import Mapping

from google.protobuf.message import Message

from twin.contract import msgs, scenario, topology
from twin.contract.checkpoint import bytes_words, flatten, unflatten, words_bytes
from twin.physics.drum import Winch as WinchModel
from twin.physics.drum import WinchMode
from twin.physics.line_loads import RainflowCounter
from twin.physics.reference import nominal_length, station
from twin.physics.snap import SnapCounter
from twin.physics.tether import PlantTether, TetherSample
from twin.physics.tether_drag import WindProfile
from twin.physics.tether_dynamic import DynamicTether
from twin.service.messages import vec3, xyz
from twin.service.runner import Service, main
from twin.service.stats import RunningStats

_MODES = {
    msgs.WINCH_MODE_TRACK: WinchMode.TRACK,
    msgs.WINCH_MODE_HOLD: WinchMode.HOLD,
    msgs.WINCH_MODE_REEL_IN: WinchMode.REEL_IN,
}
_REGIMES = {
    "slack": msgs.TETHER_REGIME_SLACK,
    "semi-slack": msgs.TETHER_REGIME_SEMI_SLACK,
    "taut": msgs.TETHER_REGIME_TAUT,
    "fouled": msgs.TETHER_REGIME_FOULED,
}


COMMAND_TIMEOUT_S = 0.5
"""Sim seconds without a fresh winch command before the winch holds its length."""


class Winch(Service):
    """Tracks ``winch/command`` under speed/acceleration/torque limits, loaded by the tether.

    The tether runs from the winch point (``usv/state``) to the UAV (``uav/state``) with the
    paid-out length, in the wind (``env/wind``, sheared over height); its tension at A,
    from the previous step, loads the drum. Without a command yet the winch holds its
    initial length. Entering the taut or fouled regime raises an event.

    The tether plant is ``[tether] model``: "quasi-static" (solved anew each tick) or
    "dynamic" (:class:`~twin.physics.tether_dynamic.DynamicTether`, MoorDyn, stepped once a
    tick; a segment going slack raises an event). The dynamic plant lives here, inside the
    winch, not in a service of its own: the drum's length and the line's tension at A are one
    loop within the tick (the drum steps on the tension the line had, the line on the length
    the drum paid out), which a bus hop between two services would make a tick late; and a
    restart then carries both in one checkpoint.

    The line's loads are counted as they happen (``twin.physics.line_loads``): snap loads
    (a take-up after a slack segment, then a peak above k x the mean tension at A or B: a
    ``snap-load`` event as its window closes, judged against the mean so far; the run's
    count against the whole run's mean), and with ``[tether.fatigue]`` rainflow with Miner's
    sum at A and B.
    """

    name = "winch"
    inputs = topology.reads(name)
    outputs = topology.provides(name)

    def __init__(self, sc: scenario.Scenario) -> None:
        super().__init__(sc)
        length = sc.tether.initial_length_m or nominal_length(sc.planner, sc.tether.lam_kg_m)
        self.model = WinchModel(sc.winch, initial_length_m=length)
        self.tether = PlantTether(sc.tether)
        self.dynamic: DynamicTether | None = None  # model "dynamic": built at the first step
        self.slack = False
        self._reel_limited = False
        rate = sc.tether.shape_rate_hz
        self.shape_every = max(1, round(sc.run.rate_hz / rate)) if rate > 0 else 0
        # Where the boat, the UAV and the sea were last seen (the nominal state at first).
        self.a = (0.0, 0.0, sc.tether.freeboard_m)
        self.b = station(sc.planner, self.a)
        self.va = self.vb = (0.0, 0.0, 0.0)
        self.sea_z = 0.0
        self.wind = sc.mean_wind()
        self.tension_a_n = 0.0
        self.regime = ""
        self._in_failsafe = False
        self.time_in = {"slack": 0.0, "semi-slack": 0.0, "taut": 0.0, "fouled": 0.0}
        self.tension_b = RunningStats()
        self.length_error = RunningStats()
        self.tension_a_max_n = 0.0  # at the winch: what a snap does to the drum
        self.time_segment_slack_s = 0.0  # with a slack segment (the dynamic plant's snaps)
        self.rate_max_mps = 0.0  # the speed and torque this mission asked of the winch
        self.torque_max_nm = 0.0
        self.overloaded = False
        self.time_overload_s = 0.0  # the line back-driving the drum (WinchStep.overloaded)
        # Sim time the quasi-static line first reached the sea (-1: never, or the dynamic
        # plant, which rests it on the sea): the quasi-static sea is air, so every figure
        # from then on is outside that model (docs/analysis.md).
        self.outside_model_from_s = -1.0
        self._unsettled_seen, self._was_unsettled = 0, False  # the chain's count a tick ago
        self.snaps = SnapCounter()
        fat = sc.tether_fatigue
        curve = fat.curve(sc.tether.breaking_strength_n) if fat.enabled else None
        self.fatigue = (RainflowCounter(curve), RainflowCounter(curve)) if curve else None

    def stats(self) -> dict[str, float]:
        return {
            "time_fouled_s": self.time_in["fouled"],
            "time_taut_s": self.time_in["taut"],
            "time_slack_s": self.time_in["slack"],
            "tension_b_max_n": self.tension_b.max,
            "tension_a_max_n": self.tension_a_max_n,
            "time_segment_slack_s": self.time_segment_slack_s,
            "tension_b_mean_n": self.tension_b.mean,
            "length_error_max_m": self.length_error.max,
            "length_error_rms_m": self.length_error.rms,
            "energy_j": self.model.energy_j,
            "rate_max_mps": self.rate_max_mps,
            "torque_max_nm": self.torque_max_nm,
            "time_overload_s": self.time_overload_s,
            "outside_model_from_s": self.outside_model_from_s,
            # The quasi-static line's fallback (the chain) and its solves short of equilibrium.
            "time_tether_chain_s": self.tether.chain_solves * self.scenario.run.dt_s,
            "time_tether_unsettled_s": self.tether.unsettled * self.scenario.run.dt_s,
            **self._load_stats(),
        }

    def _load_stats(self) -> dict[str, float]:
        """Snap loads, and with their inputs the breaking strength and the fatigue damage."""
        snaps = self.snaps.report()
        out = {
            "snap_count": float(len(snaps)),
            "snap_amplification_max": max((e.amplification for e in snaps), default=0.0),
        }
        if (bs := self.scenario.tether.breaking_strength_n) is not None:
            out["breaking_strength_n"] = bs
        if self.fatigue is not None:
            out["fatigue_damage_a"] = self.fatigue[0].damage()
            out["fatigue_damage_b"] = self.fatigue[1].damage()
        return out

    def checkpoint(self) -> dict[str, float]:
        return flatten(
            {
                "model": self.model.snapshot(),
                "tether": self.tether.snapshot(),
                **({"dynamic": self._dynamic_snapshot()} if self.dynamic is not None else {}),
                "slack": self.slack,
                "reel_limited": self._reel_limited,
                "tension_a_n": self.tension_a_n,
                "regime": list(_REGIMES).index(self.regime) if self.regime else -1,
                "in_failsafe": self._in_failsafe,
                "time_in": self.time_in,
                "tension_b": self.tension_b.snapshot(),
                "length_error": self.length_error.snapshot(),
                "a": self.a,
                "b": self.b,
                "va": self.va,
                "vb": self.vb,
                "sea_z": self.sea_z,
                "wind": self.wind.velocity,
                "wind_height_m": self.wind.station_height_m,
                "rate_max_mps": self.rate_max_mps,
                "torque_max_nm": self.torque_max_nm,
                "tension_a_max_n": self.tension_a_max_n,
                "time_segment_slack_s": self.time_segment_slack_s,
                "overloaded": self.overloaded,
                "time_overload_s": self.time_overload_s,
                "outside_model_from_s": self.outside_model_from_s,
                "snaps": self.snaps.snapshot(),
                **(
                    {"fatigue": dict(zip("ab", (c.snapshot() for c in self.fatigue), strict=True))}
                    if self.fatigue is not None
                    else {}
                ),
            }
        )

    def restore(self, values: Mapping[str, float]) -> None:
        snap = unflatten(values)
        self.model.restore(snap["model"])
        self.tether.restore(snap["tether"])
        if "dynamic" in snap:
            self._restore_dynamic(snap["dynamic"])
        self.slack = bool(snap.get("slack", False))
        self._reel_limited = bool(snap.get("reel_limited", False))
        self.tension_a_n = snap["tension_a_n"]
        regime = int(snap["regime"])
        self.regime = list(_REGIMES)[regime] if regime >= 0 else ""
        self._in_failsafe = bool(snap["in_failsafe"])
        self.time_in = {k: snap["time_in"][k] for k in self.time_in}
        self.tension_b.restore(snap["tension_b"])
        self.length_error.restore(snap["length_error"])
        self.a, self.b, self.sea_z = tuple(snap["a"]), tuple(snap["b"]), snap["sea_z"]
        self.va = tuple(snap.get("va", (0.0, 0.0, 0.0)))
        self.vb = tuple(snap.get("vb", (0.0, 0.0, 0.0)))
        self.wind = WindProfile(
            tuple(snap["wind"]), snap["wind_height_m"], self.scenario.wind.shear_exponent
        )
        self.rate_max_mps, self.torque_max_nm = snap["rate_max_mps"], snap["torque_max_nm"]
        self.tension_a_max_n = snap.get("tension_a_max_n", 0.0)
        self.time_segment_slack_s = snap.get("time_segment_slack_s", 0.0)
        self.overloaded = bool(snap.get("overloaded", False))
        self.time_overload_s = snap.get("time_overload_s", 0.0)
        self._unsettled_seen = self.tether.unsettled
        self.outside_model_from_s = snap.get("outside_model_from_s", -1.0)
        if "snaps" in snap:
            self.snaps.restore(snap["snaps"])
        if self.fatigue is not None and "fatigue" in snap:
            for counter, end in zip(self.fatigue, "ab", strict=True):
                counter.restore(snap["fatigue"][end])

    @classmethod
    def hint(cls, exc: Exception) -> str:
        """What to try when the tether plant raised: the other plant."""
        notes = super().hint(exc)
        other = "quasi-static" if isinstance(exc, ValueError) else "dynamic"
        return notes or f'try tether.model = "{other}"'

    def _dynamic_snapshot(self) -> dict:
        """The dynamic plant's snapshot as checkpoint numbers (MoorDyn's bytes as words)."""
        snap = dict(self.dynamic.snapshot())
        snap["moordyn"] = bytes_words(base64.b64decode(snap["moordyn"]))
        return snap

    def _restore_dynamic(self, snap: Mapping) -> None:
        """A dynamic plant carrying on from :meth:`_dynamic_snapshot`."""
        snap = dict(snap)
        snap["moordyn"] = base64.b64encode(words_bytes(snap["moordyn"])).decode("ascii")
        snap["version"] = int(snap["version"])
        sc = self.scenario
        if self.dynamic is not None:
            self.dynamic.close()  # frees its MoorDyn system now, not at garbage collection
        self.dynamic = DynamicTether(
            sc.tether, snap["a"], snap["b"], snap["length_m"], None, tick_s=sc.run.dt_s
        )
        self.dynamic.restore(snap)

    def _tether_sample(
        self, initial: bool, dt_s: float, a, b, length_m: float, sea_z: float, with_shape: bool
    ) -> TetherSample:
        """The tether this tick, from the scenario's plant.

        The dynamic line starts on its equilibrium where the boat and the UAV first are, at
        the first step with inputs, moving with them. The initial step has none (its A and B
        are nominal), so it is the quasi-static line's; starting the line there would jerk its
        ends onto the real ones within a tick (a 500 N snap, measured). Until the line has
        stepped once, the sample is the quasi-static one it starts on. The line follows any
        length the drum pays out (it re-lays its mesh beyond its reel's travel) down to its
        shortest line, which only a drum's ``min_length_m`` below it reaches.
        """
        if initial or self.scenario.tether.model == "quasi-static":
            return self.tether.solve(a, b, length_m, sea_z, with_shape, self.wind)
        if self.dynamic is None:
            self.dynamic = DynamicTether(
                self.scenario.tether,
                a,
                b,
                length_m,
                self.wind,
                tick_s=dt_s,
                va_world=self.va,
                vb_world=self.vb,
                sea_surface_z_m=sea_z,
            )  # on the lumped line's equilibrium: the quasi-static tensions to ~1 %
            return self.tether.solve(a, b, length_m, sea_z, with_shape, self.wind)
        lo, hi = self.dynamic.length_range_m
        plant_length = min(max(length_m, lo), hi)
        if plant_length != length_m and not self._reel_limited:
            self._reel_limited = True  # said once: the drum's min_length_m is a setting
            self.event(
                "reel-limit",
                f"paid-out {length_m:.2f} m is outside the lengths the dynamic tether "
                f"represents [{lo:.2f}, {hi:.2f}] m: the line keeps {plant_length:.2f} m",
                msgs.SEVERITY_ERROR,
            )
        return self.dynamic.step(a, b, plant_length, dt_s, sea_z, with_shape, self.wind)

    def _failsafe(self, tick: int, t_s: float, cmd, uav) -> int:
        """The mode to run: the command's, or a fail-safe (each change is an event).

        No command for COMMAND_TIMEOUT_S of sim time (the planner died, hung or lost its
        inputs): hold the present length rather than act on a stale reference. The UAV
        reports it has landed: reel in, whatever the planner says.
        """
        if tick == self.first_tick:
            return msgs.WINCH_MODE_HOLD  # nothing to follow yet at the initial state
        if uav is not None and uav.landed:
            mode, why = msgs.WINCH_MODE_REEL_IN, "the UAV reports it has landed: reeling in"
        elif cmd is None or t_s - cmd.header.sim_time_s > COMMAND_TIMEOUT_S:
            held = self.model.length_m
            mode = msgs.WINCH_MODE_HOLD
            why = f"no winch command for {COMMAND_TIMEOUT_S} s: holding {held:.2f} m"
        else:
            if self._in_failsafe:
                self._in_failsafe = False
                self.event("failsafe-clear", "fresh commands again", msgs.SEVERITY_INFO)
            return cmd.mode if cmd.mode in _MODES else msgs.WINCH_MODE_HOLD
        if not self._in_failsafe:
            self._in_failsafe = True
            self.event("failsafe", why, msgs.SEVERITY_ERROR)
        return mode

    def _unsettled(self, sample: TetherSample) -> None:
        """An event as the quasi-static line's chain first stops short of equilibrium (its
        nearest state is used; the time is ``time_tether_unsettled_s``)."""
        now = self.tether.unsettled > self._unsettled_seen
        self._unsettled_seen = self.tether.unsettled
        if now and not self._was_unsettled:
            self.event(
                "tether-unsettled",
                f"the tether's chain did not settle (T_A {sample.tension_a_n:.2f} N, least "
                f"tension {sample.min_segment_tension_n:.2f} N): its nearest state is used",
                msgs.SEVERITY_ERROR,
            )
        self._was_unsettled = now

    def _overload(self, overloaded: bool, dt_s: float, m: WinchModel) -> None:
        """Count the time the line back-drives the drum; an event as it starts."""
        self.time_overload_s += dt_s if overloaded else 0.0
        if overloaded and not self.overloaded:
            p = m.params
            self.event(
                "winch-overload",
                f"the line back-drives the drum: T_A {self.tension_a_n:.1f} N against the "
                f"motor's {p.max_torque_nm / p.drum_radius_m:.0f} N, line at "
                f"{m.rate_mps:+.2f} m/s (limit {p.max_speed_mps:.2f})",
                msgs.SEVERITY_ERROR,
            )
        self.overloaded = overloaded

    def _count_loads(self, t_s: float, sample: TetherSample) -> None:
        """Feed the snap and fatigue counters; an event for a snap as its window closes."""
        ta, tb = sample.tension_a_n, sample.tension_b_n
        snap = self.snaps.add(t_s, ta, tb, sample.slack)
        if snap is not None:
            self.event(
                "snap-load",
                f"snap load at {snap.t_taut_s:.2f} s: peaks T_A {snap.peak_a_n:.1f} N, T_B "
                f"{snap.peak_b_n:.1f} N, {snap.amplification:.2f}x the mean tension so far",
            )
        if self.fatigue is not None:
            self.fatigue[0].add(ta)
            self.fatigue[1].add(tb)

    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: Mapping[str, Message]
    ) -> dict[str, Message]:
        usv = inputs.get("usv/state")
        uav = inputs.get("uav/state")
        cmd = inputs.get("winch/command")
        a = self.a = xyz(usv.winch_point) if usv else self.a
        b = self.b = xyz(uav.position) if uav else self.b
        self.va = xyz(usv.winch_velocity) if usv else self.va  # where the dynamic line starts
        self.vb = xyz(uav.velocity) if uav else self.vb
        sea_z = self.sea_z = usv.sea_surface_z_m if usv else self.sea_z
        if (air := inputs.get("env/wind")) is not None:
            exponent = self.scenario.wind.shear_exponent
            self.wind = WindProfile(xyz(air.velocity), air.height_m, exponent)
        m = self.model
        mode_msg = self._failsafe(tick, t_s, cmd, uav)
        if tick > self.first_tick:
            if mode_msg == msgs.WINCH_MODE_TRACK:
                st = m.step(dt_s, cmd.length_ref_m, cmd.rate_ff_mps, self.tension_a_n)
            else:
                st = m.step(dt_s, m.length_m, 0.0, self.tension_a_n, _MODES[mode_msg])
            ref, saturated, power = st.length_ref_m, st.saturated, st.electrical_power_w
            self.rate_max_mps = max(self.rate_max_mps, abs(m.rate_mps))
            self.torque_max_nm = max(self.torque_max_nm, abs(m.motor_torque_nm))
            self._overload(st.overloaded, dt_s, m)
        else:
            ref, saturated, power = m.length_m, False, 0.0
        with_shape = bool(self.shape_every) and (
            tick % self.shape_every == 0 or tick == self.first_tick
        )
        sample = self._tether_sample(
            tick == self.first_tick, dt_s, a, b, m.length_m, sea_z, with_shape
        )
        self.tension_a_n = sample.tension_a_n
        self._unsettled(sample)
        if sample.slack != self.slack:
            self.slack = sample.slack
            if sample.slack:
                self.event(
                    "segment-slack",
                    f"a tether segment went slack (T_A {sample.tension_a_n:.1f} N, "
                    f"T_B {sample.tension_b_n:.1f} N): it snaps taut again",
                )
        if tick > self.first_tick:
            self.time_in[sample.regime] += dt_s
            self.tension_b.add(sample.tension_b_n)
            self.tension_a_max_n = max(self.tension_a_max_n, sample.tension_a_n)
            self.time_segment_slack_s += dt_s if sample.slack else 0.0
            if cmd is not None:
                self.length_error.add(abs(m.length_m - cmd.length_ref_m))
            self._count_loads(t_s, sample)
        quasi_static = self.scenario.tether.model == "quasi-static"
        if sample.regime == "fouled" and quasi_static and self.outside_model_from_s < 0.0:
            self.outside_model_from_s = t_s
        if sample.regime != self.regime:
            if sample.regime in ("taut", "fouled"):
                self.event(
                    sample.regime,
                    f"tether {sample.regime}: T_B {sample.tension_b_n:.1f} N, "
                    f"clearance {sample.clearance_m:.2f} m, length {m.length_m:.2f} m",
                )
            self.regime = sample.regime
        winch = msgs.WinchState(
            length_m=m.length_m,
            rate_mps=m.rate_mps,
            accel_mps2=m.accel_mps2,
            motor_torque_nm=m.motor_torque_nm,
            motor_power_w=power,
            tension_n=sample.tension_a_n,
            length_ref_m=ref,
            mode=mode_msg,
            saturated=saturated,
        )
        tether = msgs.TetherState(
            dx_m=sample.dx_m,
            dy_m=sample.dy_m,
            length_m=sample.length_m,
            a_m=sample.a_m,
            tension_a_n=sample.tension_a_n,
            tension_b_n=sample.tension_b_n,
            alpha_rad=sample.alpha_rad,
            beta_rad=sample.beta_rad,
            clearance_m=sample.clearance_m,
            regime=_REGIMES[sample.regime],
            force_on_uav=vec3(sample.force_on_uav),
            # Dicts: protobuf fills the repeated field in place instead of copying 24
            # messages built first (half the cost).
            shape=[{"x": x, "y": y, "z": z} for x, y, z in sample.shape],
            lowest_point=vec3(sample.lowest_point),
            stretch_m=sample.stretch_m,
            min_segment_tension_n=sample.min_segment_tension_n,
            slack=sample.slack,
        )
        # Published in this order: the UAV waits for the tether, nobody for the winch state.
        return {"tether/state": tether, "winch/state": winch}


if __name__ == "__main__":
    sys.exit(main(Winch))
