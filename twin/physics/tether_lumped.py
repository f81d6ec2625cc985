"""The quasi-static tether as a chain: the static equilibrium of compression-free segments.

The fallback of :mod:`twin.physics.tether_drag` where its shot fails: a line whose tension
nearly vanishes inside it (blown back over the boat in a headwind, it folds) leaves the shot
an ill-posed start, but a chain of point loads joined by elastic segments that carry tension
only has an equilibrium for every pair of ends, fold or no fold. This is what MoorDyn's and
MoorPy's static solvers do. Here it is pseudo-transient continuation (an implicit, damped
relaxation whose last steps are Newton's) on the interior nodes' positions, with their
exact banded Jacobian, warm-started from the previous tick.

World frame: z up, m, N. ``segments`` segments of equal unstretched length l0 = L / n; each
carries the tension EA max(0, l / l0 - 1) along it, the weight w l0 and the normal drag
k |u_n| u_n l (u at its midpoint's height, the sheared :class:`WindProfile`), its loads
shared half and half by its two nodes. The sea is not a contact (as in the shot: air all
the way down; a line below the sea surface is ``fouled``, docs/analysis.md).

The ends' tensions are the continuous line's: the end segment's tension plus the end node's
half-segment loads (as the dynamic plant and tests/support/moordyn_static.py take them). The
least tension is taken at the segments and at the nodes, a node's as the mean of its two
segments' tension vectors: a fold is a node where they point opposite ways, and its tension is
near zero, as the continuous line's is there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

from twin.physics import catenary_elastic
from twin.physics._drag_kernel import MIN_HEIGHT_M
from twin.physics.tether_drag import DragLine, WindProfile, profile_factor

SEGMENTS = 100
"""Segments of the chain. At the scenario's station, calm or in a Beaufort 5 wind, its end
tensions are the shot's to ~0.05 %; blown back over the boat in a Beaufort 6 headwind (a
T_A of 0.58 N), 0.8 % from the limit of many segments (50: 7 %, 200: 0.15 %;
tests/test_tether_lumped.py)."""
TOL_N = 1e-7
"""Largest force left on any node (N) at which the relaxation stops."""
RELAX_STEP_M = 3.0
"""How far a node's weight alone would move it in the first step of a relaxation (m):
sets the first step's damping stiffness, w l0 / RELAX_STEP_M. Measured (0.3 / 1 / 3 m):
from the calm line into 40 random winds up to Beaufort 8, at most 330 / 142 / 82 steps;
40 headwind ticks in the fold band, warm, at most 95 / 71 / 50."""
MAX_STEPS = 100
"""Most steps of one relaxation: a solve (warm, then from the calm line) costs at most twice
that, ~0.3 s of CPU; one short of equilibrium goes on from where it stopped next tick."""
_SLACK_STIFFNESS = 1e-3
"""A slack segment's axial stiffness in the matrix only, a fraction of EA / l0."""
_ACROSS = 1e-4
"""... and across it, a fraction of that."""

Vec = tuple[float, float, float]


@dataclass(frozen=True)
class ChainSolution:
    """One solved chain. ``nodes`` (n + 1, 3) m from A to B; ``tension_a`` the line's pull on
    A, ``tension_b`` the tension vector at B (it pulls B with ``-tension_b``), N;
    ``segment_tensions`` (n,) N; ``min_tension_n`` the least tension (segments and nodes);
    ``stretch_m`` the elongation; ``converged``: False where the relaxation stopped short
    (the state it reached, ``residual_n`` the largest force left on a node)."""

    nodes: np.ndarray
    tension_a: Vec
    tension_b: Vec
    segment_tensions: np.ndarray
    min_tension_n: float
    stretch_m: float
    converged: bool
    residual_n: float


@dataclass(frozen=True)
class _Chain:
    """One equilibrium problem: l0 (m) a segment's unstretched length, the line, the wind
    velocity (m/s at the station height) and its shear."""

    l0: float
    line: DragLine
    velocity: np.ndarray
    station_height_m: float
    exponent: float

    def loads(self, x: np.ndarray):
        """(force on every node (n + 1, 3) N, tension vectors (n, 3) N, tensions (n,) N,
        lengths (n,) m, each segment's loads on each of its nodes (n, 3) N: half its weight
        and drag) for the nodes x (n + 1, 3) m."""
        _, ell, t = _segments(x)
        tau = self.line.ea_n * np.maximum(ell / self.l0 - 1.0, 0.0)
        pull = tau[:, None] * t
        seg = 0.5 * self._drag(x, ell, t)
        seg[:, 2] -= 0.5 * self.line.w * self.l0
        force = np.zeros_like(x)
        force[:-1] += pull + seg
        force[1:] += seg - pull
        return force, pull, tau, ell, seg

    def residual(self, x: np.ndarray) -> np.ndarray:
        """The force on each interior node (n - 1, 3), N."""
        return self.loads(x)[0][1:-1]

    def _drag(self, x: np.ndarray, ell: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Each segment's normal drag (n, 3) N, in the wind at its midpoint's height."""
        mid_z = 0.5 * (x[:-1, 2] + x[1:, 2])
        u = profile_factor(mid_z, self.station_height_m, self.exponent)[:, None] * self.velocity
        u_n = u - np.einsum("ij,ij->i", u, t)[:, None] * t
        return (self.line.k * ell * np.sqrt(np.einsum("ij,ij->i", u_n, u_n)))[:, None] * u_n

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """d(residual)/d(interior nodes), exactly, banded (5, 5) as solve_banded takes it.

        Exactly, not by differences: across a segment near a fold the stiffness is T / l
        ~ 0.2 N/m against EA / l0 ~ 1.6e5 N/m along it, and a difference quotient of the
        whole force errs by ~0.01 N/m there (the stretch is second order in a sideways move),
        enough to stall the iteration.
        """
        ab = np.zeros((11, 3 * (len(x) - 2)))
        spring = self._stiffness(x)
        # A spring pulls its near node toward the far one: d(force)/d(near) = -K, /d(far) = K.
        _add_blocks(ab, -spring, spring, spring, -spring)
        if self.velocity.any():
            by_left, by_right = self._drag_derivatives(x)
            # Each node takes half the drag: every block is half the segment's derivative.
            _add_blocks(ab, 0.5 * by_left, 0.5 * by_right, 0.5 * by_left, 0.5 * by_right)
        return ab

    def _stiffness(self, x: np.ndarray) -> np.ndarray:
        """Each segment's stiffness (n, 3, 3) N/m: (EA / l0) t t' along it, (T / l) (I - t t')
        across it. A slack one carries nothing and so would leave its nodes undetermined: in
        the matrix only, it gets a spring along it and a weaker one across it (the forces
        stay compression-free)."""
        _, ell, t = _segments(x)
        along = t[:, :, None] * t[:, None, :]
        across = np.eye(3) - along
        strain = ell / self.l0 - 1.0
        stiff = self.line.ea_n / self.l0
        spring = stiff * along + (self.line.ea_n * strain / ell)[:, None, None] * across
        slack = strain <= 0.0
        spring[slack] = _SLACK_STIFFNESS * stiff * (along[slack] + _ACROSS * np.eye(3))
        return spring

    def _drag_derivatives(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """d(each segment's drag)/d(its left node) and /d(its right node), (n, 3, 3) N/m:
        through its direction and length, and through its midpoint's height in the shear."""
        _, ell, t = _segments(x)
        mid_z = 0.5 * (x[:-1, 2] + x[1:, 2])
        f = profile_factor(mid_z, self.station_height_m, self.exponent)
        u = f[:, None] * self.velocity
        eye = np.eye(3)
        across = eye - t[:, :, None] * t[:, None, :]  # P = I - t t'
        u_n = np.einsum("nij,nj->ni", across, u)
        speed = np.sqrt(np.einsum("ij,ij->i", u_n, u_n))
        safe = np.where(speed > 0.0, speed, 1.0)
        # With d the segment's vector: d(u_n)/d(d) = -(t (P u)' + (u.t) P) / l.
        ut = np.einsum("ij,ij->i", u, t)
        dun = -(t[:, :, None] * u_n[:, None, :] + ut[:, None, None] * across) / ell[:, None, None]
        # g = k l |u_n| u_n, so d(g)/d(d) = k (|u_n| u_n t' + l G du_n/dd), with
        # G = d(|u_n| u_n)/d(u_n) = |u_n| I + u_n u_n' / |u_n|.
        grow = speed[:, None, None] * eye + u_n[:, :, None] * u_n[:, None, :] / safe[:, None, None]
        by_d = self.line.k * (
            speed[:, None, None] * u_n[:, :, None] * t[:, None, :]
            + ell[:, None, None] * np.einsum("nij,njk->nik", grow, dun)
        )
        # Through the height: d(g)/d(u) = k l G P and du/dz = f'(z) U, z the midpoint's
        # (the power law; constant below MIN_HEIGHT_M).
        df = np.where(mid_z > MIN_HEIGHT_M, self.exponent * f / np.maximum(mid_z, 1e-9), 0.0)
        dg_dz = self.line.k * ell[:, None] * np.einsum("nij,njk,k->ni", grow, across, self.velocity)
        by_height = np.zeros_like(by_d)
        by_height[:, :, 2] = 0.5 * df[:, None] * dg_dz  # the midpoint moves half as far
        return by_height - by_d, by_height + by_d

    def relax(self, x: np.ndarray, max_steps: int) -> tuple[np.ndarray, float]:
        """Pseudo-transient continuation from the nodes x: (nodes, largest force left N).

        Every step is Newton's with a stiffness sigma (N/m) on each node added to the matrix,
        as an implicit step of a damped motion would have it; sigma shrinks with the forces
        (switched evolution relaxation), so the last steps are Newton's own. Plain Newton
        stalls here: where the line's tension is small, its swing is a soft mode and the
        equilibrium it followed can vanish (a loop of slack line snapping through); relaxed,
        the line comes to rest in the nearest stable equilibrium, as the real one would.
        The steps taken: :data:`RELAX_STEP_M`.
        """
        f = self.residual(x)
        size = first = float(np.linalg.norm(f))
        sigma0 = self.line.w * self.l0 / RELAX_STEP_M
        for _ in range(max_steps):
            if float(np.max(np.abs(f))) <= TOL_N:
                break
            ab = self.jacobian(x)
            ab[5] -= sigma0 * min(size / first, 1.0)
            step = _banded_step(ab, f)
            if step is None:
                break
            x = x.copy()
            x[1:-1] += step
            f = self.residual(x)
            size = float(np.linalg.norm(f))
        return x, float(np.max(np.abs(f)))


def _segments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The segments of the nodes x (n + 1, 3): vectors (n, 3) m, lengths (n,) m, unit (n, 3)."""
    d = np.diff(x, axis=0)
    ell = np.sqrt(np.einsum("ij,ij->i", d, d))
    return d, ell, d / ell[:, None]


def _add_blocks(ab: np.ndarray, ll: np.ndarray, lr: np.ndarray, rl: np.ndarray, rr) -> None:
    """Add each segment's derivatives (n, 3, 3) to the banded d(force)/d(position) of the
    interior nodes (the ends are fixed): ll, d(force on its left node)/d(left node); lr,
    .../d(right node); rl and rr, those of the force on its right node."""
    inner = ab.shape[1] // 3
    # Interior node j is segment j's right node and segment j + 1's left one.
    own, below, above = rr[:-1] + ll[1:], rl[1:-1], lr[1:-1]
    node = np.arange(inner)
    for i in range(3):
        for k in range(3):
            ab[5 + i - k, 3 * node + k] += own[:, i, k]
            ab[5 + 3 + i - k, 3 * node[:-1] + k] += below[:, i, k]  # row j + 1, column j
            ab[5 - 3 + i - k, 3 * node[1:] + k] += above[:, i, k]  # row j, column j + 1


def _banded_step(ab: np.ndarray, f: np.ndarray) -> np.ndarray | None:
    """The step (m, (n - 1, 3)) for the forces f, or None for a singular matrix."""
    try:
        step = solve_banded((5, 5), ab, -f.ravel()).reshape(-1, 3)
    except (np.linalg.LinAlgError, ValueError):
        return None
    return step if np.all(np.isfinite(step)) else None


def calm_start(a: Vec, b: Vec, length_m: float, line: DragLine, segments: int) -> np.ndarray:
    """Nodes (segments + 1, 3), world m: the elastic catenary in calm air (the paper's line,
    exact for the continuous line), at equal steps of unstretched arc length."""
    a_, b_ = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ex, ey = b_[0] - a_[0], b_[1] - a_[1]
    dx = max(float(np.hypot(ex, ey)), 1e-6)
    ux, uy = (ex / dx, ey / dx) if dx > 1e-6 else (1.0, 0.0)
    state = catenary_elastic.solve_elastic(dx, b_[2] - a_[2], length_m, line.ea_n, 1.0, line.w)
    h, v = float(state.horizontal_tension), float(state.vertical_a)
    xz = np.array(catenary_elastic.elastic_points(h, v, length_m, line.ea_n, line.w, segments + 1))
    x = np.column_stack((a_[0] + xz[:, 0] * ux, a_[1] + xz[:, 0] * uy, a_[2] + xz[:, 1]))
    x[0], x[-1] = a_, b_
    return x


def solve(
    a: Vec,
    b: Vec,
    length_m: float,
    line: DragLine,
    wind: WindProfile,
    start: np.ndarray | None = None,
    segments: int = SEGMENTS,
    max_steps: int = MAX_STEPS,
) -> ChainSolution:
    """The chain from A to B (world, m) of unstretched length_m (m) in the wind.

    Relaxed from ``start`` (the previous tick's nodes, their ends moved onto A and B here),
    else, or where that does not settle, from the calm line (:func:`calm_start`). Never
    raises for finite input: a chain that did not settle in ``max_steps`` comes back with
    ``converged`` False, in the nearer of the two states.
    """
    n = segments if start is None else len(start) - 1
    velocity = np.asarray(wind.velocity, dtype=float)
    chain = _Chain(length_m / n, line, velocity, wind.station_height_m, wind.exponent)
    best = None
    starts = () if start is None else (_moved(start, a, b),)
    for x0 in (*starts, calm_start(a, b, length_m, line, n)):
        x, size = chain.relax(x0, max_steps)
        if best is None or size < best[1]:
            best = (x, size)
        if size <= TOL_N:
            break
    return _solution(chain, *best)


def _moved(start: np.ndarray, a: Vec, b: Vec) -> np.ndarray:
    """The nodes of ``start`` with its ends carried onto A and B, each node moving with the
    ends in proportion to its place along the chain."""
    s = np.linspace(0.0, 1.0, len(start))[:, None]
    da = np.asarray(a, dtype=float) - start[0]
    db = np.asarray(b, dtype=float) - start[-1]
    x = start + (1.0 - s) * da + s * db
    x[0], x[-1] = a, b
    return x


def _solution(chain: _Chain, x: np.ndarray, size: float) -> ChainSolution:
    """The settled chain as a :class:`ChainSolution`."""
    _, pull, tau, ell, seg = chain.loads(x)
    nodal = np.linalg.norm(0.5 * (pull[:-1] + pull[1:]), axis=1)
    return ChainSolution(
        nodes=x,
        tension_a=tuple(float(c) for c in pull[0] + seg[0]),
        tension_b=tuple(float(c) for c in pull[-1] - seg[-1]),
        segment_tensions=tau,
        min_tension_n=float(min(tau.min(), nodal.min(initial=np.inf))),
        stretch_m=float(ell.sum() - chain.l0 * len(ell)),
        converged=size <= TOL_N,
        residual_n=size,
    )
