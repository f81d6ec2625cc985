"""Figs. 4-9 as PNG, with matplotlib's object API (no pyplot state, Agg canvas)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from twin.analysis.fits import condition_key, samples
from twin.analysis.sweep import (
    CONDITIONS,
    GRID_LENGTHS,
    LIMITS,
    PAPER_CLAIM_DX,
    PAPER_CLAIM_HEAVE,
    PAPER_R_OPT,
    SECTION_DY,
    grid_top,
    rob,
)
from twin.physics import catenary, catenary_elastic
from twin.physics import polynomials as poly

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from twin.analysis.results import Analysis, Report

_COLOURS = {
    "taut": "tab:cyan",
    "slack": "tab:red",
    "min": "tab:green",
    "rob5": "tab:orange",
    "rob10": "tab:purple",
    "rob20": "tab:brown",
}
_LABELS = {
    "taut": "taut",
    "slack": "slack",
    "min": "min tension",
    **{rob(p): f"robust {round(p * 100)} %" for p in LIMITS},
}
_PLOT_R_MAX = 1.5  # nondimensional panels show r up to here; the fits stop at 1.1


def _figure(ncols: int, width: float = 6.0, height: float = 4.5) -> tuple[Figure, list[Axes]]:
    # matplotlib is imported here, not at module level, to keep `twin` start-up fast.
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width * ncols, height), layout="constrained")
    return fig, fig.subplots(1, ncols, squeeze=False)[0]


def figure_shapes(path: Path) -> None:
    """Fig. 4: the 480 grid shapes for dy = 55 m, dx = 44 m with taut/slack/min/max."""
    from matplotlib.collections import LineCollection

    dx, dy = 44.0, SECTION_DY
    l_min = float(catenary.min_tension_length(dx, dy))
    lengths = np.linspace(float(np.hypot(dx, dy)), float(grid_top(dx, dy, l_min)), GRID_LENGTHS)
    points, _ = catenary_elastic.shape(dx, dy, lengths, 80)
    fig, (ax,) = _figure(1, 6.5, 6.0)
    ax.add_collection(LineCollection(points, colors="0.8", linewidths=0.3))
    marked = {
        "taut": (lengths[0], "tab:cyan"),
        "slack": (float(catenary.slack_length(dx, dy)), "tab:red"),
        "min tension": (l_min, "tab:green"),
        "max grid length": (lengths[-1], "tab:blue"),
    }
    for label, (length, colour) in marked.items():
        pts, _ = catenary_elastic.shape(dx, dy, length, 200)
        ax.plot(pts[:, 0], pts[:, 1], color=colour, lw=1.6, label=f"{label} ({length:.1f} m)")
    ax.axhline(0.0, color="k", lw=0.6, ls=":", label="winch level (A)")
    ax.set(xlabel="x (m)", ylabel="z (m)", aspect="equal")
    ax.set_title(f"Fig. 4: {GRID_LENGTHS} grid lengths {lengths[0]:.1f}-{lengths[-1]:.1f} m")
    ax.legend(fontsize=8, loc="upper left")
    fig.savefig(path, dpi=120)


def figure_tension_vs_length(path: Path) -> None:
    """Fig. 5: T_B vs tether length at dy = 55 m, dx = 5, 30, 55 m, slack and min marked."""
    fig, axes = _figure(3, 4.5, 4.0)
    for ax, dx in zip(axes, (5.0, 30.0, 55.0), strict=True):
        l_min = float(catenary.min_tension_length(dx, SECTION_DY))
        top = float(grid_top(dx, SECTION_DY, l_min))
        lengths = np.linspace(float(np.hypot(dx, SECTION_DY)), top, GRID_LENGTHS)[1:]
        t_b = catenary.solve(dx, SECTION_DY, lengths).tension_b
        ax.plot(lengths, t_b, color="k", lw=1.0)
        for key, length in (
            ("slack", float(catenary.slack_length(dx, SECTION_DY))),
            ("min", l_min),
        ):
            t = float(catenary.solve(dx, SECTION_DY, length).tension_b)
            ax.plot(length, t, "o", color=_COLOURS[key], label=f"{_LABELS[key]} {length:.2f} m")
        t_lo = float(catenary.solve(dx, SECTION_DY, l_min).tension_b)
        ax.set(xlabel="tether length L (m)", ylabel="T_B (N)", ylim=(0.97 * t_lo, 1.6 * t_lo))
        ax.set_title(f"dx = {dx:g} m, dy = {SECTION_DY:g} m")
        ax.legend(fontsize=8)
    fig.savefig(path, dpi=120)


def figure_heave(a: Analysis, path: Path) -> None:
    """Fig. 6: heave tolerance up (+) and down (-) vs dx at dy = 55 m and vs r (combined)."""
    fig, (ax1, ax2) = _figure(2)
    r = a.dx / a.dy
    sel = (a.dx > 0) & (r <= _PLOT_R_MAX)
    for p in LIMITS:
        key = rob(p)
        up, down = a.section_heave[key]
        ax1.plot(a.section_dx, up, color=_COLOURS[key], label=_LABELS[key])
        ax1.plot(a.section_dx, -down, color=_COLOURS[key])
        up_all, down_all = a.heave[key]
        ax2.plot(r[sel], (up_all / a.dy)[sel], ".", ms=1, color=_COLOURS[key], rasterized=True)
        ax2.plot(r[sel], -(down_all / a.dy)[sel], ".", ms=1, color=_COLOURS[key], rasterized=True)
        r_opt = a.summary["heave"]["optimum"][key]["r"]
        ax2.axvline(r_opt, color=_COLOURS[key], lw=0.8, ls="--", label=f"{key} optimum {r_opt:.3f}")
    ax1.plot(
        [PAPER_CLAIM_DX] * 2,
        [PAPER_CLAIM_HEAVE, -PAPER_CLAIM_HEAVE],
        "kx",
        label=f"paper: ~{PAPER_CLAIM_HEAVE} m at dx = {PAPER_CLAIM_DX:g} m",
    )
    ax1.axvline(25.0, color="0.5", lw=0.8, ls=":", label="paper: 5 % peak ~25 m")
    ax2.axvline(PAPER_R_OPT, color="k", lw=0.8, ls=":", label=f"paper optimum {PAPER_R_OPT}")
    ax1.axhline(0.0, color="k", lw=0.5)
    ax2.axhline(0.0, color="k", lw=0.5)
    ax1.set(xlabel="dx (m)", ylabel="heave tolerance (m): up +, down -")
    ax1.set_title(f"Fig. 6a: dy = {SECTION_DY:g} m")
    ax2.set(xlabel="r = dx/dy", ylabel="heave tolerance / dy", xlim=(0, _PLOT_R_MAX))
    ax2.set_title("Fig. 6b: all positions (collapse)")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=8)
    fig.savefig(path, dpi=120)


def _section_value(a: Analysis, quantity: poly.Quantity, key: str) -> np.ndarray:
    o = a.section
    if quantity == "length":
        return o.length[key]
    if quantity == "tension":
        return o.tension_b[key]
    return np.degrees(o.alpha[key])


def _paper_fit(quantity: poly.Quantity, key: str) -> poly.Fit | None:
    """The published fit of ``quantity`` at condition ``key``, if the paper has one."""
    return next(
        (f for f in poly.PAPER_FITS.values() if f.quantity == quantity and condition_key(f) == key),
        None,
    )


def figure_vs_offset(a: Analysis, quantity: poly.Quantity, number: int, path: Path) -> None:
    """Figs. 7-9: T_B, L or alpha vs dx at dy = 55 m, and nondimensional with both fits."""
    keys = [k for k in ("taut", *CONDITIONS) if not (quantity == "tension" and k == "taut")]
    fig, (ax1, ax2) = _figure(2)
    dense = np.linspace(poly.R_DATA_MIN, poly.R_MAX, 400)
    units = {"length": ("L (m)", "L / dy"), "tension": ("T_B (N)", "T_B / (lam dy) (m/s^2)")}
    y1, y2 = units.get(quantity, ("alpha (deg)", "alpha (deg)"))
    for key in keys:
        colour = _COLOURS[key]
        # alpha of the vertical hang (dx = 0) is a degenerate 90 deg, not the r -> 0 limit.
        x = a.section_dx > 0 if quantity == "angle" else np.ones(a.section_dx.shape, bool)
        ax1.plot(
            a.section_dx[x],
            _section_value(a, quantity, key)[x],
            color=colour,
            label=_LABELS[key],
        )
        r, y = samples(a.dx, a.dy, a.continuous, quantity, key, _PLOT_R_MAX)
        ax2.plot(r, y, ".", ms=1, color=colour, rasterized=True)
        fit = _paper_fit(quantity, key)
        if fit is not None:
            ours = replace(fit, coefficients=a.fits[fit.name])
            ax2.plot(dense, ours.raw(dense), color=colour, lw=1.2, label=f"{fit.name} ours")
            ax2.plot(dense, fit.raw(dense), color="k", lw=0.8, ls="--")
    ax2.plot([], [], color="k", lw=0.8, ls="--", label="paper's fits")
    ax2.axvline(poly.R_MAX, color="0.5", lw=0.6, ls=":")
    title = {"tension": "tension at the UAV", "length": "tether length", "angle": "alpha at boat"}
    ax1.set(xlabel="dx (m)", ylabel=y1)
    ax1.set_title(f"Fig. {number}a: {title[quantity]}, dy = {SECTION_DY:g} m")
    ax2.set(xlabel="r = dx/dy", ylabel=y2, xlim=(0, _PLOT_R_MAX))
    ax2.set_title(f"Fig. {number}b: all positions (dots) and fits to r = {poly.R_MAX}")
    ax1.legend(fontsize=8)
    ax2.legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=120)


FIGURES: dict[str, str] = {
    "fig4_shapes.png": "Fig. 4: tether shapes on the 480-length grid, dy = 55 m, dx = 44 m",
    "fig5_tension_vs_length.png": "Fig. 5: T_B vs length, dy = 55 m, dx = 5, 30, 55 m",
    "fig6_heave_tolerance.png": "Fig. 6: heave tolerance vs dx (dy = 55 m) and vs r",
    "fig7_tension.png": "Fig. 7: T_B vs offset, dy = 55 m and nondimensional with fits",
    "fig8_length.png": "Fig. 8: tether length vs offset, dy = 55 m and nondimensional with fits",
    "fig9_alpha.png": "Fig. 9: alpha vs offset, dy = 55 m and nondimensional with fits",
}


def draw_figures(a: Analysis, out: Path, report: Report | None = None) -> list[Path]:
    """Write Figs. 4-9 as PNG into ``out``; ``report`` gets the fraction of figures done."""
    say = report or (lambda _what, _done: None)
    names = list(FIGURES)
    draw: list[Callable[[Path], None]] = [
        figure_shapes,
        figure_tension_vs_length,
        lambda p: figure_heave(a, p),
        lambda p: figure_vs_offset(a, "tension", 7, p),
        lambda p: figure_vs_offset(a, "length", 8, p),
        lambda p: figure_vs_offset(a, "angle", 9, p),
    ]
    paths = []
    for i, (name, fn) in enumerate(zip(names, draw, strict=True)):
        say(f"figure {name}", i / len(names))
        fn(out / name)
        paths.append(out / name)
    say("figures done", 1.0)
    return paths
