"""The campaign report's tables: the missions grouped into cells of the matrix, and per cell
the fouling and taut probabilities (Wilson intervals), T_B and the UAV's power against r with
the best r, the winch's needs, the tether designer's figures and whether the cell flies.

Every table is a list of entries, one per cell: ``cell`` (key -> value), ``n`` (missions that
ran), ``failed``, and the figures of the missions that ran (SI units, as in the results).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable, Iterable
from typing import Any

from twin.campaign.run import ran

HS, METHOD, R = "sea.hs_m", "planner.method", "planner.offset_ratio"
PAPER_R, STATIC_R = 0.46, 0.479
Z95 = 1.959964
HEADS = {HS: "Hs (m)", METHOD: "strategy", R: "r"}
"""Headings (tables, axes) of the usual keys (any other key is its own heading)."""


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


def value_order(values: tuple) -> tuple:
    """Numbers in numeric order, before anything else in text order."""
    return tuple((0, v, "") if isinstance(v, int | float) else (1, 0, str(v)) for v in values)


def _group(rows: Iterable[dict[str, Any]], keys: list[str]) -> dict[tuple, list[dict[str, Any]]]:
    """Rows by the values of ``keys``, sorted."""
    out: dict[tuple, list[dict[str, Any]]] = defaultdict(list)
    for row in rows:
        out[tuple(_hashable(row[k]) for k in keys)].append(row)
    return dict(sorted(out.items(), key=lambda kv: value_order(kv[0])))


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


R_FIGURES = (
    ("tension_b_max_n", "peak T_B (N)"),
    ("tension_b_mean_n", "mean T_B (N)"),
    ("uav_power_max_w", "peak UAV power (W)"),
    ("uav_power_mean_w", "mean UAV power (W)"),
)


def _offsets(done: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and 95 % half-width of each R_FIGURES figure and of the time fouled + taut (s)."""
    entry = {column: mean_ci([g[column] for g in done]) for column, _ in R_FIGURES}
    entry["out_of_region_s"] = mean_ci([g["time_fouled_s"] + g["time_taut_s"] for g in done])
    return entry


def offset_table(rows: list[dict[str, Any]], keys: list[str]) -> list[dict[str, Any]]:
    """Per cell: mean and 95 % half-width of each figure over seeds, and the time out of the
    operating region (fouled + taut, s)."""
    return _per_cell(rows, keys, _offsets)


def line_of(cell: dict[str, Any], *leave: str) -> tuple:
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
        line = line_of(e["cell"], R)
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
DESIGN = (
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
    """The designer's columns (:data:`DESIGN`) with a value in some row that ran."""
    done = [r for r in rows if ran(r)]
    return [c for c, *_ in DESIGN if _values(done, c)]


def _worst(values: list[float], how: str) -> float:
    if not values:
        return math.nan
    return min(values) if how == "min" else max(values) if how == "max" else mean_ci(values)[0]


def _design(columns: list[str]) -> Callable[[list[dict[str, Any]]], dict[str, Any]]:
    """A cell's designer's figures: each column's worst (or mean) and its mean with a 95 %
    half-width over seeds; the missions in brownout; whether it flies."""
    hows = {c: how for c, how, *_ in DESIGN}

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
