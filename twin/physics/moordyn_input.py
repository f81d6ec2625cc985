"""The dynamic tether's MoorDyn model: how the line is cut into segments (a main line and a
reel, :func:`layout`), its time step, its mass and sea contact, and the input file MoorDyn
reads (:func:`input_file`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from twin.physics import tether_drag
from twin.physics.tether import TetherParams

Vec = tuple[float, float, float]

DEPTH_OFFSET_M = -300.0
"""The sea surface under the boat (MoorDyn's seabed) sits this far below MoorDyn's fluid
surface."""
CFL = 1.2
"""Time step times the axial wave speed over the shortest segment. Measured: with ZETA 0.4,
stable at 1.4 through a reel-in that leaves the reel slack; with MoorDyn's usual 0.8
(overdamped short segments) it diverges there above 0.8."""
ZETA = 0.4
"""The line's internal axial damping, a fraction of each segment's critical damping."""
REEL_MIN_FRACTION = 0.6
"""Shortest reel segment (fully reeled in) over the longest (``reel_segment_m``)."""
MIN_MAIN_M = 1.0
"""The shortest main line a mesh with a reel leaves."""
MIN_TRAVEL_M = 0.25
"""The least reel travel worth a reel: a line too short for it rescales every segment."""
SHORTEST_M = 0.25
"""The shortest line the plant represents (m)."""


def line_mass_kg_m(lam_kg_m: float, diameter_m: float, rho: float) -> float:
    """MoorDyn's mass per metre for the tether: its own plus the displaced fluid's, which
    cancels the buoyancy MoorDyn applies, so the weight is the tether's in air."""
    return lam_kg_m + rho * math.pi * diameter_m**2 / 4.0


def sea_contact(params: TetherParams) -> tuple[float, float, float]:
    """The sea surface as MoorDyn's seabed: its stiffness kBot (Pa/m), its damping cBot
    (Pa s/m) and the angular frequency (rad/s) of a node on it.

    The stiffness is MoorDyn's default for a seabed, 3e6 Pa/m: the tether's weight sinks it
    27 um, and a line paid out onto it lands 1.1 mm deep (``bench/bench_tether_dynamic.py
    --sea``; water's own hydrostatic stiffness, rho_w g = 1e4 Pa/m, let it 35 cm under). The
    damping is critical for a node on that spring, so a landing line does not bounce:
    MoorDyn's default, 3e5 Pa s/m, is 30x that, and the plant's RK4 step of 0.16 ms is
    unstable with it (NaN 2.7 s into that landing, measured).
    """
    kbot = 3.0e6
    mass = line_mass_kg_m(params.lam_kg_m, params.diameter_m, tether_drag.RHO_AIR_KG_M3)
    omega = math.sqrt(kbot * params.diameter_m / mass)
    return kbot, 2.0 * omega * mass / params.diameter_m, omega


def input_file(
    *,
    points: Sequence[tuple[str, Vec]],
    lines: Sequence[tuple[int, int, float, int]],
    ea_n: float,
    lam_kg_m: float,
    diameter_m: float,
    cd: float,
    rho: float,
    g: float,
    dt_s: float,
    options: Mapping[str, object],
    zeta: float = 0.8,
    seabed: tuple[float, float] | None = None,
) -> str:
    """A MoorDyn input file for tether lines in air. ``points``: (Fixed|Coupled|Free, world
    position) numbered from 1; ``lines``: (point A, point B, unstretched m, segments); every
    line is the tether (its mass carries the fluid's buoyancy; internal damping ``zeta`` of
    critical). World z is shifted by ``DEPTH_OFFSET_M``. ``seabed``: (kBot, cBot) of a
    contact at world z = 0 (MoorDyn's seabed there, no friction); None: the seabed 2 km down.
    MoorDyn moves its seabed down to any point given below it: give none there."""
    mass = line_mass_kg_m(lam_kg_m, diameter_m, rho)
    line_type = f"{float(diameter_m)!r} {mass:.12f} {float(ea_n)!r} {-float(zeta)!r} 0 "
    line_type += f"{float(cd)!r} 0 0 0"
    point_rows = "\n".join(
        f"{i} {kind} {float(p[0])!r} {float(p[1])!r} {float(p[2]) + DEPTH_OFFSET_M!r} 0 0 0 0"
        for i, (kind, p) in enumerate(points, start=1)
    )
    line_rows = "\n".join(
        f"{i} tether {pa} {pb} {float(length)!r} {n} -"
        for i, (pa, pb, length, n) in enumerate(lines, start=1)
    )
    if seabed is None:
        bottom = "2000       WtrDpth"
    else:
        kbot, cbot = seabed
        bottom = f"{-DEPTH_OFFSET_M!r} WtrDpth\n{float(kbot)!r} kBot\n{float(cbot)!r} cBot"
    option_rows = "\n".join(f"{value} {name}" for name, value in options.items())
    return f"""--------------------- MoorDyn Input File ------------------------------------
tethertwin: the tether in air
----------------------- LINE TYPES ------------------------------------------
TypeName   Diam    Mass/m     EA     BA/-zeta    EI    Cd     Ca    CdAx    CaAx
(name)     (m)     (kg/m)     (N)    (N-s/-)     (N-m^2) (-)  (-)   (-)     (-)
tether  {line_type}
---------------------- POINTS --------------------------------
ID  Attachment  X  Y  Z  Mass  Volume  CdA  Ca
(#) (-) (m) (m) (m) (kg) (m^3) (m^2) (-)
{point_rows}
---------------------- LINES --------------------------------------
ID   LineType   AttachA  AttachB  UnstrLen  NumSegs  LineOutputs
(#)  (name)     (#)      (#)      (m)       (-)      (-)
{line_rows}
---------------------- OPTIONS -----------------------------------------
0          writeLog
{bottom}
{float(rho)!r}      rho
{float(g)!r}       g
RK4        tScheme
{float(dt_s)!r}     dtM
1          disableOutTime
{option_rows}
------------------------- need this line -------------------------------------
"""


# --- meshes and the static chain -----------------------------------------------------------


@dataclass(frozen=True)
class Layout:
    """A mesh of the line: reel segments (0: no reel, every segment rescales), the reel's
    length as laid, its shortest and longest, the main line's length and segments, the
    paid-out lengths the mesh takes (m; beyond them the line is re-laid), and the axial wave
    speed sqrt(EA / m) (m/s) that bounds the time step."""

    reel_segments: int
    reel_initial_m: float
    reel_min_m: float
    reel_max_m: float
    main_m: float
    segments: int
    length_lo_m: float
    length_hi_m: float
    wave_speed_mps: float

    def to_dict(self) -> dict:
        return dict(vars(self))


def _layout_value(name: str, value: float) -> float | int:
    """A Layout field from a snapshot (which may carry every number as a float)."""
    if name in ("reel_segments", "segments"):
        if value != int(value):
            raise ValueError(f"layout {name}={value!r} is not a whole number")
        return int(value)
    return float(value)


def _main_segments(params: TetherParams, shortest_m: float) -> int:
    """The main line's segments: ``segments``, fewer on a line so short that they would be
    shorter than the reel's shortest (which sets the time step), but at least 4 (a line of
    2 lumps half its weight in one node: its tension errs ~20 % at 0.5 m)."""
    if params.reel_segment_m == 0.0:
        return params.segments
    fit = math.floor(shortest_m / (REEL_MIN_FRACTION * params.reel_segment_m))
    return min(params.segments, max(4, fit))


def layout(params: TetherParams, length_m: float) -> Layout:
    """The mesh laid about ``length_m`` (module docstring: the reel). The reel's travel is
    ``reel_travel_m``, less on a line that could not keep ``MIN_MAIN_M`` of main line; with less
    than ``MIN_TRAVEL_M`` of it (or ``reel_segment_m = 0``), no reel."""
    if not length_m >= SHORTEST_M:
        raise ValueError(f"length_m={length_m!r} is below the plant's shortest line {SHORTEST_M}")
    mass = line_mass_kg_m(params.lam_kg_m, params.diameter_m, tether_drag.RHO_AIR_KG_M3)
    c = math.sqrt(params.ea_n / mass)
    seg = params.reel_segment_m
    travel = min(params.reel_travel_m, (length_m - MIN_MAIN_M - seg) / 4.0)
    if seg > 0.0 and travel >= MIN_TRAVEL_M:
        # reel0 = n seg - travel < 4 travel + seg: the main line keeps MIN_MAIN_M
        n = math.ceil(2.0 * travel / ((1.0 - REEL_MIN_FRACTION) * seg) - 1e-9)
        reel_max = n * seg
        reel0 = reel_max - travel
        reel_min = reel0 - travel
        main = length_m - reel0
        segments = _main_segments(params, main)
        lo, hi = length_m - travel, length_m + travel
        return Layout(n, reel0, reel_min, reel_max, main, segments, lo, hi, c)
    travel = min(params.reel_travel_m, 0.25 * length_m)
    segments = _main_segments(params, length_m - travel)
    return Layout(0, 0.0, 0.0, 0.0, length_m, segments, length_m - travel, length_m + travel, c)


def substep_s(params: TetherParams, lay: Layout, tick_s: float = 0.02) -> float:
    """MoorDyn's step for the mesh: the largest below ``substep_s`` with CFL ``CFL`` on the
    shortest segment it can have and stable on the sea, a 50 Hz tick a whole number of it."""
    if lay.reel_segments:
        shortest = min(lay.main_m / lay.segments, lay.reel_min_m / lay.reel_segments)
    else:
        shortest = lay.length_lo_m / lay.segments
    on_sea = 1.0 / sea_contact(params)[2]  # RK4 is stable to 2.8 / omega
    dt = min(params.substep_s, CFL * shortest / lay.wave_speed_mps, on_sea)
    return tick_s / math.ceil(tick_s / dt - 1e-9)
