"""``twin campaign SPEC.toml`` and ``twin campaign report RESULTS``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rich.console import Console

from twin.campaign.spec import MAX_MISSIONS, packaged
from twin.contract.scenario import ScenarioError
from twin.service.argtypes import bounded_int

EXIT_OK, EXIT_FAILED_MISSIONS, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


def add_cli(sub: argparse._SubParsersAction) -> None:
    """Register ``twin campaign``."""
    p = sub.add_parser(
        "campaign",
        help="many closed-loop missions over a matrix of scenario keys, on Dask",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            f"twin campaign SPEC.toml (or a packaged name: {', '.join(packaged())}): run every "
            "mission of the spec (each cell of its matrix of scenario keys, times its seeds) on "
            "Dask distributed, in-process "
            "(twin/coordinator/inproc.py), and write DIR/results.parquet, one row per mission: "
            "every "
            "summary figure, the matrix keys, seed, scenario_hash and error. Missions already "
            "in the results are not run again; Ctrl-C saves the rows so far, and the same "
            f"command resumes. At most {MAX_MISSIONS:,} missions, each resolved before any "
            "runs.\n\n"
            "twin campaign report RESULTS [--by KEY ...]: figures (PNG) and report.md from a "
            "results file, a row per cell of the matrix (or per value of the --by keys), failed "
            "missions counted in every table and figure."
        ),
        epilog="exit codes: 0 every mission ran, 1 some failed (their rows say why), "
        "2 bad spec, arguments or results file (left as it is), 130 interrupted (Ctrl-C)."
        "\nspec format: twin/campaign/packaged/heave-design.toml, docs/analysis.md",
    )
    p.add_argument("spec", metavar="SPEC.toml|report", help="the campaign spec, or 'report'")
    p.add_argument("results", nargs="?", metavar="RESULTS", help="(report) a results.parquet")
    p.add_argument(
        "--out",
        metavar="DIR",
        help="output folder (default: campaigns/<spec name>; for report: beside RESULTS)",
    )
    p.add_argument(
        "--workers", type=_positive, metavar="N", help="LocalCluster workers (default: cores)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="an existing Dask scheduler, e.g. tcp://HOST:8786 (dask scheduler / dask worker)",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="run each mission as a full Zenoh twin (twin launch) instead of in-process",
    )
    p.add_argument(
        "--by",
        action="append",
        metavar="KEY",
        help="(report) group by this matrix key, e.g. --by sea.hs_m --by planner.method "
        "(repeat it; default: every matrix key, a row per cell)",
    )
    p.set_defaults(func=_campaign)


_positive = bounded_int(1)
"""argparse type of ``--workers``: a count of at least 1."""


def _refuse(text: str) -> int:
    print(f"twin campaign: error: {text}", file=sys.stderr)
    return EXIT_USAGE


def _campaign(args: argparse.Namespace) -> int:
    if args.spec == "report":
        return _report(args)
    if args.results is not None:
        return _refuse(f"unexpected argument {args.results!r} (did you mean: report?)")
    if args.by:
        return _refuse("--by is an option of twin campaign report")
    from twin.campaign import run, spec

    console = Console()
    try:
        camp = spec.load(args.spec)
        out = Path(args.out or Path("campaigns") / camp.name)
        result = run.run_campaign(
            camp,
            out,
            workers=args.workers,
            scheduler=args.scheduler,
            distributed=args.distributed,
            console=console,
        )
    except (spec.SpecError, ScenarioError, run.CampaignError) as exc:
        return _refuse(str(exc))
    except KeyboardInterrupt:  # before the missions ran, or while saving (atomic: no half file)
        console.print("[yellow]interrupted; run the same command to resume")
        return EXIT_INTERRUPTED
    if result.interrupted:
        again = f" ({result.failed} failed, to run again)" if result.failed else ""
        console.print(
            f"[yellow]interrupted: {result.saved} of {result.total} missions saved{again}; "
            "run the same command to resume"
        )
        return EXIT_INTERRUPTED
    color = "red" if result.failed else "green"
    console.print(
        f"[{color}]{result.run} missions run, {result.failed} failed, {result.skipped} "
        f"already done, in {result.wall_s:.1f} s: {result.path}"
    )
    return EXIT_FAILED_MISSIONS if result.failed else EXIT_OK


def _report(args: argparse.Namespace) -> int:
    from twin.campaign import report
    from twin.campaign.run import CampaignError

    if args.results is None:
        return _refuse("twin campaign report RESULTS: the results.parquet is missing")
    results = Path(args.results)
    if not results.is_file():
        return _refuse(f"{results}: no such results file")
    out = Path(args.out) if args.out else results.parent
    try:
        written = report.write_report(results, out, args.by)
    except (report.ReportError, CampaignError) as exc:
        return _refuse(str(exc))
    Console().print(f"report: {written}")
    return EXIT_OK
