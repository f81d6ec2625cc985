"""The tether's power line stepped in time: the scenario's ``[tether.power]`` and its books.

:mod:`twin.physics.power` solves the line at one instant; :class:`PowerLine` carries what
lasts from tick to tick: the conductors' temperature rise (so R' is the previous tick's
temperature's), the energies (supply = UAV + converter loss + line loss, tick by tick), the
time in brownout and over temperature, the least UAV voltage and the hottest conductor.

Brownout and thrust: the converter cannot deliver more than ``eta P_avail``
(:func:`~twin.physics.power.available_input_power_w`), so the UAV's thrust is limited to
what that power lifts. For an ideal rotor (momentum theory, ``P = T^1.5 / k``) the thrust
fraction is the rotor power's fraction to the 2/3: :func:`thrust_limit_n` inverts the
airframe's power model, the avionics served first.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from twin.physics import power
from twin.physics.airframe import UavParams, induced_power_w


@dataclass(frozen=True)
class PowerParams:
    """The DC line from the winch's supply to the UAV (scenario table ``[tether.power]``).

    enabled: off by default (the twin then has no power model, as before). supply_v: V_s
    at the winch (V); v_min_v: the converter's least input voltage (V); efficiency: its
    eta. Conductors: gauge_awg of material ("copper", "aluminium"), n_conductors split
    between the two legs, or loop_ohm_per_m (both legs' resistance per metre at 20 C,
    ohm/m) which then replaces the gauge's. Build (for the line's mass per metre and
    outer diameter): insulation_thickness_m, insulation_density_kg_m3, strength_area_m2 and
    strength_density_kg_m3 of the strength member (aramid 1440, UHMWPE 975 kg/m^3),
    jacket_thickness_m and jacket_density_kg_m3 (polyurethane 1200), fill_factor;
    lambda_from_build: the tether's lam_kg_m and diameter_m follow from the build (giving
    them too is an error). reel_energised: the drum's stored length (capacity minus
    deployed) carries current too. Heating: ambient_c (C), h_w_m2_k (W/(m^2 K)) at the
    surface, rated_temp_c (C) the insulation's limit.
    """

    enabled: bool = False
    supply_v: float = 400.0
    v_min_v: float = 250.0
    efficiency: float = 0.95
    gauge_awg: int = 22
    material: str = "copper"
    n_conductors: int = 2
    loop_ohm_per_m: float | None = None
    insulation_thickness_m: float = power.INSULATION_THICKNESS_M
    insulation_density_kg_m3: float = power.INSULATION_DENSITY_KG_M3
    strength_area_m2: float = 1.0e-6
    strength_density_kg_m3: float = 1440.0
    jacket_thickness_m: float = 0.5e-3
    jacket_density_kg_m3: float = 1200.0
    fill_factor: float = power.FILL_FACTOR
    lambda_from_build: bool = False
    reel_energised: bool = False
    ambient_c: float = 25.0
    h_w_m2_k: float = power.CONVECTION_W_M2_K
    rated_temp_c: float = 90.0

    def validate(self) -> None:
        """Raise ValueError naming the first bad field (the build's own checks included)."""
        for name, lo, hi in (
            ("supply_v", 1.0, 1.0e5),
            ("v_min_v", 0.0, 1.0e5),
            ("efficiency", 0.05, 1.0),
            ("ambient_c", -60.0, 80.0),
            ("h_w_m2_k", 0.1, 1.0e4),
            ("rated_temp_c", -20.0, 500.0),
        ):
            v = getattr(self, name)
            if not (lo <= v <= hi):  # also NaN
                raise ValueError(f"{name}={v!r} must be in [{lo}, {hi}]")
        if self.v_min_v >= self.supply_v:
            raise ValueError(f"v_min_v={self.v_min_v!r} must be below supply_v={self.supply_v!r}")
        if self.loop_ohm_per_m is not None and not (0.0 <= self.loop_ohm_per_m <= 100.0):
            raise ValueError(f"loop_ohm_per_m={self.loop_ohm_per_m!r} must be in [0, 100]")
        self.build()  # gauge, material, thicknesses, densities, n_conductors

    def build(self) -> power.LineBuild:
        """The line's build: its mass per metre, outer diameter, loop R' at 20 C."""
        wire = power.conductor(
            self.gauge_awg,
            self.material,
            self.insulation_thickness_m,
            self.insulation_density_kg_m3,
        )
        return power.line_build(
            wire,
            self.strength_area_m2,
            self.strength_density_kg_m3,
            self.jacket_thickness_m,
            self.jacket_density_kg_m3,
            self.n_conductors,
            self.fill_factor,
        )

    @property
    def alpha_per_k(self) -> float:
        """The conductors' temperature coefficient of resistance (1/K)."""
        return power.MATERIALS[self.material].alpha_per_k


def thrust_limit_n(delivered_w: float, params: UavParams) -> float:
    """The most thrust (N) ``delivered_w`` (W at the UAV's bus) lifts: the inverse of
    :func:`~twin.physics.airframe.induced_power_w`, the avionics served first; at least
    1 mN (a thrust axis needs a length)."""
    rotor_w = max(delivered_w - params.avionics_power_w, 0.0)
    one_newton = induced_power_w(1.0, params) - params.avionics_power_w  # = 1 / k
    return max((rotor_w / one_newton) ** (2.0 / 3.0), 1.0e-3)


@dataclass(frozen=True)
class PowerTick:
    """The line at one tick: its state (power.LineState's fields as floats) and more.

    demand_w: what the UAV drew (W); wanted_w: what it would have drawn unlimited (W);
    energised_length_m (m); loop_resistance_ohm (ohm);
    conductor_temp_c (C) at the tick's end; brownout: the demand was cut; over_temperature:
    the conductors are above their rating.
    """

    demand_w: float
    wanted_w: float
    energised_length_m: float
    loop_resistance_ohm: float
    current_a: float
    v_uav_v: float
    loss_w: float
    p_supply_w: float
    p_input_w: float
    p_delivered_w: float
    fraction: float
    brownout: bool
    conductor_temp_c: float
    over_temperature: bool


class PowerLine:
    """The line from tick to tick (module docstring). capacity_m: the drum's (m)."""

    def __init__(self, params: PowerParams, capacity_m: float) -> None:
        params.validate()
        self.params = params
        self.capacity_m = capacity_m
        b = params.build()
        self.loop_r20_ohm_per_m = (
            b.loop_r20_ohm_per_m if params.loop_ohm_per_m is None else params.loop_ohm_per_m
        )
        self.outer_diameter_m = b.outer_diameter_m
        self.mass_kg_per_m = b.mass_kg_per_m
        self.time_constant_s = power.thermal_time_constant_s(
            b.heat_capacity_j_per_m_k, b.outer_diameter_m, params.h_w_m2_k
        )
        self.rise_k = 0.0
        self.supply_j = self.delivered_j = self.converter_loss_j = self.line_loss_j = 0.0
        self.time_brownout_s = self.time_over_temperature_s = 0.0
        self.v_uav_min_v = params.supply_v
        self.temp_max_c = params.ambient_c

    def energised_length_m(self, deployed_m: float) -> float:
        """The length carrying current (m): deployed, plus the reel's if it is energised."""
        deployed = max(deployed_m, 0.0)
        return max(deployed, self.capacity_m) if self.params.reel_energised else deployed

    def loop_ohm_per_m(self) -> float:
        """Both legs' resistance per metre (ohm/m) at the conductors' present temperature."""
        temp = self.params.ambient_c + self.rise_k
        return float(power.resistance_at(self.loop_r20_ohm_per_m, self.params.alpha_per_k, temp))

    def deliverable_w(self, deployed_m: float) -> float:
        """The most the converter can give the UAV now (W): eta P_avail (inf for R = 0)."""
        return self._deliverable(self.energised_length_m(deployed_m), self.loop_ohm_per_m())

    def _deliverable(self, length_m: float, r_per_m: float) -> float:
        p = self.params
        r = length_m * r_per_m
        return p.efficiency * float(power.available_input_power_w(p.supply_v, r, p.v_min_v))

    def step(
        self, demand_w: float, deployed_m: float, dt_s: float, wanted_w: float | None = None
    ) -> PowerTick:
        """Serve ``demand_w`` (W, the UAV's mean over the tick) for ``dt_s`` (s) over
        ``deployed_m`` (m): R' at the previous tick's temperature, then the heating.

        wanted_w: what the UAV would have drawn unlimited (W; default ``demand_w``): above
        what the line delivers, the tick is a brownout and ``fraction`` is of it.
        """
        p = self.params
        length = self.energised_length_m(deployed_m)
        r_per_m = self.loop_ohm_per_m()
        s = power.solve_line(
            max(demand_w, 0.0), length, p.supply_v, r_per_m, p.efficiency, p.v_min_v
        )
        current = float(s.current_a)
        steady = float(power.steady_rise_k(current, r_per_m, self.outer_diameter_m, p.h_w_m2_k))
        self.rise_k = float(power.step_rise_k(self.rise_k, steady, dt_s, self.time_constant_s))
        temp, hot = power.over_temperature(self.rise_k, p.ambient_c, p.rated_temp_c)
        delivered = float(s.p_delivered_w)
        wanted = demand_w if wanted_w is None else wanted_w
        brownout = bool(s.brownout) or wanted > self._deliverable(length, r_per_m)
        tick = PowerTick(
            demand_w=demand_w,
            wanted_w=wanted,
            energised_length_m=length,
            loop_resistance_ohm=length * r_per_m,
            current_a=current,
            v_uav_v=float(s.v_uav_v),
            loss_w=float(s.loss_w),
            p_supply_w=float(s.p_supply_w),
            p_input_w=float(s.p_input_w),
            p_delivered_w=delivered,
            fraction=min(delivered / wanted, 1.0) if wanted > 0.0 else 1.0,
            brownout=brownout,
            conductor_temp_c=float(temp),
            over_temperature=bool(hot),
        )
        self.supply_j += tick.p_supply_w * dt_s
        self.delivered_j += tick.p_delivered_w * dt_s
        self.converter_loss_j += (tick.p_input_w - tick.p_delivered_w) * dt_s
        self.line_loss_j += tick.loss_w * dt_s
        self.v_uav_min_v = min(self.v_uav_min_v, tick.v_uav_v)
        self.temp_max_c = max(self.temp_max_c, tick.conductor_temp_c)
        self.time_over_temperature_s += dt_s if tick.over_temperature else 0.0
        self.time_brownout_s += dt_s if brownout else 0.0
        return tick

    _STATE = (
        "rise_k",
        "supply_j",
        "delivered_j",
        "converter_loss_j",
        "line_loss_j",
        "time_brownout_s",
        "time_over_temperature_s",
        "v_uav_min_v",
        "temp_max_c",
    )

    def snapshot(self) -> dict[str, float]:
        """What lasts between ticks, as checkpoint numbers."""
        return {name: getattr(self, name) for name in self._STATE}

    def restore(self, snap: Mapping[str, float]) -> None:
        """Carry on from a :meth:`snapshot`."""
        for name in self._STATE:
            setattr(self, name, float(snap[name]))
