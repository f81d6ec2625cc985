"""Campaigns: --set overrides, specs, Dask runs checked against single in-process runs;
failed missions in the results and the report; bad specs, results files and arguments.

Real Dask: a two-worker LocalCluster, and ``dask scheduler`` plus ``dask worker`` started
as processes on loopback; Ctrl-C is a SIGINT to a real ``twin campaign``'s process group.
Missions are tiny (1 s of sim time), but for the one that is interrupted.
"""

from __future__ import annotations

import dataclasses
import io
import math
import os
import re
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from PIL import Image
from rich.console import Console

from twin.bus.endpoints import free_port
from twin.campaign import report, run, spec, tables
from twin.campaign.run import KEY, figures, read_results, run_campaign, run_mission
from twin.commands.main import main
from twin.contract import scenario
from twin.coordinator import inproc

SPEC = """
[campaign]
scenario = "sea-state-4"
duration_s = 1
seeds = 2
[set]
"wind.beaufort" = 4
[matrix]
"sea.hs_m" = [0.5, 1.5]
"planner.method" = ["robust", "slack"]
"""


def _spec(tmp_path: Path, text: str = SPEC) -> spec.Spec:
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return spec.load(path)


def _quiet() -> Console:
    return Console(quiet=True)


def _check_rows_against_inproc(rows: list[dict], camp: spec.Spec) -> None:
    """Each row equals a single in-process run of its mission, figure for figure."""
    by_key = {r[KEY]: r for r in rows}
    missions = camp.missions()
    assert set(by_key) == {m.key for m in missions}
    for m in missions:
        row = by_key[m.key]
        assert row["error"] == ""
        assert (
            type(row["seed"]) is int
            and row["seed"] == m.seed
            and all(row[k] == v for k, v in m.cell.items())
        )
        alone = figures(inproc.run(m.scenario).summary)
        for name in ("tension_b_max_n", "heave_max_m", "winch_rate_max_mps", "uav_energy_wh"):
            assert row[name] == alone[name], name


def test_set_overrides_are_validated_and_name_the_key() -> None:
    sc = scenario.load("sea-state-4").with_overrides(["sea.hs_m=1.5", "planner.method=slack"])
    assert (sc.sea.hs_m, sc.planner.method, sc.name) == (1.5, "slack", "sea-state-4")
    again = scenario.loads(sc.text, name="x")  # the resolved file is the same scenario
    assert again.resolved_digest == sc.resolved_digest
    assert sc.resolved_digest != scenario.load("sea-state-4").resolved_digest
    for bad, named in (
        ("sea.hs_m=abc", "sea.hs_m"),
        ("sea.nope=1", "sea.nope"),
        ("nope.x=1", "nope"),
        ("hs_m", "TABLE.KEY=VALUE"),
        ("sea.hs_m=-3", "hs_m"),
    ):
        with pytest.raises(scenario.ScenarioError, match=named.replace(".", r"\.")):
            scenario.load("sea-state-4").with_overrides([bad])


def test_launch_refuses_a_bad_set_naming_the_key(capsys) -> None:
    assert main(["launch", "--set", "planner.method=fastest", "--no-record"]) == 2
    err = capsys.readouterr().err
    assert "--set planner.method=fastest" in err and "method" in err


def test_spec_errors_name_the_key(tmp_path: Path) -> None:
    camp = _spec(tmp_path)
    assert len(camp.missions()) == 8 and camp.seeds == (1, 2)
    bad = SPEC.replace('"sea.hs_m" = [0.5, 1.5]', '"sea.hs_m" = [0.5, -1.0]')
    with pytest.raises(spec.SpecError, match="hs_m"):
        _spec(tmp_path, bad).missions()
    with pytest.raises(spec.SpecError, match=r"campaign\.seeds"):
        _spec(tmp_path, SPEC.replace("seeds = 2", "seeds = 0"))
    with pytest.raises(spec.SpecError, match=r"matrix\.sea\.hs_m"):
        _spec(tmp_path, SPEC.replace("[0.5, 1.5]", "[]"))
    assert main(["campaign", str(tmp_path / "missing.toml")]) == 2


def test_a_failing_mission_is_a_row_with_its_error(tmp_path: Path) -> None:
    m = _spec(tmp_path).missions()[0]
    # A run that cannot step (dt = 1/0), past validation: the mission fails, not the caller.
    run = dataclasses.replace(m.scenario.run, rate_hz=0.0)
    broken = spec.Mission(m.cell, m.seed, dataclasses.replace(m.scenario, run=run))
    row = run_mission(broken)
    assert row["error"] and row[KEY] == broken.key and "tension_b_max_n" not in row


def test_two_worker_local_cluster_campaign_equals_inproc_runs_and_resumes(tmp_path: Path) -> None:
    camp = _spec(tmp_path, SPEC.replace("seeds = 2", "seeds = 1"))
    result = run_campaign(camp, tmp_path / "out", workers=2, console=_quiet())
    assert (result.run, result.failed, result.skipped) == (4, 0, 0)
    rows = read_results(result.path)
    assert len(rows) == 4 and all(not math.isnan(r["tension_b_max_n"]) for r in rows)
    _check_rows_against_inproc(rows, camp)
    again = run_campaign(camp, tmp_path / "out", workers=2, console=_quiet())
    assert (again.run, again.skipped) == (0, 4) and len(read_results(result.path)) == 4
    written = report.write_report(result.path, tmp_path / "report")
    text = written.read_text()
    assert "P(fouled)" in text and "| 1.5 | slack | 1 | 0 |" in text
    for png in ("fouling.png", "winch.png"):
        assert (tmp_path / "report" / png).stat().st_size > 10_000
        assert not _red_pixels(tmp_path / "report" / png)  # no failure to mark


def _wait_for_workers(address: str, n: int, timeout_s: float = 120.0) -> None:
    from dask.distributed import Client

    with Client(address, timeout=timeout_s) as client:
        client.wait_for_workers(n, timeout=timeout_s)


def _dask(*args: str) -> subprocess.Popen:
    """``dask ARGS`` (the venv's console script) as a process, quiet."""
    exe = Path(sys.executable).with_name("dask")
    return subprocess.Popen([str(exe), *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def test_campaign_on_dask_scheduler_and_worker_processes(tmp_path: Path) -> None:
    """A real cluster on loopback: `dask scheduler` and `dask worker` as processes."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard")]
    try:
        procs.append(_dask("worker", address, "--nworkers", "1", "--nthreads", "1",
                           "--no-dashboard"))  # fmt: skip
        _wait_for_workers(address, 1)
        one_method = SPEC.replace('"planner.method" = ["robust", "slack"]', "")
        camp = _spec(tmp_path, one_method.replace("seeds = 2", "seeds = [7]"))
        result = run_campaign(camp, tmp_path / "out", scheduler=address, console=_quiet())
        assert (result.run, result.failed) == (2, 0)
        _check_rows_against_inproc(read_results(result.path), camp)
    finally:
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_distributed_mission_with_set_overrides_equals_inproc(tmp_path: Path) -> None:
    """--distributed: a full Zenoh twin of a mission whose keys come from --set (the
    children load the resolved file) gives the in-process figures."""
    m = _spec(tmp_path).missions()[-1]  # Hs 1.5, slack, Beaufort 4: all from overrides
    assert m.scenario.overrides
    twin_row = run_mission(m, distributed=True)
    assert twin_row["error"] == "", twin_row["error"]
    alone = run_mission(m)
    for name in ("tension_b_max_n", "heave_max_m", "uav_energy_wh", "winch_torque_max_nm"):
        assert twin_row[name] == alone[name], name
    default = run_mission(spec.Mission({}, m.seed, scenario.load("sea-state-4")
                                       .with_run(seed=m.seed, duration_s=1)))  # fmt: skip
    assert default["heave_max_m"] != alone["heave_max_m"]  # the overrides took effect


@pytest.mark.parametrize("name", spec.packaged())
def test_packaged_campaigns_load_and_every_mission_is_a_valid_scenario(name: str) -> None:
    camp = spec.load(name)
    missions = camp.missions()
    assert missions and len({m.key for m in missions}) == len(missions)
    for m in missions:
        m.scenario.tether.validate()  # resolved with the matrix values, validated


# -- bad specs: sizes, duplicates, no tick, names ------------------------------------------


_MILLION_CELLS = "".join(f'"sea.{k}" = {list(range(1, 101))}\n' for k in ("hs_m", "tp_s", "gamma"))


@pytest.mark.parametrize(
    "campaign, matrix",
    [("seeds = 99999999999999999", ""), ("seeds = 20000000", ""), ("seeds = 1", _MILLION_CELLS)],
)
def test_the_mission_count_is_checked_before_anything_is_built(
    campaign: str, matrix: str, tmp_path: Path, capsys
) -> None:
    path = tmp_path / "huge.toml"
    path.write_text(f"[campaign]\n{campaign}\n[matrix]\n{matrix}")
    tracemalloc.start()
    try:
        with pytest.raises(spec.SpecError, match=f"more than a campaign's {spec.MAX_MISSIONS}"):
            spec.load(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2_000_000  # bytes: was a tuple of every seed (870 MB for 2e7), or a MemoryError
    assert main(["campaign", str(path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def _loads_while(resolving) -> int:
    """How many scenario files (texts) ``resolving()`` loads and validates."""
    calls = 0

    def count(frame, event, _arg) -> None:
        nonlocal calls
        calls += event == "call" and frame.f_code is scenario.loads.__code__

    sys.setprofile(count)
    try:
        resolving()
    finally:
        sys.setprofile(None)
    return calls


def test_missions_resolve_once_per_cell_sharing_their_first_keys_with_progress(
    tmp_path: Path,
) -> None:
    text = SPEC.replace(
        "[matrix]", '"run.rate_hz" = 25\n[matrix]\n"planner.offset_ratio" = [0.4, 0.46, 0.5]'
    )
    one_seed = _spec(tmp_path, text.replace("seeds = 2", "seeds = 1"))
    many_seeds = _spec(tmp_path, text.replace("seeds = 2", "seeds = 6"))
    cells = 12
    assert len(one_seed.missions()) == cells and many_seeds.size == 6 * cells
    loads = _loads_while(one_seed.missions)
    assert loads == _loads_while(many_seeds.missions)  # per cell, not per mission
    assert loads <= 4 * cells  # was 2 [set] + 3 matrix keys + 1 = 6 a cell
    shown = io.StringIO()
    console = Console(file=shown, force_terminal=True, width=100)
    assert len(run.resolve(many_seeds, console)) == 6 * cells
    assert "resolving tiny" in shown.getvalue() and "72/72" in shown.getvalue()


def test_a_cell_listed_twice_or_a_seed_matrix_is_refused(tmp_path: Path, capsys) -> None:
    for values in ("[1.0, 1.0]", "[1, 1.0]"):  # two rows of one hash, before
        twice = SPEC.replace('"sea.hs_m" = [0.5, 1.5]', f'"sea.hs_m" = {values}')
        with pytest.raises(spec.SpecError, match=r"tiny.toml: \[matrix\] the cells sea.hs_m"):
            _spec(tmp_path, twice).missions()
    seeds = SPEC + '"run.seed" = [5, 6]\n'  # both rows said seed 1; the cell for 6 was gone
    with pytest.raises(spec.SpecError, match=r"matrix\.run\.seed: .*campaign\.seeds"):
        _spec(tmp_path, seeds)
    fixed = SPEC.replace("[matrix]", '"run.duration_s" = 5\n[matrix]')
    with pytest.raises(spec.SpecError, match=r"set\.run\.duration_s: .*campaign\.duration_s"):
        _spec(tmp_path, fixed)
    both = SPEC.replace("[matrix]", '"sea.hs_m" = 2.0\n[matrix]')  # the matrix overrode it
    with pytest.raises(spec.SpecError, match=r"matrix\.sea\.hs_m: also in \[set\]"):
        _spec(tmp_path, both)
    (tmp_path / "seeds.toml").write_text(seeds)
    assert main(["campaign", str(tmp_path / "seeds.toml")]) == 2
    assert "give the seeds as campaign.seeds" in capsys.readouterr().err


def test_bad_input_is_one_line_and_exit_2_naming_the_spec(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cases = {
        "scheduler": (SPEC, ["--scheduler", "garbage://x"], "--scheduler garbage://x: unknown"),
        "no tick": (SPEC.replace("duration_s = 1", "duration_s = 0.001"), [], "0 ticks at 50 Hz"),
        "escape": ('[campaign]\nname = "../escape"\n', [], "campaign.name: must be one folder"),
        "key": (SPEC.replace("hs_m", "nope"), [], "[matrix] sea.nope = 0.5: sea.nope: unknown"),
    }
    for name, (text, extra, said) in cases.items():
        path = work / f"{name}.toml"
        path.write_text(text)
        assert main(["campaign", str(path), *extra]) == 2, name
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and said in err, (name, err)
        assert f"{path}: " in err or name == "scheduler", err  # the spec, not its base:
        assert "sea-state-4.toml" not in err, err
    assert not (tmp_path / "escape").exists()
    assert sorted(p.name for p in work.iterdir()) == sorted(f"{n}.toml" for n in cases)


# -- results files that are not, Ctrl-C ---------------------------------------------------


def _twin(*args: str, cwd: Path) -> subprocess.Popen:
    """``twin ARGS`` (the venv's console script) in its own process group, as a terminal
    runs it (a Ctrl-C there goes to the whole group: the Dask workers too)."""
    exe = Path(sys.executable).with_name("twin")
    return subprocess.Popen(
        [str(exe), *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def test_ctrl_c_saves_the_missions_done_and_says_how_to_resume(tmp_path: Path) -> None:
    # 8 missions of 30 s, one worker: the results file is first written with a row that
    # comes SAVE_EVERY_S (5 s) in, with more missions still to run.
    (tmp_path / "long.toml").write_text("[campaign]\nduration_s = 30\nseeds = 8\n")
    proc = _twin("campaign", "long.toml", "--out", "out", "--workers", "1", cwd=tmp_path)
    results = tmp_path / "out" / run.RESULTS
    deadline = time.monotonic() + 240
    while not results.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, out + err
    said = re.search(r"interrupted: (\d) of 8 missions saved; run the same command to resume", out)
    assert said, out + err
    assert "Traceback" not in out + err and "KeyboardInterrupt" not in out + err
    saved = read_results(results)
    assert 1 <= len(saved) == int(said[1]) < 8 and not any(r["error"] for r in saved)


def _damaged(kind: str, path: Path) -> None:
    """A results.parquet that is not one: truncated, random bytes, empty, another table."""
    if kind == "another table":
        pq.write_table(pa.table({"x": [1, 2]}), path)
        return
    whole = io.BytesIO()
    pq.write_table(pa.table({KEY: ["a"], "seed": [1], "error": [""]}), whole)
    data = {
        "truncated": whole.getvalue()[:-20],
        "random bytes": np.random.default_rng(1).bytes(4096),
        "empty": b"",
    }[kind]
    path.write_bytes(data)


@pytest.mark.parametrize("kind", ["truncated", "random bytes", "empty", "another table"])
def test_a_damaged_results_file_is_one_line_exit_2_and_left_untouched(
    kind: str, tmp_path: Path, capsys
) -> None:
    results = tmp_path / "out" / run.RESULTS
    results.parent.mkdir()
    _damaged(kind, results)
    before = results.read_bytes()
    (tmp_path / "tiny.toml").write_text(SPEC)
    for argv in (
        ["campaign", str(tmp_path / "tiny.toml"), "--out", str(results.parent)],
        ["campaign", "report", str(results)],
    ):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and str(results) in err, err
        assert results.read_bytes() == before
    assert sorted(p.name for p in results.parent.iterdir()) == [run.RESULTS]


# -- failed missions in the results and the report ----------------------------------------

# The drum holds 80 m of line: a station 50 m up at r = 1.2 needs 81.7 m, so that mission
# fails as it starts (a real failure, at run time, after validation). It is the first cell,
# and one worker runs the missions in the order submitted, so it is the first row in. At
# 30 m up r = 1.2 flies.
FAILING_FIRST = """
[campaign]
scenario = "sea-state-4"
duration_s = 1
seeds = 1
[matrix]
"planner.offset_ratio" = [1.2, 0.46]
"planner.height_m" = [50, 30]
"""


@pytest.fixture(scope="module")
def failing_first(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """A real campaign whose first mission fails: its results file and the rows in the
    order they came."""
    tmp = tmp_path_factory.mktemp("failing-first")
    came: list[dict] = []
    result = run_campaign(
        _spec(tmp, FAILING_FIRST), tmp / "out", workers=1, console=_quiet(), on_row=came.append
    )
    assert (result.run, result.failed) == (4, 1)
    return result.path, came


def _same(a, b) -> bool:
    """Equal, or both NaN."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


def test_a_failed_first_mission_keeps_every_figure(failing_first) -> None:
    path, came = failing_first
    assert "initial_length_m" in came[0]["error"]  # the failed one was the first row in
    table = pq.read_table(path)
    types = {f.name: f.type for f in table.schema}
    ran = [r for r in came if not r["error"]]
    names = set(ran[0]) - {"seed", KEY, "error", "mission_wall_s", tables.R, "planner.height_m"}
    assert {"tension_b_max_n", "time_fouled_s", "uav_power_mean_w"} <= names  # the figures
    want = {name: run.DESIGN_COLUMNS.get(name, pa.float64()) for name in names}
    assert {name: types.get(name) for name in names} == want  # were 7 columns
    assert types["snap_count"] == pa.int64()  # the designer's count, an integer
    # sea-state-4 has no power model, breaking strength or fatigue curve: null, not NaN
    assert all(r["min_v_uav_v"] is None and r["safety_factor_min"] is None for r in ran)
    assert types[tables.R] == pa.float64() and types["planner.height_m"] == pa.int64()
    assert types["seed"] == pa.int64() and types["error"] == pa.string()
    by_key = {r[KEY]: r for r in table.to_pylist()}
    for row in ran:  # every figure of the missions that ran is in the file, as it came
        # (NaN, as outside_model_from_s of a line that never met the sea, is NaN there too)
        assert all(_same(by_key[row[KEY]][k], v) for k, v in row.items()), row
    assert all(by_key[came[0][KEY]][name] is None for name in names)  # the failed one: none


def _red_pixels(png: Path) -> int:
    """Pixels of pure red, the report's colour for failed missions (matplotlib's line
    colours are not): how many."""
    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    return int(((rgb[..., 0] > 240) & (rgb[..., 1] < 30) & (rgb[..., 2] < 30)).sum())


def test_a_file_that_lost_its_figures_runs_those_missions_again(
    failing_first, tmp_path: Path, capsys
) -> None:
    path, came = failing_first
    lost = tmp_path / "out" / run.RESULTS
    lost.parent.mkdir()
    pq.write_table(pa.Table.from_pylist(came), lost)  # as written before: the first row's columns
    assert "tension_b_max_n" not in pq.read_table(lost).column_names
    assert main(["campaign", "report", str(lost)]) == 2
    assert "3 missions without an error have no figures" in capsys.readouterr().err
    again = run_campaign(_spec(tmp_path, FAILING_FIRST), lost.parent, workers=1, console=_quiet())
    assert (again.run, again.failed, again.skipped) == (4, 1, 0)  # not "done": run again
    peaks = {r[KEY]: r["tension_b_max_n"] for r in read_results(lost)}
    assert peaks == {r[KEY]: r["tension_b_max_n"] for r in read_results(path)}


def test_report_counts_failed_missions_per_cell_and_never_ranks_one_best(
    failing_first, tmp_path: Path
) -> None:
    path, _ = failing_first
    # r alone: r = 1.2 pools a mission that ran at 30 m (peak T_B 31.5 N) and the failed one
    # at 50 m; 0.46's two ran (25.2 and 43.4 N, mean 34.3). Leaving the failure out, 1.2
    # would be "best".
    text = report.write_report(path, tmp_path / "by-r", by=[tables.R]).read_text()
    assert "| 1.2 | 1 | **1** |" in text and "| 0.46 **best** | 2 | 0 |" in text
    assert "1.2 **best**" not in text and "- all: r = 0.46" in text
    # in each table: fouling, offsets, winch, and the design table (snap loads are counted
    # in every run; sea-state-4 gives no strength, fatigue or power: no verdict column)
    assert text.count("| 1.2 | 1 | **1** |") == 4
    assert "snap loads a mission" in text and "SF ≥" not in text and "brownout" not in text
    assert "1 failed, in 1 of the cells" in text and "Winch.initial_length_m" in text
    for png in ("fouling.png", "offsets.png", "winch.png"):
        assert _red_pixels(tmp_path / "by-r" / png) > 20, png  # the failed cell's ×
    every = report.write_report(path, tmp_path / "all").read_text()
    assert "| 1.2 | 50 | 0 | **1** | - | - | - | - | - |" in every  # none ran: no figure
    assert "- planner.height_m = 50: r = 0.46" in every  # 1.2's only mission there failed


def test_report_rows_are_cells_of_every_matrix_key_or_the_by_keys(
    failing_first, tmp_path: Path, capsys
) -> None:
    path, _ = failing_first
    rows = read_results(path)
    keys = tables.matrix_keys(rows)
    assert keys == [tables.R, "planner.height_m"]  # not only Hs, strategy and r
    cells = tables.fouling_table(rows, keys)
    every = [(0.46, 30), (0.46, 50), (1.2, 30), (1.2, 50)]
    assert [tuple(e["cell"].values()) for e in cells] == every
    assert [(e["n"], e["failed"]) for e in cells] == [(1, 0), (1, 0), (1, 0), (0, 1)]
    out = tmp_path / "by-height"
    argv = ["campaign", "report", str(path), "--out", str(out), "--by", "planner.height_m"]
    assert main(argv) == 0
    text = (out / "report.md").read_text()
    assert "| planner.height_m | ran | failed |" in text and "| 50 | 1 | **1** |" in text
    assert "offsets.png" not in text  # r pooled: no figure against r
    assert main([*argv[:-1], "sea.hs_m"]) == 2
    err = capsys.readouterr().err
    assert "--by sea.hs_m: not a matrix key" in err and "planner.height_m" in err


def test_the_wilson_interval_holds_its_proportion() -> None:
    """At k = n the upper end came out 1 - 1e-16 (104 of the k <= n < 300 cases missed k/n):
    an error bar below its point, which stopped the report of a cell fouled in every seed."""
    for n in range(1, 300):
        for k in range(n + 1):
            lo, hi = tables.wilson(k, n)
            assert 0.0 <= lo <= k / n <= hi <= 1.0, (k, n)
    assert tables.wilson(4, 4)[1] == 1.0 and tables.wilson(0, 4)[0] == 0.0
    assert tables.wilson(0, 4)[1] == pytest.approx(0.4899, abs=1e-4)  # 4 seeds, none fouled


def test_a_cell_that_fouled_in_every_seed_is_reported(failing_first, tmp_path: Path) -> None:
    path, _ = failing_first
    rows = read_results(path)
    for r in rows:  # every mission that ran fouled: P(fouled) = 1 in its cells
        if not r["error"]:
            r["time_fouled_s"] = 1.0
    fouled = tmp_path / "results.parquet"
    pq.write_table(pa.Table.from_pylist(rows, schema=pq.read_schema(path)), fouled)
    text = report.write_report(fouled, tmp_path / "report", by=[tables.R]).read_text()
    assert "| 0.46 | 2 | 0 | 1.00 [0.34, 1.00] |" in text
    assert (tmp_path / "report" / "fouling.png").stat().st_size > 10_000
