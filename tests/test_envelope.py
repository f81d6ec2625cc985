"""Issue 22's flight envelope, reduced: the headwind cells of the packaged wind sweep that
stopped the twin, flown with each tether plant through the real campaign runner.

The cells: Beaufort 5 blowing from the UAV toward the boat at r = 0.6, where the line is
blown back over the boat and leaves the winch at ~2 N (before the quasi-static plant's
fallback chain, commit ac4b1bb, its shot failed at 5.62 s of this mission: `tether drag did
not converge from either end`, and the mission was a failed row); and the Beaufort 7
headwind at r = 0.3, where the line back-drives the winch drum. Hs 3 m, robust, the sea
built up over 10 s as in twin/campaign/packaged/wind-sweep.toml; 6 s each: 4 missions, 14 s on this
2-core machine idle, 56 s beside a 2-worker campaign (most of it the quasi-static mission on
the chain, ~20 ms a tick idle).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import tomllib
from importlib import resources
from pathlib import Path

import pytest
from dask.distributed import LocalCluster
from rich.console import Console

from twin.campaign import spec
from twin.campaign.run import read_results, run_campaign

HEADWIND = math.pi  # wind.direction_rad: from the UAV toward the boat
DURATION_S = 6.0
PLANTS = ("quasi-static", "dynamic")
CELLS = {"fold": {"wind.beaufort": 5, "r": 0.6}, "overload": {"wind.beaufort": 7, "r": 0.3}}
OPTIONAL = {"outside_model_from_s"}
"""Figures that are None (NaN in a row) by design: the quasi-static line never met the sea,
or the dynamic plant (it rests the line on the sea)."""


def _cell(name: str) -> spec.Spec:
    """The packaged wind sweep reduced to one headwind cell at Hs 3 m, both plants."""
    sweep = spec.load("wind-sweep")
    cell = CELLS[name]
    matrix = {
        "tether.model": PLANTS,
        "wind.direction_rad": (HEADWIND,),
        "wind.beaufort": (cell["wind.beaufort"],),
        "sea.hs_m": (3.0,),
        "planner.offset_ratio": (cell["r"],),
    }
    assert set(matrix) - {"tether.model"} == set(sweep.matrix)  # the sweep's own keys
    assert HEADWIND in sweep.matrix["wind.direction_rad"]
    return dataclasses.replace(sweep, name=f"envelope-{name}", duration_s=DURATION_S,
                               matrix=matrix)  # fmt: skip


@pytest.fixture(scope="module")
def rows(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], dict]:
    """Each (cell, plant)'s row: both cells' campaigns on one 2-worker LocalCluster (its
    workers load numba once), each through ``run_campaign`` as ``twin campaign`` runs it."""
    out = tmp_path_factory.mktemp("envelope")
    got: dict[tuple[str, str], dict] = {}
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        silence_logs=logging.CRITICAL,  # as run_campaign's own cluster
    ) as cluster:
        for name in CELLS:
            camp = _cell(name)
            result = run_campaign(
                camp, out / name, scheduler=cluster.scheduler_address, console=Console(quiet=True)
            )
            assert (result.run, result.skipped) == (len(PLANTS), 0), name
            for row in read_results(result.path):
                got[name, row["tether.model"]] = row
    return got


def test_the_headwind_cells_that_stopped_the_twin_fly_with_each_plant(rows) -> None:
    assert sorted(rows) == sorted((c, p) for c in CELLS for p in PLANTS)
    failed = {key: row["error"] for key, row in rows.items() if row["error"]}
    assert not failed, failed
    for key, row in rows.items():
        assert row["sim_time_s"] == pytest.approx(DURATION_S), key
        bad = [
            k
            for k, v in row.items()
            if isinstance(v, float) and k not in OPTIONAL and not math.isfinite(v)
        ]
        assert not bad, (key, bad)
        assert row["tension_b_max_n"] > 0.0 and row["tension_a_max_n"] > 0.0, key
        # Outside the quasi-static model (its sea is air) from its first fouling on, and only
        # then; the dynamic plant rests the line on the sea and is never outside.
        fouled_qs = row["tether.model"] == "quasi-static" and row["time_fouled_s"] > 0.0
        assert math.isfinite(row["outside_model_from_s"]) == fouled_qs, key
        if fouled_qs:
            assert 0.0 <= row["outside_model_from_s"] <= DURATION_S


def test_the_quasi_static_fallback_chain_carries_the_fold(rows) -> None:
    fold = rows["fold", "quasi-static"]
    # The line leaves the winch at under the shot's 1 N threshold: the chain answers for
    # most of the mission (5.1 s of 6 measured), and flies it.
    assert fold["time_tether_chain_s"] > 0.5 * DURATION_S
    assert fold["tension_a_max_n"] < 5.0  # N: the headwind unloads the line at the winch
    assert rows["overload", "quasi-static"]["time_tether_chain_s"] == 0.0  # a taut line: shot
    # The Beaufort 7 headwind back-drives the drum (0.24 s quasi-static, 0.12 s dynamic).
    for plant in PLANTS:
        assert rows["overload", plant]["time_winch_overload_s"] > 0.0, plant


@pytest.mark.parametrize("name", ["wind-sweep", "headwind"])
def test_each_dynamic_spec_is_its_quasi_static_spec_with_the_dynamic_plant(name: str) -> None:
    """The packaged *-dynamic specs are their quasi-static spec plus tether.model alone."""
    folder = resources.files("twin.campaign.packaged")

    def data(stem: str) -> dict:
        return tomllib.loads(Path(str(folder / f"{stem}.toml")).read_text())

    quasi, dynamic = data(name), data(f"{name}-dynamic")
    assert dynamic["set"].pop("tether.model") == "dynamic"
    assert "tether.model" not in quasi["set"]
    assert dynamic["campaign"].pop("name") == f"{name}-dynamic"
    quasi["campaign"].pop("name")
    assert dynamic == quasi
    assert spec.load(name).size == spec.load(f"{name}-dynamic").size
