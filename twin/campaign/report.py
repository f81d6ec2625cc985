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
first key; without r, the offsets figure is left out. The tables are computed in
:mod:`twin.campaign.tables` and drawn by :mod:`twin.campaign.figures`; here they become
report.md.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from twin.campaign.figures import plot_design, plot_fouling, plot_offsets, plot_winch, x_axis
from twin.campaign.run import ran, read_results
from twin.campaign.tables import (
    DESIGN,
    HEADS,
    HS,
    PAPER_R,
    R_FIGURES,
    SAFETY_FACTOR,
    STATIC_R,
    R,
    best_offsets,
    design_columns,
    design_table,
    fouling_table,
    line_of,
    matrix_keys,
    offset_table,
    winch_table,
)

FAILED_LISTED = 50
"""The most failed missions report.md lists one by one (the tables count all of them)."""


class ReportError(ValueError):
    """Results that cannot be reported on (empty, or asked by a key they do not have)."""


def _num(value: float, digits: int) -> str:
    return "-" if math.isnan(value) else f"{value:.{digits}f}"


def _ci(pair: tuple[float, float], digits: int = 1) -> str:
    return "-" if math.isnan(pair[0]) else f"{pair[0]:.{digits}f} ± {pair[1]:.{digits}f}"


def _head(keys: list[str], *columns: str) -> list[str]:
    """A markdown table's heading: the keys, missions that ran and failed, ``columns``."""
    names = [*(HEADS.get(k, k) for k in keys), "ran", "failed", *columns]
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
        cells = [_ci(e[c]) for c, _ in R_FIGURES] + [_ci(e["out_of_region_s"], 2)]
        lines.append(_row(e, *cells, best=best.get(line_of(e["cell"], R)) == e["cell"][R]))
    lines += [
        "",
        "Best r per line (least time fouled or taut, then the lowest peak T_B, among the r "
        f"without a failed mission), beside the paper's {PAPER_R} and the static optimum "
        f"{STATIC_R}:",
        "",
    ]
    for line in dict.fromkeys(line_of(e["cell"], R) for e in table):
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
    shown = [d for d in DESIGN if d[0] in columns]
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
        for x_key, png in ((x_axis(keys, HS), "design.png"), (R, "design_r.png")):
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
