"""The dynamic tether read out: its nodes and end tensions as the
:class:`~twin.physics.tether.TetherSample` every plant gives (the tensions and angles at both
ends, the clearance and lowest point, the stretch, the least segment tension, the shape)."""

from __future__ import annotations

import math

import numpy as np

from twin.physics.tether import SLACK_N, TetherParams, TetherSample, regime


def sample_line(
    nodes: np.ndarray,
    arc_m: np.ndarray,
    tension_a: np.ndarray,
    tension_b: np.ndarray,
    params: TetherParams,
    w: float,
    length_m: float,
    sea_surface_z_m: float,
    with_shape: bool,
) -> TetherSample:
    """The line with every node at ``nodes`` (A to B, (N, 3), world m), each ``arc_m`` along
    it unstretched from A (m). ``tension_a``: the line's pull on A, ``tension_b``: its tension
    vector at B (world N; the UAV feels ``-tension_b``). ``w``: its weight per metre (N/m);
    ``length_m``: paid out (m); ``sea_surface_z_m``: the sea under the boat (world m), which
    the clearance is measured from; ``with_shape``: ``params.shape_points`` points of the
    shape (else none)."""
    t_a, t_b, s = tension_a, tension_b, arc_m
    seg = np.diff(nodes, axis=0)
    stretched = np.sqrt((seg * seg).sum(axis=1))
    strain = stretched / np.diff(s) - 1.0
    min_t = float(max(0.0, params.ea_n * strain.min()))
    a, b = nodes[0], nodes[-1]
    dx = max(math.hypot(b[0] - a[0], b[1] - a[1]), 1e-6)
    dy = float(b[2] - a[2])
    alpha = math.atan2(t_a[2], math.hypot(t_a[0], t_a[1]))
    low = int(np.argmin(nodes[:, 2]))
    lowest = (float(nodes[low, 0]), float(nodes[low, 1]), float(nodes[low, 2]))
    clearance = lowest[2] - sea_surface_z_m
    shape: list[tuple[float, float, float]] = []
    if with_shape:
        q = np.linspace(0.0, s[-1], params.shape_points)
        cols = [np.interp(q, s, nodes[:, k]) for k in range(3)]
        shape = list(zip(*(c.tolist() for c in cols), strict=True))
    return TetherSample(
        dx_m=dx,
        dy_m=dy,
        length_m=length_m,
        a_m=math.hypot(t_a[0], t_a[1]) / w,
        tension_a_n=float(np.linalg.norm(t_a)),
        tension_b_n=float(np.linalg.norm(t_b)),
        alpha_rad=alpha,
        beta_rad=math.atan2(t_b[2], math.hypot(t_b[0], t_b[1])),
        clearance_m=clearance,
        regime=regime(alpha, math.hypot(dx, dy), length_m, clearance),
        force_on_uav=(float(-t_b[0]), float(-t_b[1]), float(-t_b[2])),
        shape=shape,
        lowest_point=lowest,
        stretch_m=float(stretched.sum() - s[-1]),
        min_segment_tension_n=min_t,
        slack=min_t <= SLACK_N,
    )
