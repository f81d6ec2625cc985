"""Scenario files: every key validated, every error names the file and the key."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.support.paths import ROOT
from twin.contract import scenario

DOC = ROOT / "docs" / "scenarios.md"


@pytest.mark.parametrize(
    "text,fragment",
    [
        ("[sea]\nhs_mm = 2.0\n", "sea.hs_mm: unknown key"),
        ("[seas]\nhs_m = 2.0\n", "unknown table [seas]"),
        ('[sea]\nhs_m = "two"\n', "sea.hs_m: expected float"),
        ("[sea]\nhs_m = 99.0\n", "hs_m"),
        ("[run]\nrate_hz = 0.0\n", "rate_hz"),
        ('[run]\nclock = "fast"\n', "clock"),
        ("[run]\nseed = 1.5\n", "run.seed: expected int"),
        ("[winch]\nmax_speed_mps = true\n", "winch.max_speed_mps: expected float"),
        ('[services]\nexternal = ["radar"]\n', "unknown service 'radar'"),
        ('[planner]\nmethod = "best"\n', "method"),
        ("[tether]\nea_n = -1.0\n", "ea_n"),
        ("sea = 3\n", "sea must be a table"),
        ("[sea\n", "not valid TOML"),
    ],
)
def test_errors_name_the_key(text: str, fragment: str) -> None:
    with pytest.raises(scenario.ScenarioError, match=r"custom\.toml") as info:
        scenario.loads(text, "custom.toml")
    assert fragment in str(info.value)


def test_packaged_and_overrides() -> None:
    assert set(scenario.packaged()) >= {"sea-state-4", "calm", "slow-winch"}
    sc = scenario.load("sea-state-4")
    assert sc.planner.offset_ratio == 0.46 and sc.run.rate_hz == 50.0
    fast = sc.with_run(duration_s=12.0, seed=None)
    assert fast.run.duration_s == 12.0 and fast.run.seed == sc.run.seed
    with pytest.raises(scenario.ScenarioError, match="duration_s"):
        sc.with_run(duration_s=-1.0)
    assert sc.with_external(["uav"]).services.external == ("uav",)
    with pytest.raises(scenario.ScenarioError, match="no scenario named"):
        scenario.load("sea-state-9")


def test_docs_list_every_key() -> None:
    text = DOC.read_text()
    for section, cls in scenario.SECTIONS.items():
        assert f"[{section}]" in text, section
        for f in dataclasses.fields(cls):
            assert f"`{f.name}`" in text, f"docs/scenarios.md misses {section}.{f.name}"


@settings(max_examples=300, deadline=None)
@given(
    st.dictionaries(
        st.sampled_from(list(scenario.SECTIONS)),
        st.dictionaries(
            st.text(min_size=1, max_size=12),
            st.one_of(st.floats(), st.integers(), st.booleans(), st.text(max_size=5)),
            max_size=4,
        ),
        max_size=3,
    )
)
def test_fuzzed_scenarios_load_or_fail_clearly(tables: dict) -> None:
    lines = []
    for section, table in tables.items():
        lines.append(f"[{section}]")
        for key, value in table.items():
            if isinstance(value, bool):
                literal = "true" if value else "false"
            elif isinstance(value, str):
                literal = '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
            elif isinstance(value, float) and value != value:
                literal = "nan"
            elif isinstance(value, float) and value in (float("inf"), float("-inf")):
                literal = "inf" if value > 0 else "-inf"
            else:
                literal = repr(value)
            lines.append(f'"{key}" = {literal}')
    try:
        scenario.loads("\n".join(lines), "fuzz.toml")
    except scenario.ScenarioError as exc:
        assert "fuzz.toml" in str(exc)


@pytest.mark.parametrize(
    ("entry", "why"),
    [
        ("x kill winch", "must be numbers"),
        ("60 explode winch", "kind must be one of"),
        ("60 kill boat", "target must be one of"),
        ("60 flood boat/state", "flood a data key"),
        ("60 stop uav -1", "stop seconds"),
        ("60 hang recorder", "only a service"),
        ("nan kill winch", "at_s"),
        ("60 kill", "AT_S KIND TARGET"),
    ],
)
def test_bad_drills_are_refused_by_entry(entry: str, why: str) -> None:
    with pytest.raises(scenario.ScenarioError, match=why):
        scenario.loads(f"[faults]\nschedule = [{entry!r}]\n")


def test_drills_come_in_time_order() -> None:
    entries = '"120 stop uav", "60 kill winch", "90 flood uav/state 5"'
    sc = scenario.loads(f"[faults]\nschedule = [{entries}]\n")
    assert [(d.at_s, d.kind, d.target, d.arg) for d in sc.faults.drills] == [
        (60.0, "kill", "winch", 1000.0),
        (90.0, "flood", "uav/state", 5.0),
        (120.0, "stop", "uav", 3.0),
    ]


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (b"\xff\xfe[run]\n", "not UTF-8 text (byte 0)"),
        (b"x = " + b"[" * 100_000 + b"]" * 100_000, "nested too deep"),
        (b'name = "' + b"x" * scenario.MAX_SCENARIO_BYTES + b'"', "more than a scenario's"),
        (b'name = "../../etc/cron.d/x"', "name must be 1-64 letters"),
        (b"name = 3", "name must be 1-64 letters"),
    ],
)
def test_hostile_files_are_refused_clearly(content: bytes, fragment: str, tmp_path: Path) -> None:
    path = tmp_path / "hostile.toml"
    path.write_bytes(content)
    with pytest.raises(scenario.ScenarioError, match=r"hostile\.toml") as info:
        scenario.load(str(path))
    assert fragment in str(info.value)


def test_text_beyond_the_size_limit_is_refused_unparsed() -> None:
    with pytest.raises(scenario.ScenarioError, match="more than a scenario's"):
        scenario.loads("#" * (scenario.MAX_SCENARIO_BYTES + 1))


def test_a_directory_is_no_scenario(tmp_path: Path) -> None:
    with pytest.raises(scenario.ScenarioError, match="is not a regular file"):
        scenario.load(str(tmp_path))
