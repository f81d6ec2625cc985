"""The campaign report's figures (matplotlib, PNG) of the tables of
:mod:`twin.campaign.tables`: a line per value of the keys off the axis, failed missions marked
(a red × with how many).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from twin.campaign.tables import (
    DESIGN,
    HEADS,
    HS,
    METHOD,
    PAPER_R,
    R_FIGURES,
    SAFETY_FACTOR,
    STATIC_R,
    R,
    line_of,
    value_order,
)

_SHORT = {HS: "Hs", R: "r"}
"""Legend names of the usual keys (a strategy names itself: 'robust')."""


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def x_axis(keys: list[str], preferred: str) -> str | None:
    """A figure's x axis: ``preferred`` if it is a key, else the first key (None: no keys)."""
    return preferred if preferred in keys else next(iter(keys), None)


def _x(cell: dict[str, Any], key: str | None) -> Any:
    """A cell's place on the x axis: its number, else its value as text (a category)."""
    value = cell.get(key, "all")
    return value if isinstance(value, int | float) else str(value)


def _legend(cell: dict[str, Any], *leave: str) -> str:
    """A line's name: the values of the cell's keys but ``leave`` ('all' for none)."""
    parts = [
        f"{_SHORT.get(k, k)} = {v}" if k != METHOD else str(v)
        for k, v in cell.items()
        if k not in leave
    ]
    return ", ".join(parts) or "all"


def _lines(table: list[dict[str, Any]], *leave: str) -> dict[str, list[dict[str, Any]]]:
    """Entries by line: one per value of the keys but ``leave`` (the x axis, the panel)."""
    out: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for e in table:
        out[_legend(e["cell"], *leave)].append(e)
    return out


_MARKERS = "os^vD<>ph8"  # not "x": a red × marks failed missions


def _styles(labels: Iterable[str]) -> dict[str, dict[str, str]]:
    """A colour and marker per line, the same in every panel: ten colours, then the next
    marker (a matrix of 45 cells draws 15 lines against Hs)."""
    return {
        label: {"color": f"C{i % 10}", "marker": _MARKERS[i // 10 % len(_MARKERS)]}
        for i, label in enumerate(labels)
    }


def _mark_failed(ax, entries: list[dict[str, Any]], xs: list[Any], ys: list[float]) -> None:
    """A red × at each cell with failed missions, with how many; at the axis' foot when no
    mission of the cell ran (it has no value to stand on)."""
    for e, x, y in zip(entries, xs, ys, strict=True):
        if not e["failed"]:
            continue
        at = (ax.xaxis.convert_units(x), 0.03 if math.isnan(y) else y)
        where = ax.get_xaxis_transform() if math.isnan(y) else ax.transData
        ax.plot(*at, "x", color="red", ms=9, mew=2, transform=where, zorder=5)
        ax.annotate(
            f"{e['failed']} failed",
            at,
            xycoords=where,
            xytext=(4, 4),
            textcoords="offset points",
            color="red",
            fontsize=7,
        )


_FAILED_NOTE = "red ×: a cell with failed missions (how many; at the foot: none ran)"


def _finish(fig, legend_ax, path: Path, dpi: int, title: str = "") -> None:
    """The lines' legend right of ``legend_ax``, the failures' note, saved and closed."""
    legend_ax.legend(fontsize=7, title=title or None, loc="upper left", bbox_to_anchor=(1.02, 1))
    fig.suptitle(_FAILED_NOTE, fontsize=9)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    _plt().close(fig)


def plot_fouling(table: list[dict[str, Any]], keys: list[str], path: Path) -> None:
    """P(fouled) and P(taut) against Hs (else the first key), a line per value of the other
    keys, Wilson error bars, failed missions marked."""
    plt = _plt()
    x_key = x_axis(keys, HS)
    lines = _lines(table, x_key)
    styles = _styles(lines)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True, layout="constrained")
    for ax, what in zip(axes, ("fouled", "taut"), strict=True):
        for label, entries in lines.items():
            xs = [_x(e["cell"], x_key) for e in entries]
            p = [e[f"p_{what}"] for e in entries]
            lo = [e[f"p_{what}"] - e[f"{what}_ci"][0] for e in entries]
            hi = [e[f"{what}_ci"][1] - e[f"p_{what}"] for e in entries]
            ax.errorbar(xs, p, yerr=[lo, hi], capsize=3, label=label, **styles[label])
            _mark_failed(ax, entries, xs, p)
        ax.set(xlabel=HEADS.get(x_key, x_key or ""), title=f"P({what}) per mission")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("probability (Wilson 95 %)")
    _finish(fig, axes[-1], path, 110)


def plot_offsets(
    table: list[dict[str, Any]], keys: list[str], best: dict[tuple, Any], path: Path
) -> None:
    """Each figure of R_FIGURES against r: a row of panels per sea state, a line per value
    of the other keys, its best r starred, failed missions marked."""
    plt = _plt()
    seas = sorted({e["cell"].get(HS, "all") for e in table}, key=lambda v: value_order((v,)))
    styles = _styles(_lines(table, R, HS))
    fig, axes = plt.subplots(
        len(seas),
        len(R_FIGURES),
        figsize=(4 * len(R_FIGURES), 3 * len(seas)),
        squeeze=False,
        layout="constrained",
    )
    for i, hs in enumerate(seas):
        panel = [e for e in table if e["cell"].get(HS, "all") == hs]
        for label, entries in _lines(panel, R, HS).items():
            r = [e["cell"][R] for e in entries]
            chosen = best.get(line_of(entries[0]["cell"], R))
            for j, (column, heading) in enumerate(R_FIGURES):
                ax = axes[i][j]
                mean = [e[column][0] for e in entries]
                err = [e[column][1] for e in entries]
                ax.errorbar(r, mean, yerr=err, capsize=2, label=label, **styles[label])
                if chosen is not None:
                    ax.plot(chosen, mean[r.index(chosen)], "*", ms=13, color=styles[label]["color"])
                _mark_failed(ax, entries, r, mean)
                ax.set(xlabel="r = dx/dy", ylabel=heading, title=f"Hs {hs} m" * (HS in keys))
        for ax in axes[i]:
            ax.axvline(PAPER_R, color="k", ls="--", lw=0.8)
            ax.axvline(STATIC_R, color="grey", ls=":", lw=0.8)
            ax.grid(alpha=0.3)
    fig.supxlabel("dashed: the paper's r = 0.46; dotted: the static optimum 0.479", fontsize=9)
    _finish(fig, axes[0][-1], path, 100, title="★ best r (no failed mission)")


def plot_winch(table: list[dict[str, Any]], keys: list[str], path: Path) -> None:
    """Peak winch speed and torque needed against Hs (else the first key), a line per value
    of the other keys (worst solid, mean dotted), failed missions marked."""
    plt = _plt()
    x_key = x_axis(keys, HS)
    lines = _lines(table, x_key)
    styles = _styles(lines)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), layout="constrained")
    for label, entries in lines.items():
        xs = [_x(e["cell"], x_key) for e in entries]
        for ax, what in zip(axes, ("speed", "torque"), strict=True):
            unit = "mps" if what == "speed" else "nm"
            worst = [e[f"{what}_max_{unit}"] for e in entries]
            ax.plot(xs, worst, "-", label=label, **styles[label])
            ax.plot(xs, [e[f"{what}_mean_{unit}"] for e in entries], ":", **styles[label])
            _mark_failed(ax, entries, xs, worst)
    head = HEADS.get(x_key, x_key or "")
    axes[0].set(
        xlabel=head, ylabel="peak winch speed (m/s)", title="speed (solid worst, dotted mean)"
    )
    axes[1].set(
        xlabel=head, ylabel="peak motor torque (N m)", title="torque (solid worst, dotted mean)"
    )
    for ax in axes:
        ax.grid(alpha=0.3)
    _finish(fig, axes[-1], path, 110)


def plot_design(
    table: list[dict[str, Any]], keys: list[str], columns: list[str], x_key: str, path: Path
) -> None:
    """Each designer's figure with values (its worst, or mean, over seeds) against ``x_key``
    (Hs or r), a line per value of the other keys (each strategy, gauge, voltage...), failed
    missions marked; the safety factor's SAFETY_FACTOR dashed; a life of inf (no damage)
    not drawn."""
    plt = _plt()
    lines = _lines(table, x_key)
    styles = _styles(lines)
    shown = [d for d in DESIGN if d[0] in columns]
    ncols = min(3, len(shown))
    nrows = -(-len(shown) // ncols)
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), squeeze=False, layout="constrained"
    )
    flat = [ax for row in axes for ax in row]
    for ax, (column, how, heading, _) in zip(flat, shown, strict=False):
        for label, entries in lines.items():
            xs = [_x(e["cell"], x_key) for e in entries]
            ys = [e[column] if math.isfinite(e[column]) else math.nan for e in entries]
            ax.plot(xs, ys, "-", label=label, **styles[label])
            _mark_failed(ax, entries, xs, ys)
        if column == "safety_factor_min":
            ax.axhline(SAFETY_FACTOR, color="k", ls="--", lw=0.8)
        if column == "fatigue_life_min_h":
            ax.set_yscale("log")
        worst = {"min": "least over seeds", "max": "most over seeds", "mean": "mean"}[how]
        ax.set(xlabel=HEADS.get(x_key, x_key), ylabel=heading, title=worst)
        ax.grid(alpha=0.3)
    for ax in flat[len(shown) :]:
        ax.set_visible(False)
    _finish(fig, flat[ncols - 1], path, 100)
