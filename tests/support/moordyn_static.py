"""MoorDyn's static equilibrium of the tether in a steady sheared wind (validation only).

MoorDyn (the ``moordyn`` package, MoorDyn-C 2.7) models lines in water: it applies drag and
buoyancy only below z = 0. Air is modelled as its fluid: the surface is put far above the
line (the line hangs ``DEPTH_OFFSET_M`` below it, the seabed far below), the wind becomes a
steady current profile (``Currents 1``: ``current_profile.txt``, linear between rows).

MoorDyn's initial-condition solver runs without currents, so the equilibrium in the flow
is found by time-stepping until the nodes stop moving. To settle fast the fluid is made
``scale**2`` times denser and the flow ``scale`` times slower: the steady drag
0.5 rho Cd d |u_n| u_n is unchanged, the drag damping (~ rho U) is ``scale`` times larger.
The buoyancy of that fluid is added to the line's mass so its weight in the fluid is the
tether's weight in air (no added mass: Ca = 0). The setters that leak references in the
Python wrapper (SetLine*) are never called: each geometry is a fresh input file.

The input file and the stdout silencer are the dynamic plant's (``twin.physics.moordyn_input``,
``twin.physics.moordyn_wrapper``).

The tension at an end is the continuous line's: the end segment's tension plus the end
node's own loads (its half segment's weight and drag), signed as the line's pull on A and
the tension vector at B (as ``twin.physics.tether_drag``).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.physics.moordyn_input import DEPTH_OFFSET_M, input_file
from twin.physics.moordyn_wrapper import quiet


@dataclass(frozen=True)
class MoorDynStatic:
    """MoorDyn's equilibrium: node positions (N+1, 3) world m, T at A and B (3,) N."""

    nodes: np.ndarray
    tension_a: np.ndarray
    tension_b: np.ndarray
    settle_s: float


def _profile_rows(wind: np.ndarray, station_m: float, exponent: float, top_m: float) -> str:
    """current_profile.txt rows: the power-law wind every 0.1 m, heights below 1 m as 1 m."""
    z = np.arange(0.0, top_m + 0.1, 0.1)
    f = (np.maximum(z, 1.0) / max(station_m, 1.0)) ** exponent
    rows = [
        f"{zi + DEPTH_OFFSET_M:.4f} {fi * wind[0]:.10f} {fi * wind[1]:.10f} {fi * wind[2]:.10f}"
        for zi, fi in zip(z, f, strict=True)
    ]
    return "--- MoorDyn steady currents ---\nthe wind, as a current\nz ux uy uz\n" + "\n".join(rows)


def static(
    a: tuple[float, float, float],
    b: tuple[float, float, float],
    length_m: float,
    wind: tuple[float, float, float],
    station_m: float,
    *,
    exponent: float = 0.12,
    segments: int = 30,
    ea_n: float = 2e5,
    lam_kg_m: float = 0.042,
    diameter_m: float = 0.005,
    cd: float = 1.2,
    scale: float = 10.0,
    tol_m: float = 1e-5,
    max_s: float = 400.0,
) -> MoorDynStatic:
    """Settle the line A -> B (world m) in the sheared wind (velocity at station_m, m/s)."""
    import moordyn

    rho = 1.225 * scale**2
    dt_s = 1e-3 * min(1.0, 30.0 / segments)  # CFL ~0.18 at 30 segments of 1.9 m
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "current_profile.txt").write_text(
            _profile_rows(np.asarray(wind) / scale, station_m, exponent, max(a[2], b[2]) + 20.0)
        )
        path = folder / "tether.txt"
        path.write_text(
            input_file(
                points=[("Fixed", a), ("Fixed", b)],
                lines=[(1, 2, length_m, segments)],
                ea_n=ea_n,
                lam_kg_m=lam_kg_m,
                diameter_m=diameter_m,
                cd=cd,
                rho=rho,
                g=9.81,
                dt_s=dt_s,
                options={"Currents": 1, "TmaxIC": 5},
            )
        )
        with quiet():  # MoorDyn-C prints its progress on the C stdout
            system = moordyn.Create(str(path))
            try:
                moordyn.Init(system, [], [])
                line = moordyn.GetLine(system, 1)
                nodes, t = _settle(moordyn, system, line, segments, tol_m, max_s)
                w0, wn = (np.array(moordyn.GetLineNodeWeight(line, i)) for i in (0, segments))
                d0, dn = (np.array(moordyn.GetLineNodeDrag(line, i)) for i in (0, segments))
            finally:
                moordyn.Close(system)
    nodes[:, 2] -= DEPTH_OFFSET_M
    seg = np.diff(nodes, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    tension = ea_n * (lengths / (length_m / segments) - 1.0)
    t_seg = tension[:, None] * seg / lengths[:, None]
    return MoorDynStatic(nodes, t_seg[0] + w0 + d0, t_seg[-1] - wn - dn, t)


def _settle(moordyn, system, line, segments: int, tol_m: float, max_s: float):
    """Step one simulated second at a time until no node moves more than tol_m."""
    last, t = None, 0.0
    while t < max_s:
        moordyn.Step(system, [], [], t, 1.0)
        t += 1.0
        nodes = np.array([moordyn.GetLineNodePos(line, i) for i in range(segments + 1)])
        if last is not None and np.abs(nodes - last).max() < tol_m:
            return nodes, t
        last = nodes
    raise RuntimeError(f"MoorDyn did not settle in {max_s} s")
