"""The dynamic tether's nodes at rest and after a change of length: the static equilibrium of
the lumped chain, in still air and in the wind (:func:`chain_equilibrium`,
:func:`drag_chain_equilibrium`), and a new mesh laid along the old one (:func:`remesh`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.physics import catenary_elastic, tether_drag
from twin.physics.tether_drag import WindProfile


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
    st = catenary_elastic.solve_elastic(max(dx, 1e-6), dz, float(seg_m.sum()), ea_n, 1.0, w)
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


# --- re-laying the line on a new mesh --------------------------------------------------------


@dataclass(frozen=True)
class Mesh:
    """A mesh of the line at an instant: every node's unstretched arc length from A (m), the
    part of it that is the reel (m: its nodes slide along the line as it pays out, the rest are
    material points; no reel: the whole line) and the reel's pay-out rate (m/s), and each
    segment's internal damping coefficient (N s: MoorDyn's damping force is it x the segment's
    stretching rate / its unstretched length)."""

    arc_m: np.ndarray
    reel_m: float
    reel_rate_mps: float
    damping_ns: np.ndarray

    def drift(self, s: np.ndarray) -> np.ndarray:
        """How fast the nodes at arc lengths ``s`` slide toward A along the line, in
        unstretched metres per second: a reel node at s follows s / reel of the reel's length,
        so it slides by (1 - s / reel) of the pay-out against the line's material."""
        return self.reel_rate_mps * np.maximum(1.0 - s / self.reel_m, 0.0)


def _chords(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each segment's stretched length (m) and unit vector, nodes ``x`` (M+1, 3)."""
    d = np.diff(x, axis=0)
    length = np.sqrt((d * d).sum(axis=1))
    return length, d / length[:, None]


def _node_tangents(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """dx/ds at every node (the mean of its segments'; the end segment's at an end)."""
    d = np.diff(x, axis=0) / np.diff(s)[:, None]
    return np.vstack((d[:1], 0.5 * (d[:-1] + d[1:]), d[-1:]))


def _along(s_new: np.ndarray, s_old: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Node values (N, 3) interpolated linearly in arc length."""
    return np.column_stack([np.interp(s_new, s_old, values[:, k]) for k in range(3)])


def _pulls(mesh: Mesh, x: np.ndarray, v: np.ndarray, ea_n: float) -> np.ndarray:
    """Each segment's pull (N, vectors from A to B), as MoorDyn's: its tension (0 slack)
    plus its internal damping."""
    length, e = _chords(x)
    l0 = np.diff(mesh.arc_m)
    stretching = (e * np.diff(v, axis=0)).sum(axis=1)
    pull = ea_n * np.maximum(length / l0 - 1.0, 0.0) + mesh.damping_ns * stretching / l0
    return pull[:, None] * e


def _node_loads(old: Mesh, pulls: np.ndarray, s_new: np.ndarray) -> np.ndarray:
    """The change of pull across each interior node of the new mesh (N): the old line's,
    per metre of the line each node carries (half of each adjacent segment), interpolated."""
    carried = 0.5 * (np.diff(old.arc_m)[1:] + np.diff(old.arc_m)[:-1])
    per_m = np.diff(pulls, axis=0) / carried[:, None]
    l0 = np.diff(s_new)
    return _along(s_new[1:-1], old.arc_m[1:-1], per_m) * (0.5 * (l0[1:] + l0[:-1]))[:, None]


def remesh(
    old: Mesh, x_old: np.ndarray, v_old: np.ndarray, new: Mesh, ea_n: float
) -> tuple[np.ndarray, np.ndarray]:
    """The line's state on a new mesh of the same line (the same unstretched length), the ends
    where they are: ``x``, ``v`` the nodes' positions (m) and velocities (m/s), A to B, in any
    one frame. Returns the new nodes' positions and velocities.

    Velocities: the line's material velocity (a reel node's own corrected for its slide along
    the line, :meth:`Mesh.drift`), interpolated along the arc, with the new nodes' slide.

    Positions are not interpolated: a new node on an old chord has no kink to carry its weight
    (a 1.6 m segment at 6 N sags 2 cm between the nodes that carry it), and a new segment across
    an old node is shorter than the line it replaces, a strain error of newtons at EA = 2e5 N
    (interpolated, a re-lay in a 10 m reel-in snapped T_A from 3.9 to 12.7 N:
    ``bench/bench_tether_dynamic.py --relay``). The new line carries the old one's loads: the
    change of pull across each node (its weight, drag, contact and inertia) per metre is
    interpolated along the arc, and the nodes are shot from A, each segment stretched by its
    pull less its own damping, the first segment's pull found by Newton so that the line ends
    at B (a chain at rest comes out on the new chain's own equilibrium, to 1e-9 m). A segment
    whose pull is no more than its damping is slack: it keeps its interpolated chord (at most
    its unstretched length). A pull against the interpolated chord is a damping force
    outweighing the tension.
    """
    s_old, s_new = old.arc_m, np.clip(new.arc_m, old.arc_m[0], old.arc_m[-1])
    tangent = _node_tangents(x_old, s_old)
    material = v_old + old.drift(s_old)[:, None] * tangent
    v = _along(s_new, s_old, material) - new.drift(s_new)[:, None] * _along(s_new, s_old, tangent)
    guess = _along(s_new, s_old, x_old)
    pulls = _pulls(old, x_old, v_old, ea_n)
    rise = np.vstack((np.zeros(3), np.cumsum(_node_loads(old, pulls, s_new), axis=0)))
    l0 = np.diff(s_new)
    damping = new.damping_ns / l0  # x the stretching rate along the pull: its damping
    spread = np.diff(v, axis=0)
    length, along = _chords(guess)
    slack_chords = np.diff(guess, axis=0) * np.minimum(1.0, l0 / length)[:, None]

    def shoot(first: np.ndarray) -> np.ndarray:
        pull = first + rise
        # A segment's pull is along it, or against it where damping outweighs its tension
        signed = np.copysign(np.sqrt((pull * pull).sum(axis=1)), (pull * along).sum(axis=1))
        e = pull / signed[:, None]
        tension = signed - damping * (e * spread).sum(axis=1)
        steps = (l0 * (1.0 + tension / ea_n))[:, None] * e
        steps[tension <= 0.0] = slack_chords[tension <= 0.0]
        return x_old[0] + np.vstack((np.zeros(3), np.cumsum(steps, axis=0)))

    reach = 1e-11 * (1.0 + np.abs(x_old[-1] - x_old[0]).max())
    try:
        first = _newton(lambda p: shoot(p)[-1] - x_old[-1], pulls[0], reach, "the re-laid line")
    except (ArithmeticError, np.linalg.LinAlgError):
        return guess, v  # slack from end to end: no pull to shoot with
    x = shoot(first)
    x[-1] = x_old[-1]
    return x, v
