"""``twin campaign report RESULTS [--by KEY ...]``: what a tether-system designer asks of a
campaign.

A row of every table is a cell of the matrix: the missions grouped by every matrix key (the
results' ``TABLE.KEY`` columns), or by the ``--by`` keys only. Failed missions are counted in
each cell (``failed``), marked in every figure (a red × with how many; at the axis' foot when
none of the cell's missions ran) and left out of the figures' values; a cell with a failure
is never ranked best. Per cell:

- the probability that a mission fouls (any time with the tether in the sea) and that it
  goes taut, against Hs, with Wilson 95 % intervals over the seeds;
- peak and mean T_B, and the UAV's peak and mean power, against r (a row of panels per sea
  state, a line per value of the other keys), mean over seeds with a 95 % interval; the best
  r of each line (least time fouled or taut, then the lowest peak T_B, among the r without a
  failed mission) marked beside the paper's 0.46 and our static optimum 0.479;
- the winch speed and torque the mission needed against Hs (the worst and mean over seeds);
- the tether designer's figures (issue 26), for the columns that have values (a model that
  is off leaves its column null): the safety factor of the weaker end, snap loads, the
  fatigue life, the least voltage at the UAV, brownout, the hottest conductor, the line's
  loss and mass per metre, against Hs and against r; and per cell whether it meets
  SAFETY_FACTOR (the weaker end's worst over seeds) without a brownout in any seed (a
  cell with a failed mission never does);
- and a list of the failed missions with their errors.

Each is a PNG and a table in report.md. Without Hs among the keys the figures' x axis is the
first key; without r, the offsets figure is left out.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from twin.campaign.run import ran, read_results

HS, METHOD, R = "sea.hs_m", "planner.method", "planner.offset_ratio"
PAPER_R, STATIC_R = 0.46, 0.479
Z95 = 1.959964
_HEADS = {HS: "Hs (m)", METHOD: "strategy", R: "r"}
"""Table headings of the usual keys (any other key is its own heading)."""
_SHORT = {HS: "Hs", R: "r"}
"""Legend names of the usual keys (a strategy names itself: 'robust')."""
FAILED_LISTED = 50
"""The most failed missions report.md lists one by one (the tables count all of them)."""


class ReportError(ValueError):
    """Results that cannot be reported on (empty, or asked by a key they do not have)."""


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (0..1), holding k/n: at k = n its
    upper end is 1 - 1e-16 or so in floating point, below p = 1 (a figure's error bar below
    its point, which matplotlib refuses: a cell that fouled in all 4 seeds stopped the
    report)."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half)))


def mean_ci(values: list[float], z: float = Z95) -> tuple[float, float]:
    """Mean and the half-width of its normal 95 % interval (0 for one value, NaN for none)."""
    n = len(values)
    if n == 0:
        return math.nan, math.nan
    mean = sum(values) / n
    if n < 2:
        return mean, 0.0
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, z * math.sqrt(var / n)


def matrix_keys(rows: list[dict[str, Any]]) -> list[str]:
    """The matrix keys of a results file: its ``TABLE.KEY`` columns, in column order."""
    return [k for k in rows[0] if "." in k] if rows else []


def _hashable(value: Any) -> Any:
    """A cell's value as a dict key (an array value comes as a list)."""
    return tuple(value) if isinstance(value, list) else value


def _order(values: tuple) -> tuple:
    """Numbers in numeric order, before anything else in text order."""
    return tuple((0, v, "") if isinstance(v, int | float) else (1, 0, str(v)) for v in values)


def _group(rows: Iterable[dict[str, Any]], keys: list[str]) -> dict[tuple, list[dict[str, Any]]]:
    """Rows by the values of ``keys``, sorted."""
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        out[tuple(_hashable(row[k]) for k in keys)].append(row)
    return dict(sorted(out.items(), key=lambda kv: _order(kv[0])))


def _per_cell(
    rows: list[dict[str, Any]],
    keys: list[str],
    figures: Callable[[list[dict[str, Any]]], dict[str, Any]],
) -> list[dict[str, Any]]:
    """A table entry per cell: its values, missions that ran (n), failed, and ``figures`` of
    the missions that ran."""
    table = []
    for values, cell_rows in _group(rows, keys).items():
        done = [r for r in cell_rows if ran(r)]
        entry = {"cell": dict(zip(keys, values, strict=True)), "n": len(done)}
        table.append(entry | {"failed": len(cell_rows) - len(done)} | figures(done))
    return table


def _fouling(done: list[dict[str, Any]]) -> dict[str, Any]:
    """P(fouled) and P(taut) of the missions that ran (NaN for none), Wilson intervals."""
    n = len(done)
    entry: dict[str, Any] = {}
    for what, column in (("fouled", "time_fouled_s"), ("taut", "time_taut_s")):
        k = sum(r[column] > 0 for r in done)
        entry[f"p_{what}"], entry[f"{what}_ci"] = (k / n if n else math.nan), wilson(k, n)
    return entry


def fouling_table(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    """Per cell: missions, failed, P(fouled) and P(taut) with Wilson intervals."""
    return _per_cell(rows, keys, _fouling)


_R_FIGURES = (
    ("tension_b_max_n", "peak T_B (N)"),
    ("tension_b_mean_n", "mean T_B (N)"),
    ("uav_power_max_w", "peak UAV power (W)"),
    ("uav_power_mean_w", "mean UAV power (W)"),
)


def _offsets(done: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and 95 % half-width of each _R_FIGURES figure and of the time fouled + taut (s)."""
    entry = {column: mean_ci([g[column] for g in done]) for column, _ in _R_FIGURES}
    entry["out_of_region_s"] = mean_ci([g["time_fouled_s"] + g["time_taut_s"] for g in done])
    return entry


def offset_table(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    """Per cell: mean and 95 % half-width of each figure over seeds, and the time out of the
    operating region (fouled + taut, s)."""
    return _per_cell(rows, keys, _offsets)


def _line(cell: dict[str, Any], *leave: str) -> tuple:
    """The cell's values without the ``leave`` keys: the line (or panel) it belongs to."""
    return tuple(v for k, v in cell.items() if k not in leave)


def best_offsets(table: list[dict[str, Any]]) -> dict[tuple, Any]:
    """Per line (a cell's values but r): the r with the least time fouled or taut, then the
    lowest mean peak T_B (the closed-loop counterpart of the paper's heave-robust choice),
    among the r whose missions all ran. A line where every r had a failure has none."""
    best: dict[tuple, tuple] = {}
    for e in table:
        if e["failed"] or not e["n"]:
            continue
        score = (e["out_of_region_s"][0], e["tension_b_max_n"][0])
        line = _line(e["cell"], R)
        if line not in best or score < best[line][0]:
            best[line] = (score, e["cell"][R])
    return {line: r for line, (_, r) in best.items()}


def _winch(done: list[dict[str, Any]]) -> dict[str, Any]:
    """Worst and mean peak winch speed (m/s) and motor torque (N m); NaN for none."""
    speed = [g["winch_rate_max_mps"] for g in done]
    torque = [g["winch_torque_max_nm"] for g in done]
    return {
        "speed_max_mps": max(speed, default=math.nan),
        "speed_mean_mps": mean_ci(speed)[0],
        "torque_max_nm": max(torque, default=math.nan),
        "torque_mean_nm": mean_ci(torque)[0],
    }


def winch_table(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    """Per cell: the worst and mean peak winch speed (m/s) and torque (N m)."""
    return _per_cell(rows, keys, _winch)


SAFETY_FACTOR = 5.0
"""The least safety factor (breaking strength / peak tension, the weaker end) a cell must keep
in every seed to fly (with no brownout)."""
_DESIGN = (
    # column, the cell's figure over seeds (the worst, or the mean), heading, digits
    ("safety_factor_min", "min", "safety factor, weaker end", 1),
    ("snap_count", "mean", "snap loads a mission", 1),
    ("worst_snap_amplification", "max", "worst snap amplification", 2),
    ("fatigue_life_min_h", "min", "fatigue life, weaker end (h)", 3),
    ("min_v_uav_v", "min", "least V at the UAV (V)", 1),
    ("brownout_s", "mean", "brownout (s a mission)", 2),
    ("max_conductor_temp_c", "max", "hottest conductor (C)", 1),
    ("line_loss_wh", "mean", "line loss (Wh a mission)", 3),
    ("lam_kg_m", "mean", "line mass (kg/m)", 4),
)
"""The designer's figures: a cell's worst over seeds (the least safety factor, life or
voltage; the highest amplification or temperature) or the mean (with its 95 % interval)."""


def _values(rows: Iterable[dict[str, Any]], column: str) -> list[float]:
    """A column's values in ``rows``: null (the model off, a failed mission) and NaN left
    out; inf (a life without damage) kept."""
    out = []
    for r in rows:
        v = r.get(column)
        if isinstance(v, int | float) and not isinstance(v, bool) and not math.isnan(v):
            out.append(float(v))
    return out


def design_columns(rows: list[dict[str, Any]]) -> list[str]:
    """The designer's columns (:data:`_DESIGN`) with a value in some row that ran."""
    done = [r for r in rows if ran(r)]
    return [c for c, *_ in _DESIGN if _values(done, c)]


def _worst(values: list[float], how: str) -> float:
    if not values:
        return math.nan
    return min(values) if how == "min" else max(values) if how == "max" else mean_ci(values)[0]


def _design(columns: list[str]) -> Callable[[list[dict[str, Any]]], dict[str, Any]]:
    """A cell's designer's figures: each column's worst (or mean) and its mean with a 95 %
    half-width over seeds; the missions in brownout; whether it flies."""
    hows = {c: how for c, how, *_ in _DESIGN}

    def figures(done: list[dict[str, Any]]) -> dict[str, Any]:
        entry: dict[str, Any] = {}
        for c in columns:
            values = _values(done, c)
            entry[c] = _worst(values, hows[c])
            finite = [v for v in values if math.isfinite(v)]
            entry[f"{c}_mean"] = mean_ci(finite) if len(finite) == len(values) else (math.inf, 0.0)
        brownouts = _values(done, "brownout_s")
        entry["browned_out"] = sum(v > 0.0 for v in brownouts)
        return entry

    return figures


def design_table(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    """Per cell: the designer's figures (the columns with values), and ``flies``: every
    mission ran, the weaker end's safety factor is at least SAFETY_FACTOR in every seed (when
    a breaking strength is given) and no seed browned out (when the power model is on). A
    cell with a failed mission never flies: its worst seed is not known."""
    columns = design_columns(rows)
    table = _per_cell(rows, keys, _design(columns))
    for e in table:
        sf = e.get("safety_factor_min", math.nan)
        e["flies"] = (
            e["n"] > 0
            and not e["failed"]
            and ("safety_factor_min" not in columns or sf >= SAFETY_FACTOR)
            and not e["browned_out"]
        )
    return table


# -- figures -----------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _x_key(keys: list[str], preferred: str) -> str | None:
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
    x_key = _x_key(keys, HS)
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
        ax.set(xlabel=_HEADS.get(x_key, x_key or ""), title=f"P({what}) per mission")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("probability (Wilson 95 %)")
    _finish(fig, axes[-1], path, 110)


def plot_offsets(
    table: list[dict[str, Any]], keys: list[str], best: dict[tuple, Any], path: Path
) -> None:
    """Each figure of _R_FIGURES against r: a row of panels per sea state, a line per value
    of the other keys, its best r starred, failed missions marked."""
    plt = _plt()
    seas = sorted({e["cell"].get(HS, "all") for e in table}, key=lambda v: _order((v,)))
    styles = _styles(_lines(table, R, HS))
    fig, axes = plt.subplots(
        len(seas),
        len(_R_FIGURES),
        figsize=(4 * len(_R_FIGURES), 3 * len(seas)),
        squeeze=False,
        layout="constrained",
    )
    for i, hs in enumerate(seas):
        panel = [e for e in table if e["cell"].get(HS, "all") == hs]
        for label, entries in _lines(panel, R, HS).items():
            r = [e["cell"][R] for e in entries]
            chosen = best.get(_line(entries[0]["cell"], R))
            for j, (column, heading) in enumerate(_R_FIGURES):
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
    x_key = _x_key(keys, HS)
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
    head = _HEADS.get(x_key, x_key or "")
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
    shown = [d for d in _DESIGN if d[0] in columns]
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
        ax.set(xlabel=_HEADS.get(x_key, x_key), ylabel=heading, title=worst)
        ax.grid(alpha=0.3)
    for ax in flat[len(shown) :]:
        ax.set_visible(False)
    _finish(fig, flat[ncols - 1], path, 100)


# -- report.md ---------------------------------------------------------------------------


def _num(value: float, digits: int) -> str:
    return "-" if math.isnan(value) else f"{value:.{digits}f}"


def _ci(pair: tuple[float, float], digits: int = 1) -> str:
    return "-" if math.isnan(pair[0]) else f"{pair[0]:.{digits}f} ± {pair[1]:.{digits}f}"


def _head(keys: list[str], *columns: str) -> list[str]:
    """A markdown table's heading: the keys, missions that ran and failed, ``columns``."""
    names = [*(_HEADS.get(k, k) for k in keys), "ran", "failed", *columns]
    return ["| " + " | ".join(names) + " |", "|---" * len(names) + "|"]


def _row(e: dict[str, Any], *cells: str, best: bool = False) -> str:
    """A markdown table's row: the cell's values (r marked if ``best``), ran, failed (bold
    when any), ``cells``."""
    values = [f"{v} **best**" if best and k == R else str(v) for k, v in e["cell"].items()]
    failed = f"**{e['failed']}**" if e["failed"] else "0"
    return "| " + " | ".join([*values, str(e["n"]), failed, *cells]) + " |"


def _md_fouling(table: list[dict[str, Any]], keys: list[str]) -> list[str]:
    lines = _head(keys, "P(fouled) [95 %]", "P(taut) [95 %]")
    for e in table:
        f, t = e["fouled_ci"], e["taut_ci"]
        lines.append(
            _row(
                e,
                f"{_num(e['p_fouled'], 2)} [{f[0]:.2f}, {f[1]:.2f}]",
                f"{_num(e['p_taut'], 2)} [{t[0]:.2f}, {t[1]:.2f}]",
            )
        )
    return lines


def _md_offsets(table: list[dict[str, Any]], keys: list[str], best: dict[tuple, Any]) -> list[str]:
    heads = ["peak T_B (N)", "mean T_B (N)", "peak P (W)", "mean P (W)", "fouled+taut (s)"]
    lines = _head(keys, *heads)
    for e in table:
        cells = [_ci(e[c]) for c, _ in _R_FIGURES] + [_ci(e["out_of_region_s"], 2)]
        lines.append(_row(e, *cells, best=best.get(_line(e["cell"], R)) == e["cell"][R]))
    lines += [
        "",
        "Best r per line (least time fouled or taut, then the lowest peak T_B, among the r "
        f"without a failed mission), beside the paper's {PAPER_R} and the static optimum "
        f"{STATIC_R}:",
        "",
    ]
    for line in dict.fromkeys(_line(e["cell"], R) for e in table):
        names = dict(zip([k for k in keys if k != R], line, strict=True))
        where = ", ".join(f"{k} = {v}" for k, v in names.items()) or "all"
        chosen = best.get(line)
        lines.append(
            f"- {where}: r = {chosen}"
            if chosen is not None
            else f"- {where}: none (every r had a failed mission)"
        )
    return lines


def _md_winch(table: list[dict[str, Any]], keys: list[str]) -> list[str]:
    lines = _head(keys, "peak speed, worst / mean (m/s)", "peak torque, worst / mean (N m)")
    for e in table:
        speed = f"{_num(e['speed_max_mps'], 3)} / {_num(e['speed_mean_mps'], 3)}"
        torque = f"{_num(e['torque_max_nm'], 2)} / {_num(e['torque_mean_nm'], 2)}"
        lines.append(_row(e, speed, torque))
    return lines


def _design_num(value: float, digits: int) -> str:
    """A designer's figure: '-' for none, '∞' for a life without damage, 3 significant digits
    from 10^5 up (a fatigue life runs to 1e15 h), else ``digits`` decimals."""
    if math.isnan(value):
        return "-"
    if math.isinf(value):
        return "∞"
    return f"{value:.3g}" if abs(value) >= 1e5 else f"{value:.{digits}f}"


def _verdict(columns: list[str]) -> str:
    """The heading of the cells' verdict: what flying asks of the columns there are ('' when
    neither a safety factor nor the power model is there: snap loads alone judge nothing)."""
    parts = [f"SF ≥ {SAFETY_FACTOR:g}"] * ("safety_factor_min" in columns)
    return ", ".join(parts + ["no brownout"] * ("brownout_s" in columns))


def _md_design(table: list[dict[str, Any]], keys: list[str], columns: list[str]) -> list[str]:
    shown = [d for d in _DESIGN if d[0] in columns]
    verdict = _verdict(columns)
    heads = []
    for column, how, heading, _ in shown:
        heads.append(f"{heading}, {'worst / mean' if how != 'mean' else 'mean'}")
        if column == "brownout_s":
            heads.append("missions in brownout")
    lines = _head(keys, *heads, *[verdict] * bool(verdict))
    for e in table:
        cells = []
        for column, how, _, digits in shown:
            mean, half = e[f"{column}_mean"]
            if how == "mean":
                ok = math.isfinite(mean)
                cells.append(_ci((mean, half), digits) if ok else _design_num(mean, digits))
            else:
                cells.append(f"{_design_num(e[column], digits)} / {_design_num(mean, digits)}")
            if column == "brownout_s":
                cells.append(f"{e['browned_out']} of {e['n']}")
        if verdict:
            cells.append("**yes**" if e["flies"] else "no")
        lines.append(_row(e, *cells))
    return lines


def _md_failed(rows: list[dict[str, Any]]) -> list[str]:
    """The failed missions, their whole cell, seed and error (the first FAILED_LISTED)."""
    failed = [r for r in rows if not ran(r)]
    keys = matrix_keys(rows)
    names = [*keys, "seed", "error"]
    lines = ["| " + " | ".join(names) + " |", "|---" * len(names) + "|"]
    for r in failed[:FAILED_LISTED]:
        error = " ".join(str(r["error"]).split()).replace("|", "\\|")[:300]
        lines.append("| " + " | ".join([*(str(r[k]) for k in keys), str(r["seed"]), error]) + " |")
    if len(failed) > FAILED_LISTED:
        lines += ["", f"... and {len(failed) - FAILED_LISTED} more (results.parquet, `error`)."]
    return lines


def _keys(rows: list[dict[str, Any]], by: list[str] | None, results: Path) -> list[str]:
    """The grouping keys: ``by`` (each a matrix key of the results), else every matrix key."""
    known = matrix_keys(rows)
    for key in by or ():
        if key not in known:
            raise ReportError(
                f"--by {key}: not a matrix key of {results} (its keys: "
                f"{', '.join(known) or 'none'})"
            )
    return list(dict.fromkeys(by)) if by else known


def write_report(results: str | Path, out: str | Path, by: list[str] | None = None) -> Path:
    """Figures (PNG) and report.md for a results.parquet, into ``out``, a row per cell of
    ``by`` (default: every matrix key); returns report.md."""
    results = Path(results)
    rows = read_results(results)
    if not rows:
        raise ReportError(f"{results}: no missions")
    if lost := sum(not r["error"] and not ran(r) for r in rows):
        raise ReportError(
            f"{results}: {lost} missions without an error have no figures (the file was "
            "written from a failed first row): run the campaign again, it runs them again"
        )
    keys = _keys(rows, by, results)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = [r for r in rows if ran(r)]
    fouling = fouling_table(rows, keys)
    bad_cells = sum(bool(e["failed"]) for e in fouling)
    md = [
        f"# Campaign report: {results}",
        "",
        f"{len(rows)} missions, {len(fouling)} cells by {', '.join(keys) or 'nothing'}: "
        f"{len(done)} ran ({sum(r['sim_time_s'] for r in done):.0f} s of sim time), "
        f"{len(rows) - len(done)} failed, in {bad_cells} of the cells (counted in every "
        "table, a red × in every figure, listed at the end).",
    ]
    plot_fouling(fouling, keys, out / "fouling.png")
    md += ["", "## Fouling and taut probability", "", "![](fouling.png)", ""]
    md += _md_fouling(fouling, keys)
    if R in keys:
        offsets = offset_table(rows, keys)
        best = best_offsets(offsets)
        plot_offsets(offsets, keys, best, out / "offsets.png")
        md += ["", "## Tension and UAV power against r", "", "![](offsets.png)", ""]
        md += _md_offsets(offsets, keys, best)
    winch = winch_table(rows, keys)
    plot_winch(winch, keys, out / "winch.png")
    md += ["", "## Winch speed and torque needed", "", "![](winch.png)", ""]
    md += _md_winch(winch, keys)
    if columns := design_columns(rows):
        design = design_table(rows, keys)
        md += ["", "## Tether design: strength, snap loads, fatigue, power", ""]
        for x_key, png in ((_x_key(keys, HS), "design.png"), (R, "design_r.png")):
            if x_key in keys:
                plot_design(design, keys, columns, x_key, out / png)
                md.append(f"![]({png})")
        md += [
            "",
            "Worst over seeds (the least safety factor, life and voltage; the highest "
            "amplification and temperature) / mean; ∞: no fatigue damage."
            + (
                f" A cell flies ({_verdict(columns)}) with every mission run, the weaker end's "
                f"safety factor ≥ {SAFETY_FACTOR:g} in every seed (when a breaking strength is "
                "given) and no seed in brownout (when the power model is on); one with a "
                "failed mission never does."
                if _verdict(columns)
                else ""
            ),
            "",
        ]
        md += _md_design(design, keys, columns)
    if len(done) < len(rows):
        md += ["", "## Failed missions", "", *_md_failed(rows)]
    path = out / "report.md"
    path.write_text("\n".join(md) + "\n")
    return path
