"""The packaged tether-design campaign, reduced, through the real campaign runner (issue 26):
its rows carry the designer's figures, typed, null where a model is off; a cell that browns
out shows it; the report's design table and figures; a failed mission is counted and its
cell never flies.

The cells: AWG 18 and AWG 26 at 300 V, slack, Hs 3 m (the packaged matrix's corner where
the thin line browns out: its UAV sinks into the sea, 582 N at the UAV in 60 s measured),
each with the power model on and off; then a station 50 m up at r = 1.2, which needs 81.7 m
of the drum's 80 and fails as it starts, beside r = 0.46. 10 s missions, on one 2-worker
LocalCluster.
"""

from __future__ import annotations

import dataclasses
import logging
import math

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from dask.distributed import LocalCluster
from rich.console import Console

from twin.campaign import report, spec, tables
from twin.campaign.run import DESIGN_COLUMNS, read_results, run_campaign

DURATION_S = 10.0
GAUGE, VOLTS, POWER = "tether.power.gauge_awg", "tether.power.supply_v", "tether.power.enabled"
POWER_COLUMNS = {
    "min_v_uav_v",
    "brownout_s",
    "over_temperature_s",
    "max_conductor_temp_c",
    "line_loss_wh",
    "supply_wh",
    "converter_loss_wh",
    "line_uav_wh",
    "lam_kg_m",
}
"""The designer's columns of the power model: null when it is off."""


def _reduced(name: str, duration_s: float, **matrix: tuple) -> spec.Spec:
    """The packaged tether-design campaign with ``matrix``, one seed."""
    packaged = spec.load("tether-design")
    assert set(packaged.matrix) >= {GAUGE, VOLTS, tables.METHOD, tables.HS}
    assert 300.0 in packaged.matrix[VOLTS] and {18, 26} <= set(packaged.matrix[GAUGE])
    return dataclasses.replace(
        packaged, name=name, duration_s=duration_s, seeds=(1,), matrix=dict(matrix)
    )


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory: pytest.TempPathFactory) -> dict[str, pa.Table]:
    """The two reduced campaigns' results tables, on one 2-worker LocalCluster."""
    out = tmp_path_factory.mktemp("tether-campaign")
    specs = {
        "gauges": _reduced(
            "gauges",
            DURATION_S,
            **{GAUGE: (18, 26), VOLTS: (300.0,), POWER: (True, False)},
            **{tables.METHOD: ("slack",), tables.HS: (3.0,)},
        ),
        "failing": _reduced(
            "failing",
            2.0,
            **{GAUGE: (18,), "planner.offset_ratio": (1.2, 0.46), tables.HS: (1.0,)},
        ),
    }
    results = {}
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.CRITICAL,
    ) as cluster:
        for name, camp in specs.items():
            result = run_campaign(
                camp, out / name, scheduler=cluster.scheduler_address, console=Console(quiet=True)
            )
            assert result.run == camp.size and result.failed == (name == "failing"), name
            results[name] = pq.read_table(result.path)
    return results


def test_rows_carry_the_designers_figures_typed_and_null_where_off(campaigns) -> None:
    table = campaigns["gauges"]
    types = {f.name: f.type for f in table.schema}
    assert {k: types[k] for k in DESIGN_COLUMNS} == DESIGN_COLUMNS  # snap_count int64
    rows = table.to_pylist()
    assert len(rows) == 4 and not any(r["error"] for r in rows)
    for row in rows:
        where = (row[GAUGE], row[POWER])
        assert row["sim_time_s"] == pytest.approx(DURATION_S)
        for column in DESIGN_COLUMNS:
            value = row[column]
            if column in POWER_COLUMNS and not row[POWER]:
                assert value is None, (where, column)  # off: null, never NaN
                continue
            assert value is not None and not math.isnan(value), (where, column)
            assert value == math.inf or math.isfinite(value), (where, column)
        assert type(row["snap_count"]) is int
        assert row["safety_factor_min"] == min(row["safety_factor_a"], row["safety_factor_b"])
        assert row["fatigue_life_min_h"] == min(row["fatigue_life_h_a"], row["fatigue_life_h_b"])
        # 1500 N over the peak tension at each end
        assert row["safety_factor_a"] == pytest.approx(1500.0 / row["tension_a_max_n"])
        assert row["safety_factor_b"] == pytest.approx(1500.0 / row["tension_b_max_n"])
        assert row["fatigue_life_min_h"] > 0.0
    by = {(r[GAUGE], r[POWER]): r for r in rows}
    thin, thick = by[26, True], by[18, True]
    assert thin["brownout_s"] > 0.5 * DURATION_S  # the thin line cannot carry the hover
    assert thin["min_v_uav_v"] == pytest.approx(250.0)  # folded back to the converter's least
    assert thick["brownout_s"] == 0.0 and thick["min_v_uav_v"] > 280.0
    assert thin["line_loss_wh"] > thick["line_loss_wh"] > 0.0
    assert thick["lam_kg_m"] > thin["lam_kg_m"] > 0.0
    # Browned out, the UAV sinks: more tension than the same line unpowered (24.2 against
    # 16.1 N in 10 s measured; 582 N by 60 s).
    assert thin["tension_b_max_n"] > 1.25 * by[26, False]["tension_b_max_n"]
    assert thin["safety_factor_min"] < by[26, False]["safety_factor_min"]


def test_the_report_has_the_design_table_and_figures(campaigns, tmp_path) -> None:
    path = tmp_path / "results.parquet"
    pq.write_table(campaigns["gauges"], path)
    text = report.write_report(path, tmp_path / "report").read_text()
    assert "## Tether design" in text and "![](design.png)" in text
    assert "design_r.png" not in text  # no r in the matrix
    png = tmp_path / "report" / "design.png"
    assert png.stat().st_size > 20_000
    rows = read_results(path)
    design = tables.design_table(rows, tables.matrix_keys(rows))
    by = {(e["cell"][GAUGE], e["cell"][POWER]): e for e in design}
    assert by[26, True]["browned_out"] == 1 and not by[26, True]["flies"]
    assert by[18, True]["browned_out"] == 0
    assert by[18, True]["flies"] == (by[18, True]["safety_factor_min"] >= tables.SAFETY_FACTOR)
    assert math.isnan(by[18, False]["min_v_uav_v"])  # the power model off: no value
    # The cell's row in the design table (the last table with one per cell).
    line = [ln for ln in text.splitlines() if ln.startswith("| 26 | 300.0 | True |")][-1]
    assert "| 1 of 1 |" in line and line.endswith("| no |"), line  # browned out: no
    sf = f"{by[26, True]['safety_factor_min']:.1f}"
    assert "e+0" not in line and f"| {sf} / {sf} |" in line  # the safety factor, not 6e+01


def test_a_failed_mission_is_counted_and_its_cell_never_flies(campaigns, tmp_path) -> None:
    table = campaigns["failing"]
    rows = table.to_pylist()
    failed = [r for r in rows if r["error"]]
    assert len(failed) == 1 and "initial_length_m" in failed[0]["error"]
    assert all(failed[0][c] is None for c in DESIGN_COLUMNS)  # no figure, not a zero
    keys = tables.matrix_keys(rows)
    alone = {e["cell"]["planner.offset_ratio"]: e for e in tables.design_table(rows, keys)}
    assert (alone[0.46]["n"], alone[0.46]["failed"]) == (1, 0) and alone[0.46]["flies"]
    assert (alone[1.2]["n"], alone[1.2]["failed"]) == (0, 1) and not alone[1.2]["flies"]
    pooled = tables.design_table(rows, [GAUGE])
    assert [(e["n"], e["failed"], e["flies"]) for e in pooled] == [(1, 1, False)]
    path = tmp_path / "results.parquet"
    pq.write_table(table, path)
    text = report.write_report(path, tmp_path / "report", by=[GAUGE]).read_text()
    line = [ln for ln in text.splitlines() if ln.startswith("| 18 | 1 | **1** |")][-1]
    # The mission that ran flew (no brownout, SF ~50): the failed one keeps the cell out.
    assert "| 0 of 1 |" in line and line.endswith("| no |"), line
