"""Wind drag on the tether: the quasi-static 3-D elastic line under weight and normal drag.

World frame: z up, origin on the mean sea surface. The wind is the disturbance service's:
a velocity measured at the station height, sheared over height with the power law of
``twin.physics.wind.power_law_speed`` (U(z) = U_s (z / z_s)^a, heights below 1 m as 1 m), the
whole vector scaled alike (turbulence and gusts fully correlated along the line). Each
element feels the cross-flow (Morison) drag 0.5 rho Cd d |u_n| u_n per stretched metre, u_n
the part of the wind normal to the line; the tangential drag and the line's own motion
are neglected (quasi-static, like the paper's catenary).

The line's equations along the unstretched arc length s from A (T the tension vector, the
pull of the part beyond s, w = lam g, e = 1 + |T| / EA):

    dr/ds = e T / |T|,    dT/ds = (0, 0, w) - e f_n(z, T / |T|)

are integrated with fixed-step RK4 from a tension T_A at A (shooting); Newton on T_A puts
the end on B. Plain floats: a per-tick path, where numpy's overhead on 3-vectors would
cost ~10x the arithmetic. The RK4 kernel (``_drag_kernel``) is compiled by numba (the
Python function's results bit for bit), in every run. ``profile_factor`` and
``normal_drag`` are the vectorised forms of the same loads (numpy in and out), for analysis
and tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from twin.physics import _drag_kernel, catenary_elastic
from twin.physics._drag_kernel import MIN_HEIGHT_M

RHO_AIR_KG_M3 = 1.225
"""Air density (ISA, sea level), the UAV model's default too."""
STEPS = 16
"""RK4 steps along the line (default): 1e-5 relative on the tensions of the scenario's
station in calm air, 0.5 % on a 1.4 N T_A when the wind pushes the line back (docs)."""

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class WindProfile:
    """The wind over height: velocity (world, m/s) at station_height_m (m above the mean
    sea surface), sheared with exponent (``WindParams.shear_exponent``)."""

    velocity: Vec
    station_height_m: float
    exponent: float = 0.12

    @property
    def calm(self) -> bool:
        """True when there is no wind at all (the catenary holds exactly)."""
        return not any(self.velocity)


@dataclass(frozen=True)
class DragLine:
    """The line's constants: w (N/m, weight per unstretched metre), ea_n (N), k (kg/m^2,
    0.5 rho Cd d: the drag per stretched metre is k |u_n| u_n) and the RK4 steps."""

    w: float
    ea_n: float
    k: float
    steps: int = STEPS


@dataclass(frozen=True)
class DragSolution:
    """One solved line. Forces N, positions m, world frame.

    ``tension_a`` is the line's pull on A (toward B), ``tension_b`` the tension vector at B
    (the line pulls B with ``-tension_b``); ``nodes``, ``rates`` and ``tensions`` are the
    RK4 nodes (position, dr/ds, T) at equal steps ``step_m`` of unstretched length;
    ``stretch_m`` the elongation; ``jacobian`` d(end point)/d(T_A), row-major (warm start).
    """

    tension_a: Vec
    tension_b: Vec
    nodes: list[Vec]
    rates: list[Vec]
    tensions: list[Vec]
    step_m: float
    stretch_m: float
    jacobian: tuple[float, ...]
    table: np.ndarray | None = field(default=None, compare=False, repr=False)
    """The nodes as one (steps + 1, 9) array (position, dr/ds, T), for the compiled
    interpolation; None: built from the lists."""


def profile_factor(height_m: npt.ArrayLike, station_height_m: float, exponent: float) -> np.ndarray:
    """U(z) / U(z_s) of the power law (``wind.power_law_speed``), vectorised."""
    z = np.maximum(np.asarray(height_m, dtype=float), MIN_HEIGHT_M)
    return (z / max(station_height_m, MIN_HEIGHT_M)) ** exponent


def normal_drag(
    tangent: npt.ArrayLike, wind: npt.ArrayLike, k: float, stretch: npt.ArrayLike = 1.0
) -> np.ndarray:
    """Drag per unstretched metre (N/m, (..., 3)) on a line of unit tangent(s) (..., 3) in
    wind (..., 3) m/s: k e |u_n| u_n with u_n = u - (u.t) t and e = 1 + strain."""
    t = np.asarray(tangent, dtype=float)
    u = np.asarray(wind, dtype=float)
    u_n = u - np.sum(u * t, axis=-1, keepdims=True) * t
    e = np.asarray(stretch, dtype=float)[..., None]
    return k * e * np.linalg.norm(u_n, axis=-1, keepdims=True) * u_n


def uniform_guess(a: Vec, b: Vec, length_m: float, line: DragLine, wind: WindProfile) -> Vec:
    """T_A (N) of the elastic catenary under a uniform load: the weight plus the drag of the
    mid-height wind on the chord. Exact without wind; a Newton start with it."""
    chord = [b[i] - a[i] for i in range(3)]
    size = math.sqrt(sum(c * c for c in chord))
    u = profile_factor(0.5 * (a[2] + b[2]), wind.station_height_m, wind.exponent) * np.array(
        wind.velocity
    )
    drag = normal_drag(np.array(chord) / size, u, line.k)
    q = drag + np.array([0.0, 0.0, -line.w])
    q_n = float(np.linalg.norm(q))
    up = -q / q_n
    rise = float(np.dot(chord, up))
    across = np.array(chord) - rise * up
    run = float(np.linalg.norm(across))
    # A chord along the load: any direction across it serves (the catenary is a line).
    e_h = (
        across / run
        if run > 1e-9 * size
        else np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
    )
    e_h = e_h / np.linalg.norm(e_h)
    state = catenary_elastic.solve_elastic(max(run, 1e-6), rise, length_m, line.ea_n, q_n, 1.0)
    t_a = float(state.horizontal_tension) * e_h + float(state.vertical_a) * up
    return (float(t_a[0]), float(t_a[1]), float(t_a[2]))


def solve(
    a: Vec,
    b: Vec,
    length_m: float,
    line: DragLine,
    wind: WindProfile,
    guess: Vec | None = None,
    jacobian: Sequence[float] | None = None,
) -> DragSolution:
    """The line from A to B (world, m) of unstretched length_m (m) in the wind.

    ``guess``: T_A (N) to start from (the previous tick's; None: :func:`uniform_guess`);
    ``jacobian``: a previous :attr:`DragSolution.jacobian` to reuse (chord Newton: one
    shot per iteration; refreshed by finite differences when it stops converging). Damped
    Newton: a step that does not shrink the miss is halved. A cold start (no ``guess``) that
    does not converge is tried once more from B (the same line: the equations hold either
    way along it), which a headwind needs: blown back over the boat, the line leaves A at a
    small tension from which the shot from A is too sensitive (measured: a Beaufort 5
    headwind, slack length, r = 0.6). Raises ArithmeticError if it does not converge.
    """
    try:
        return _solve_from_a(a, b, length_m, line, wind, guess, jacobian)
    except ArithmeticError:
        if guess:
            raise
    try:
        return _reversed(_solve_from_a(b, a, length_m, line, wind, None, None))
    except ArithmeticError:
        raise ArithmeticError(
            f"tether drag did not converge from either end: A={a}, B={b}, L={length_m}"
        ) from None


def _reversed(sol: DragSolution) -> DragSolution:
    """The solution of the line from B to A as the one from A to B: nodes in reverse order,
    tension and dr/ds vectors reversed in sign (T(s) = -T'(L - s)); no Jacobian (it was of
    the other end's tension)."""
    return DragSolution(
        tension_a=_neg(sol.tension_b),
        tension_b=_neg(sol.tension_a),
        nodes=sol.nodes[::-1],
        rates=[_neg(r) for r in sol.rates[::-1]],
        tensions=[_neg(t) for t in sol.tensions[::-1]],
        step_m=sol.step_m,
        stretch_m=sol.stretch_m,
        jacobian=(),
        table=None if sol.table is None else _reversed_table(sol.table),
    )


def _reversed_table(table: np.ndarray) -> np.ndarray:
    """A shot's table run from its other end: nodes reversed, dr/ds and T negated."""
    out = table[::-1].copy()
    out[:, 3:] = -out[:, 3:]
    return out


def _neg(v: Vec) -> Vec:
    return (-v[0], -v[1], -v[2])


def _solve_from_a(
    a: Vec,
    b: Vec,
    length_m: float,
    line: DragLine,
    wind: WindProfile,
    guess: Vec | None,
    jacobian: Sequence[float] | None,
) -> DragSolution:
    """:func:`solve` by shooting from A only: the compiled Newton (``_drag_kernel.newton``)
    from ``guess`` (else :func:`uniform_guess`), and once more from :func:`uniform_guess`
    where the first shot fails."""
    t = np.array(guess if guess else uniform_guess(a, b, length_m, line, wind), dtype=float)
    jac = np.array(jacobian, dtype=float) if jacobian else np.zeros(9)
    out, trial = np.empty((line.steps + 1, 9)), np.empty((line.steps + 1, 9))
    zs = max(wind.station_height_m, MIN_HEIGHT_M)
    ends_and_line = (*a, *b, length_m, line.steps, line.ea_n, line.k, line.w)
    args = (*ends_and_line, *wind.velocity, zs, wind.exponent, MIN_HEIGHT_M / zs, 2.0)
    args = tuple(map(float, args))  # floats: one compiled signature
    status, stretch, has_jac = _drag_kernel.newton(*args, t, jac, bool(jacobian), out, trial)
    if status == _drag_kernel.FIRST_SHOT_FAILED:
        t[:] = uniform_guess(a, b, length_m, line, wind)
        status, stretch, has_jac = _drag_kernel.newton(*args, t, jac, False, out, trial)
    if status == _drag_kernel.CONVERGED:
        t_a = (float(t[0]), float(t[1]), float(t[2]))
        jac_out = tuple(jac.tolist()) if has_jac else ()
        return _solution(t_a, out, float(stretch), length_m / line.steps, jac_out)
    what = "did not converge" if status == _drag_kernel.NOT_CONVERGED else "shot blew up"
    raise ArithmeticError(f"tether drag {what}: A={a}, B={b}, L={length_m}")


def _solution(t_a: Vec, table, stretch, step_m: float, jac: tuple[float, ...]) -> DragSolution:
    """The converged shot as a :class:`DragSolution` (nodes as tuples of floats)."""
    nodes, rates, tensions = (list(map(tuple, table[:, j : j + 3].tolist())) for j in (0, 3, 6))
    return DragSolution(t_a, tensions[-1], nodes, rates, tensions, step_m, stretch, jac, table)


def _table(sol: DragSolution) -> np.ndarray:
    """The solution's nodes as one (steps + 1, 9) array (its own, else built)."""
    if sol.table is not None:
        return sol.table
    return np.array(
        [[*p, *r, *t] for p, r, t in zip(sol.nodes, sol.rates, sol.tensions, strict=True)]
    )


def hermite(sol: DragSolution, s_m: float) -> Vec:
    """Position (m) at unstretched arc length s_m, cubic Hermite between RK4 nodes."""
    return _drag_kernel.hermite(_table(sol), float(sol.step_m), float(s_m), 2.0)


def points(sol: DragSolution, length_m: float, n: int) -> list[Vec]:
    """n points (world, m) equally spaced in unstretched arc length from A to B."""
    out = np.empty((n, 3))
    _drag_kernel.shape(_table(sol), float(sol.step_m), float(length_m), 2.0, out)
    return list(map(tuple, out.tolist()))


def lowest_arc_m(sol: DragSolution) -> float:
    """Unstretched arc length (m) of the lowest point: where dz/ds changes sign (or an end)."""
    return _drag_kernel.lowest_arc(_table(sol), float(sol.step_m), 2.0)


def min_tension_n(sol: DragSolution) -> float:
    """The least tension (N) at the RK4 nodes."""
    return _drag_kernel.min_tension(_table(sol))
