"""Running a campaign on Dask distributed: one task per mission, one Parquet row each.

The missions go to a Dask cluster: by default an embedded ``LocalCluster`` (one worker
process per core, one thread each), or an existing scheduler (``dask scheduler`` plus
``dask worker`` on any machines). Dask does the scheduling, the data movement and the
re-running of a lost worker's tasks; nothing here is home-made for that.

A mission runs in the worker's process with the in-process runner (:mod:`twin.coordinator.inproc`),
or with ``distributed=True`` as a full Zenoh twin (``twin launch``, no recording), for
cross-checks. A mission that fails is a row with its error; the campaign goes on. Rows are
keyed by the hash of the resolved scenario: a mission already in the results without an
error is not run again (resume); a failed one is tried again. Ctrl-C saves the rows that came
in and ends the campaign; the same command resumes it.
"""

from __future__ import annotations

import io
import logging
import math
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
    ProgressColumn,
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
MISSION_COLUMNS = {
    "seed": pa.int64(),
    KEY: pa.string(),
    "error": pa.string(),
    "mission_wall_s": pa.float64(),
}
"""A row's own columns besides its cell's and its figures (float64, null in a failed row)."""
_FLOAT = pa.float64()
DESIGN_COLUMNS: dict[str, pa.DataType] = {
    # strength: breaking strength / peak tension (tether.breaking_strength_n)
    "safety_factor_min": _FLOAT,
    "safety_factor_a": _FLOAT,
    "safety_factor_b": _FLOAT,
    # snap loads (always counted)
    "snap_count": pa.int64(),
    "worst_snap_amplification": _FLOAT,
    # fatigue ([tether.fatigue]); a life without damage is inf, not null
    "fatigue_life_min_h": _FLOAT,
    "fatigue_life_h_a": _FLOAT,
    "fatigue_life_h_b": _FLOAT,
    "fatigue_damage_per_hour_a": _FLOAT,
    "fatigue_damage_per_hour_b": _FLOAT,
    # power over the line ([tether.power])
    "min_v_uav_v": _FLOAT,
    "brownout_s": _FLOAT,
    "over_temperature_s": _FLOAT,
    "max_conductor_temp_c": _FLOAT,
    "line_loss_wh": _FLOAT,
    "supply_wh": _FLOAT,
    "converter_loss_wh": _FLOAT,
    "line_uav_wh": _FLOAT,
    "lam_kg_m": _FLOAT,
}
"""The tether designer's figures (issue 26) and their types. Unlike the other figures (None
-> NaN), a model that is off leaves its figures null (None), so a null is "not asked" and
a NaN never appears; a fatigue life without any damage is ``inf`` (hours), never null, so
"off" and "lasts for ever" stay apart; ``snap_count`` is an integer. ``safety_factor_min``
and ``fatigue_life_min_h`` are the lesser of the two ends (A at the winch, B at the UAV)."""
_REQUIRED = ("seed", KEY, "error")  # what makes a Parquet file a campaign's results


class CampaignError(ValueError):
    """A campaign that cannot start: results that are not a campaign's, a scheduler that
    cannot be reached. The message is one line and names the file or address."""


def figures(summary: dict[str, Any]) -> dict[str, float | int | None]:
    """The run summary's scalar figures under their summary names (None -> NaN), and the
    UAV's mean power (W), which the summary gives as energy; the designer's figures
    (:data:`DESIGN_COLUMNS`) typed, None where their model is off."""
    out: dict[str, float | int | None] = {
        k: math.nan if v is None else float(v)
        for k, v in summary.items()
        if k not in _NOT_FIGURES
        and k not in DESIGN_COLUMNS
        and (v is None or (isinstance(v, int | float) and not isinstance(v, bool)))
    }
    sim_s = out.get("sim_time_s", 0.0)
    if sim_s > 0:
        out["uav_power_mean_w"] = out["uav_energy_wh"] * 3600.0 / sim_s
    return out | design_figures(summary)


def _number(value: Any) -> float | None:
    """A summary figure as a float; None (and a bool, or anything else) as None."""
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    return float(value) if ok else None


def design_figures(summary: dict[str, Any]) -> dict[str, float | int | None]:
    """The :data:`DESIGN_COLUMNS` of a run summary: None where the model is off (and
    where the summary has no such key, as one from before issue 26), the fatigue life of
    an end that took no damage inf, the least of both ends."""
    out: dict[str, float | int | None] = {
        k: _number(summary.get(k)) for k in DESIGN_COLUMNS if k in summary
    }
    for k in DESIGN_COLUMNS:
        out.setdefault(k, None)
    if out["snap_count"] is not None:
        out["snap_count"] = int(out["snap_count"])
    for end in ("a", "b"):  # fatigue on (a damage rate) but no life: no damage, for ever
        if (
            out[f"fatigue_damage_per_hour_{end}"] is not None
            and out[f"fatigue_life_h_{end}"] is None
        ):
            out[f"fatigue_life_h_{end}"] = math.inf
    for least, a, b in (
        ("safety_factor_min", "safety_factor_a", "safety_factor_b"),
        ("fatigue_life_min_h", "fatigue_life_h_a", "fatigue_life_h_b"),
    ):
        given = [v for v in (out[a], out[b]) if v is not None]
        out[least] = min(given) if given else None
    return out


def _distributed_summary(mission: Mission) -> tuple[dict[str, Any], str]:
    """A full Zenoh twin of the mission (no recording): its summary and error ('' if none)."""
    from twin.coordinator.launch import LaunchOptions, launch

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
    from twin.coordinator import inproc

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


def ran(row: dict[str, Any]) -> bool:
    """Whether a row is a mission that ran: no error, and its figures (a file written from a
    failed first row, before the one schema, lost every figure column)."""
    return not row["error"] and row.get("sim_time_s") is not None


def read_table(path: str | Path) -> pa.Table | None:
    """A results file's table (None when there is none); CampaignError, in one line, for a
    file that is not a campaign's results (it is only read, never changed)."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        why = " ".join(str(exc).split())  # pyarrow's reasons can end in a newline
        raise CampaignError(f"{path}: not a readable Parquet file ({why})") from None
    missing = [c for c in _REQUIRED if c not in table.column_names]
    if missing:
        raise CampaignError(f"{path}: not a campaign's results (no column {', '.join(missing)})")
    return table


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a results file ([] when there is none; CampaignError if not results)."""
    table = read_table(path)
    return [] if table is None else table.to_pylist()


def results_schema(
    spec: Spec, rows: list[dict[str, Any]], old: pa.Schema | None = None
) -> pa.Schema:
    """One schema for every row, whichever row comes first: the matrix keys (typed by the
    spec's values), the mission's own columns, the designer's (:data:`DESIGN_COLUMNS`), an
    older file's other columns (its types), and every figure any row has (float64; null
    where a row has none, as a failed one)."""
    cell = [(k, pa.array(list(v)).type) for k, v in spec.matrix.items()]
    known = pa.schema([*cell, *MISSION_COLUMNS.items(), *DESIGN_COLUMNS.items()])
    if old is not None:  # an older spec's keys stay; 1 and 1.5 in one column are float64
        known = pa.unify_schemas([old, known], promote_options="permissive")
    types = {f.name: f.type for f in known}
    names = dict.fromkeys([*types, *(k for row in rows for k in row)])
    return pa.schema([(name, types.get(name, pa.float64())) for name in names])


def write_results(rows: list[dict[str, Any]], path: str | Path, schema: pa.Schema) -> None:
    """Write the rows in ``schema`` (atomically: a crash leaves the previous file)."""
    path = Path(path)
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(pa.Table.from_pylist(rows, schema=schema), tmp)
    os.replace(tmp, path)


@dataclass
class CampaignResult:
    """How a campaign went: the results file, missions run, failed and skipped (resumed),
    the wall time (s), the spec's missions and whether Ctrl-C ended it early."""

    path: Path
    run: int
    failed: int
    skipped: int
    wall_s: float
    total: int = 0
    interrupted: bool = False

    @property
    def saved(self) -> int:
        """Missions whose rows are saved and that will not run again (failed ones will)."""
        return self.skipped + self.run - self.failed


def _client(workers: int | None, scheduler: str | None):
    """A Dask client: on ``scheduler``, or on a new LocalCluster of ``workers`` processes."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler), None
        except (ValueError, OSError) as exc:  # a malformed address; nothing answering in 30 s
            raise CampaignError(f"--scheduler {scheduler}: {exc}") from None
    with _workers_deaf_to_ctrl_c():
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,  # the models are pure Python: one process per core
            processes=True,
            dashboard_address=None,
            # A worker's failed heartbeat while the cluster closes logs an ERROR traceback
            # after a campaign that went well; a mission's real failure is its row, a lost
            # worker Dask's retry or the row's "dask:" error.
            silence_logs=logging.CRITICAL,
        )
    return Client(cluster), cluster


@contextmanager
def _workers_deaf_to_ctrl_c() -> Iterator[None]:
    """SIGINT ignored while the LocalCluster spawns its workers, which keep that: a Ctrl-C at
    the terminal goes to the whole process group, and each worker printed its own
    KeyboardInterrupt traceback. They end when this process does (Dask's parent-alive pipe).
    A Ctrl-C in that second or two is not seen."""
    if threading.current_thread() is not threading.main_thread():  # signal's rule
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _shut(client, cluster) -> bool:
    """Close the client and the cluster; True if a Ctrl-C came meanwhile (the rows are saved
    by then, and the cluster's processes end with this one)."""
    try:
        client.close()
        if cluster is not None:
            cluster.close()
    except KeyboardInterrupt:
        return True
    return False


def _progress(console: Console, *columns: ProgressColumn, transient: bool = False) -> Progress:
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        *columns,
        TimeRemainingColumn(),
        TimeElapsedColumn(),
        console=console,
        transient=transient,
    )


def resolve(spec: Spec, console: Console) -> list[Mission]:
    """Every mission of ``spec``, resolved and validated, with a progress bar (a matrix of
    10^4 cells takes a minute or two)."""
    with _progress(console, transient=True) as progress:
        task = progress.add_task(f"resolving {spec.name}", total=spec.size)
        return spec.missions(lambda n: progress.advance(task, n))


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
    """Run every mission of ``spec`` not yet in ``out_dir/results.parquet``; write its rows.

    Before anything runs, the results file is read (CampaignError if it is not a campaign's;
    it is left as it is), every mission resolved (SpecError) and the cluster reached
    (CampaignError). Ctrl-C while the missions run saves the rows so far and returns
    (``interrupted``)."""
    console = console or Console()
    started = time.perf_counter()
    path = Path(out_dir) / RESULTS
    old = read_table(path)
    old_schema = None if old is None else old.schema
    # A failed mission (or one whose figures were lost) runs again: its old row goes.
    rows = [] if old is None else [r for r in old.to_pylist() if ran(r)]
    every = resolve(spec, console)
    done = {r[KEY] for r in rows}
    missions = [m for m in every if m.key not in done]
    skipped = len(every) - len(missions)
    if skipped:
        console.print(f"{skipped} missions already in {path}: not run again")
    if not missions:
        return CampaignResult(path, 0, 0, skipped, time.perf_counter() - started, len(every))
    client, cluster = _client(workers, scheduler)
    path.parent.mkdir(parents=True, exist_ok=True)
    kept = len(rows)

    def save() -> None:
        write_results(rows, path, results_schema(spec, rows, old_schema))

    interrupted = False
    try:
        saved = time.monotonic()
        for row in _rows(client, missions, distributed, console, spec.name):
            rows.append(row)
            if on_row is not None:
                on_row(row)
            if time.monotonic() - saved > SAVE_EVERY_S:
                save()
                saved = time.monotonic()
    except KeyboardInterrupt:
        interrupted = True
    finally:
        save()
        interrupted |= _shut(client, cluster)
    new = rows[kept:]
    failed = sum(bool(r["error"]) for r in new)
    wall_s = time.perf_counter() - started
    return CampaignResult(path, len(new), failed, skipped, wall_s, len(every), interrupted)


def _rows(
    client, missions: list[Mission], distributed: bool, console: Console, name: str
) -> Iterator[dict[str, Any]]:
    """Every mission on the cluster; each row as it comes, with a progress bar."""
    from dask.distributed import as_completed

    futures = [
        client.submit(run_mission, m, distributed, key=f"mission-{m.key}", pure=False)
        for m in missions
    ]
    by_key = {f.key: m for f, m in zip(futures, missions, strict=True)}
    failed = 0
    with _progress(console, TextColumn("[red]{task.fields[failed]} failed")) as progress:
        task = progress.add_task(name, total=len(missions), failed=0)
        for future in as_completed(futures):
            row = _row_of(future, by_key[future.key])
            future.release()
            failed += bool(row["error"])
            progress.update(task, advance=1, failed=failed)
            yield row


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
