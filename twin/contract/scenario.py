"""Scenario files: TOML, one table per model, validated with errors that name the bad key.

A scenario fixes everything a run depends on: the sea, drift and wind, the tether, winch and
UAV parameters, the planner's method, the run's rate, duration, seed and clock mode, and which
services are provided from outside. Packaged scenarios live in ``twin/scenarios/`` and are
named without their ``.toml``; any other file is given by path. Every table and key is
optional: a missing key takes the model's documented default. A file is at most
MAX_SCENARIO_BYTES of UTF-8 text (checked before it is read: TOML parsing of a huge value
takes minutes). The models' tables are defined with their models in ``twin/physics``, the
run's own in :mod:`twin.contract.run_tables`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from twin.contract.deprecated import deprecated
from twin.contract.run_tables import FaultsParams, RunParams, ServicesParams, SupervisionParams
from twin.physics.airframe import UavParams
from twin.physics.coupling import check_cutoff
from twin.physics.drum import WinchParams
from twin.physics.line_loads import FatigueParams
from twin.physics.power_line import PowerParams
from twin.physics.reference import PlannerParams
from twin.physics.sea import DriftParams, SeaParams
from twin.physics.tether import TetherParams
from twin.physics.tether_drag import WindProfile
from twin.physics.wind import WindParams, mean_profile

RENAMED = {("run", "mode"): "clock"}
"""(table, old key) -> the key's name now: the old one is read, with a deprecation line, for
one release (issue 24: one word per meaning)."""


MAX_SCENARIO_BYTES = 1_000_000
"""The largest scenario accepted (bytes): the packaged ones are ~2 kB."""
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
"""A scenario's name: it becomes part of recording file names."""


class ScenarioError(ValueError):
    """A scenario that cannot be used; the message names the file and the key."""


SECTIONS: dict[str, type] = {
    "run": RunParams,
    "sea": SeaParams,
    "drift": DriftParams,
    "wind": WindParams,
    "tether": TetherParams,
    "tether.power": PowerParams,
    "tether.fatigue": FatigueParams,
    "winch": WinchParams,
    "uav": UavParams,
    "planner": PlannerParams,
    "services": ServicesParams,
    "supervision": SupervisionParams,
    "faults": FaultsParams,
}
"""TOML table name -> parameter dataclass. A dotted name is a sub-table (``[tether.power]``),
held by the scenario as ``tether_power``; it is left out of the resolved file and digest
while it is at its defaults, so adding one changes no earlier scenario's."""


def attr(section: str) -> str:
    """The :class:`Scenario` attribute of a SECTIONS table: ``tether.power`` -> ``tether_power``."""
    return section.replace(".", "_")


def _at_default(section: str, value: Any) -> bool:
    """A sub-table left at its defaults (not written into resolved files or digests)."""
    return "." in section and value == SECTIONS[section]()


DIGEST_SINCE = "3f3f8a5"
"""The commit whose resolved digests are kept: the campaign results written since resume."""
_DIGEST_NEW_KEYS: dict[tuple[str, str], Any] = {("tether", "breaking_strength_n"): None}
"""(table, key) -> default of a key added to a table after DIGEST_SINCE: left out of the
digest while at that default (as a new sub-table at its defaults is), so adding it changes
no earlier scenario's digest. A key given a value is hashed, and its missions are new."""
_DIGEST_SPELLINGS: dict[tuple[str, str], str] = {("run", "clock"): "mode"}
"""(table, key) -> the name a key renamed after DIGEST_SINCE is hashed under (its first):
a rename changes no digest (issue 24's run.mode -> run.clock)."""


def _digest_values(section: str, value: Any) -> dict[str, Any]:
    """A table's values as the resolved digest hashes them (:data:`_DIGEST_NEW_KEYS` at their
    defaults left out, :data:`_DIGEST_SPELLINGS` under their first names)."""
    values = dataclasses.asdict(value)
    for (table, key), default in _DIGEST_NEW_KEYS.items():
        if table == section and key in values and values[key] == default:
            del values[key]
    for (table, key), first in _DIGEST_SPELLINGS.items():
        if table == section and key in values:
            values[first] = values.pop(key)
    return values


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario. ``text`` is the file as read (recorded with each run)."""

    name: str
    path: str
    text: str
    run: RunParams = field(default_factory=RunParams)
    sea: SeaParams = field(default_factory=SeaParams)
    drift: DriftParams = field(default_factory=DriftParams)
    wind: WindParams = field(default_factory=WindParams)
    tether: TetherParams = field(default_factory=TetherParams)
    tether_power: PowerParams = field(default_factory=PowerParams)
    tether_fatigue: FatigueParams = field(default_factory=FatigueParams)
    winch: WinchParams = field(default_factory=WinchParams)
    uav: UavParams = field(default_factory=UavParams)
    planner: PlannerParams = field(default_factory=PlannerParams)
    services: ServicesParams = field(default_factory=ServicesParams)
    supervision: SupervisionParams = field(default_factory=SupervisionParams)
    faults: FaultsParams = field(default_factory=FaultsParams)
    #: The ``--set KEY=VALUE`` overrides applied (``text`` is then the resolved file).
    overrides: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        # A check across tables (each table checks its own keys): the UAV's coupling filter
        # runs at the tick rate.
        if cutoff := self.tether.uav_coupling_hz:
            try:
                check_cutoff(cutoff, self.run.dt_s, "tether.coupling_cutoff_hz")
            except ValueError as exc:
                raise ScenarioError(f"{self.path}: {exc} (or 0: off)") from None
        if self.tether_fatigue.enabled:
            try:
                self.tether_fatigue.curve(self.tether.breaking_strength_n)
            except ValueError as exc:
                raise ScenarioError(f"{self.path}: [tether.fatigue] {exc}") from None

    @property
    def station_height_m(self) -> float:
        """The UAV's station above the mean sea surface (m): where the wind is evaluated."""
        return self.tether.freeboard_m + self.planner.height_m

    def mean_wind(self) -> WindProfile:
        """The mean wind at the station height (world, m/s; sheared over height): the
        tether's and the UAV's wind before any ``env/wind``."""
        return mean_profile(self.wind, self.station_height_m)

    def with_changes(self, section: str, **changes: Any) -> Scenario:
        """A copy with keys of one scalar table overridden (None: kept), validated."""
        changes = {k: v for k, v in changes.items() if v is not None}
        table = {**dataclasses.asdict(getattr(self, attr(section))), **changes}
        return dataclasses.replace(
            self, **{attr(section): _build(SECTIONS[section], table, self.path, section)}
        )

    def with_run(self, **changes: Any) -> Scenario:
        """A copy with run parameters overridden (from the command line), validated."""
        return self.with_changes("run", **changes)

    def with_external(self, names: list[str]) -> Scenario:
        """A copy with more services marked external."""
        merged = tuple(dict.fromkeys([*self.services.external, *names]))
        services = _build(ServicesParams, {"external": list(merged)}, self.path, "services")
        return dataclasses.replace(self, services=services)

    @property
    def digest(self) -> str:
        """Short hash of the file's text: two runs with the same digest read the same file."""
        return hashlib.sha256(self.text.encode()).hexdigest()[:12]

    @property
    def resolved_digest(self) -> str:
        """Hash of every parameter's value, defaults included: two scenarios with the same
        one run the same mission, however their files were written (campaign resume key).
        Keys and sub-tables added since :data:`DIGEST_SINCE`, at their defaults, are left
        out, and renamed keys hashed under their first names: those commits' digests stand
        (a campaign's results resume)."""
        values = {
            name: _digest_values(name, v)
            for name in SECTIONS
            if not _at_default(name, v := getattr(self, attr(name)))
        }
        text = json.dumps(values, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def resolved_text(self) -> str:
        """Every parameter's value, defaults and command-line overrides included, as scenario
        TOML: what every process of a run loads (:func:`write_resolved`). Loading it gives
        this scenario's :attr:`resolved_digest`. A value of None (a model's "derive it") is
        left out: TOML has no null, and it is the default."""
        raw: dict[str, Any] = {"name": self.name}
        for section in SECTIONS:
            value = getattr(self, attr(section))
            if _at_default(section, value):
                continue
            values = {k: v for k, v in dataclasses.asdict(value).items() if v is not None}
            parent, _, sub = section.partition(".")
            if sub:
                raw[parent][sub] = values  # an inline table in its parent's
            else:
                raw[section] = values
        if self.tether_power.lambda_from_build:  # derived: giving them is an error
            for key in _BUILD_KEYS:
                raw["tether"].pop(key, None)
        # json.dumps: a path with a newline must not end the comment
        return f"# {json.dumps(self.path)} resolved: every key as this run uses it\n{dumps(raw)}"

    def with_overrides(self, sets: list[str] | tuple[str, ...]) -> Scenario:
        """A copy with ``--set KEY=VALUE`` overrides applied, validated like the file.

        KEY is ``table.key`` (``sea.hs_m``, ``planner.method``); VALUE is a TOML value
        (``1.5``, ``true``, ``[1, 2]``, ``"slack"``), or else taken as a bare string
        (``slack``). The result's ``text`` is the resolved file (what a launch hands its
        children). ScenarioError names the ``--set`` item and the key.
        """
        if not sets:
            return self
        raw = _parse_toml(self.text, self.path)
        _read_renamed(raw, self.path)  # the file's run.mode and a --set run.clock are one key
        for item in sets:
            raw = apply_overrides(raw, [item])
            try:
                loads(dumps(raw), self.path, self.name)
            except ScenarioError as exc:
                raise ScenarioError(f"--set {item}: {exc}") from None
        raw.setdefault("name", self.name)
        resolved = loads(dumps(raw), self.path, self.name)
        return dataclasses.replace(resolved, overrides=(*self.overrides, *sets))


def write_resolved(sc: Scenario, path: str | Path) -> str:
    """Write :meth:`Scenario.resolved_text` to ``path`` (a file); return the path as text.

    The launcher writes it once and hands it to every child as ``--scenario``, so they all run
    the same mission without re-applying ``--rate-hz``, ``--seed`` or ``--clock``."""
    Path(path).write_text(sc.resolved_text(), encoding="utf-8")
    return str(path)


def _parse_set(item: str) -> tuple[str, str, Any]:
    """``table.key=VALUE`` -> (table, key, value); ScenarioError for a malformed item."""
    key, sep, text = item.partition("=")
    table, dot, name = key.strip().rpartition(".")
    if not sep or not dot or not table or not name:
        raise ScenarioError(f"--set {item!r}: expected TABLE.KEY=VALUE, e.g. sea.hs_m=1.5")
    if table not in SECTIONS:
        raise ScenarioError(f"--set {item}: unknown table {table!r} (known: {', '.join(SECTIONS)})")
    try:
        value = tomllib.loads(f"v = {text.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = text.strip()  # a bare word: planner.method=slack
    return table, name, value


def apply_overrides(raw: dict[str, Any], sets: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """A copy of parsed scenario TOML ``raw`` with ``table.key=VALUE`` items set (not yet
    validated: :func:`loads` of :func:`dumps` of the result does that)."""
    out = {k: _copy_table(v) if isinstance(v, dict) else v for k, v in raw.items()}
    for item in sets:
        table, name, value = _parse_set(item)
        if (new := RENAMED.get((table, name))) is not None:
            deprecated(f"{table}.{name}", f"{table}.{new}")
            name = new
        section = out
        for part in table.split("."):  # tether.power: the sub-table of [tether]
            section = section.setdefault(part, {})
            if not isinstance(section, dict):
                raise ScenarioError(f"--set {item}: {table} is not a table in the scenario")
        section[name] = value
    return out


def _copy_table(table: dict[str, Any]) -> dict[str, Any]:
    """A copy of a parsed table and its sub-tables (``--set`` must not edit the original)."""
    return {k: _copy_table(v) if isinstance(v, dict) else v for k, v in table.items()}


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def toml_value(value: Any) -> str:
    """A value in TOML syntax (scalars, arrays, inline tables)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)  # round-trips exactly; non-finite floats never validate
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(map(toml_value, value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise ScenarioError(f"cannot write {type(value).__name__} {value!r} as TOML")


def dumps(raw: dict[str, Any]) -> str:
    """Scenario TOML text of parsed ``raw`` (top-level keys, then one [table] each)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in raw.items() if not isinstance(v, dict)]
    for table, values in raw.items():
        if isinstance(values, dict):
            lines += ["", f"[{table}]"]
            lines += [f"{_toml_key(k)} = {toml_value(v)}" for k, v in values.items()]
    return "\n".join(lines) + "\n"


def _parse_toml(text: str, path: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not valid TOML: arrays or tables nested too deep") from None


def packaged() -> list[str]:
    """Names of the scenarios shipped with tethertwin."""
    folder = resources.files("twin.scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def resolve(name_or_path: str) -> Path:
    """Path of a packaged scenario name, or the given file path."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.exists():
            raise ScenarioError(f"scenario file {path} does not exist")
        if not path.is_file():
            raise ScenarioError(f"scenario file {path} is not a regular file")
        return path
    candidate = resources.files("twin.scenarios") / f"{name_or_path}.toml"
    if not candidate.is_file():
        raise ScenarioError(
            f"no scenario named {name_or_path!r}; packaged: {', '.join(packaged())} "
            "(or give a path to a .toml file)"
        )
    return Path(str(candidate))


def load(name_or_path: str = "sea-state-4") -> Scenario:
    """Load and validate a scenario by packaged name or path."""
    path = resolve(name_or_path)
    try:
        size = path.stat().st_size
        if size > MAX_SCENARIO_BYTES:
            raise ScenarioError(
                f"{path}: {size} bytes, more than a scenario's {MAX_SCENARIO_BYTES} bytes"
            )
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not UTF-8 text (byte {exc.start}): not a TOML file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read: {exc.strerror}") from None
    return loads(text, str(path), name=path.stem)


def loads(text: str, path: str = "<string>", name: str = "custom") -> Scenario:
    """Parse and validate scenario TOML text; errors name ``path`` and the key."""
    if len(text) > MAX_SCENARIO_BYTES:
        raise ScenarioError(f"{path}: more than a scenario's {MAX_SCENARIO_BYTES} bytes")
    data = _parse_toml(text, path)
    _read_renamed(data, path)
    built: dict[str, Any] = {}
    for section, table in _tables(data, path):
        built[attr(section)] = _build(SECTIONS[section], table, path, section)
    if (power := built.get("tether_power")) is not None and power.lambda_from_build:
        given = [k for k in _BUILD_KEYS if k in data.get("tether", {})]
        if given:
            raise ScenarioError(
                f"{path}: tether.{given[0]}: given, and also derived by "
                "tether.power.lambda_from_build = true: give one"
            )
        line = power.build()
        built["tether"] = dataclasses.replace(
            built.get("tether", TetherParams()),
            lam_kg_m=line.mass_kg_per_m,
            diameter_m=line.outer_diameter_m,
        )
    scenario_name = data.get("name", name)
    if "name" in data and not (isinstance(scenario_name, str) and _NAME.fullmatch(scenario_name)):
        raise ScenarioError(
            f"{path}: name must be 1-64 letters, digits, '.', '_' or '-' (it names the "
            f"recording files), got {scenario_name!r:.80}"
        )
    return Scenario(name=scenario_name, path=path, text=text, **built)


_BUILD_KEYS = ("lam_kg_m", "diameter_m")
"""The tether's keys that ``tether.power.lambda_from_build`` derives."""


def _read_renamed(data: dict[str, Any], path: str) -> None:
    """Move each :data:`RENAMED` key of parsed TOML to its name now, with the deprecation line."""
    for (table, old), new in RENAMED.items():
        values = data.get(table)
        if not (isinstance(values, dict) and old in values):
            continue
        if new in values:
            raise ScenarioError(f"{path}: {table}.{old} and {table}.{new} are one key: give {new}")
        deprecated(f"{table}.{old}", f"{table}.{new}")
        values[new] = values.pop(old)


def _tables(data: dict[str, Any], path: str) -> list[tuple[str, dict[str, Any]]]:
    """The (SECTIONS name, table) pairs of parsed TOML, sub-tables split off their parent."""
    out = []
    for section, table in data.items():
        if section == "name":
            continue
        if section not in SECTIONS or "." in section:
            raise ScenarioError(f"{path}: unknown table [{section}] (known: {', '.join(SECTIONS)})")
        if not isinstance(table, dict):
            raise ScenarioError(f"{path}: {section} must be a table, like [{section}]")
        own = {}
        for key, value in table.items():
            sub = f"{section}.{key}"
            if sub in SECTIONS:
                if not isinstance(value, dict):
                    raise ScenarioError(f"{path}: {sub} must be a table, like [{sub}]")
                out.append((sub, value))
            else:
                own[key] = value
        out.append((section, own))
    return out


def _build(cls: type, table: dict[str, Any], path: str, section: str) -> Any:
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    values = {}
    for key, value in table.items():
        if key not in hints:
            raise ScenarioError(f"{path}: {section}.{key}: unknown key (known: {', '.join(names)})")
        values[key] = _coerce(value, hints[key], f"{path}: {section}.{key}")
    obj = cls(**values)
    try:
        obj.validate()
    except ValueError as exc:
        raise ScenarioError(f"{path}: [{section}] {exc}") from None
    return obj


def _coerce(value: Any, hint: Any, where: str) -> Any:
    """Check a TOML value against a field's type; ints are accepted for floats."""
    options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    options = tuple(o for o in options if o is not type(None))
    for option in options:
        origin = typing.get_origin(option)
        if option is bool and isinstance(value, bool):
            return value
        if option is int and isinstance(value, int) and not isinstance(value, bool):
            return value
        if option is float and isinstance(value, int | float) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise ScenarioError(f"{where}: must be finite, got {value!r}")
            return float(value)
        if option is str and isinstance(value, str):
            return value
        if origin in (tuple, list) and isinstance(value, list):
            item = typing.get_args(option)[0]
            return tuple(_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    wanted = " or ".join(getattr(o, "__name__", str(o)) for o in options)
    raise ScenarioError(f"{where}: expected {wanted}, got {type(value).__name__} {value!r}")
