"""Running a campaign on Dask distributed: one task per mission, one Parquet row each.

The missions go to a Dask cluster: by default an embedded ``LocalCluster`` (one worker
process per core, one thread each), or an existing scheduler (``dask scheduler`` plus
``dask worker`` on any machines). Dask does the scheduling, the data movement and the
re-running of a lost worker's tasks; nothing here is home-made for that.

A mission runs in the worker's process with the in-process runner (:mod:`twin.runtime.inproc`),
or with ``distributed=True`` as a full Zenoh twin (``twin launch``, no recording), for
cross-checks. A mission that fails is a row with its error; the campaign goes on. Rows are
keyed by the hash of the resolved scenario: a mission already in the results without an
error is not run again (resume); a failed one is tried again.
"""

from __future__ import annotations

import io
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from twin.campaign.spec import Mission, Spec

RESULTS = "results.parquet"
"""The results file in the campaign's output folder."""
SAVE_EVERY_S = 5.0
"""Wall time between rewrites of the results file while missions complete."""
KEY = "scenario_hash"
"""The column holding a mission's resume key (its resolved scenario's hash)."""
START_TIMEOUT_S = 300.0
"""--distributed: wall time a mission's services get to come up (a loaded worker is slow)."""
_NOT_FIGURES = {"seed"}  # the mission's own column (an int), not a result


def figures(summary: dict[str, Any]) -> dict[str, float]:
    """The run summary's scalar figures under their summary names (None -> NaN), and the
    UAV's mean power (W), which the summary gives as energy."""
    out = {
        k: math.nan if v is None else float(v)
        for k, v in summary.items()
        if k not in _NOT_FIGURES
        and (v is None or (isinstance(v, int | float) and not isinstance(v, bool)))
    }
    sim_s = out.get("sim_time_s", 0.0)
    if sim_s > 0:
        out["uav_power_mean_w"] = out["uav_energy_wh"] * 3600.0 / sim_s
    return out


def _distributed_summary(mission: Mission) -> tuple[dict[str, Any], str]:
    """A full Zenoh twin of the mission (no recording): its summary and error ('' if none)."""
    from twin.runtime.launch import LaunchOptions, launch

    opts = LaunchOptions(
        twin_id=f"campaign-{mission.key}",
        record=None,
        progress=False,
        start_timeout_s=START_TIMEOUT_S,
    )
    result = launch(mission.scenario, opts, Console(file=io.StringIO()))
    error = "; ".join(result.summary["outcome"]["reasons"]) if result.exit_code else ""
    return result.summary, error


def run_mission(mission: Mission, distributed: bool = False) -> dict[str, Any]:
    """One mission, on a worker: its row (cell, seed, hash, figures, error)."""
    from twin.runtime import inproc

    row: dict[str, Any] = {**mission.cell, "seed": mission.seed, KEY: mission.key, "error": ""}
    started = time.perf_counter()
    try:
        if distributed:
            summary, row["error"] = _distributed_summary(mission)
        else:
            summary = inproc.run(mission.scenario).summary
        row.update(figures(summary))
    except Exception as exc:  # a mission's failure is its row, never the campaign's end
        row["error"] = f"{type(exc).__name__}: {exc}"
    row["mission_wall_s"] = time.perf_counter() - started
    return row


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results file ([] when there is none)."""
    path = Path(path)
    return pq.read_table(path).to_pylist() if path.exists() else []


def write_results(rows: list[dict[str, Any]], path: str | Path) -> None:
    """Write the rows (atomically: a crash leaves the previous file)."""
    path = Path(path)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(pa.Table.from_pylist(rows), tmp)
    os.replace(tmp, path)


@dataclass
class CampaignResult:
    """How a campaign went: the results file, missions run, failed and skipped (resumed)."""

    path: Path
    run: int
    failed: int
    skipped: int
    wall_s: float


def _client(workers: int | None, scheduler: str | None):
    """A Dask client: on ``scheduler``, or on a new LocalCluster of ``workers`` processes."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        return Client(scheduler), None
    cluster = LocalCluster(
        n_workers=workers or os.cpu_count() or 1,
        threads_per_worker=1,  # the models are pure Python: one process per core
        processes=True,
        dashboard_address=None,
        # A worker's failed heartbeat while the cluster closes logs an ERROR traceback after
        # a campaign that went well; a mission's real failure is its row, a lost worker Dask's
        # retry or the row's "dask:" error.
        silence_logs=logging.CRITICAL,
    )
    return Client(cluster), cluster


def _progress(console: Console) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("[red]{task.fields[failed]} failed"),
        TimeRemainingColumn(),
        TimeElapsedColumn(),
        console=console,
    )


def run_campaign(
    spec: Spec,
    out_dir: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    distributed: bool = False,
    console: Console | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> CampaignResult:
    """Run every mission of ``spec`` not yet in ``out_dir/results.parquet``; write its rows."""
    from dask.distributed import as_completed

    console = console or Console()
    started = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RESULTS
    old = read_results(path)
    done = {r[KEY] for r in old if not r.get("error")}
    rows = [r for r in old if not r.get("error")]  # failed ones are tried again
    every = spec.missions()
    missions = [m for m in every if m.key not in done]
    skipped = len(every) - len(missions)
    failed = 0
    if skipped:
        console.print(f"{skipped} missions already in {path}: not run again")
    if not missions:
        return CampaignResult(path, 0, 0, skipped, time.perf_counter() - started)
    client, cluster = _client(workers, scheduler)
    try:
        futures = [
            client.submit(run_mission, m, distributed, key=f"mission-{m.key}", pure=False)
            for m in missions
        ]
        by_key = {f.key: m for f, m in zip(futures, missions, strict=True)}
        saved = time.monotonic()
        with _progress(console) as progress:
            task = progress.add_task(spec.name, total=len(missions), failed=0)
            for future in as_completed(futures):
                row = _row_of(future, by_key[future.key])
                failed += bool(row["error"])
                rows.append(row)
                if on_row is not None:
                    on_row(row)
                progress.update(task, advance=1, failed=failed)
                future.release()
                if time.monotonic() - saved > SAVE_EVERY_S:
                    write_results(rows, path)
                    saved = time.monotonic()
        write_results(rows, path)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return CampaignResult(path, len(missions), failed, skipped, time.perf_counter() - started)


def _row_of(future, mission: Mission) -> dict[str, Any]:
    """A finished task's row; a task Dask could not run (a worker lost for good, a
    result that did not arrive) is the mission's row with that error."""
    try:
        return future.result()
    except Exception as exc:
        return {
            **mission.cell,
            "seed": mission.seed,
            KEY: mission.key,
            "error": f"dask: {type(exc).__name__}: {exc}",
        }
