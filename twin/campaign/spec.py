"""Campaign specs: a base scenario, a matrix of scenario keys, seeds and a duration.

```toml
[campaign]
scenario = "sea-state-4"   # packaged name or path
duration_s = 20            # sim seconds per mission (at least one tick)
seeds = 2                  # seeds 1..N for every cell (or a list: [3, 7])

[set]                      # optional: keys set for every mission
"run.rate_hz" = 50

[matrix]                   # every combination of these is a cell
"sea.hs_m" = [0.5, 1.5]
"planner.method" = ["robust", "slack"]
```

A mission is one cell and one seed: the base scenario with ``--set`` overrides of the
``[set]`` table and the cell, exactly such a launch. Every mission is resolved (and so
validated) before anything runs; errors name the spec file and the key. The mission count
is checked before anything is built; two cells that are one mission are refused.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any

from twin.contract import scenario
from twin.contract.scenario import ScenarioError

_CAMPAIGN_KEYS = ("scenario", "duration_s", "seeds", "name")
_TABLES = ("campaign", "set", "matrix")
MAX_MISSIONS = 100_000
"""The most missions one campaign may have: ~100 core-days of 60 s missions, resolved in
minutes (a bigger study is several campaigns)."""
MAX_SPEC_BYTES = 1_000_000
"""The largest spec file read (bytes): the packaged ones are ~1 kB."""
_CAMPAIGN_OWNED = {
    "run.seed": "give the seeds as campaign.seeds (N, or a list such as [5, 6])",
    "run.duration_s": "give it as campaign.duration_s",
    "run.clock": "every mission runs in lockstep",
    "run.mode": "every mission runs in lockstep",  # run.clock's spelling before issue 24
}
"""Scenario keys the campaign sets for each mission: a [set] or [matrix] value of one would
be overwritten (a matrix of seeds would lose its cells), so it is refused, with advice."""


class SpecError(ValueError):
    """A campaign spec that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Mission:
    """One closed-loop run: its cell (matrix key -> value), seed and resolved scenario."""

    cell: dict[str, Any]
    seed: int
    scenario: scenario.Scenario

    @cached_property
    def key(self) -> str:
        """The resume key: the hash of the resolved scenario (seed and duration included)."""
        return self.scenario.resolved_digest


@dataclass(frozen=True)
class Spec:
    """A loaded campaign: name, base scenario name, duration, seeds, fixed sets, matrix and
    the file it came from (errors name it)."""

    name: str
    base: str
    duration_s: float
    seeds: tuple[int, ...]
    sets: dict[str, Any]
    matrix: dict[str, tuple[Any, ...]]
    path: str = "<spec>"

    @property
    def size(self) -> int:
        """The number of missions: cells times seeds."""
        return math.prod(map(len, self.matrix.values())) * len(self.seeds)

    def missions(self, advance: Callable[[int], object] = lambda n: None) -> list[Mission]:
        """Every cell times every seed, resolved and validated (SpecError names the key);
        ``advance(n)`` after each cell's n missions (a progress bar)."""
        base = self._with_sets()
        out = []
        seen: dict[str, dict[str, Any]] = {}
        for cell, sc in self._cells(base, {}, list(self.matrix)):
            timed = self._timed(sc)
            if (twin := seen.setdefault(timed.resolved_digest, cell)) is not cell:
                raise SpecError(
                    f"{self.path}: [matrix] the cells {_cell_text(twin)} and {_cell_text(cell)} "
                    "are one mission (the same resolved scenario): list each value once"
                )
            out += [Mission(cell, seed, timed.with_run(seed=seed)) for seed in self.seeds]
            advance(len(self.seeds))
        return out

    def _with_sets(self) -> scenario.Scenario:
        """The base scenario with the [set] keys, each checked on its own."""
        try:
            sc = scenario.load(self.base)
        except ScenarioError as exc:
            raise SpecError(f"{self.path}: campaign.scenario: {exc}") from None
        for key, value in self.sets.items():
            sc = self._override(sc, "[set]", key, value)
        return sc

    def _cells(
        self, sc: scenario.Scenario, cell: dict[str, Any], keys: list[str]
    ) -> Iterator[tuple[dict[str, Any], scenario.Scenario]]:
        """Every cell (itertools.product's order) and its scenario. A cell's first keys are
        resolved once for all the cells that share them: 2-4 scenario loads a cell, not one
        per key of [set] and [matrix] and one more."""
        if not keys:
            yield cell, sc
            return
        key, rest = keys[0], keys[1:]
        for value in self.matrix[key]:
            yield from self._cells(
                self._override(sc, "[matrix]", key, value), {**cell, key: value}, rest
            )

    def _override(
        self, sc: scenario.Scenario, table: str, key: str, value: Any
    ) -> scenario.Scenario:
        """``sc`` with ``key = value`` of the spec's ``table``; SpecError names the spec
        file and the key (the base scenario's file is not where the value was written)."""
        item = f"{key}={scenario.toml_value(value)}"
        try:
            return sc.with_overrides([item])
        except ScenarioError as exc:
            why = str(exc).removeprefix(f"--set {item}: ").removeprefix(f"{sc.path}: ")
            raise SpecError(f"{self.path}: {table} {_cell_text({key: value})}: {why}") from None

    def _timed(self, sc: scenario.Scenario) -> scenario.Scenario:
        """A cell's scenario with the campaign's duration in lockstep: at least one tick."""
        timed = sc.with_run(duration_s=self.duration_s, clock="lockstep")
        if timed.run.ticks < 1:
            raise SpecError(
                f"{self.path}: campaign.duration_s: {self.duration_s:g} s is 0 ticks at "
                f"{timed.run.rate_hz:g} Hz: a mission needs at least one ({timed.run.dt_s:g} s)"
            )
        return timed


def _cell_text(cell: dict[str, Any]) -> str:
    """``key = value, ...`` of a cell, in TOML (as in the spec)."""
    return ", ".join(f"{k} = {scenario.toml_value(v)}" for k, v in cell.items())


def _require(ok: bool, where: str, text: str) -> None:
    if not ok:
        raise SpecError(f"{where}: {text}")


def packaged() -> list[str]:
    """Names of the campaigns shipped with tethertwin (twin/campaign/packaged/)."""
    folder = resources.files("twin.campaign.packaged")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str | Path) -> Path:
    """A spec file's path: a packaged campaign's name, or the path given."""
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists() and str(name_or_path) in packaged():
        return Path(str(resources.files("twin.campaign.packaged") / f"{name_or_path}.toml"))
    return path


def load(path: str | Path) -> Spec:
    """Read and check a campaign spec, by path or packaged name (SpecError names the file
    and the key)."""
    path = resolve(path)
    try:
        size = path.stat().st_size
        _require(size <= MAX_SPEC_BYTES, str(path), f"{size} bytes, more than {MAX_SPEC_BYTES}")
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    return parse(data, str(path))


def parse(data: dict[str, Any], where: str = "<spec>") -> Spec:
    """Check parsed spec TOML; SpecError names ``where`` and the key."""
    for table in data:
        _require(table in _TABLES, f"{where}: [{table}]", f"unknown table (known: {_TABLES})")
    camp = data.get("campaign", {})
    _require(isinstance(camp, dict), where, "[campaign] must be a table")
    for key in camp:
        _require(key in _CAMPAIGN_KEYS, f"{where}: campaign.{key}", "unknown key")
    base = camp.get("scenario", "sea-state-4")
    _require(isinstance(base, str), f"{where}: campaign.scenario", "must be a name or path")
    duration = camp.get("duration_s", 60.0)
    _require(
        isinstance(duration, int | float) and not isinstance(duration, bool) and duration > 0,
        f"{where}: campaign.duration_s",
        f"must be a number of seconds > 0, got {duration!r}",
    )
    sets = data.get("set", {})
    _require(isinstance(sets, dict), where, "[set] must be a table of key = value")
    matrix = data.get("matrix", {})
    _require(isinstance(matrix, dict), where, "[matrix] must be a table of key = [values]")
    for key, values in matrix.items():
        _require(
            isinstance(values, list) and len(values) > 0,
            f"{where}: matrix.{key}",
            "must be a non-empty list of values",
        )
        _require(key not in sets, f"{where}: matrix.{key}", "also in [set]: give it once")
    for table, keys in (("set", sets), ("matrix", matrix)):
        for key in keys:
            advice = _CAMPAIGN_OWNED.get(key)
            _require(advice is None, f"{where}: {table}.{key}", f"the campaign's own: {advice}")
    seeds = camp.get("seeds", 1)
    count = _seed_count(seeds, f"{where}: campaign.seeds")
    cells = math.prod(len(v) for v in matrix.values())
    _require(
        cells * count <= MAX_MISSIONS,  # before anything is built
        where,
        f"{cells * count} missions (cells {cells} x seeds {count}): more than a campaign's "
        f"{MAX_MISSIONS}; split it into several",
    )
    name = str(camp.get("name", Path(where).stem))
    _require(
        name not in ("", ".", "..") and not set(name) & set("/\\\0"),
        f"{where}: campaign.name",
        f"must be one folder's name (it names campaigns/NAME), got {name!r:.80}",
    )
    return Spec(
        name=name,
        base=_relative_to(base, where),
        duration_s=float(duration),
        seeds=tuple(seeds) if isinstance(seeds, list) else tuple(range(1, count + 1)),
        sets=dict(sets),
        matrix={k: tuple(v) for k, v in matrix.items()},
        path=where,
    )


def _seed_count(value: Any, where: str) -> int:
    """How many seeds ``N`` (seeds 1..N) or a list of distinct integers gives."""
    if isinstance(value, list):
        ok = bool(value) and all(type(s) is int for s in value) and len(set(value)) == len(value)
        _require(ok, where, f"must be N or a list of distinct integers, got {value!r:.80}")
        return len(value)
    _require(type(value) is int and value >= 1, where, f"must be at least 1, got {value!r}")
    return value


def _relative_to(base: str, where: str) -> str:
    """A scenario path in a spec is relative to the spec's folder; a name stays a name."""
    if base.endswith(".toml") and not Path(base).is_absolute():
        return str(Path(where).parent / base)
    return base
