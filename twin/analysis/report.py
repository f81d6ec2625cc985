"""The analysis report: Markdown (report.md) and rich tables on the terminal."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table

from twin.analysis.figures import FIGURES
from twin.analysis.fits import printed_decimals
from twin.analysis.sweep import PAPER_R_OPT, SECTION_DY
from twin.physics import polynomials as poly


def _coeffs(values: list[float], paper: tuple[float, ...]) -> str:
    return " ".join(f"{v:.{printed_decimals(p)}f}" for v, p in zip(values, paper, strict=True))


def fit_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the coefficient table: fit, paper, ours, curve differences, R^2."""
    rows = []
    for name, e in summary["fits"].items():
        paper = poly.PAPER_FITS[name].coefficients
        rows.append(
            [
                name,
                _coeffs(list(paper), paper),
                _coeffs(e["ours"], paper),
                f"{e['error_ulp']:.2f}" + (" (exact)" if e["reproduced_to_print"] else ""),
                f"{e['curve_max']:.2e} / {e['curve_rms']:.2e}",
                f"{e['curve_max_at_55']:.4f} / {e['curve_rms_at_55']:.4f} {e['unit_at_55']}",
                f"{e['r2_paper']:.6f} / {e['r2_ours']:.6f}",
                f"{e['paper_vs_exact_max']:.2e}",
            ]
        )
    return rows


FIT_HEADER = [
    "fit",
    "paper c1..",
    "ours c1..",
    "max |dc| (last printed digit)",
    "curve diff max / RMS (nondim)",
    "curve diff max / RMS at dy = 55 m",
    "R^2 paper / ours",
    "paper fit vs exact, max (nondim)",
]


def optimum_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the optimum-r table, one per tension limit."""
    h = summary["heave"]
    rows = []
    for key, o in h["optimum"].items():
        rows.append(
            [
                key,
                f"{o['r']:.4f}",
                f"{o['flat_0p1pct_r'][0]:.3f}-{o['flat_0p1pct_r'][1]:.3f}",
                f"{o['tolerance_per_dy']:.5f}",
                f"{o['tolerance_per_dy'] * SECTION_DY:.3f}",
                f"{h['sweep_argmax_r'][key]:.4f}",
                f"{h['section_argmax_dx_m'][key]:g}",
                f"{h['claim_dx20_dy55_m'][key]:.3f}",
            ]
        )
    return rows


OPTIMUM_HEADER = [
    "limit",
    "r_opt (continuous)",
    "r within 0.1 % of peak",
    "tolerance / dy",
    "tolerance at dy = 55 m (m)",
    "best r among sweep positions",
    "best dx at dy = 55 m (sweep step)",
    "tolerance at dx = 20, dy = 55 (m)",
]


def grid_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Rows of the grid-vs-continuous table."""
    return [
        [
            key,
            f"{e['max_dL_m']:.4f}",
            f"{e['max_dL_over_dy']:.2e}",
            f"{100 * e['max_rel_dT']:.3f}",
            f"{e['max_dalpha_deg']:.3f}",
            f"{e['max_dL_m_all_positions']:.4f}",
        ]
        for key, e in summary["grid"]["effect"].items()
    ]


GRID_HEADER = [
    "length",
    "max |dL| (m), r <= 1.1",
    "max |dL|/dy",
    "max |dT_B|/T_B (%)",
    "max |d alpha| (deg)",
    "max |dL| (m), all resolved",
]


def _md_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def markdown(summary: dict[str, Any]) -> str:
    """The report as Markdown (coefficients, reproduction, optimum r, grid, claims)."""
    sw, grid, norm = summary["sweep"], summary["grid"], summary["normalisation"]
    search = summary["subset_search"]
    names = list(poly.PAPER_FITS)
    search_rows = [
        [label, *(f"{scores[n]:.1f}" for n in names)]
        for label, scores in search["candidates"].items()
    ]
    scan = search["r_max_scan"]
    scan_rows = [[n, f"{scan[n]['best_r_max']:.2f}", f"{scan[n]['error_ulp']:.2f}"] for n in names]
    claim_rows = [[c["claim"], c["paper"], c["ours"]] for c in summary["claims"]]
    t = summary["timings"]
    parts = [
        "# Flying-space analysis (paper Sec. III-IV)",
        "",
        f"Sweep: dx in [0, {sw['max_m']:g}] m, dy in [{sw['step_m']:g}, {sw['max_m']:g}] m, "
        f"step {sw['step_m']:g} m: {sw['positions']} positions, {sw['positions_dx_gt_0']} with "
        f"dx > 0 (the paper's set), {sw['fitted_positions_r_le_1p1']} fitted (r <= 1.1). "
        f"Excluded: {sw['excluded']}. lambda = {sw['lam_kg_m']} kg/m, g = {sw['g_m_s2']} m/s^2.",
        "",
        f"Method: {summary['method']}.",
        "",
        f"Run time: {t.get('total_s', sum(t.values())):.1f} s in total ("
        + ", ".join(f"{k.removesuffix('_s')} {v:.1f} s" for k, v in t.items() if k != "total_s")
        + ").",
        "",
        "## Polynomial fits: paper vs ours",
        "",
        "Ours: one sample per flying position with dx > 0 and r <= 1.1, continuous optima. "
        "Curve differences are ours minus the paper's over r in [1/120, 1.1]; at dy = 55 m "
        "they are in m (length), N (tension, lambda = 0.042 kg/m) or deg (alpha). "
        "'exact' marks coefficients that round to the published digits.",
        "",
        _md_table(FIT_HEADER, fit_rows(summary)),
        "",
        "## Which subset and weighting reproduces the published coefficients",
        "",
        "Largest coefficient error in units of the last printed digit (<= 0.5: reproduced). "
        f"Best overall: **{search['best']}**.",
        "",
        _md_table(["subset", *names], search_rows),
        "",
        "Scan of r_max (0.90-1.30, one sample per position, continuous optima):",
        "",
        _md_table(["fit", "best r_max", "error there (last digit)"], scan_rows),
        "",
        "## Tension normalisation",
        "",
        f"T_B/(lambda dy) gives c1 = {norm['T_over_lam_dy_c1']:.5f} (paper "
        f"{norm['paper_c1']}); T_B/(lambda g dy) gives {norm['T_over_lam_g_dy_c1']:.5f}. "
        f"The paper's T/lambda has g folded in; its printed c1 pins g to "
        f"{norm['g_range_matching_print'][0]:.4f}-{norm['g_range_matching_print'][1]:.4f} m/s^2.",
        "",
        "## Heave-optimal offset ratio",
        "",
        _md_table(OPTIMUM_HEADER, optimum_rows(summary)),
        "",
        "Check: at every robust length |up - down| <= "
        f"{summary['heave']['max_up_minus_down_m']:.1e} m.",
        "",
        "Heave margin kept when flying the published L_rob fit instead of the exact length "
        "(min(up, down) over the exact tolerance; the fits' ranges start where it is 0.5):",
        "",
        _md_table(
            ["fit", "valid r", "worst fraction kept", "at r", f"kept at r = {PAPER_R_OPT}"],
            [
                [
                    name,
                    "{:.3f}-{:.1f}".format(*poly.PAPER_FITS[name].r_range),
                    f"{m['min_fraction_kept']:.3f}",
                    f"{m['at_r']:.3f}",
                    f"{m['at_paper_r_opt']:.3f}",
                ]
                for name, m in summary["heave"]["paper_fit_margin"].items()
            ],
        ),
        "",
        "## Grid method vs continuous optimum",
        "",
        f"{grid['lengths']} lengths per position, {grid['span_rule']}; Fig. 4 position: "
        f"{grid['fig4_range_m'][0]:.1f}-{grid['fig4_range_m'][1]:.1f} m (paper "
        f"{grid['paper_fig4_range_m'][0]}-{grid['paper_fig4_range_m'][1]} m). The grid cannot "
        f"resolve the slack length at {grid['unresolved_positions']} positions (slack within half "
        f"a step of taut; all at r >= {grid['unresolved_min_r']}).",
        "",
        _md_table(GRID_HEADER, grid_rows(summary)),
        "",
        "## The paper's claims",
        "",
        _md_table(["claim", "paper", "ours"], claim_rows),
        "",
        f"Speed: the L_rob5 polynomial is {summary['speed']['ratio']:.0f}x faster than the exact "
        f"robust length on {summary['speed']['positions']} positions (paper: 2300x against a "
        "lookup table).",
        "",
        "## Figures",
        "",
        *(f"- `{name}`: {what}" for name, what in FIGURES.items()),
        "",
    ]
    return "\n".join(parts)


def print_tables(summary: dict[str, Any], console: Console) -> None:
    """The coefficient, optimum-r, grid and claims tables on the terminal (rich)."""
    console.print(f"[bold]Method:[/bold] {summary['method']}.")
    fits = fit_rows(summary)
    for title, header, rows in (
        ("Polynomial fits: coefficients", FIT_HEADER[:4], [row[:4] for row in fits]),
        (
            "Polynomial fits: differences",
            [FIT_HEADER[0], *FIT_HEADER[4:]],
            [[row[0], *row[4:]] for row in fits],
        ),
        ("Heave-optimal offset ratio", OPTIMUM_HEADER, optimum_rows(summary)),
        ("Grid method vs continuous optimum", GRID_HEADER, grid_rows(summary)),
        (
            "The paper's claims",
            ["claim", "paper", "ours"],
            [[c["claim"], c["paper"], c["ours"]] for c in summary["claims"]],
        ),
    ):
        table = Table(title=title, show_lines=False)
        for column in header:
            table.add_column(column, overflow="fold")
        for row in rows:
            table.add_row(*row)
        console.print(table)
