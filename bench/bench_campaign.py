"""Campaign engine ratios, measured side by side in one run (issue 16).

    python -m bench.bench_campaign [--duration 60] [--missions 8] [--mission-s 60]
                                   [--scenario sea-state-4] [--json PATH]

1. the in-process runner (twin/coordinator/inproc.py) against the distributed lockstep twin (twin
   launch, no recording): ticks/s of the same scenario, seed and duration, and ticks per
   CPU second (on a shared machine the twin's five processes get more CPU than one);
2. the distributed lockstep twin with the recorder at 50 Hz: its real-time factor;
3. the in-process runner's real-time factor at 50 Hz;
4. campaign throughput (missions/s) on a LocalCluster of 2 workers against 1, the same
   missions each time (wall time of ``run_campaign``, cluster start included; and once each
   worker's first mission is done, which holds its start-up), beside the
   machine's own ceiling: two pure-Python loops in two processes against one (a VM's two
   cores do not give 2x).

Figures are single runs on whatever else the machine is doing: say the load beside them.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from twin.campaign.run import run_campaign
from twin.campaign.spec import Spec
from twin.contract import scenario
from twin.coordinator import inproc
from twin.coordinator.launch import LaunchOptions, launch


def _rates(sc: scenario.Scenario, wall_s: float, cpu_s: float) -> dict[str, float]:
    """Ticks per wall second and per CPU second, real-time factor, wall and CPU time."""
    n = sc.run.ticks
    return {
        "ticks_per_s": n / wall_s,
        "ticks_per_cpu_s": n / cpu_s,
        "rtf": sc.run.duration_s / wall_s,
        "wall_s": wall_s,
        "cpu_s": cpu_s,
    }


def _inproc(sc: scenario.Scenario) -> dict[str, float]:
    cpu = time.process_time()
    wall = inproc.run(sc).wall_s
    return _rates(sc, wall, time.process_time() - cpu)


def _distributed(sc: scenario.Scenario, record_dir: str | None) -> dict[str, float]:
    """The clock's wall time (the run itself, not the processes' start)."""
    opts = LaunchOptions(
        twin_id=f"bench-{os.getpid()}", record=record_dir, progress=False, start_timeout_s=600.0
    )
    result = launch(sc, opts, Console(file=io.StringIO()))
    if result.exit_code:
        raise SystemExit(f"distributed run failed: {result.summary['outcome']}")
    # CPU of the service processes (recorder included when recording); the supervisor and
    # its router are left out, so this flatters the distributed twin.
    cpu = sum(s["cpu_time_s"] for s in result.summary["services"].values())
    return _rates(sc, result.summary["clock_wall_s"], cpu)


def _campaign(base: str, missions: int, mission_s: float, workers: int) -> dict[str, float]:
    camp = Spec(
        name=f"bench-{workers}",
        base=base,
        duration_s=mission_s,
        seeds=tuple(range(1, missions + 1)),
        sets={},
        matrix={},
    )
    done_at: list[float] = []
    with tempfile.TemporaryDirectory() as out:
        result = run_campaign(
            camp,
            out,
            workers=workers,
            console=Console(quiet=True),
            on_row=lambda _row: done_at.append(time.perf_counter()),
        )
    if result.failed:
        raise SystemExit(f"{result.failed} campaign missions failed")
    # After each worker's first mission (its start-up: imports, numba's cache, the table).
    steady = (missions - workers) / (done_at[-1] - done_at[workers - 1])
    return {
        "missions_per_s": missions / result.wall_s,
        "steady_missions_per_s": steady,
        "wall_s": result.wall_s,
    }


def _burn(loops: int) -> float:
    """Wall time of a pure-Python loop (s)."""
    started = time.perf_counter()
    x = 0
    for i in range(loops):
        x += i * i
    return time.perf_counter() - started


def _parallel_ceiling(loops: int = 20_000_000) -> dict[str, float]:
    """Throughput of the same loop in two processes at once against one alone."""
    import multiprocessing

    alone = _burn(loops)
    with multiprocessing.get_context("spawn").Pool(2) as pool:
        both = max(pool.map(_burn, [loops, loops]))
    return {"alone_s": alone, "two_at_once_s": both, "ratio": 2.0 * alone / both}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="sea-state-4")
    p.add_argument("--duration", type=float, default=60.0, help="sim s of the single runs")
    p.add_argument("--missions", type=int, default=8, help="campaign missions per run")
    p.add_argument("--mission-s", type=float, default=60.0, help="sim s per mission")
    p.add_argument("--json", metavar="PATH", help="write the figures as JSON")
    args = p.parse_args()
    sc = scenario.load(args.scenario).with_run(duration_s=args.duration, clock="lockstep")
    load_before = os.getloadavg()[0]
    figures = {"inproc": _inproc(sc), "distributed": _distributed(sc, None)}
    with tempfile.TemporaryDirectory() as rec:
        figures["distributed_recorded"] = _distributed(sc, rec)
    figures["campaign_1"] = _campaign(args.scenario, args.missions, args.mission_s, 1)
    figures["campaign_2"] = _campaign(args.scenario, args.missions, args.mission_s, 2)
    figures["two_processes"] = _parallel_ceiling()
    ratios = {
        "inproc_vs_distributed_ticks": figures["inproc"]["ticks_per_s"]
        / figures["distributed"]["ticks_per_s"],
        "inproc_vs_distributed_ticks_per_cpu_s": figures["inproc"]["ticks_per_cpu_s"]
        / figures["distributed"]["ticks_per_cpu_s"],
        "campaign_2_vs_1_workers": figures["campaign_2"]["missions_per_s"]
        / figures["campaign_1"]["missions_per_s"],
        "campaign_2_vs_1_workers_steady": figures["campaign_2"]["steady_missions_per_s"]
        / figures["campaign_1"]["steady_missions_per_s"],
        "machine_2_vs_1_processes": figures["two_processes"]["ratio"],
        "inproc_rtf_50hz": figures["inproc"]["rtf"],
        "distributed_recorded_rtf_50hz": figures["distributed_recorded"]["rtf"],
    }
    load = {"loadavg_1min_before": load_before, "loadavg_1min_after": os.getloadavg()[0]}
    t = Table(title=f"bench_campaign: {args.scenario}, {args.duration:g} s at 50 Hz")
    t.add_column("figure")
    t.add_column("value", justify="right")
    t.add_column("goal", justify="right")
    t.add_row(
        "in-process / distributed ticks/s",
        f"{ratios['inproc_vs_distributed_ticks']:.2f}x",
        ">= 10x",
    )
    per_cpu = ratios["inproc_vs_distributed_ticks_per_cpu_s"]
    t.add_row("in-process / distributed ticks per CPU s", f"{per_cpu:.2f}x", "")
    t.add_row("campaign 2 workers / 1", f"{ratios['campaign_2_vs_1_workers']:.2f}x", ">= 1.8x")
    steady = ratios["campaign_2_vs_1_workers_steady"]
    t.add_row("  after each worker's first mission", f"{steady:.2f}x", "")
    ceiling = ratios["machine_2_vs_1_processes"]
    t.add_row("  the machine: 2 processes / 1 (pure Python)", f"{ceiling:.2f}x", "")
    t.add_row("in-process real-time factor", f"{ratios['inproc_rtf_50hz']:.1f}x", "")
    t.add_row(
        "distributed + recorder RTF", f"{ratios['distributed_recorded_rtf_50hz']:.1f}x", ">= 20x"
    )
    for name, f in figures.items():
        t.add_row(f"  {name}", ", ".join(f"{k} {v:.2f}" for k, v in f.items()), "")
    after = load["loadavg_1min_after"]
    t.add_row("load average (1 min) before / after", f"{load_before:.1f} / {after:.1f}", "")
    Console().print(t)
    if args.json:
        Path(args.json).write_text(
            json.dumps({"figures": figures, "ratios": ratios, **load}, indent=2)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
