"""The plant tether: an elastic catenary between the winch point A and the UAV at B, in 3-D.

World frame: z up, origin on the mean sea surface. In calm air (or with ``drag`` off) the
tether hangs in the vertical plane through A and B: the catenary library solves it in that
plane and this module maps the result back to world coordinates. In a wind it also carries
the normal drag of the wind profile (``twin.physics.tether_drag``) and leaves that plane.
Either way this module classifies the regime and gives the force on the UAV.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from twin.physics import catenary, catenary_elastic, tether_drag, tether_lumped
from twin.physics.tether_drag import WindProfile

REGIMES = ("slack", "semi-slack", "taut", "fouled")
SLACK_N = 0.01
"""A segment at or below this tension (N) is slack."""
SHOT_AGAIN_N = 1.0
"""Least tension (N) along the line below which the chain (``tether_lumped``) stands in for
the shot: there the shot's 16 RK4 steps are too coarse (25 % on a 0.58 N T_A) and its start
too sensitive (it fails, from either end). In the packaged scenarios the least tension
stays above 3 N, where the shot answers as before."""


@dataclass(frozen=True)
class TetherParams:
    """Tether and winch-point geometry.

    lam_kg_m: linear density (the paper's 0.042 kg/m); ea_n: axial stiffness (a ~5 mm
    aramid-braided power tether is 1e5–5e5 N); freeboard_m: height of the winch point above
    the sea surface when the boat floats level; shape_points: points in each published
    shape; shape_rate_hz: how often ``tether/state`` carries the shape (sim time; 0: never;
    at most every tick): it is for viewers, and half of a recording at every tick;
    initial_length_m: paid-out length at t = 0 (None: the planner's reference at the
    station, so the run starts in equilibrium). Wind on the tether: drag (on/off) of the
    cross-flow 0.5 rho Cd d |u_n| u_n per metre, with diameter_m and cd (a braided cable
    across the flow: 1.0–1.2), in the sheared ``[wind]`` at the station (off, or no wind:
    the paper's catenary exactly).

    model: "quasi-static" (the catenary, or the drag solver, solved anew each tick) or
    "dynamic" (MoorDyn's lumped-mass line, ``twin.physics.tether_dynamic``). The dynamic
    model only: segments, the main line's segment count; substep_s, the longest MoorDyn time
    step (s; the plant takes a shorter one where the shortest segment needs it); the reel at
    the winch, a variable-length line of segments of at most reel_segment_m (m; 0: no reel,
    pay-out rescales the whole line, for comparison only) covering reel_travel_m (m) of
    pay-out and reel-in about the present length (beyond it the line is re-laid about the
    length it has: any length the drum pays out is followed);
    coupling_cutoff_hz, the cutoff (Hz; 0: off) of the low-pass the line's pull passes
    before the simulated UAV feels it (``twin.physics.coupling``: the tick-delayed exchange
    cannot carry the line's 3–8 Hz axial modes stably; the reported tensions are the line's).
    breaking_strength_n: the line's (N; None: no safety factor is reported, and the rope
    form of ``[tether.fatigue]`` cannot be used). Sub-tables: ``[tether.power]``
    (``twin.physics.power_line``) and ``[tether.fatigue]`` (``twin.physics.line_loads``).
    """

    lam_kg_m: float = catenary.LAMBDA_KG_M
    ea_n: float = 2.0e5
    freeboard_m: float = 0.8
    shape_points: int = 24
    shape_rate_hz: float = 10.0
    initial_length_m: float | None = None
    drag: bool = True
    diameter_m: float = 0.005
    cd: float = 1.2
    model: str = "quasi-static"
    segments: int = 30
    substep_s: float = 1e-3
    reel_segment_m: float = 0.5
    reel_travel_m: float = 2.5
    coupling_cutoff_hz: float = 2.0
    breaking_strength_n: float | None = None

    @property
    def uav_coupling_hz(self) -> float | None:
        """The cutoff of the low-pass the simulated UAV feels the line's pull through (Hz),
        or None: off, or the quasi-static line (which has no axial modes to excite)."""
        on = self.model == "dynamic" and self.coupling_cutoff_hz > 0.0
        return self.coupling_cutoff_hz if on else None

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.model not in ("quasi-static", "dynamic"):
            raise ValueError(f"model={self.model!r} must be 'quasi-static' or 'dynamic'")
        for name, lo, hi in (
            ("lam_kg_m", 1e-4, 10.0),
            ("ea_n", 1.0, 1e12),
            ("freeboard_m", 0.0, 20.0),
            ("shape_rate_hz", 0.0, 1000.0),
            ("diameter_m", 0.0, 0.1),
            ("cd", 0.0, 3.0),
            ("substep_s", 1e-6, 0.02),
            ("reel_segment_m", 0.0, 5.0),
            ("reel_travel_m", 0.01, 50.0),
            ("coupling_cutoff_hz", 0.0, 100.0),
        ):
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"{name}={value!r} must be in [{lo}, {hi}]")
        if not (2 <= self.shape_points <= 1000):
            raise ValueError(f"shape_points={self.shape_points!r} must be in [2, 1000]")
        if not (isinstance(self.segments, int) and 2 <= self.segments <= 500):
            raise ValueError(f"segments={self.segments!r} must be an integer in [2, 500]")
        if self.initial_length_m is not None and not (0.5 <= self.initial_length_m <= 1e4):
            raise ValueError(f"initial_length_m={self.initial_length_m!r} must be in [0.5, 1e4]")
        bs = self.breaking_strength_n
        if bs is not None and not (1.0 <= bs <= 1e8):
            raise ValueError(f"breaking_strength_n={bs!r} must be in [1, 1e8]")


@dataclass(frozen=True)
class TetherSample:
    """The tether at one instant. Lengths m, tensions N, angles rad, vectors world frame.

    ``force_on_uav`` is the pull of the tether on B; ``shape`` holds world points from A to
    B; ``clearance_m`` is the lowest point's height above the sea surface at the boat. In a
    wind, ``a_m`` is the horizontal tension at A over the weight per metre, and alpha, beta
    are the tension's angles above the horizontal at A and B. ``min_segment_tension_n`` is
    the lowest tension along the line (quasi-static: at the lowest point, or the RK4 nodes
    of the drag solve; dynamic: over the segments) and ``slack`` says it is at most
    :data:`SLACK_N` (a segment that can snap taut again: the dynamic plant's).
    """

    dx_m: float
    dy_m: float
    length_m: float
    a_m: float
    tension_a_n: float
    tension_b_n: float
    alpha_rad: float
    beta_rad: float
    clearance_m: float
    regime: str
    force_on_uav: tuple[float, float, float]
    shape: list[tuple[float, float, float]]
    lowest_point: tuple[float, float, float]
    stretch_m: float
    min_segment_tension_n: float
    slack: bool


def regime(alpha_rad: float, chord_m: float, length_m: float, clearance_m: float) -> str:
    """Classify: fouled (touches the sea) > taut (chord >= length) > slack (dips) > semi-slack."""
    if clearance_m <= 0.0:
        return "fouled"
    if chord_m >= length_m:
        return "taut"
    if alpha_rad < 0.0:
        return "slack"
    return "semi-slack"


class PlantTether:
    """Solves the elastic tether each step, warm-started from the previous solution."""

    def __init__(self, params: TetherParams, g: float = catenary.G) -> None:
        params.validate()
        self.params = params
        self.w = params.lam_kg_m * g
        k = 0.5 * tether_drag.RHO_AIR_KG_M3 * params.cd * params.diameter_m
        self.line = tether_drag.DragLine(self.w, params.ea_n, k)
        self._guess: tuple[float, float] | None = None
        # The drag solver's warm start: T_A (N) and its Jacobian (m/N), empty before a solve.
        self._drag_guess: tuple[float, ...] = ()
        self._drag_jac: tuple[float, ...] = ()
        # The chain's nodes (n + 1, 3) while the chain stands in for the shot, else None;
        # the last shot's solution, the chain's start when the shot first fails.
        self._chain: np.ndarray | None = None
        self._last_shot: tether_drag.DragSolution | None = None
        self.chain_solves = 0
        """Solves the chain answered (the shot failed): how often the fallback ran."""
        self.unsettled = 0
        """Chain solves that stopped short of equilibrium (its least-force state was used)."""

    def snapshot(self) -> dict:
        """The warm starts (H, V_A in N; T_A in N and its Jacobian), for a checkpoint."""
        return {
            "guess": list(self._guess or ()),
            "drag_guess": list(self._drag_guess),
            "drag_jac": list(self._drag_jac),
            "chain": [] if self._chain is None else self._chain.ravel().tolist(),
            "chain_solves": self.chain_solves,
            "unsettled": self.unsettled,
        }

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`: the next solve starts where the last one ended."""
        guess = [float(v) for v in snap["guess"]]
        self._guess = (guess[0], guess[1]) if len(guess) == 2 else None
        self._drag_guess = tuple(float(v) for v in snap.get("drag_guess", ()))
        self._drag_jac = tuple(float(v) for v in snap.get("drag_jac", ()))
        chain = [float(v) for v in snap.get("chain", ())]
        self._chain = np.reshape(chain, (-1, 3)) if chain else None
        self._last_shot = None  # only a start for the chain: the chain then starts cold
        self.chain_solves = int(snap.get("chain_solves", 0))
        self.unsettled = int(snap.get("unsettled", 0))

    def drags(self, wind: WindProfile | None) -> bool:
        """True when this wind loads the tether (drag on, a line with area, some wind)."""
        return self.params.drag and self.line.k > 0.0 and wind is not None and not wind.calm

    def _solve_hv(self, dx: float, dy: float, length_m: float) -> tuple[float, float]:
        p = self.params
        if self._guess is not None:
            try:
                return catenary_elastic.elastic_hv(dx, dy, length_m, p.ea_n, self.w, *self._guess)
            except ArithmeticError:
                pass  # a jump too large for the warm start: fall back to the cold solver
        state = catenary_elastic.solve_elastic(
            dx, dy, length_m, p.ea_n, p.lam_kg_m, self.w / p.lam_kg_m
        )
        return float(state.horizontal_tension), float(state.vertical_a)

    def solve(
        self,
        a_world: tuple[float, float, float],
        b_world: tuple[float, float, float],
        length_m: float,
        sea_surface_z_m: float,
        with_shape: bool = True,
        wind: WindProfile | None = None,
    ) -> TetherSample:
        """Tether state for A, B (world, m), paid-out length (m), the local sea level (m)
        and the wind (None or calm: the catenary in the vertical plane)."""
        if self.drags(wind):
            return self._solve_drag(a_world, b_world, length_m, sea_surface_z_m, with_shape, wind)
        return self._solve_calm(a_world, b_world, length_m, sea_surface_z_m, with_shape)

    def _solve_drag(self, a, b, length_m, sea_surface_z_m, with_shape, wind) -> TetherSample:
        """The tether in the wind: 3-D, out of the vertical plane in a crosswind.

        The shot (``tether_drag``) where it converges (warm, else cold from either end) with
        a least tension of at least :data:`SHOT_AGAIN_N`. Where it does not (a line blown
        back over the boat, or folded), the chain (``tether_lumped``) answers, warm-started
        from the last tick's chain or shot, until its own least tension is back above that;
        then the shot is tried from the chain's T_A each tick, and takes over again once it
        passes.
        """
        chain = None
        if self._chain is None:
            sol = self._shot(a, b, length_m, wind)
            self._last_shot = sol or self._last_shot  # the chain's start where it is too slack
            sol = self._taut_enough(sol)
        else:
            chain = tether_lumped.solve(a, b, length_m, self.line, wind, self._chain)
            sol = self._shot_from(chain, a, b, length_m, wind)
        if sol is None and chain is None:
            chain = tether_lumped.solve(a, b, length_m, self.line, wind, self._shot_nodes())
            sol = self._shot_from(chain, a, b, length_m, wind)
        if sol is None:
            return self._chain_sample(chain, a, b, length_m, sea_surface_z_m, with_shape)
        self._chain, self._last_shot = None, sol
        self._drag_guess, self._drag_jac = sol.tension_a, sol.jacobian
        return self._shot_sample(sol, a, b, length_m, sea_surface_z_m, with_shape)

    def _shot_from(self, chain, a, b, length_m, wind) -> tether_drag.DragSolution | None:
        """The shot from the chain's T_A where the chain's line is taut enough, else None."""
        if chain.min_tension_n < SHOT_AGAIN_N:
            return None
        try:
            sol = tether_drag.solve(a, b, length_m, self.line, wind, chain.tension_a)
        except ArithmeticError:
            return None
        return self._taut_enough(sol)

    @staticmethod
    def _taut_enough(sol: tether_drag.DragSolution | None) -> tether_drag.DragSolution | None:
        """The shot where its least tension is at least SHOT_AGAIN_N, else None: below, its 16
        RK4 steps are too coarse (a 0.58 N T_A blown back over the boat comes out 0.72 N)."""
        if sol is None or tether_drag.min_tension_n(sol) < SHOT_AGAIN_N:
            return None
        return sol

    def _shot(self, a, b, length_m, wind) -> tether_drag.DragSolution | None:
        """The shot, warm-started where there is a last tick, else cold; None where it fails."""
        try:
            return tether_drag.solve(
                a, b, length_m, self.line, wind, self._drag_guess or None, self._drag_jac
            )
        except ArithmeticError:  # a jump too large for the warm start: start cold
            pass
        try:
            return tether_drag.solve(a, b, length_m, self.line, wind)
        except ArithmeticError:
            return None

    def _shot_nodes(self) -> np.ndarray | None:
        """The chain's start from the last shot (this tick's where it converged but was too
        slack): its line at the chain's nodes, or None."""
        sol, n = self._last_shot, tether_lumped.SEGMENTS
        if sol is None:
            return None
        length_m = sol.step_m * (len(sol.nodes) - 1)
        return np.array(tether_drag.points(sol, length_m, n + 1))

    def _chain_sample(self, chain, a, b, length_m, sea_surface_z_m, with_shape) -> TetherSample:
        """A :class:`TetherSample` of the chain (its nodes at equal unstretched arc length)."""
        self._chain = chain.nodes
        self._drag_guess, self._drag_jac = chain.tension_a, ()
        self.chain_solves += 1
        self.unsettled += not chain.converged
        nodes = chain.nodes
        lowest = tuple(float(c) for c in nodes[int(np.argmin(nodes[:, 2]))])
        shape: list[tuple[float, float, float]] = []
        if with_shape:
            s = np.linspace(0.0, 1.0, len(nodes))
            at = np.linspace(0.0, 1.0, self.params.shape_points)
            points = np.column_stack([np.interp(at, s, nodes[:, k]) for k in range(3)])
            shape = [tuple(p) for p in points.tolist()]
        return self._sample(
            chain.tension_a,
            chain.tension_b,
            a,
            b,
            length_m,
            sea_surface_z_m,
            lowest,
            shape,
            chain.stretch_m,
            chain.min_tension_n,
        )

    def _shot_sample(self, sol, a, b, length_m, sea_surface_z_m, with_shape) -> TetherSample:
        """A :class:`TetherSample` of the shot (Hermite between its RK4 nodes)."""
        lowest = tether_drag.hermite(sol, tether_drag.lowest_arc_m(sol))
        shape = tether_drag.points(sol, length_m, self.params.shape_points) if with_shape else []
        min_t = tether_drag.min_tension_n(sol)  # at the RK4 nodes
        return self._sample(
            sol.tension_a,
            sol.tension_b,
            a,
            b,
            length_m,
            sea_surface_z_m,
            lowest,
            shape,
            sol.stretch_m,
            min_t,
        )

    def _sample(
        self,
        tension_a,
        tension_b,
        a,
        b,
        length_m,
        sea_surface_z_m,
        lowest,
        shape,
        stretch_m,
        min_t,
    ) -> TetherSample:
        """The sample of a line in the wind from its end tensions (N, world) and shape."""
        (tax, tay, taz), (tbx, tby, tbz) = tension_a, tension_b
        alpha = math.atan2(taz, math.hypot(tax, tay))
        dx = max(math.hypot(b[0] - a[0], b[1] - a[1]), 1e-6)
        dy = b[2] - a[2]
        clearance = lowest[2] - sea_surface_z_m
        return TetherSample(
            dx_m=dx,
            dy_m=dy,
            length_m=length_m,
            a_m=math.hypot(tax, tay) / self.w,
            tension_a_n=math.hypot(tax, tay, taz),
            tension_b_n=math.hypot(tbx, tby, tbz),
            alpha_rad=alpha,
            beta_rad=math.atan2(tbz, math.hypot(tbx, tby)),
            clearance_m=clearance,
            regime=regime(alpha, math.hypot(dx, dy), length_m, clearance),
            force_on_uav=(-tbx, -tby, -tbz),
            shape=shape,
            lowest_point=lowest,
            stretch_m=stretch_m,
            min_segment_tension_n=min_t,
            slack=min_t <= SLACK_N,
        )

    def _solve_calm(self, a_world, b_world, length_m, sea_surface_z_m, with_shape) -> TetherSample:
        """The paper's elastic catenary in the vertical plane through A and B."""
        p = self.params
        ex, ey = b_world[0] - a_world[0], b_world[1] - a_world[1]
        # Below 1 um of offset the plane is undefined; the vertical limit is continuous.
        dx = max(math.hypot(ex, ey), 1e-6)
        ux, uy = (ex / dx, ey / dx) if dx > 1e-6 else (1.0, 0.0)
        dy = b_world[2] - a_world[2]
        h, v = self._solve_hv(dx, dy, length_m)
        self._guess = (h, v)
        vb = v + self.w * length_m
        t_a, t_b = math.hypot(h, v), math.hypot(h, vb)
        alpha, beta = math.atan2(v, h), math.atan2(vb, h)
        # Lowest point: where the vertical force vanishes, if that lies on the tether.
        s_low = min(max(-v / self.w, 0.0), length_m)
        lx, lz = catenary_elastic.elastic_point(s_low, h, v, p.ea_n, self.w)
        lowest = (a_world[0] + lx * ux, a_world[1] + lx * uy, a_world[2] + lz)
        clearance = lowest[2] - sea_surface_z_m
        min_t = math.hypot(h, v + self.w * s_low)  # T = sqrt(H^2 + V^2) is least where V is
        shape: list[tuple[float, float, float]] = []
        if with_shape:
            ax, ay, az = a_world
            shape = [
                (ax + x * ux, ay + x * uy, az + z)
                for x, z in catenary_elastic.elastic_points(
                    h, v, length_m, p.ea_n, self.w, p.shape_points
                )
            ]
        # The tether pulls B back along its tangent: horizontally toward A, down by V_B.
        force = (-h * ux, -h * uy, -vb)
        return TetherSample(
            dx_m=dx,
            dy_m=dy,
            length_m=length_m,
            a_m=h / self.w,
            tension_a_n=t_a,
            tension_b_n=t_b,
            alpha_rad=alpha,
            beta_rad=beta,
            clearance_m=clearance,
            regime=regime(alpha, math.hypot(dx, dy), length_m, clearance),
            force_on_uav=force,
            shape=shape,
            lowest_point=lowest,
            stretch_m=float(
                catenary_elastic.elastic_stretch(
                    h, v, length_m, p.ea_n, self.w, catenary_elastic.SCALAR
                )
            ),
            min_segment_tension_n=min_t,
            slack=min_t <= SLACK_N,
        )
