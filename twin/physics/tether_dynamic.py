"""The dynamic tether plant: MoorDyn's lumped-mass line between the winch point A and the UAV B.

``[tether] model = "dynamic"``. The engine is MoorDyn-C 2.7 (the ``moordyn`` package); this
module builds its input file, owns its state, couples it explicitly once per tick and turns its
nodes into the same :class:`~twin.physics.tether.TetherSample` as the quasi-static plant.

Air. MoorDyn applies drag and buoyancy only below its surface z = 0, so air is its fluid: the
line hangs ``DEPTH_OFFSET_M`` (300 m) below that surface (the seabed 2 km down), the fluid has
air's density, and the line's mass per metre carries that fluid's buoyancy so its weight is the
tether's weight in air (no added mass, Ca = 0; normal drag Cd only, as the quasi-static drag).

Wind. Fed each tick through MoorDyn's external kinematics (``WaveKin 1``): the tick's
:class:`~twin.physics.tether_drag.WindProfile` (steady, sheared; it may change every tick,
gusts included) is evaluated at every node's height at the start of the tick and held over
the tick. ``drag`` off or no wind: still air (the line keeps the drag of its own motion).

Coupling. A and B are MoorDyn coupled points. ``step`` passes their positions at the start
of the tick and the tick's mean velocities: MoorDyn moves them linearly over the tick (it
extrapolates ``x + v (t - t0)``) while it sub-steps with RK4, so the 50 Hz samples are
interpolated, not held (held, the T_A harmonic of a 1 m heave errs +20 % at 5 s, +196 % at 4 s;
interpolated, -4 % and +2 %, against 5 ms ticks: docs/analysis.md). The force
on the UAV and the tensions are the line's own: the end segment's tension (with its internal
damping) plus the end node's half-segment weight and drag, without the end node's inertia
(which MoorDyn adds to the coupled point's force).

Pay-out: the reel. A short reel line of ``n`` segments runs from A to a free point J, where
the main line (``segments`` segments of fixed unstretched length) starts. Only the reel's
unstretched length changes: within a tick MoorDyn ramps it at the tick's rate
(``SetLineUnstretchedLengthVel``, integrated inside its steps), so the main line keeps its
mesh and no spurious tangential inertia is added to it. The reel is sized once per run:
it covers ``reel_travel_m`` of pay-out either way from the initial length, with segments from
0.6 ``reel_segment_m`` (fully reeled in) to ``reel_segment_m`` (fully paid out):
``n = ceil(2 travel / (0.4 reel_segment_m))``, initial reel ``n reel_segment_m - travel``
(defaults 0.5 m, 2.5 m: 25 segments of 0.3-0.5 m, a 10 m reel). Limits: a length outside the
initial one +- ``reel_travel_m`` is refused (ValueError, state kept) - heave compensation
moves the length by ~2 m in sea state 4; a wider travel costs more segments. The initial
length must leave at least 1 m of main line. No re-meshing: MoorDyn cannot add nodes to a
running line, and rebuilding the state for a new mesh would be an interpolation of our own.
``reel_segment_m = 0``: no reel, pay-out rescales every segment of one line (comparison only).

Sub-steps. RK4 at the largest step below ``substep_s`` that keeps MoorDyn stable on the
shortest segment the run can have (the reel fully reeled in): ``1.2 l_min / c`` with
c = sqrt(EA / m) the axial wave speed, rounded so a 20 ms tick is a whole number of steps;
fixed for the run (a per-tick ``SetDt`` following the reel's length diverged in a reel-in
that the fixed step survived; not investigated further). With the defaults, 0.164 ms: the
reel's 0.3 m segments set it; this is where the reel's cost comes from. The internal axial
damping is 0.4 of critical (``ZETA``; MoorDyn's customary 0.8 overdamps the short reel
segments and diverges when the reel goes slack unless the step is ~40 % shorter).

Initial state. Not MoorDyn's initial-condition solver (its damped relaxation takes ~10 s of
CPU and stops while the line still creeps): ``Init_NoIC``, then the nodes are put on the
lumped-mass line's static equilibrium, by shooting the discrete chain (calm air: exactly,
:func:`chain_equilibrium`; in a wind, :func:`drag_chain_equilibrium`, to ~1 % of a node's
drag: the line then settles within a few seconds, the wind's drag damping its swing with a
~1.2 s time constant), written into MoorDyn's serialised state (``Serialize``/``Deserialize``).

Checkpoints: :meth:`DynamicTether.snapshot` carries MoorDyn's own serialisation (base64) plus
the reel length (which it does not serialise) and the last A, B and length; a restored plant
continues bit for bit.

MoorDyn 2.7.2's wrapper: its setters (``SetLineUnstretchedLength``, ``...Vel``,
``Deserialize``, ``SetDt``; ``ExternalWaveKinSet`` was measured not to) return None without
taking a reference, and on Python 3.11 the interpreter aborts ("none_dealloc") once None's
count runs out (~9,000 calls in a test process, two per tick here). Each call goes through
:func:`_call`, which gives None back the references a setter was measured to drop (once per
process, :func:`_none_losses`; zero where None is immortal or the wrapper is fixed).

Where it lives is the winch service's choice (it owns A, B and the length each tick); this
module is a pure plant with no bus or clock of its own. The simulated UAV feels
``force_on_uav`` through the low-pass of :mod:`twin.physics.coupling`: exchanged a tick late
each way, the raw pull and the UAV's motion lock into a 6-7 Hz oscillation. ``sample()`` is
meaningful after the first ``step`` (MoorDyn computes the tensions in its steps).
"""

from __future__ import annotations

import base64
import contextlib
import ctypes
import math
import os
import sys
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.physics import catenary, tether_drag
from twin.physics.tether import SLACK_N, TetherParams, TetherSample, regime
from twin.physics.tether_drag import WindProfile

DEPTH_OFFSET_M = -300.0
"""World z = 0 (the sea surface) sits this far below MoorDyn's fluid surface."""
CFL = 1.2
"""Time step times the axial wave speed over the shortest segment. Measured: with ZETA 0.4,
stable at 1.4 through a reel-in that leaves the reel slack; with MoorDyn's usual 0.8
(overdamped short segments) it diverges there above 0.8."""
ZETA = 0.4
"""The line's internal axial damping, a fraction of each segment's critical damping."""
REEL_MIN_FRACTION = 0.6
"""Shortest reel segment (fully reeled in) over the longest (``reel_segment_m``)."""
MIN_MAIN_M = 1.0

Vec = tuple[float, float, float]


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """File descriptor 1 to /dev/null for the duration (C++ output bypasses sys.stdout)."""
    sys.stdout.flush()
    saved = os.dup(1)
    with open(os.devnull, "wb") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(saved, 1)
            os.close(saved)


def line_mass_kg_m(lam_kg_m: float, diameter_m: float, rho: float) -> float:
    """MoorDyn's mass per metre for the tether: its own plus the displaced fluid's, which
    cancels the buoyancy MoorDyn applies, so the weight is the tether's in air."""
    return lam_kg_m + rho * math.pi * diameter_m**2 / 4.0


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
) -> str:
    """A MoorDyn input file for tether lines in air. ``points``: (Fixed|Coupled|Free, world
    position) numbered from 1; ``lines``: (point A, point B, unstretched m, segments); every
    line is the tether (its mass carries the fluid's buoyancy; internal damping ``zeta`` of
    critical). World z is shifted by ``DEPTH_OFFSET_M``."""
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
2000       WtrDpth
{float(rho)!r}      rho
{float(g)!r}       g
RK4        tScheme
{float(dt_s)!r}     dtM
1          disableOutTime
{option_rows}
------------------------- need this line -------------------------------------
"""


# --- the wrapper's None references -------------------------------------------------------

_LOSSES: dict[str, int] = {}
_incref = ctypes.pythonapi.Py_IncRef
_incref.argtypes = [ctypes.py_object]
_incref.restype = None


def _none_losses(name: str, probe) -> int:
    """References to None one call of setter ``name`` drops, measured once per process by
    calling ``probe()`` (a state-neutral call of it) 64 times."""
    if name not in _LOSSES:
        calls = 64
        before = sys.getrefcount(None)
        for _ in range(calls):
            probe()
        lost = before - sys.getrefcount(None)
        for _ in range(max(lost, 0)):
            _incref(None)  # give back what the probe took
        _LOSSES[name] = max(0, round(lost / calls))
    return _LOSSES[name]


def _call(name: str, fn, *args):
    """``fn(*args)``, then the references to None it dropped (see :func:`_none_losses`)."""
    result = fn(*args)
    for _ in range(_LOSSES[name]):
        _incref(None)
    return result


# --- layout and the static chain -----------------------------------------------------------


@dataclass(frozen=True)
class Layout:
    """The run's mesh: reel segments (0: no reel), its length at the start, main-line length
    and segments, and the axial wave speed sqrt(EA / m) (m/s) that bounds the time step."""

    reel_segments: int
    reel_initial_m: float
    reel_min_m: float
    reel_max_m: float
    main_m: float
    segments: int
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


def layout(params: TetherParams, length_m: float) -> Layout:
    """The reel and the time step for a run starting at ``length_m`` (module docstring)."""
    mass = line_mass_kg_m(params.lam_kg_m, params.diameter_m, tether_drag.RHO_AIR_KG_M3)
    c = math.sqrt(params.ea_n / mass)
    if params.reel_segment_m > 0.0:
        travel = params.reel_travel_m
        n = math.ceil(2.0 * travel / ((1.0 - REEL_MIN_FRACTION) * params.reel_segment_m) - 1e-9)
        reel_max = n * params.reel_segment_m
        reel0 = reel_max - travel
        reel_min = reel0 - travel
        main = length_m - reel0
    else:
        n, reel0, reel_min, reel_max, main = 0, 0.0, 0.0, 0.0, length_m
    if main < MIN_MAIN_M:
        raise ValueError(
            f"length_m={length_m!r} leaves {main:.3g} m of main line after a {reel0:.3g} m "
            f"reel: at least {MIN_MAIN_M} m (shorten reel_travel_m)"
        )
    return Layout(n, reel0, reel_min, reel_max, main, params.segments, c)


def substep_s(params: TetherParams, lay: Layout, tick_s: float = 0.02) -> float:
    """MoorDyn's step for the run: the largest below ``substep_s`` with CFL ``CFL`` on the
    shortest segment the run can have, a 50 Hz tick a whole number of it."""
    shortest = lay.main_m / lay.segments
    if lay.reel_segments:
        shortest = min(shortest, lay.reel_min_m / lay.reel_segments)
    else:
        shortest = (lay.main_m - params.reel_travel_m) / lay.segments
    dt = min(params.substep_s, CFL * shortest / lay.wave_speed_mps)
    return tick_s / math.ceil(tick_s / dt - 1e-9)


def _newton(residual, x0, tol: float, what: str) -> np.ndarray:
    """Newton on ``residual(x)`` (a forward-difference Jacobian each iteration) from ``x0``
    until every component of the residual is below ``tol``; ArithmeticError naming ``what``
    after 50 iterations."""
    x = np.asarray(x0, dtype=float).copy()
    for _ in range(50):
        miss = residual(x)
        if np.abs(miss).max() < tol:
            return x
        jac = np.empty((len(miss), len(x)))
        for j in range(len(x)):
            h = 1e-7 * max(abs(x[j]), 1.0)
            xp = x.copy()
            xp[j] += h
            jac[:, j] = (residual(xp) - miss) / h
        x = x - np.linalg.solve(jac, miss)
    raise ArithmeticError(f"{what} did not converge")


def chain_equilibrium(
    dx: float, dz: float, seg_m: np.ndarray, ea_n: float, w: float
) -> tuple[np.ndarray, np.ndarray]:
    """Static equilibrium of the lumped-mass chain in its vertical plane, in calm air.

    ``seg_m``: unstretched segment lengths from A; every interior node carries half of each
    adjacent segment's weight (w N/m), the end nodes' halves go to the ends. Returns the
    nodes (M+1, 2: horizontal, vertical from A) and the segment tensions (M, 2), found by
    Newton on the first segment's tension (H, V) so the chain ends at (dx, dz).
    """
    lumps = 0.5 * w * (seg_m[:-1] + seg_m[1:])
    rise = np.concatenate(([0.0], np.cumsum(lumps)))
    st = catenary.solve_elastic(max(dx, 1e-6), dz, float(seg_m.sum()), ea_n, 1.0, w)
    x = np.array([float(st.horizontal_tension), float(st.vertical_a) + 0.5 * w * seg_m[0]])

    def end(t0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.column_stack((np.full(len(seg_m), t0[0]), t0[1] + rise))
        norm = np.hypot(t[:, 0], t[:, 1])
        steps = (seg_m * (1.0 + norm / ea_n) / norm)[:, None] * t
        return steps, t

    target = np.array([max(dx, 1e-6), dz])
    x = _newton(
        lambda t0: end(t0)[0].sum(axis=0) - target,
        x,
        1e-11 * (1.0 + np.abs(target).max()),
        "the chain's static equilibrium",
    )
    steps, t = end(x)
    nodes = np.vstack(([0.0, 0.0], np.cumsum(steps, axis=0)))
    return nodes, t


def drag_chain_equilibrium(
    a: np.ndarray,
    b: np.ndarray,
    seg_m: np.ndarray,
    ea_n: float,
    w: float,
    k: float,
    wind: WindProfile,
    guess: np.ndarray,
) -> np.ndarray:
    """Static equilibrium of the lumped-mass chain A -> B in a steady wind: the nodes (M+1, 3).

    As :func:`chain_equilibrium`, in 3-D, with each interior node's drag k |u_n| u_n over
    half of each adjacent stretched segment (MoorDyn's lumping), u_n normal to the incoming
    segment (MoorDyn takes the mean of both: a residual force of ~1 % of a node's drag).
    Newton on the first segment's tension vector (from ``guess``, N). The nodes come from
    the tensions through the discrete constitutive law: sampling the continuous solution
    would shorten every chord by its curvature, a strain error of ~4e-5 (8 N) here.
    """
    vel = np.asarray(wind.velocity, dtype=float)
    lumps = 0.5 * w * (seg_m[:-1] + seg_m[1:])

    def shoot(t0: np.ndarray) -> np.ndarray:
        nodes = np.empty((len(seg_m) + 1, 3))
        nodes[0] = a
        t = t0.copy()
        for i, l0 in enumerate(seg_m):
            norm = math.sqrt(t @ t)
            nodes[i + 1] = nodes[i] + (l0 * (1.0 + norm / ea_n) / norm) * t
            if i + 1 == len(seg_m):
                break
            q = t / norm
            u = float(
                tether_drag.profile_factor(nodes[i + 1, 2], wind.station_height_m, wind.exponent)
            )
            un = u * vel - (u * vel @ q) * q
            half = 0.5 * (l0 * (1.0 + norm / ea_n) + seg_m[i + 1] * (1.0 + norm / ea_n))
            t = t + np.array([0.0, 0.0, lumps[i]]) - k * half * math.sqrt(un @ un) * un
        return nodes

    x = _newton(
        lambda t0: shoot(t0)[-1] - b,
        guess,
        1e-11 * (1.0 + np.abs(b - a).max()),
        "the chain's equilibrium in the wind",
    )
    return shoot(x)


def _finite_vec(name: str, value) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name}={value!r} must be three finite coordinates (m)")
    return v


class DynamicTether:
    """MoorDyn-backed tether between winch point A (on the boat) and the UAV at B. World
    frame z up, origin mean sea surface. SI units."""

    def __init__(
        self,
        params: TetherParams,
        a_world,
        b_world,
        length_m: float,
        wind: WindProfile | None,
        g: float = catenary.G,
        tick_s: float = 0.02,
        va_world=None,
        vb_world=None,
    ) -> None:
        """``tick_s``: the run's tick (s), a whole number of MoorDyn's steps. ``va_world``,
        ``vb_world``: the ends' velocities now (m/s; None: at rest): the line starts moving
        with them, so ends already in motion do not jerk a line at rest."""
        params.validate()
        if not (math.isfinite(tick_s) and 0.0 < tick_s <= 1.0):
            raise ValueError(f"tick_s={tick_s!r} must be in (0, 1] s")
        self.tick_s = float(tick_s)
        a, b = _finite_vec("a_world", a_world), _finite_vec("b_world", b_world)
        if not (math.isfinite(length_m) and length_m > 0.0):
            raise ValueError(f"length_m={length_m!r} must be finite and > 0")
        import moordyn  # here: only a dynamic plant loads MoorDyn-C

        self._md = moordyn
        self.params = params
        self.g = g
        self.w = params.lam_kg_m * g
        self.layout = layout(params, length_m)
        self._system = None
        self._tmp = tempfile.TemporaryDirectory(prefix="tethertwin-moordyn-")
        self.t = 0.0
        self.a, self.b, self.length_m = a, b, float(length_m)
        self._open(a, b)
        rest = self._equilibrium(a, b, wind)
        self._set_initial_shape(rest)
        if va_world is not None or vb_world is not None:
            zero = (0.0, 0.0, 0.0)
            va = _finite_vec("va_world", zero if va_world is None else va_world)
            vb = _finite_vec("vb_world", zero if vb_world is None else vb_world)
            # The equilibrium's rate over one tick: a linear field in arc length still
            # jerked the line (measured).
            moved = self._equilibrium(a + va * self.tick_s, b + vb * self.tick_s, wind)
            self._set_initial_velocity((moved - rest) / self.tick_s)

    # --- building ------------------------------------------------------------------------

    def _open(self, a: np.ndarray, b: np.ndarray) -> None:
        """Create and initialise (no IC) MoorDyn for ``self.layout``, lines straight-ish."""
        p, lay, md = self.params, self.layout, self._md
        self._dt_s = substep_s(p, lay, self.tick_s)
        if lay.reel_segments:
            j = a + (b - a) * (lay.reel_initial_m / (lay.reel_initial_m + lay.main_m))
            points = [("Coupled", tuple(a)), ("Free", tuple(j)), ("Coupled", tuple(b))]
            lines = [
                (1, 2, lay.reel_initial_m, lay.reel_segments),
                (2, 3, lay.main_m, lay.segments),
            ]
        else:
            points = [("Coupled", tuple(a)), ("Coupled", tuple(b))]
            lines = [(1, 2, lay.main_m, lay.segments)]
        text = input_file(
            points=points,
            lines=lines,
            ea_n=p.ea_n,
            lam_kg_m=p.lam_kg_m,
            diameter_m=p.diameter_m,
            cd=p.cd,
            rho=tether_drag.RHO_AIR_KG_M3,
            g=self.g,
            dt_s=self._dt_s,
            options={"WaveKin": 1, "TmaxIC": 0},
            zeta=ZETA,
        )
        path = Path(self._tmp.name) / "tether.txt"
        path.write_text(text)
        with quiet():  # MoorDyn-C prints its banner on the C stdout
            system = md.Create(str(path))
            if system is None:
                raise RuntimeError("MoorDyn could not read its input file")
            err = md.Init_NoIC(system, self._coupled(a, b), [0.0] * 6)
        if err:
            md.Close(system)
            raise RuntimeError(f"MoorDyn Init_NoIC failed: error {err}")
        self._system = system
        md.ExternalWaveKinInit(system)
        self._lines = [md.GetLine(system, i + 1) for i in range(len(lines))]
        self._reel = self._lines[0] if lay.reel_segments else None
        self._main = self._lines[-1]
        self._counts = [n for _, _, _, n in lines]
        self._n_kin = len(md.ExternalWaveKinGetCoordinates(system))
        zeros = [[0.0, 0.0, 0.0]] * self._n_kin
        _none_losses("ext_wave_set", lambda: md.ExternalWaveKinSet(system, zeros, zeros, 0.0))
        _call("ext_wave_set", md.ExternalWaveKinSet, system, zeros, zeros, 0.0)
        line = self._reel or self._main
        ulen = md.GetLineUnstretchedLength(line)
        _none_losses("ulen", lambda: md.SetLineUnstretchedLength(line, ulen))
        _none_losses("ulenv", lambda: md.SetLineUnstretchedLengthVel(line, 0.0))
        self._reel_m = lay.reel_initial_m if lay.reel_segments else lay.main_m
        self._calm_fed = True  # the kinematics are zero

    @staticmethod
    def _coupled(a: np.ndarray, b: np.ndarray) -> list[float]:
        return [a[0], a[1], a[2] + DEPTH_OFFSET_M, b[0], b[1], b[2] + DEPTH_OFFSET_M]

    def _arc_m(self) -> np.ndarray:
        """Unstretched arc length of every node from A (reel then main line)."""
        lay = self.layout
        main = np.linspace(0.0, lay.main_m, lay.segments + 1)
        if not lay.reel_segments:
            return main * (self._reel_m / lay.main_m)
        reel = np.linspace(0.0, self._reel_m, lay.reel_segments + 1)
        return np.concatenate((reel, self._reel_m + main[1:]))

    def _set_initial_shape(self, target: np.ndarray) -> None:
        """Nodes at ``target`` (world, m: the lumped chain's static equilibrium, calm exactly,
        wind to ~1 % of a node's drag), written into MoorDyn's serialised state."""
        if not np.isfinite(target).all():
            raise ArithmeticError("the line's initial shape is not finite")
        current = self._nodes_md()
        data = self._md.Serialize(self._system)
        for old, new in zip(current[1:-1], target[1:-1], strict=True):
            new_md = (new[0], new[1], new[2] + DEPTH_OFFSET_M)
            key = np.asarray(old, dtype="<f8").tobytes()
            if key not in data:
                raise RuntimeError("a node's position is not in MoorDyn's serialised state")
            data = data.replace(key, np.asarray(new_md, dtype="<f8").tobytes())
        self._deserialize(data)
        got = self._nodes_md()
        got[:, 2] -= DEPTH_OFFSET_M
        if not np.abs(got - target).max() <= 1e-9:  # "not <=": a NaN is a miss too
            raise RuntimeError("MoorDyn did not take the initial node positions")

    def _equilibrium(self, a: np.ndarray, b: np.ndarray, wind: WindProfile | None) -> np.ndarray:
        """The lumped chain's static equilibrium between A and B, nodes (world, m)."""
        p = self.params
        s = self._arc_m()
        seg = np.diff(s)
        if p.drag and wind is not None and not wind.calm:
            k = 0.5 * tether_drag.RHO_AIR_KG_M3 * p.cd * p.diameter_m
            line = tether_drag.DragLine(self.w, p.ea_n, k)
            sol = tether_drag.solve(tuple(a), tuple(b), self.length_m, line, wind)
            guess = np.array(sol.tension_a) + np.array([0.0, 0.0, 0.5 * self.w * seg[0]])
            target = drag_chain_equilibrium(a, b, seg, p.ea_n, self.w, k, wind, guess)
        else:
            ex, ey = b[0] - a[0], b[1] - a[1]
            dx = math.hypot(ex, ey)
            ux, uy = (ex / dx, ey / dx) if dx > 1e-6 else (1.0, 0.0)
            nodes, _ = chain_equilibrium(dx, b[2] - a[2], seg, p.ea_n, self.w)
            target = np.column_stack(
                (a[0] + nodes[:, 0] * ux, a[1] + nodes[:, 0] * uy, a[2] + nodes[:, 1])
            )
        target[0], target[-1] = a, b
        return target

    def _set_initial_velocity(self, target: np.ndarray) -> None:
        """Every free node (J included) moving at ``target`` (m/s, A to B), written into
        MoorDyn's serialised state: it holds each free node as [r, v], so the velocity sits
        right after the first copy of the node's position. Checked by serialising again
        (MoorDyn's velocity getters only change at its next step)."""
        if not np.isfinite(target).all():
            raise ArithmeticError("the line's initial velocities are not finite")
        data = bytearray(self._md.Serialize(self._system))
        for node, v in zip(self._nodes_md()[1:-1], target[1:-1], strict=True):
            at = data.find(np.asarray(node, dtype="<f8").tobytes())
            if at < 0:
                raise RuntimeError("a node's position is not in MoorDyn's serialised state")
            data[at + 24 : at + 48] = np.asarray(v, dtype="<f8").tobytes()
        self._deserialize(bytes(data))
        if self._md.Serialize(self._system) != data:
            raise RuntimeError("MoorDyn did not take the initial node velocities")

    def _deserialize(self, data: bytes) -> None:
        md, system = self._md, self._system
        _none_losses("deserialize", lambda: md.Deserialize(system, data))
        _call("deserialize", md.Deserialize, system, data)

    def _nodes_md(self) -> np.ndarray:
        """Every node, A to B (J once), in MoorDyn's frame."""
        md = self._md
        rows = []
        for k, (line, n) in enumerate(zip(self._lines, self._counts, strict=True)):
            rows.extend(md.GetLineNodePos(line, i) for i in range(1 if k else 0, n + 1))
        return np.array(rows, dtype=float)

    # --- stepping ------------------------------------------------------------------------

    def step(
        self,
        a_world,
        b_world,
        length_m: float,
        dt_s: float,
        sea_surface_z_m: float,
        with_shape: bool = True,
        wind: WindProfile | None = None,
    ) -> TetherSample:
        """Advance dt_s from the last call's A, B and length to these (A and B move linearly
        over the tick, the reel's length ramps); wind None or calm: still air. Bad input
        raises ValueError and leaves the plant as it was."""
        a, b = _finite_vec("a_world", a_world), _finite_vec("b_world", b_world)
        if not (math.isfinite(length_m) and length_m > 0.0):
            raise ValueError(f"length_m={length_m!r} must be finite and > 0")
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            raise ValueError(f"dt_s={dt_s!r} must be in (0, 1] s")
        if not math.isfinite(sea_surface_z_m):
            raise ValueError(f"sea_surface_z_m={sea_surface_z_m!r} must be finite")
        lay, md = self.layout, self._md
        if lay.reel_segments:
            reel_end = length_m - lay.main_m
            if not (lay.reel_min_m - 1e-9 <= reel_end <= lay.reel_max_m + 1e-9):
                lo, hi = lay.main_m + lay.reel_min_m, lay.main_m + lay.reel_max_m
                raise ValueError(
                    f"length_m={length_m!r} is outside the reel's range [{lo:.3f}, {hi:.3f}] m "
                    "(reel_travel_m about the initial length)"
                )
        else:
            reel_end = length_m
        line = self._reel or self._main
        _call("ulen", md.SetLineUnstretchedLength, line, self._reel_m)
        _call("ulenv", md.SetLineUnstretchedLengthVel, line, (reel_end - self._reel_m) / dt_s)
        self._feed_wind(wind)
        va, vb = (a - self.a) / dt_s, (b - self.b) / dt_s
        md.Step(self._system, self._coupled(self.a, self.b), [*va, *vb], self.t, dt_s)
        self.t += dt_s
        self.a, self.b, self.length_m, self._reel_m = a, b, float(length_m), reel_end
        return self.sample(sea_surface_z_m, with_shape)

    def _feed_wind(self, wind: WindProfile | None) -> None:
        md = self._md
        calm = wind is None or wind.calm or not self.params.drag
        if calm and self._calm_fed:
            return
        if calm:
            u = [[0.0, 0.0, 0.0]] * self._n_kin
        else:
            z = np.array(md.ExternalWaveKinGetCoordinates(self._system))[:, 2] - DEPTH_OFFSET_M
            f = tether_drag.profile_factor(z, wind.station_height_m, wind.exponent)
            u = (f[:, None] * np.asarray(wind.velocity, dtype=float)).tolist()
        zeros = [[0.0, 0.0, 0.0]] * self._n_kin
        _call("ext_wave_set", md.ExternalWaveKinSet, self._system, u, zeros, self.t)
        self._calm_fed = calm

    def sample(self, sea_surface_z_m: float = 0.0, with_shape: bool = True) -> TetherSample:
        """The tether now, as :meth:`twin.physics.tether.PlantTether.solve` gives it."""
        md, p = self._md, self.params
        nodes = self._nodes_md()
        nodes[:, 2] -= DEPTH_OFFSET_M
        first, last = self._lines[0], self._main
        n_last = self._counts[-1]
        t_a = np.add(md.GetLineNodeTen(first, 0), md.GetLineNodeWeight(first, 0))
        t_a += md.GetLineNodeDrag(first, 0)
        t_b = np.subtract(md.GetLineNodeTen(last, n_last), md.GetLineNodeWeight(last, n_last))
        t_b -= md.GetLineNodeDrag(last, n_last)
        s = self._arc_m()
        seg = np.diff(nodes, axis=0)
        stretched = np.sqrt((seg * seg).sum(axis=1))
        strain = stretched / np.diff(s) - 1.0
        min_t = float(max(0.0, p.ea_n * strain.min()))
        a, b = nodes[0], nodes[-1]
        dx = max(math.hypot(b[0] - a[0], b[1] - a[1]), 1e-6)
        dy = float(b[2] - a[2])
        alpha = math.atan2(t_a[2], math.hypot(t_a[0], t_a[1]))
        low = int(np.argmin(nodes[:, 2]))
        lowest = (float(nodes[low, 0]), float(nodes[low, 1]), float(nodes[low, 2]))
        clearance = lowest[2] - sea_surface_z_m
        shape: list[tuple[float, float, float]] = []
        if with_shape:
            q = np.linspace(0.0, s[-1], p.shape_points)
            cols = [np.interp(q, s, nodes[:, k]) for k in range(3)]
            shape = list(zip(*(c.tolist() for c in cols), strict=True))
        return TetherSample(
            dx_m=dx,
            dy_m=dy,
            length_m=self.length_m,
            a_m=math.hypot(t_a[0], t_a[1]) / self.w,
            tension_a_n=float(np.linalg.norm(t_a)),
            tension_b_n=float(np.linalg.norm(t_b)),
            alpha_rad=alpha,
            beta_rad=math.atan2(t_b[2], math.hypot(t_b[0], t_b[1])),
            clearance_m=clearance,
            regime=regime(alpha, math.hypot(dx, dy), self.length_m, clearance),
            force_on_uav=(float(-t_b[0]), float(-t_b[1]), float(-t_b[2])),
            shape=shape,
            lowest_point=lowest,
            stretch_m=float(stretched.sum() - s[-1]),
            min_segment_tension_n=min_t,
            slack=min_t <= SLACK_N,
        )

    @property
    def length_range_m(self) -> tuple[float, float]:
        """The paid-out lengths the reel can take (m): the initial one +- reel_travel_m."""
        lay = self.layout
        if not lay.reel_segments:
            return (MIN_MAIN_M, math.inf)
        return (lay.main_m + lay.reel_min_m, lay.main_m + lay.reel_max_m)

    def segment_lengths_m(self) -> np.ndarray:
        """Unstretched segment lengths now, A to B."""
        return np.diff(self._arc_m())

    # --- checkpoints ---------------------------------------------------------------------

    def snapshot(self) -> dict:
        """JSON-friendly: MoorDyn's serialised state (base64), the reel length it does not
        serialise, the time and the last A, B and length, and the layout to rebuild it."""
        return {
            "version": 1,
            "layout": self.layout.to_dict(),
            "moordyn": base64.b64encode(self._md.Serialize(self._system)).decode("ascii"),
            "t": self.t,
            "a": self.a.tolist(),
            "b": self.b.tolist(),
            "length_m": self.length_m,
            "reel_m": self._reel_m,
        }

    def restore(self, snap: Mapping) -> None:
        """Carry on exactly from a :meth:`snapshot` (of a plant with the same params)."""
        try:
            if snap.get("version") != 1:
                raise ValueError(f"unknown snapshot version {snap.get('version')!r}")
            lay = Layout(**{k: _layout_value(k, v) for k, v in snap["layout"].items()})
            data = base64.b64decode(snap["moordyn"], validate=True)
            a, b = _finite_vec("a", snap["a"]), _finite_vec("b", snap["b"])
            t, length, reel = float(snap["t"]), float(snap["length_m"]), float(snap["reel_m"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a DynamicTether snapshot: {exc}") from exc
        old = self._system
        self.layout = lay
        self._open(a, b)
        if old is not None:
            self._md.Close(old)
        self._deserialize(data)
        self.t, self.a, self.b, self.length_m, self._reel_m = t, a, b, length, reel

    def close(self) -> None:
        """Free MoorDyn's system (idempotent)."""
        if self._system is not None:
            self._md.Close(self._system)
            self._system = None
            self._tmp.cleanup()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
