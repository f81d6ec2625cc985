#!/usr/bin/env python3
"""Busy machine (issue 11): false losses, recordings and SIGSTOP detection under CPU load.

For each load, first with no burners (the baseline, in the same invocation), then with each
of ``--loads`` CPU burners per core: ``--lockstep-runs`` lockstep runs of ``--duration`` sim
seconds and ``--realtime-runs`` real-time runs of ``--realtime-duration`` s (seeds 1, 2, ...:
the same runs at every load), and ``--stop-runs`` lockstep runs with the drill
``"--stop-at stop winch 3"``. Each run is a recorded ``twin launch --summary-json``
subprocess. Reported per load: false losses (faults no drill explains; goal 0), recordings
complete (goal all), the real-time factor against the baseline's, and how long a SIGSTOP
takes to be reported (``fault-injected`` to ``service-lost`` on the bus, seen by a client of
the twin's router).

    python -m bench.bench_load [--lockstep-runs 20] [--realtime-runs 3] [--stop-runs 3]
        [--duration 60] [--realtime-duration 30] [--loads 2 4] [--json PATH]

The defaults take about an hour on 2 cores; a quick check: ``--lockstep-runs 2 --duration 20
--realtime-runs 1 --realtime-duration 10 --stop-runs 1 --stop-at 8 --loads 2``.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import zenoh
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from tests.support.burners import burners
from tests.support.cli import twin_cmd
from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import Bus
from twin.contract import msgs
from twin.contract.validate import InvalidMessage, decode

TWIN_ID = "bench-load"
STOP_TARGET, STOP_S = "winch", 3.0
#: A burner exits by itself after this long (wall s), should the bench never stop it.
BURNER_MAX_S = 4 * 3600.0


@dataclass
class Run:
    """One ``twin launch``: what was asked for and what its summary says."""

    load: int  # burners per core
    kind: str  # "lockstep", "realtime" or "stop"
    seed: int
    exit_code: int = -1
    wall_s: float = 0.0
    real_time_factor: float | None = None
    faults: list[dict[str, object]] = field(default_factory=list)
    false_losses: int = 0
    recording_complete: bool = False
    recording_missing: int = 0
    stop_reported_after_s: float | None = None
    error: str = ""


class EventWatch:
    """A client of the twin's router: when (monotonic s) a drill on ``STOP_TARGET`` was
    announced and when its loss was reported, both as they arrive on ``events``."""

    def __init__(self) -> None:
        self.injected_at: float | None = None
        self.lost_at: float | None = None
        self._bus: Bus | None = None

    def join(self, endpoint: str, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
        """Connect once the launcher's router is up (it opens it after its imports)."""
        deadline = time.monotonic() + timeout_s
        while self._bus is None and proc.poll() is None and time.monotonic() < deadline:
            try:
                self._bus = Bus(BusConfig(twin_id=TWIN_ID, connect=[endpoint]))
            except zenoh.ZError:  # nothing listens there yet
                time.sleep(0.2)
        if self._bus is not None:
            self._bus.subscribe("events", self._on_event)

    def _on_event(self, _suffix: str, payload: bytes) -> None:
        try:
            ev = decode(msgs.Event, payload)
        except InvalidMessage:
            return
        if ev.service != STOP_TARGET:
            return
        if ev.kind == "fault-injected" and self.injected_at is None:
            self.injected_at = time.monotonic()
        elif ev.kind == "service-lost" and self.lost_at is None:
            self.lost_at = time.monotonic()

    @property
    def reported_after_s(self) -> float | None:
        """Drill to report (s), if both were seen."""
        if self.injected_at is None or self.lost_at is None:
            return None
        return self.lost_at - self.injected_at

    def close(self) -> None:
        if self._bus is not None:
            self._bus.close()


def false_losses(summary: dict[str, object]) -> int:
    """Faults that no drill explains: each kill, stop or hang drill accounts for one loss
    of its target; any other loss is a live service declared lost (goal 0)."""
    expected: dict[str, int] = {}
    for d in summary.get("injected", []):
        if d["kind"] in ("kill", "stop", "hang"):
            expected[d["target"]] = expected.get(d["target"], 0) + 1
    false = 0
    for f in summary.get("faults", []):
        if expected.get(f["service"], 0) > 0:
            expected[f["service"]] -= 1
        else:
            false += 1
    return false


def launch_command(run: Run, args: argparse.Namespace, rec: Path, out: Path, ep: str) -> list[str]:
    """The ``twin launch`` line of one run."""
    duration = args.realtime_duration if run.kind == "realtime" else args.duration
    cmd = twin_cmd("launch", "--scenario", args.scenario)
    cmd += ["--duration", repr(duration), "--seed", str(run.seed), "--twin-id", TWIN_ID]
    cmd += ["--no-progress", "--summary-json", str(out), "--record", str(rec), "--listen", ep]
    cmd += ["--clock", "realtime" if run.kind == "realtime" else "lockstep"]
    if run.kind == "stop":
        cmd += ["--inject", f"{args.stop_at:g} stop {STOP_TARGET} {STOP_S:g}"]
    return cmd


def finish(proc: subprocess.Popen, timeout_s: float) -> int:
    """Wait for a launch; past ``timeout_s`` stop it as Ctrl-C does (it still writes its
    summary), and kill it if that does not end it within a minute."""
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=60.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait()


def execute(run: Run, args: argparse.Namespace, tmp: Path) -> Run:
    """Run one launch to its end and take its figures; its recording is deleted after."""
    rec, out, log = tmp / "run.mcap", tmp / "summary.json", tmp / "launch.log"
    for path in (rec, out):
        path.unlink(missing_ok=True)
    endpoint = loopback_endpoint()
    watch = EventWatch()
    started = time.monotonic()
    with log.open("w") as log_file:
        proc = subprocess.Popen(
            launch_command(run, args, rec, out, endpoint),
            stdout=log_file,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        joining = threading.Thread(target=watch.join, args=(endpoint, proc), daemon=True)
        if run.kind == "stop":
            joining.start()
        run.exit_code = finish(proc, args.run_timeout)
    run.wall_s = time.monotonic() - started
    if joining.is_alive():
        joining.join()
    watch.close()
    run.stop_reported_after_s = watch.reported_after_s
    if run.exit_code != 0 or not out.exists():
        run.error = _last_lines(log)
    if not out.exists():
        return run
    summary = json.loads(out.read_text())
    recording = summary.get("recording") or {}
    run.real_time_factor = summary.get("real_time_factor")
    run.faults = [
        {k: f.get(k) for k in ("service", "sim_time_s", "reason", "action")}
        for f in summary["faults"]
    ]
    run.false_losses = false_losses(summary)
    run.recording_missing = int(recording.get("missing", -1))
    run.recording_complete = bool(
        recording.get("complete") and recording["missing"] == 0 and recording["gaps"] == 0
    )
    for path in rec.parent.glob("run*.mcap"):  # the first file and any rotated segments
        path.unlink()
    return run


def _last_lines(log: Path, n: int = 6) -> str:
    """The end of a launch's output, minus the tables' frames: why it failed."""
    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln[:1] not in "┃│┏┡└━"]
    return "\n".join(lines[-n:])


def planned(args: argparse.Namespace) -> list[Run]:
    """Every run, load by load: the baseline (0 burners) first."""
    runs = []
    for load in (0, *args.loads):
        runs += [Run(load, "lockstep", k) for k in range(1, args.lockstep_runs + 1)]
        runs += [Run(load, "realtime", k) for k in range(1, args.realtime_runs + 1)]
        runs += [Run(load, "stop", k) for k in range(1, args.stop_runs + 1)]
    return runs


def _median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None


def aggregate(runs: list[Run]) -> list[dict[str, object]]:
    """Per load: the figures of the issue's benchmark, with the baseline's RTF ratio."""
    rows = []
    baseline: dict[str, float | None] = {}
    for load in sorted({r.load for r in runs}):
        mine = [r for r in runs if r.load == load]
        row: dict[str, object] = {"burners_per_core": load, "runs": len(mine)}
        for kind in ("lockstep", "realtime"):
            factors = [r.real_time_factor for r in mine if r.kind == kind]
            rtf = _median([f for f in factors if f is not None])
            baseline.setdefault(kind, rtf)
            row[f"{kind}_rtf_median"] = rtf
            base = baseline[kind]
            row[f"{kind}_rtf_vs_idle"] = rtf / base if rtf and base else None
        stops = [r.stop_reported_after_s for r in mine if r.stop_reported_after_s is not None]
        row.update(
            false_losses=sum(r.false_losses for r in mine),
            recordings_complete=sum(r.recording_complete for r in mine),
            recordings_missing=sum(max(r.recording_missing, 0) for r in mine),
            exit_codes=sorted(r.exit_code for r in mine),
            runs_not_exit_0=sum(r.exit_code != 0 for r in mine),
            stop_reported_median_s=_median(stops),
            stop_reported_max_s=max(stops) if stops else None,
            stop_runs_reported=f"{len(stops)}/{sum(r.kind == 'stop' for r in mine)}",
        )
        rows.append(row)
    return rows


def _fmt(value: object, spec: str = ".2f") -> str:
    return "-" if value is None else format(value, spec)


def print_table(rows: list[dict[str, object]], console: Console) -> None:
    t = Table(title="twin on a busy machine (bench_load.py)")
    for col in (
        "burners/core",
        "runs",
        "false losses",
        "recordings complete",
        "lockstep RTF (vs idle)",
        "real-time RTF (vs idle)",
        "SIGSTOP reported after, median / max",
        "exit codes",
    ):
        t.add_column(col, justify="right")
    for r in rows:
        t.add_row(
            str(r["burners_per_core"]),
            str(r["runs"]),
            str(r["false_losses"]),
            f"{r['recordings_complete']}/{r['runs']} (missing {r['recordings_missing']})",
            f"{_fmt(r['lockstep_rtf_median'], '.1f')} ({_fmt(r['lockstep_rtf_vs_idle'])})",
            f"{_fmt(r['realtime_rtf_median'], '.3f')} ({_fmt(r['realtime_rtf_vs_idle'])})",
            f"{_fmt(r['stop_reported_median_s'])} / {_fmt(r['stop_reported_max_s'])} s "
            f"({r['stop_runs_reported']})",
            " ".join(str(c) for c in r["exit_codes"]),
        )
    console.print(t)


def parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lockstep-runs", type=int, default=20, metavar="N")
    ap.add_argument("--realtime-runs", type=int, default=3, metavar="M")
    ap.add_argument("--stop-runs", type=int, default=3, metavar="K", help="lockstep, SIGSTOP drill")
    ap.add_argument("--duration", type=float, default=60.0, metavar="S", help="lockstep sim s")
    ap.add_argument("--realtime-duration", type=float, default=30.0, metavar="S")
    ap.add_argument("--stop-at", type=float, default=20.0, metavar="S", help="drill sim time")
    ap.add_argument("--loads", type=int, nargs="+", default=[2, 4], metavar="PER_CORE")
    ap.add_argument(
        "--run-timeout",
        type=float,
        default=900.0,
        metavar="S",
        help="wall time after which a run is stopped (Ctrl-C) and counted as it stands",
    )
    ap.add_argument("--scenario", default="sea-state-4")
    ap.add_argument("--json", metavar="PATH", default="bench_load.json", help="figures as JSON")
    args = ap.parse_args()
    if args.stop_runs and args.duration < args.stop_at + 2 * STOP_S:
        ap.error("--duration must leave room for the SIGSTOP drill: raise it or lower --stop-at")
    if min(args.loads) < 1:
        ap.error("--loads are burners per core, at least 1 (the idle baseline always runs)")
    return args


def main() -> int:
    args = parse_args()
    console = Console()
    console.width = max(console.width, 132)  # the table's columns, also in a log file
    runs = planned(args)
    progress = Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
    )
    with tempfile.TemporaryDirectory(prefix="bench-load-") as tmp, progress:
        task = progress.add_task("runs", total=len(runs))
        for load in (0, *args.loads):
            with burners(load, BURNER_MAX_S) as n:
                for run in (r for r in runs if r.load == load):
                    progress.update(task, description=f"{n} burners: {run.kind} seed {run.seed}")
                    execute(run, args, Path(tmp))
                    if run.false_losses or not run.recording_complete or run.error:
                        console.print(f"[yellow]{load}/core {run.kind} seed {run.seed}: {run}")
                    progress.advance(task)
    rows = aggregate(runs)
    print_table(rows, console)
    figures = {"args": vars(args), "cpus": os.cpu_count(), "loads": rows}
    figures["runs"] = [asdict(r) for r in runs]
    Path(args.json).write_text(json.dumps(figures, indent=2))
    console.print(f"figures in {args.json}")
    ok = all(r["false_losses"] == 0 and r["recordings_complete"] == r["runs"] for r in rows)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
