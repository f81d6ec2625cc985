"""The plant tether: an elastic catenary between the winch point A and the UAV at B, in 3-D.

World frame: z up, origin on the mean sea surface. The tether hangs in the vertical plane
through A and B; the catenary library solves it in that plane and this module maps the
result back to world coordinates, classifies the regime and gives the force on the UAV.
Wind drag on the tether itself is neglected (the paper's quasi-static assumption).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from twin.physics import catenary

REGIMES = ("slack", "semi-slack", "taut", "fouled")


@dataclass(frozen=True)
class TetherParams:
    """Tether and winch-point geometry.

    lam_kg_m: linear density (the paper's 0.042 kg/m); ea_n: axial stiffness (a ~5 mm
    aramid-braided power tether is 1e5–5e5 N); freeboard_m: height of the winch point above
    the sea surface when the boat floats level; shape_points: points in each published
    shape; shape_rate_hz: how often ``tether/state`` carries the shape (sim time; 0: never;
    at most every tick): it is for viewers, and half of a recording at every tick;
    initial_length_m: paid-out length at t = 0 (None: the planner's reference at the
    station, so the run starts in equilibrium).
    """

    lam_kg_m: float = catenary.LAMBDA_KG_M
    ea_n: float = 2.0e5
    freeboard_m: float = 0.8
    shape_points: int = 24
    shape_rate_hz: float = 10.0
    initial_length_m: float | None = None

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        for name, lo, hi in (
            ("lam_kg_m", 1e-4, 10.0),
            ("ea_n", 1.0, 1e12),
            ("freeboard_m", 0.0, 20.0),
            ("shape_rate_hz", 0.0, 1000.0),
        ):
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"{name}={value!r} must be in [{lo}, {hi}]")
        if not (2 <= self.shape_points <= 1000):
            raise ValueError(f"shape_points={self.shape_points!r} must be in [2, 1000]")
        if self.initial_length_m is not None and not (0.5 <= self.initial_length_m <= 1e4):
            raise ValueError(f"initial_length_m={self.initial_length_m!r} must be in [0.5, 1e4]")


@dataclass(frozen=True)
class TetherSample:
    """The tether at one instant. Lengths m, tensions N, angles rad, vectors world frame.

    ``force_on_uav`` is the pull of the tether on B; ``shape`` holds world points from A to
    B; ``clearance_m`` is the lowest point's height above the sea surface at the boat.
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
        self._guess: tuple[float, float] | None = None

    def snapshot(self) -> dict:
        """The warm start (H, V_A in N; empty before the first solve), for a checkpoint."""
        return {"guess": list(self._guess or ())}

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`: the next solve starts where the last one ended."""
        guess = [float(v) for v in snap["guess"]]
        self._guess = (guess[0], guess[1]) if len(guess) == 2 else None

    def _solve_hv(self, dx: float, dy: float, length_m: float) -> tuple[float, float]:
        p = self.params
        if self._guess is not None:
            try:
                return catenary.elastic_hv(dx, dy, length_m, p.ea_n, self.w, *self._guess)
            except ArithmeticError:
                pass  # a jump too large for the warm start: fall back to the cold solver
        state = catenary.solve_elastic(dx, dy, length_m, p.ea_n, p.lam_kg_m, self.w / p.lam_kg_m)
        return float(state.horizontal_tension), float(state.vertical_a)

    def solve(
        self,
        a_world: tuple[float, float, float],
        b_world: tuple[float, float, float],
        length_m: float,
        sea_surface_z_m: float,
        with_shape: bool = True,
    ) -> TetherSample:
        """Tether state for A, B (world, m), paid-out length (m) and the local sea level (m)."""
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
        lx, lz = catenary.elastic_point(s_low, h, v, p.ea_n, self.w)
        lowest = (a_world[0] + lx * ux, a_world[1] + lx * uy, a_world[2] + lz)
        clearance = lowest[2] - sea_surface_z_m
        shape: list[tuple[float, float, float]] = []
        if with_shape:
            ax, ay, az = a_world
            shape = [
                (ax + x * ux, ay + x * uy, az + z)
                for x, z in catenary.elastic_points(h, v, length_m, p.ea_n, self.w, p.shape_points)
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
                catenary.elastic_stretch(h, v, length_m, p.ea_n, self.w, catenary.SCALAR)
            ),
        )
