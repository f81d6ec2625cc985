"""The dynamic tether plant: MoorDyn's lumped-mass line between the winch point A and the UAV B.

``[tether] model = "dynamic"``. The engine is MoorDyn-C 2.7 (the ``moordyn`` package); this
module builds its input file, owns its state, couples it explicitly once per tick and turns its
nodes into the same :class:`~twin.physics.tether.TetherSample` as the quasi-static plant.

Air. MoorDyn applies drag and buoyancy only below its surface z = 0, so air is its fluid: the
line hangs ``DEPTH_OFFSET_M`` (300 m) below that surface, the fluid has air's density, and the
line's mass per metre carries that fluid's buoyancy so its weight is the tether's weight in air
(no added mass, Ca = 0; normal drag Cd only, as the quasi-static drag).

The sea. MoorDyn's seabed is the sea surface under the boat (``sea_surface_z_m``, the height
the clearance is measured from), extended flat under the whole line: a line that reaches the
sea rests on it instead of falling through it as through air (:func:`sea_contact`: a stiff,
critically damped vertical contact without friction; the line slides on the sea freely and
feels the wind there, not the water; the waves' slope along the line is not modelled). Such a
line is fouled (its clearance <= 0, by the contact's 27 um). MoorDyn's seabed cannot move,
so MoorDyn's frame heaves with the sea: world z = MoorDyn z - ``DEPTH_OFFSET_M`` + the sea's
height, the frame moving at the tick's sea rate (constant over a tick, so the frame is
inertial within it); at a tick whose rate differs from the last, every free node's velocity
is shifted by the difference (a Galilean change of frame written into MoorDyn's state,
~0.15 ms of CPU), and the coupled ends and the air are given in the moving frame. The
issue-15 snap (A heaving 1 m with the sea) peaks as in a fixed frame to 1e-8 N. A seabed fixed
at the mean sea surface was measured to be wrong: a boat's trough takes A below it and the
line's first metres into it (Hs 3 m, 120 s: T_A peaked at 2,604 N, 12.5 N with the heaving
one; ``bench/bench_tether_dynamic.py --sea``).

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
mesh and no spurious tangential inertia is added to it. A mesh (:func:`layout`) is laid about
a length: its reel covers ``reel_travel_m`` of pay-out either way, with segments from 0.6
``reel_segment_m`` (fully reeled in) to ``reel_segment_m`` (fully paid out):
``n = ceil(2 travel / (0.4 reel_segment_m))``, the reel laid at ``n reel_segment_m - travel``
(defaults 0.5 m, 2.5 m: 25 segments of 0.3-0.5 m, a 10 m reel). A length beyond the mesh's
travel re-lays the line (:meth:`DynamicTether.step`): a new MoorDyn system with the mesh laid
about the present length, its state the old one's carried onto the new mesh (:func:`remesh`),
so the plant follows any length from ``SHORTEST_M`` up. A re-lay costs ~4 ms of CPU (a tick's
worth) and leaves no mark on the tensions: in a 10 m reel-in, T_A's second difference at a
re-lay 0.03 N, 0.1 N at other ticks; the state merely interpolated, 9.6 N, a snap to 12.7 N
from 3.9 N (``bench/bench_tether_dynamic.py --relay``). Lines too short for a reel and 1 m of
main line have none: every segment (at least 4) rescales, over +-25 % of the length.
``reel_segment_m = 0``: no reel (comparison only).

Sub-steps. RK4 at the largest step below ``substep_s`` that keeps MoorDyn stable on the
shortest segment the mesh can have (the reel fully reeled in): ``1.2 l_min / c`` with
c = sqrt(EA / m) the axial wave speed, and on the sea (1 / the contact's angular frequency,
1.7 ms), rounded so a 20 ms tick is a whole number of steps;
fixed for the mesh (a per-tick ``SetDt`` following the reel's length diverged in a reel-in
that the fixed step survived; not investigated further). With the defaults, 0.164 ms: the
reel's 0.3 m segments set it; this is where the reel's cost comes from. The internal axial
damping is 0.4 of critical (``ZETA``; MoorDyn's customary 0.8 overdamps the short reel
segments and diverges when the reel goes slack unless the step is ~40 % shorter).

Initial state. Not MoorDyn's initial-condition solver (its damped relaxation takes ~10 s of
CPU and stops while the line still creeps): ``Init_NoIC``, then the nodes are put on the
lumped-mass line's static equilibrium, by shooting the discrete chain (calm air: exactly,
:func:`chain_equilibrium`; in a wind, :func:`drag_chain_equilibrium`, to ~1 % of a node's
drag: the line then settles within a few seconds, the wind's drag damping its swing with a
~1.2 s time constant; nodes it puts below the sea start on it), written into MoorDyn's
serialised state (``Serialize``/``Deserialize``: each free node's row [r, v] in the
integrator's state, and every copy of its position).

Checkpoints: :meth:`DynamicTether.snapshot` carries MoorDyn's own serialisation (base64) plus
what it does not serialise (the mesh, the reel's length and rate, the frame's height and rate)
and the last A, B and length; a restored plant continues bit for bit.

Every call of MoorDyn's Python wrapper that needs it goes through
:mod:`twin.physics.moordyn_wrapper`: its setters drop references to None, which aborts the
interpreter after some thousands of ticks.

Where it lives is the winch service's choice (it owns A, B and the length each tick); this
module is a pure plant with no bus or clock of its own. The simulated UAV feels
``force_on_uav`` through the low-pass of :mod:`twin.physics.coupling`: exchanged a tick late
each way, the raw pull and the UAV's motion lock into a 6-7 Hz oscillation. ``sample()`` is
meaningful after the first ``step`` (MoorDyn computes the tensions in its steps).
"""

from __future__ import annotations

import base64
import contextlib
import math
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from twin.physics import catenary, tether_drag
from twin.physics.line_sample import sample_line
from twin.physics.moordyn_input import (
    DEPTH_OFFSET_M,
    SHORTEST_M,
    ZETA,
    Layout,
    _layout_value,
    input_file,
    layout,
    sea_contact,
    substep_s,
)
from twin.physics.moordyn_wrapper import call, none_losses, quiet, state_words
from twin.physics.tether import TetherParams, TetherSample
from twin.physics.tether_drag import WindProfile
from twin.physics.tether_mesh import Mesh, chain_equilibrium, drag_chain_equilibrium, remesh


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
        sea_surface_z_m: float = 0.0,
    ) -> None:
        """``tick_s``: the run's tick (s), a whole number of MoorDyn's steps. ``va_world``,
        ``vb_world``: the ends' velocities now (m/s; None: at rest): the line starts moving
        with them, so ends already in motion do not jerk a line at rest.
        ``sea_surface_z_m``: the sea under the boat now (world m)."""
        params.validate()
        if not (math.isfinite(tick_s) and 0.0 < tick_s <= 1.0):
            raise ValueError(f"tick_s={tick_s!r} must be in (0, 1] s")
        self.tick_s = float(tick_s)
        a, b = _finite_vec("a_world", a_world), _finite_vec("b_world", b_world)
        if not (math.isfinite(length_m) and length_m >= SHORTEST_M):
            raise ValueError(f"length_m={length_m!r} must be finite and >= {SHORTEST_M} m")
        if not math.isfinite(sea_surface_z_m):
            raise ValueError(f"sea_surface_z_m={sea_surface_z_m!r} must be finite")
        import moordyn  # here: only a dynamic plant loads MoorDyn-C

        self._md = moordyn
        self.params = params
        self.g = g
        self.w = params.lam_kg_m * g
        self._seabed = sea_contact(params)[:2]
        self.layout = layout(params, length_m)
        self._system = None
        self._tmp = tempfile.TemporaryDirectory(prefix="tethertwin-moordyn-")
        self.t = 0.0
        self.a, self.b, self.length_m = a, b, float(length_m)
        self._sea_m, self._sea_rate = float(sea_surface_z_m), 0.0  # MoorDyn's frame
        self._reel_rate = 0.0  # m/s over the last tick
        self.relays = 0
        self._open(a, b)
        rest = self._equilibrium(a, b, wind)
        if not np.isfinite(rest).all():
            raise ArithmeticError("the line's initial shape is not finite")
        # The equilibrium in air may pass below the sea: it starts on it instead (pushed out
        # from inside, the contact would fling it)
        rest[1:-1, 2] = np.maximum(rest[1:-1, 2], self._sea_m)
        moving = np.zeros_like(rest)
        if va_world is not None or vb_world is not None:
            zero = (0.0, 0.0, 0.0)
            va = _finite_vec("va_world", zero if va_world is None else va_world)
            vb = _finite_vec("vb_world", zero if vb_world is None else vb_world)
            # The equilibrium's rate over one tick: a linear field in arc length still
            # jerked the line (measured).
            moved = self._equilibrium(a + va * self.tick_s, b + vb * self.tick_s, wind)
            moving = (moved - rest) / self.tick_s
            if not np.isfinite(moving).all():
                raise ArithmeticError("the line's initial velocities are not finite")
        self._write_free_state(self._to_md(rest)[1:-1], moving[1:-1], check=True)

    # --- building ------------------------------------------------------------------------

    def _open(self, a: np.ndarray, b: np.ndarray) -> None:
        """Create and initialise (no IC) MoorDyn for ``self.layout``, lines straight-ish, and
        find where its serialised state holds the free nodes."""
        p, lay, md = self.params, self.layout, self._md
        self._dt_s = substep_s(p, lay, self.tick_s)
        # In the file only, over the sea (MoorDyn would lower its seabed to a point below
        # it; Init_NoIC is given the real ends): heights above the sea
        lifted = [np.array((x, y, max(z - self._sea_m, 0.01))) for x, y, z in (a, b)]
        if lay.reel_segments:
            f = lay.reel_initial_m / (lay.reel_initial_m + lay.main_m)
            j = lifted[0] + (lifted[1] - lifted[0]) * f
            points = [("Coupled", lifted[0]), ("Free", j), ("Coupled", lifted[1])]
            lines = [
                (1, 2, lay.reel_initial_m, lay.reel_segments),
                (2, 3, lay.main_m, lay.segments),
            ]
        else:
            points = [("Coupled", lifted[0]), ("Coupled", lifted[1])]
            lines = [(1, 2, lay.main_m, lay.segments)]
        text = input_file(
            points=[(kind, tuple(q)) for kind, q in points],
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
            seabed=self._seabed,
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
        self._free = [
            (line, i)
            for k, (line, n) in enumerate(zip(self._lines, self._counts, strict=True))
            for i in range(1, n if k == len(self._lines) - 1 else n + 1)
        ]  # the free nodes A to B: each line's interior, J once
        self._n_kin = len(md.ExternalWaveKinGetCoordinates(system))
        zeros = [[0.0, 0.0, 0.0]] * self._n_kin
        none_losses("ext_wave_set", lambda: md.ExternalWaveKinSet(system, zeros, zeros, 0.0))
        call("ext_wave_set", md.ExternalWaveKinSet, system, zeros, zeros, 0.0)
        line = self._reel or self._main
        ulen = md.GetLineUnstretchedLength(line)
        none_losses("ulen", lambda: md.SetLineUnstretchedLength(line, ulen))
        none_losses("ulenv", lambda: md.SetLineUnstretchedLengthVel(line, 0.0))
        self._reel_m = lay.reel_initial_m if lay.reel_segments else lay.main_m
        self._still_fed = True  # the kinematics are zero
        self._words = np.frombuffer(md.Serialize(system), dtype="<u8").copy()
        # The ends' copies too: MoorDyn's wind coordinates read them before its next step
        ends = self._to_md(np.vstack((a, b)))
        rows, copies = state_words(self._words, np.vstack((self._free_md()[0], ends)))
        self._rows = rows[:-2, None] + np.arange(6)
        self._copy_node, self._copy_words = copies[:, 0], copies[:, 1:] + np.arange(3)
        self._written: tuple[np.ndarray, np.ndarray] | None = None

    # --- MoorDyn's frame and state -------------------------------------------------------

    def _to_md(self, points: np.ndarray) -> np.ndarray:
        """World points (N, 3) in MoorDyn's frame now (its seabed the sea under the boat)."""
        out = np.array(points, dtype=float, ndmin=2)
        out[:, 2] += DEPTH_OFFSET_M - self._sea_m
        return out

    def _coupled(self, a: np.ndarray, b: np.ndarray) -> list[float]:
        (a_md, b_md) = self._to_md(np.vstack((a, b)))
        return [*a_md, *b_md]

    def _free_md(self) -> tuple[np.ndarray, np.ndarray]:
        """The free nodes' positions and velocities (MoorDyn's frame) as MoorDyn's getters
        give them: its state after a step (after a write, only their next step updates them)."""
        md = self._md
        pos = np.array([md.GetLineNodePos(line, i) for line, i in self._free], dtype=float)
        vel = np.array([md.GetLineNodeVel(line, i) for line, i in self._free], dtype=float)
        return pos, vel

    def _free_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The free nodes' positions and velocities now (MoorDyn's frame)."""
        return self._written if self._written is not None else self._free_md()

    def _write_free_state(self, pos: np.ndarray, vel: np.ndarray, check: bool = False) -> None:
        """Free nodes at ``pos`` moving at ``vel`` (MoorDyn's frame), written into MoorDyn's
        serialised state: each node's row [r, v] in the integrator's state (the one MoorDyn
        steps from) and every copy of its position and of the ends' (what its getters read
        until the next step). The rest of the last state written is kept: MoorDyn recomputes
        it from these rows in its next step, after the reel's length is set again.
        ``check``: read the positions back."""
        words = self._words.view("<f8")
        words[self._rows] = np.hstack((pos, vel))
        nodes = np.vstack((pos, self._to_md(np.vstack((self.a, self.b)))))
        words[self._copy_words] = nodes[self._copy_node]
        self._deserialize(self._words.tobytes())
        self._written = (np.array(pos, dtype=float), np.array(vel, dtype=float))
        if check and not np.abs(self._free_md()[0] - pos).max() <= 1e-9:  # a NaN misses too
            raise RuntimeError("MoorDyn did not take the node positions")

    def _deserialize(self, data: bytes) -> None:
        md, system = self._md, self._system
        none_losses("deserialize", lambda: md.Deserialize(system, data))
        call("deserialize", md.Deserialize, system, data)

    def _nodes_md(self) -> np.ndarray:
        """Every node, A to B (J once), in MoorDyn's frame."""
        md = self._md
        rows = []
        for k, (line, n) in enumerate(zip(self._lines, self._counts, strict=True)):
            rows.extend(md.GetLineNodePos(line, i) for i in range(1 if k else 0, n + 1))
        return np.array(rows, dtype=float)

    def _arc_m(self) -> np.ndarray:
        """Unstretched arc length of every node from A (reel then main line)."""
        lay = self.layout
        if not lay.reel_segments:
            return np.linspace(0.0, self._reel_m, lay.segments + 1)
        reel = np.linspace(0.0, self._reel_m, lay.reel_segments + 1)
        return np.concatenate(
            (reel, self._reel_m + np.linspace(0.0, lay.main_m, lay.segments + 1)[1:])
        )

    def _mesh(self) -> Mesh:
        """The mesh now, and MoorDyn's damping coefficients (set from its file's lengths)."""
        lay = self.layout
        critical = self.params.ea_n / lay.wave_speed_mps  # sqrt(EA m), m = EA / c^2
        if lay.reel_segments:
            n, m = lay.reel_segments, lay.segments
            damping = np.concatenate(
                (np.full(n, lay.reel_initial_m / n), np.full(m, lay.main_m / m))
            )
        else:
            damping = np.full(lay.segments, lay.main_m / lay.segments)
        return Mesh(self._arc_m(), self._reel_m, self._reel_rate, ZETA * critical * damping)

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

    # --- re-laying -----------------------------------------------------------------------

    def _relay(self, length_m: float) -> None:
        """The line re-laid on the mesh laid about its present length (a new MoorDyn system
        carrying the old one's state, :func:`remesh`), which must take ``length_m``; the plant
        is kept as it was if it does not (ValueError)."""
        new = layout(self.params, self.length_m)
        if not new.length_lo_m <= length_m <= new.length_hi_m:
            raise ValueError(
                f"length_m={length_m!r} is more than the reel's travel from the present "
                f"{self.length_m:.3f} m: [{new.length_lo_m:.3f}, {new.length_hi_m:.3f}] m"
            )
        md = self._md
        pos, vel = self._free_state()
        ends = ((self._lines[0], 0), (self._main, self._counts[-1]))
        x = np.vstack([md.GetLineNodePos(*ends[0]), pos, md.GetLineNodePos(*ends[1])])
        v = np.vstack([md.GetLineNodeVel(*ends[0]), vel, md.GetLineNodeVel(*ends[1])])
        mesh = self._mesh()
        saved = dict(vars(self))  # _open replaces what it sets: the old system stays whole
        try:
            self.layout = new
            self._open(self.a, self.b)
            x, v = remesh(mesh, x, v, self._mesh(), self.params.ea_n)
            self._write_free_state(x[1:-1], v[1:-1], check=True)
        except Exception:
            if self._system is not saved["_system"]:
                md.Close(self._system)
            vars(self).update(saved)
            raise
        md.Close(saved["_system"])
        self.relays += 1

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
        """Advance dt_s from the last call's A, B, length and sea to these (A, B and the sea
        under the boat move linearly over the tick, the reel's length ramps); wind None or
        calm: still air. A length beyond the mesh's travel re-lays the line first. Bad input
        raises ValueError and leaves the plant as it was."""
        a, b = _finite_vec("a_world", a_world), _finite_vec("b_world", b_world)
        if not (math.isfinite(length_m) and length_m >= SHORTEST_M):
            raise ValueError(f"length_m={length_m!r} must be finite and >= {SHORTEST_M} m")
        if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
            raise ValueError(f"dt_s={dt_s!r} must be in (0, 1] s")
        if not math.isfinite(sea_surface_z_m):
            raise ValueError(f"sea_surface_z_m={sea_surface_z_m!r} must be finite")
        if not self.layout.length_lo_m <= length_m <= self.layout.length_hi_m:
            self._relay(length_m)
        md = self._md
        reel_end = length_m - self.layout.main_m if self.layout.reel_segments else length_m
        reel_rate = (reel_end - self._reel_m) / dt_s
        sea_rate = (sea_surface_z_m - self._sea_m) / dt_s
        self._move_frame(sea_rate)
        line = self._reel or self._main
        call("ulen", md.SetLineUnstretchedLength, line, self._reel_m)
        call("ulenv", md.SetLineUnstretchedLengthVel, line, reel_rate)
        self._feed_wind(wind)
        frame = np.array((0.0, 0.0, sea_rate))
        va, vb = (a - self.a) / dt_s - frame, (b - self.b) / dt_s - frame
        md.Step(self._system, self._coupled(self.a, self.b), [*va, *vb], self.t, dt_s)
        self._written = None
        self.t += dt_s
        self.a, self.b, self.length_m = a, b, float(length_m)
        self._reel_m, self._reel_rate, self._sea_m = reel_end, reel_rate, float(sea_surface_z_m)
        return self.sample(sea_surface_z_m, with_shape)

    def _move_frame(self, rate_mps: float) -> None:
        """MoorDyn's frame to heave at ``rate_mps`` this tick (world z): every free node's
        velocity in it shifted by the change of rate."""
        if rate_mps != self._sea_rate:
            pos, vel = self._free_state()
            self._write_free_state(pos, vel - (0.0, 0.0, rate_mps - self._sea_rate))
            self._sea_rate = rate_mps

    def _feed_wind(self, wind: WindProfile | None) -> None:
        """The air's velocity at every node for this tick, in MoorDyn's frame (still air moves
        against the frame's heave)."""
        md = self._md
        calm = wind is None or wind.calm or not self.params.drag
        still = calm and self._sea_rate == 0.0
        if still and self._still_fed:
            return
        u = np.zeros((self._n_kin, 3))
        if not calm:
            z = np.array(md.ExternalWaveKinGetCoordinates(self._system))[:, 2]
            z += self._sea_m - DEPTH_OFFSET_M
            f = tether_drag.profile_factor(z, wind.station_height_m, wind.exponent)
            u = f[:, None] * np.asarray(wind.velocity, dtype=float)
        u[:, 2] -= self._sea_rate
        zeros = [[0.0, 0.0, 0.0]] * self._n_kin
        call("ext_wave_set", md.ExternalWaveKinSet, self._system, u.tolist(), zeros, self.t)
        self._still_fed = still

    def sample(self, sea_surface_z_m: float = 0.0, with_shape: bool = True) -> TetherSample:
        """The tether now, as :meth:`twin.physics.tether.PlantTether.solve` gives it."""
        md = self._md
        nodes = self._nodes_md()
        nodes[:, 2] += self._sea_m - DEPTH_OFFSET_M
        first, last = self._lines[0], self._main
        n_last = self._counts[-1]
        t_a = np.add(md.GetLineNodeTen(first, 0), md.GetLineNodeWeight(first, 0))
        t_a += md.GetLineNodeDrag(first, 0)
        t_b = np.subtract(md.GetLineNodeTen(last, n_last), md.GetLineNodeWeight(last, n_last))
        t_b -= md.GetLineNodeDrag(last, n_last)
        return sample_line(
            nodes,
            self._arc_m(),
            t_a,
            t_b,
            self.params,
            self.w,
            self.length_m,
            sea_surface_z_m,
            with_shape,
        )

    @property
    def length_range_m(self) -> tuple[float, float]:
        """The paid-out lengths the plant follows (m): from its shortest line up."""
        return (SHORTEST_M, math.inf)

    def segment_lengths_m(self) -> np.ndarray:
        """Unstretched segment lengths now, A to B."""
        return np.diff(self._arc_m())

    def sea_push_n(self) -> float:
        """The sea's upward push on the line now (N): the part of its weight the sea carries
        (MoorDyn's seabed force on every node, at its last sub-step; 0 clear of the sea)."""
        md = self._md
        return float(
            sum(
                md.GetLineNodeSeabedForce(line, i)[2]
                for line, n in zip(self._lines, self._counts, strict=True)
                for i in range(n + 1)
            )
        )

    # --- checkpoints ---------------------------------------------------------------------

    def snapshot(self) -> dict:
        """JSON-friendly: MoorDyn's serialised state (base64), the mesh to rebuild it and what
        MoorDyn does not serialise (the reel's length and rate, its frame's height and rate),
        the time and the last A, B and length."""
        return {
            "version": 2,
            "layout": self.layout.to_dict(),
            "moordyn": base64.b64encode(self._md.Serialize(self._system)).decode("ascii"),
            "t": self.t,
            "a": self.a.tolist(),
            "b": self.b.tolist(),
            "length_m": self.length_m,
            "reel_m": self._reel_m,
            "reel_rate_mps": self._reel_rate,
            "sea_m": self._sea_m,
            "sea_rate_mps": self._sea_rate,
            "relays": self.relays,
        }

    def restore(self, snap: Mapping) -> None:
        """Carry on exactly from a :meth:`snapshot` (of a plant with the same params)."""
        try:
            if snap.get("version") != 2:
                raise ValueError(f"unknown snapshot version {snap.get('version')!r}")
            lay = Layout(**{k: _layout_value(k, v) for k, v in snap["layout"].items()})
            data = base64.b64decode(snap["moordyn"], validate=True)
            a, b = _finite_vec("a", snap["a"]), _finite_vec("b", snap["b"])
            numbers = [
                float(snap[k])
                for k in ("t", "length_m", "reel_m", "reel_rate_mps", "sea_m", "sea_rate_mps")
            ]
            relays = int(snap["relays"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"not a DynamicTether snapshot: {exc}") from exc
        old = self._system
        self.layout = lay
        self._sea_m = numbers[4]  # the frame the ends are given in
        self._open(a, b)
        if old is not None:
            self._md.Close(old)
        self._deserialize(data)
        self._words = np.frombuffer(data, dtype="<u8").copy()
        state = self._words.view("<f8")[self._rows]
        self._written = (state[:, :3], state[:, 3:])  # the integrator's: MoorDyn steps from it
        self.t, self.length_m, self._reel_m, self._reel_rate, self._sea_m, self._sea_rate = numbers
        self.a, self.b, self.relays = a, b, relays

    def close(self) -> None:
        """Free MoorDyn's system (idempotent)."""
        if self._system is not None:
            self._md.Close(self._system)
            self._system = None
            self._tmp.cleanup()

    def __del__(self) -> None:
        with contextlib.suppress(Exception):
            self.close()
