"""``twin analyze``: arguments, progress bar, and the report, figures and JSON it writes."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from twin.analysis.figures import draw_figures
from twin.analysis.pipeline import analyse
from twin.analysis.report import markdown, print_tables
from twin.analysis.sweep import flying_space


def add_cli(subparsers: Any) -> argparse.ArgumentParser:
    """Register ``twin analyze`` on an argparse subparsers object; returns its parser."""
    parser = subparsers.add_parser(
        "analyze",
        help="the paper's flying-space sweep, polynomial refits, heave optimum and figures",
        description=(
            "Sweep the UAV position (dx in [0, MAX] m, dy in (0, MAX] m, STEP apart) and find, "
            "per position, the slack, minimum-tension and heave-robust (5, 10, 20 %) tether "
            "lengths as continuous optima, and again with the paper's 480-length grid. Refit "
            "the paper's Tables I-III, compare with the published coefficients, find the "
            "offset ratio dx/dy that maximises heave tolerance, check the paper's claims and "
            "draw Figs. 4-9. Writes DIR/report.md and the PNG figures; --json adds a "
            "machine-readable summary."
        ),
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default="out/analysis",
        help="output directory (default out/analysis)",
    )
    parser.add_argument("--json", metavar="PATH", help="also write the summary as JSON here")
    parser.add_argument(
        "--step", metavar="M", type=float, default=0.5, help="position step, m (default 0.5)"
    )
    parser.add_argument(
        "--max", metavar="M", type=float, default=60.0, help="largest dx and dy, m (default 60)"
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--quiet", action="store_true", help="no progress bar and no tables")
    parser.set_defaults(func=main)
    return parser


def main(args: argparse.Namespace) -> int:
    """Run ``twin analyze``; returns the exit code (2 for bad arguments)."""
    try:
        flying_space(args.step, args.max)
    except ValueError as exc:
        print(f"twin analyze: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    share = 1.0 if args.no_figures else 0.8
    t0 = time.perf_counter()
    columns = (TextColumn("{task.description:<42}"), BarColumn(), TimeElapsedColumn())
    with Progress(*columns, console=Console(stderr=True), disable=args.quiet) as progress:
        task = progress.add_task("sweep", total=1.0)

        def say(what: str, done: float, base: float = 0.0, weight: float = share) -> None:
            progress.update(task, description=what, completed=base + weight * done)

        result = analyse(args.step, args.max, report=say)
        figures = (
            []
            if args.no_figures
            else draw_figures(result, out, report=lambda w, d: say(w, d, share, 1.0 - share))
        )
    summary = result.summary
    summary["timings"]["total_s"] = time.perf_counter() - t0
    summary["figures"] = [str(p) for p in figures]
    (out / "report.md").write_text(markdown(summary))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(summary, indent=2, allow_nan=False))
    if not args.quiet:
        console = Console()
        print_tables(summary, console)
        console.print(
            f"wrote {out / 'report.md'}"
            + (f", {len(figures)} figures" if figures else "")
            + (f", {args.json}" if args.json else "")
            + f" in {summary['timings']['total_s']:.1f} s"
        )
    return 0
