"""Campaign specs: a base scenario, a matrix of scenario keys, seeds and a duration.

```toml
[campaign]
scenario = "sea-state-4"   # packaged name or path
duration_s = 20            # sim seconds per mission
seeds = 2                  # seeds 1..N for every cell (or a list: [3, 7])

[set]                      # optional: keys set for every mission
"run.rate_hz" = 50

[matrix]                   # every combination of these is a cell
"sea.hs_m" = [0.5, 1.5]
"planner.method" = ["robust", "slack"]
```

A mission is one cell and one seed: the base scenario with ``--set`` overrides of the
``[set]`` table and the cell, exactly such a launch. Every mission is resolved (and so
validated) before anything runs; errors name the file and the key.
"""

from __future__ import annotations

import itertools
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from twin.runtime import scenario
from twin.runtime.scenario import ScenarioError

_CAMPAIGN_KEYS = ("scenario", "duration_s", "seeds", "name")
_TABLES = ("campaign", "set", "matrix")
MAX_MISSIONS = 1_000_000


class SpecError(ValueError):
    """A campaign spec that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Mission:
    """One closed-loop run: its cell (matrix key -> value), seed and resolved scenario."""

    cell: dict[str, Any]
    seed: int
    scenario: scenario.Scenario

    @property
    def key(self) -> str:
        """The resume key: the hash of the resolved scenario (seed and duration included)."""
        return self.scenario.resolved_digest


@dataclass(frozen=True)
class Spec:
    """A loaded campaign: name, base scenario name, duration, seeds, fixed sets, matrix."""

    name: str
    base: str
    duration_s: float
    seeds: tuple[int, ...]
    sets: dict[str, Any]
    matrix: dict[str, tuple[Any, ...]]

    def missions(self) -> list[Mission]:
        """Every cell times every seed, resolved and validated (SpecError names the key)."""
        try:
            base = scenario.load(self.base)
        except ScenarioError as exc:
            raise SpecError(f"campaign.scenario: {exc}") from None
        fixed = [_set_item(k, v) for k, v in self.sets.items()]
        out = []
        keys = list(self.matrix)
        for values in itertools.product(*self.matrix.values()):
            cell = dict(zip(keys, values, strict=True))
            items = fixed + [_set_item(k, v) for k, v in cell.items()]
            try:
                sc = base.with_overrides(items)
            except ScenarioError as exc:
                raise SpecError(f"{self.name}: {exc}") from None
            for seed in self.seeds:
                resolved = sc.with_run(seed=seed, duration_s=self.duration_s, mode="lockstep")
                out.append(Mission(cell=cell, seed=seed, scenario=resolved))
        return out


def _set_item(key: str, value: Any) -> str:
    """A ``--set`` item of a TOML value (written back as TOML, so it parses the same)."""
    return f"{key}={scenario.toml_value(value)}"


def _require(ok: bool, where: str, text: str) -> None:
    if not ok:
        raise SpecError(f"{where}: {text}")


def packaged() -> list[str]:
    """Names of the campaigns shipped with tethertwin (twin/campaigns/)."""
    folder = resources.files("twin.campaigns")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str | Path) -> Path:
    """A spec file's path: a packaged campaign's name, or the path given."""
    path = Path(name_or_path)
    if path.suffix != ".toml" and not path.exists() and str(name_or_path) in packaged():
        return Path(str(resources.files("twin.campaigns") / f"{name_or_path}.toml"))
    return path


def load(path: str | Path) -> Spec:
    """Read and check a campaign spec, by path or packaged name (SpecError names the file
    and the key)."""
    path = resolve(path)
    try:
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
    seeds = _seeds(camp.get("seeds", 1), f"{where}: campaign.seeds")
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
    cells = 1
    for values in matrix.values():
        cells *= len(values)
    _require(cells * len(seeds) <= MAX_MISSIONS, where, f"more than {MAX_MISSIONS} missions")
    name = camp.get("name", Path(where).stem)
    return Spec(
        name=str(name),
        base=_relative_to(base, where),
        duration_s=float(duration),
        seeds=seeds,
        sets=dict(sets),
        matrix={k: tuple(v) for k, v in matrix.items()},
    )


def _seeds(value: Any, where: str) -> tuple[int, ...]:
    """``N`` (seeds 1..N) or a list of distinct integers."""
    if isinstance(value, int) and not isinstance(value, bool):
        _require(value >= 1, where, f"must be at least 1, got {value}")
        return tuple(range(1, value + 1))
    ok = isinstance(value, list) and value and all(type(s) is int for s in value)
    _require(bool(ok) and len(set(value)) == len(value), where, "must be N or distinct integers")
    return tuple(value)


def _relative_to(base: str, where: str) -> str:
    """A scenario path in a spec is relative to the spec's folder; a name stays a name."""
    if base.endswith(".toml") and not Path(base).is_absolute():
        return str(Path(where).parent / base)
    return base
