"""Power over the tether: conductors, the DC line to the UAV's converter, conductor heating.

The line is a two-wire DC loop from the winch's supply (voltage ``V_s`` at the winch) to the
UAV's DC/DC converter (efficiency ``eta``, minimum input voltage ``V_min``). ``R`` is the loop
resistance (out and back) of the energised length: the deployed length, plus the reel's stored
length when the designer says the drum's winding is energised too.

Per tick the converter draws ``P_in = P / eta`` for the UAV's demand ``P`` (W), so its input
current ``I`` satisfies ``P_in = (V_s - I R) I``. The low-current root is taken:
``I = (V_s - sqrt(V_s^2 - 4 R P_in)) / (2 R)``, evaluated as ``2 P_in / (V_s + sqrt(...))``
(identical algebra, no cancellation, finite at ``R = 0``). Then ``V_uav = V_s - I R`` and
the line loss is ``I^2 R``; the supply gives ``V_s I = V_uav I + I^2 R``.

Brownout rule: the converter input power the line can give at a terminal voltage ``V`` is
``V (V_s - V) / R``. The converter cannot run below ``V_min``, and no root exists above
``V_s^2 / (4 R)`` (the discriminant's zero, at ``V = V_s / 2``). So the most it can take is at
``V_op = max(V_min, V_s / 2)``: ``P_avail = V_op (V_s - V_op) / R`` (0 if ``V_s < V_min``).
A demand with ``P_in <= P_avail`` is met in full; a larger one is a brownout: the converter
folds back to ``V_op`` and takes ``P_avail``, the UAV gets ``eta P_avail``, and the UAV's
thrust is to be limited to the fraction ``eta P_avail / P`` of its demand.

Conductor data (:func:`conductor`): diameters from the AWG definition
``d = 0.127 mm * 92^((36 - n) / 39)`` (ASTM B258), solid-equivalent cross-section (stranded
conductors of a gauge carry about the same metal); resistivity and temperature coefficient at
20 C from IEC 60028 (annealed copper, 1/58 ohm mm^2/m, 0.00393 /K) and ASTM B230 / IEC 60889
(aluminium 1350-H19, 61 % IACS, 0.028264 ohm mm^2/m, 0.00403 /K); densities 8890 and 2705
kg/m^3.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from twin.physics.checks import check_range as _check

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

T_REF_C = 20.0
"""Reference temperature (C) of the tabulated resistivities."""


@dataclass(frozen=True)
class Material:
    """A conductor metal: resistivity at 20 C (ohm m), its temperature coefficient (1/K),
    density (kg/m^3) and specific heat (J/(kg K))."""

    name: str
    resistivity_ohm_m: float
    alpha_per_k: float
    density_kg_m3: float
    specific_heat_j_kg_k: float


MATERIALS: dict[str, Material] = {
    # IEC 60028 International Annealed Copper Standard; c_p from CRC Handbook.
    "copper": Material("copper", 1.0 / 58.0e6, 0.00393, 8890.0, 385.0),
    # ASTM B230 / IEC 60889 aluminium 1350-H19, 61 % IACS; c_p from CRC Handbook.
    "aluminium": Material("aluminium", 0.028264e-6, 0.00403, 2705.0, 897.0),
}

INSULATION_THICKNESS_M = 0.25e-3
"""Default radial insulation allowance (m) on each conductor: thin-wall fluoropolymer."""
INSULATION_DENSITY_KG_M3 = 2150.0
"""Default insulation density (kg/m^3): FEP/PTFE."""


def awg_diameter_m(gauge: ArrayLike) -> FloatArray:
    """Solid conductor diameter (m) of AWG ``gauge`` (0 = 1/0, -1 = 2/0, -2 = 3/0, -3 = 4/0).

    ASTM B258: ``d = 0.127 mm * 92^((36 - n) / 39)``, so AWG 36 is 0.005 in and 4/0 is
    0.46 in exactly.
    """
    n = np.asarray(gauge, dtype=float)
    if np.any(~np.isfinite(n)) or np.any(n < -3) or np.any(n > 56):
        raise ValueError(f"AWG gauge must be in [-3 (4/0), 56], got {gauge!r}")
    return 0.127e-3 * 92.0 ** ((36.0 - n) / 39.0)


@dataclass(frozen=True)
class Conductor:
    """One insulated conductor of the line.

    diameter_m: metal diameter; area_m2: metal cross-section; r20_ohm_per_m: resistance of
    one conductor per metre at 20 C; alpha_per_k: its temperature coefficient;
    mass_kg_per_m: metal plus insulation per metre; heat_capacity_j_per_m_k: of the metal
    per metre (the insulation's is left out, so heating is if anything faster than real);
    outer_diameter_m: over the insulation.
    """

    material: str
    diameter_m: float
    area_m2: float
    r20_ohm_per_m: float
    alpha_per_k: float
    mass_kg_per_m: float
    heat_capacity_j_per_m_k: float
    outer_diameter_m: float


def conductor(
    gauge: int,
    material: str = "copper",
    insulation_thickness_m: float = INSULATION_THICKNESS_M,
    insulation_density_kg_m3: float = INSULATION_DENSITY_KG_M3,
) -> Conductor:
    """The :class:`Conductor` of AWG ``gauge`` in ``material`` ("copper" or "aluminium")."""
    if material not in MATERIALS:
        raise ValueError(f"conductor material must be one of {sorted(MATERIALS)}, got {material!r}")
    _check("conductor", "insulation_thickness_m", insulation_thickness_m, 0.0, 0.01)
    _check("conductor", "insulation_density_kg_m3", insulation_density_kg_m3, 0.0, 5000.0)
    m = MATERIALS[material]
    d = float(awg_diameter_m(gauge))
    area = math.pi * d * d / 4.0
    d_out = d + 2.0 * insulation_thickness_m
    insulation_area = math.pi * (d_out * d_out - d * d) / 4.0
    return Conductor(
        material=material,
        diameter_m=d,
        area_m2=area,
        r20_ohm_per_m=m.resistivity_ohm_m / area,
        alpha_per_k=m.alpha_per_k,
        mass_kg_per_m=m.density_kg_m3 * area + insulation_density_kg_m3 * insulation_area,
        heat_capacity_j_per_m_k=m.density_kg_m3 * area * m.specific_heat_j_kg_k,
        outer_diameter_m=d_out,
    )


def resistance_at(r20_ohm_per_m: ArrayLike, alpha_per_k: float, temp_c: ArrayLike) -> FloatArray:
    """Resistance per metre (ohm/m) at ``temp_c`` (C): ``R20 (1 + alpha (T - 20))``."""
    return np.asarray(r20_ohm_per_m, dtype=float) * (
        1.0 + alpha_per_k * (np.asarray(temp_c, dtype=float) - T_REF_C)
    )


@dataclass(frozen=True)
class LineState:
    """The line at one tick (arrays of the broadcast shape).

    current_a: loop current; v_uav_v: voltage at the converter's input; loss_w: I^2 R in the
    energised length; p_supply_w: V_s I from the winch's supply; p_input_w: V_uav I into the
    converter; p_delivered_w: eta p_input_w to the UAV's bus; fraction: p_delivered_w over
    the demand (1 for zero demand): the share of the demanded thrust power the UAV may use;
    brownout: the demand was not met (the converter held at V_op, or V_s < V_min).
    """

    current_a: FloatArray
    v_uav_v: FloatArray
    loss_w: FloatArray
    p_supply_w: FloatArray
    p_input_w: FloatArray
    p_delivered_w: FloatArray
    fraction: FloatArray
    brownout: BoolArray


def available_input_power_w(
    supply_v: ArrayLike, loop_resistance_ohm: ArrayLike, v_min_v: ArrayLike
) -> FloatArray:
    """Most converter input power (W) the line gives without going below ``v_min_v``.

    ``V_op (V_s - V_op) / R`` with ``V_op = max(V_min, V_s / 2)``; inf for ``R = 0`` (and
    ``V_s >= V_min``), 0 for ``V_s < V_min``.
    """
    v_s, r, v_min = np.broadcast_arrays(
        np.asarray(supply_v, dtype=float),
        np.asarray(loop_resistance_ohm, dtype=float),
        np.asarray(v_min_v, dtype=float),
    )
    v_op = np.maximum(v_min, 0.5 * v_s)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        p = v_op * (v_s - v_op) / r
    p = np.where(r == 0.0, math.inf, p)
    return np.where(v_s < v_min, 0.0, p)


def solve_line(
    demand_w: ArrayLike,
    energised_length_m: ArrayLike,
    supply_v: float,
    loop_ohm_per_m: ArrayLike,
    efficiency: float,
    v_min_v: float,
) -> LineState:
    """Solve the DC line for the UAV's electrical demand (module docstring: root, brownout).

    demand_w: the UAV's electrical demand P at its bus (W, >= 0); energised_length_m: deployed
    (+ stored, if energised) length (m); supply_v: V_s at the winch (V); loop_ohm_per_m:
    resistance per metre of tether of both conductors together (ohm/m, at the conductor's
    temperature: :func:`resistance_at`, times 2); efficiency: the converter's eta in (0, 1];
    v_min_v: its minimum input voltage (V). Arguments broadcast.
    """
    _check("power", "supply_v", supply_v, 0.0, 1.0e5)
    _check("power", "efficiency", efficiency, 1.0e-6, 1.0)
    _check("power", "v_min_v", v_min_v, 0.0, 1.0e5)
    p, length, r_per_m = np.broadcast_arrays(
        np.asarray(demand_w, dtype=float),
        np.asarray(energised_length_m, dtype=float),
        np.asarray(loop_ohm_per_m, dtype=float),
    )
    for name, a in (("demand_w", p), ("energised_length_m", length), ("loop_ohm_per_m", r_per_m)):
        if not np.all(np.isfinite(a) & (a >= 0.0)):
            raise ValueError(f"power.{name} must be finite and >= 0")
    r = length * r_per_m
    p_in_demand = p / efficiency
    p_avail = available_input_power_w(supply_v, r, v_min_v)
    # Decided on power, not on the computed discriminant's sign: at the threshold the
    # discriminant rounds to either side of 0, the comparison of powers does not.
    brownout = p_in_demand > p_avail
    p_in = np.where(brownout, p_avail, p_in_demand)
    disc = np.maximum(supply_v * supply_v - 4.0 * r * p_in, 0.0)
    denom = supply_v + np.sqrt(disc)
    with np.errstate(divide="ignore", invalid="ignore"):
        current = np.where(p_in > 0.0, 2.0 * p_in / denom, 0.0)
    v_uav = supply_v - current * r
    loss = current * current * r
    p_input = v_uav * current
    delivered = efficiency * p_input
    with np.errstate(divide="ignore", invalid="ignore"):
        fraction = np.where(p > 0.0, np.minimum(delivered / p, 1.0), 1.0)
    return LineState(
        current_a=current,
        v_uav_v=v_uav,
        loss_w=loss,
        p_supply_w=supply_v * current,
        p_input_w=p_input,
        p_delivered_w=delivered,
        fraction=fraction,
        brownout=brownout,
    )


# --------------------------------------------------------------------------------------
# Conductor heating: a first-order (lumped, per metre) thermal model
# --------------------------------------------------------------------------------------

CONVECTION_W_M2_K = 15.0
"""Default film coefficient (W/(m^2 K)) at the line's outer surface: natural convection of a
3-8 mm cylinder in still air (Churchill-Chu: 10-12 at a 40 K rise) plus radiation (about 6 at
emissivity 0.9); any wind or downwash raises it, so this errs hot."""


def steady_rise_k(
    current_a: ArrayLike,
    loop_ohm_per_m: ArrayLike,
    outer_diameter_m: float,
    h_w_m2_k: float = CONVECTION_W_M2_K,
) -> FloatArray:
    """Steady temperature rise (K) of the line over the air: ``I^2 R' / (h pi D)``.

    R' is the loop's resistance per metre (both conductors heat the one jacket) and D the
    line's outer diameter, through whose surface the heat leaves. The line is taken as
    isothermal across its section (conductors and jacket at one temperature).
    """
    _check("thermal", "outer_diameter_m", outer_diameter_m, 1.0e-5, 1.0)
    _check("thermal", "h_w_m2_k", h_w_m2_k, 1.0e-3, 1.0e4)
    i = np.asarray(current_a, dtype=float)
    return i * i * np.asarray(loop_ohm_per_m, dtype=float) / (h_w_m2_k * math.pi * outer_diameter_m)


def thermal_time_constant_s(
    heat_capacity_j_per_m_k: float, outer_diameter_m: float, h_w_m2_k: float = CONVECTION_W_M2_K
) -> float:
    """Time constant (s) of the line's rise: ``C' / (h pi D)``, C' its heat capacity per metre."""
    _check("thermal", "heat_capacity_j_per_m_k", heat_capacity_j_per_m_k, 1.0e-9, 1.0e7)
    _check("thermal", "outer_diameter_m", outer_diameter_m, 1.0e-5, 1.0)
    _check("thermal", "h_w_m2_k", h_w_m2_k, 1.0e-3, 1.0e4)
    return heat_capacity_j_per_m_k / (h_w_m2_k * math.pi * outer_diameter_m)


def step_rise_k(
    rise_k: ArrayLike, steady_k: ArrayLike, dt_s: float, time_constant_s: float
) -> FloatArray:
    """The rise (K) after ``dt_s`` toward ``steady_k`` (held over the step).

    The exact solution of ``tau dθ/dt = θ_ss - θ`` for a constant θ_ss, so any dt is stable.
    """
    _check("thermal", "dt_s", dt_s, 0.0, 1.0e9)
    _check("thermal", "time_constant_s", time_constant_s, 1.0e-9, 1.0e12)
    decay = math.exp(-dt_s / time_constant_s)
    steady = np.asarray(steady_k, dtype=float)
    return steady + (np.asarray(rise_k, dtype=float) - steady) * decay


def over_temperature(
    rise_k: ArrayLike, ambient_c: ArrayLike, rated_c: float
) -> tuple[FloatArray, BoolArray]:
    """Conductor temperature (C) = ambient + rise, and whether it exceeds ``rated_c`` (C)."""
    temp = np.asarray(ambient_c, dtype=float) + np.asarray(rise_k, dtype=float)
    return temp, temp > rated_c


# --------------------------------------------------------------------------------------
# The line's mass per metre (the paper's lambda) from its parts
# --------------------------------------------------------------------------------------

FILL_FACTOR = 0.8
"""Default share of the core's circle the round parts fill (a laid round cable: 0.75-0.85)."""


@dataclass(frozen=True)
class LineBuild:
    """A tether's build: its conductors, strength member, jacket; what follows from them.

    mass_kg_per_m: the paper's lambda; outer_diameter_m: over the jacket (for drag and
    cooling); loop_r20_ohm_per_m: both conductors' resistance per metre at 20 C;
    heat_capacity_j_per_m_k: the conductors' metal per metre.
    """

    mass_kg_per_m: float
    outer_diameter_m: float
    loop_r20_ohm_per_m: float
    heat_capacity_j_per_m_k: float


def line_build(
    wire: Conductor,
    strength_area_m2: float,
    strength_density_kg_m3: float,
    jacket_thickness_m: float,
    jacket_density_kg_m3: float,
    n_conductors: int = 2,
    fill_factor: float = FILL_FACTOR,
    outer_diameter_m: float | None = None,
) -> LineBuild:
    """The line's build from ``n_conductors`` of ``wire``, a strength member and a jacket.

    The conductors are split evenly between the outgoing and the return leg, so the loop's
    resistance per metre is ``4 R' / n`` (``2 R'`` for the usual pair).

    The core's diameter is that of a circle whose ``fill_factor`` the insulated conductors and
    the strength member fill; the jacket is an annulus of ``jacket_thickness_m`` over it.
    ``outer_diameter_m`` (a datasheet's), when given, replaces the estimate; the jacket is
    then the annulus of that thickness inside it. Strength member: e.g. aramid 1440 kg/m^3,
    UHMWPE 975 kg/m^3; jacket: e.g. polyurethane 1200 kg/m^3.
    """
    if not (isinstance(n_conductors, int) and 2 <= n_conductors <= 64 and n_conductors % 2 == 0):
        raise ValueError(
            f"line_build.n_conductors must be an even int in [2, 64], got {n_conductors!r}"
        )
    _check("line_build", "strength_area_m2", strength_area_m2, 0.0, 1.0e-2)
    _check("line_build", "strength_density_kg_m3", strength_density_kg_m3, 0.0, 2.0e4)
    _check("line_build", "jacket_thickness_m", jacket_thickness_m, 0.0, 0.05)
    _check("line_build", "jacket_density_kg_m3", jacket_density_kg_m3, 0.0, 5000.0)
    _check("line_build", "fill_factor", fill_factor, 0.1, 1.0)
    wire_area = math.pi * wire.outer_diameter_m**2 / 4.0
    core_area = (n_conductors * wire_area + strength_area_m2) / fill_factor
    d = (
        math.sqrt(4.0 * core_area / math.pi) + 2.0 * jacket_thickness_m
        if outer_diameter_m is None
        else float(outer_diameter_m)
    )
    if outer_diameter_m is not None:
        _check("line_build", "outer_diameter_m", d, 2.0 * jacket_thickness_m, 1.0)
    jacket_area = math.pi * jacket_thickness_m * (d - jacket_thickness_m)
    mass = (
        n_conductors * wire.mass_kg_per_m
        + strength_density_kg_m3 * strength_area_m2
        + jacket_density_kg_m3 * jacket_area
    )
    return LineBuild(
        mass_kg_per_m=mass,
        outer_diameter_m=d,
        loop_r20_ohm_per_m=4.0 * wire.r20_ohm_per_m / n_conductors,
        heat_capacity_j_per_m_k=n_conductors * wire.heat_capacity_j_per_m_k,
    )
