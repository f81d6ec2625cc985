"""One set of shared options and one word per meaning (issue 24): ``--connect``,
``--twin-id`` and ``--secure`` say the same in every parser; ``--zenoh-mode``, ``--clock``,
``--rate-hz``, ``--speed``, ``twin viewer --show`` and ``run.clock`` are the spellings, and
the old ones still work for one release with exactly one deprecation line."""

from __future__ import annotations

import argparse
import re
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.support.cli import twin_cmd
from tests.support.paths import ROOT
from twin.commands import main as cli
from twin.contract import deprecated, run_tables, scenario, topology
from twin.service import options
from twin.services import recorder

OLD = re.compile(r"(?<![\w-])(--rate|--mode|--lockstep|--realtime)(?![\w-])")
"""An old spelling in a help text (``--rate-hz`` and ``--clock realtime`` are not)."""
#: Options of the same spelling with another meaning, left alone: replay sends to a Rerun
#: viewer's URL; secure init writes an ACL for a twin-id pattern (``*``).
OTHER_MEANING = {("twin replay", "--connect"), ("twin secure init", "--twin-id")}


@pytest.fixture(autouse=True)
def _fresh() -> None:
    """Each test hears every deprecation line anew (they are said once per process)."""
    deprecated.SAID.clear()


def parsers() -> Iterator[argparse.ArgumentParser]:
    """Every parser of the twin: the ``twin`` command's (sub-commands included) and each
    service process's."""
    stack = [cli.parser()]
    while stack:
        p = stack.pop()
        yield p
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                stack.extend(action.choices.values())
    for name in topology.SERVICES:
        yield options.parser(name)
    yield recorder.build_parser()


def kit_parser() -> argparse.ArgumentParser:
    """The provider kit's template options (a package apart: kit/src is on pytest's path)."""
    from tethertwin_msgs import provider

    p = argparse.ArgumentParser(prog="provider uav")
    provider.arguments(p, "uav")
    return p


def command(name: str) -> argparse.ArgumentParser:
    """The parser of ``twin NAME``."""
    top = cli.parser(name)
    (subs,) = (a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    return subs.choices[name]


def option(p: argparse.ArgumentParser, name: str) -> argparse.Action | None:
    return p._option_string_actions.get(name)


def test_the_shared_options_say_the_same_everywhere() -> None:
    helps = {
        "--connect": set(options.CONNECT_HELP.values()),
        "--listen": {options.LISTEN_HELP},
        "--twin-id": {options.TWIN_ID_HELP % h for h in ("'default'", "the recorded one")},
        "--secure": {options.SECURE_HELP},
    }
    seen = {name: 0 for name in helps}
    for p in parsers():
        for name, allowed in helps.items():
            action = option(p, name)
            if action is None or (p.prog, name) in OTHER_MEANING:
                continue
            if name == "--listen" and p.prog.startswith("twin service"):
                continue  # a service's own: the endpoint a peer listens on
            seen[name] += 1
            assert action.help in allowed, (p.prog, name, action.help)
            if name == "--twin-id" and action.default is not None:
                assert action.default == "default", p.prog
    # launch, play, check, foxglove, mavlink, viewer, the four services and the recorder
    # (play has no --secure)
    assert seen["--connect"] >= 11 and seen["--twin-id"] >= 11 and seen["--secure"] >= 10, seen
    kit = kit_parser()
    assert option(kit, "--connect").help == options.CONNECT_HELP[options.JOIN]
    assert option(kit, "--twin-id").help == options.TWIN_ID_HELP % "'default'"


def test_help_shows_the_new_spellings_only() -> None:
    for p in [*parsers(), kit_parser()]:
        text = p.format_help()
        assert not OLD.search(text), (p.prog, OLD.search(text))
    launch = option(command("launch"), "--clock")
    assert launch is not None and launch.choices == run_tables.CLOCKS
    viewer = command("viewer").format_help()
    assert "--show spawn|web|URL" in viewer


def sub(*argv: str) -> argparse.Namespace:
    return cli.parser(argv[0]).parse_args(list(argv))


#: (argv with the old spelling, the same with the new one, the attribute they set, the line)
RENAMED = [
    (("launch", "--lockstep"), ("launch", "--clock", "lockstep"), "clock", "--clock lockstep"),
    (("launch", "--realtime"), ("launch", "--clock", "realtime"), "clock", "--clock realtime"),
    (("launch", "--rate", "25"), ("launch", "--rate-hz", "25"), "rate_hz", "--rate-hz"),
    (("play", "f.mcap", "--rate", "0"), ("play", "f.mcap", "--speed", "0"), "speed", "--speed"),
    (("viewer", "--mode", "web"), ("viewer", "--show", "web"), "show", "--show"),
    (
        ("mavlink", "--mavlink", "udpin:0.0.0.0:14550", "--rate", "20"),
        ("mavlink", "--mavlink", "udpin:0.0.0.0:14550", "--rate-hz", "20"),
        "rate_hz",
        "--rate-hz",
    ),
]


@pytest.mark.parametrize(("old", "new", "attr", "use"), RENAMED)
def test_an_old_spelling_still_works_and_says_so_once(
    old: tuple[str, ...], new: tuple[str, ...], attr: str, use: str, capsys
) -> None:
    want = getattr(sub(*new), attr)
    assert capsys.readouterr().err == ""
    spelling = next(a for a in old if a.startswith("--") and a not in new)
    got = sub(*old, spelling, *old[old.index(spelling) + 1 :])  # given twice: said once
    assert getattr(got, attr) == want
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"twin {old[0]}: {spelling} is deprecated, use {use}"], lines


@pytest.mark.parametrize(
    ("old", "attr", "value"),
    [(("--mode", "peer"), "zenoh_mode", "peer"), (("--rate", "25"), "rate_hz", 25.0)],
)
def test_a_services_old_spellings(old: tuple[str, ...], attr: str, value: object, capsys) -> None:
    for p in (options.parser("winch"), recorder.build_parser()):
        deprecated.SAID.clear()
        assert getattr(p.parse_args(list(old)), attr) == value
        (line,) = capsys.readouterr().err.splitlines()
        assert line.startswith(f"{p.prog}: {old[0]} is deprecated, use --")
    args = options.parser("winch").parse_args(["--zenoh-mode", "peer", "--rate-hz", "25"])
    assert (args.zenoh_mode, args.rate_hz) == ("peer", 25.0) and not capsys.readouterr().err
    assert options.bus_config(args, "winch").mode == "peer"


def test_the_kit_takes_rate_hz_and_still_reads_rate(capsys) -> None:
    kit = kit_parser()
    assert kit.parse_args(["--rate-hz", "20"]).rate_hz == 20.0
    assert kit.parse_args([]).rate_hz == 50.0 and not capsys.readouterr().err
    assert kit.parse_args(["--rate", "20"]).rate_hz == 20.0
    assert capsys.readouterr().err.splitlines() == [
        "provider uav: --rate is deprecated, use --rate-hz"
    ]


def test_launch_clock_options_exclude_each_other(capsys) -> None:
    with pytest.raises(SystemExit):
        sub("launch", "--clock", "realtime", "--lockstep")
    assert "not allowed with" in capsys.readouterr().err


def test_run_mode_is_read_as_run_clock_once(capsys) -> None:
    sc = scenario.loads('[run]\nmode = "realtime"\n', "old.toml")
    assert sc.run.clock == "realtime"
    assert re.search(r"^clock = ", sc.resolved_text(), re.M)
    assert not re.search(r"^mode = ", sc.resolved_text(), re.M)
    again = scenario.loads('[run]\nmode = "realtime"\n', "old.toml").with_overrides(["sea.hs_m=1"])
    assert again.resolved_digest == sc.with_overrides(["sea.hs_m=1"]).resolved_digest
    assert capsys.readouterr().err.splitlines() == ["twin: run.mode is deprecated, use run.clock"]
    new = scenario.loads('[run]\nclock = "realtime"\n', "new.toml")
    assert new.resolved_digest == sc.resolved_digest and not capsys.readouterr().err
    with pytest.raises(scenario.ScenarioError, match=r"run\.mode and run\.clock are one key"):
        scenario.loads('[run]\nmode = "realtime"\nclock = "lockstep"\n', "both.toml")


def test_set_run_mode_is_set_run_clock(capsys) -> None:
    sc = scenario.load("calm").with_overrides(["run.mode=realtime"])
    assert sc.run.clock == "realtime"
    assert capsys.readouterr().err.splitlines() == ["twin: run.mode is deprecated, use run.clock"]
    assert scenario.load("calm").with_overrides(["run.clock=realtime"]).run.clock == "realtime"
    assert not capsys.readouterr().err


def test_the_packaged_files_use_the_new_key(capsys) -> None:
    for name in scenario.packaged():
        scenario.load(name)
    for spec in (ROOT / "twin" / "campaign" / "packaged").glob("*.toml"):
        assert "run.mode" not in spec.read_text(), spec
    assert not capsys.readouterr().err


def launch(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    cmd = twin_cmd("launch", "--scenario", "calm")
    cmd += ["--no-record", "--no-progress", *args]
    return subprocess.run(
        cmd, cwd=cwd, capture_output=True, text=True, timeout=240, stdin=subprocess.DEVNULL
    )


@pytest.mark.timeout(600)
def test_a_launch_says_deprecated_only_for_the_old_spellings_it_was_given(tmp_path: Path) -> None:
    """What the repository itself starts (services, recorder-less run) uses no old spelling;
    a launch given three says each once, its children nothing."""
    done = launch("--duration", "2", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "deprecated" not in done.stdout + done.stderr
    old = tmp_path / "old.toml"
    old.write_text('name = "old"\n[run]\nmode = "lockstep"\nrate_hz = 25.0\n')
    done = launch(
        "--scenario", str(old), "--realtime", "--rate", "20", "--duration", "1", cwd=tmp_path
    )
    assert done.returncode == 0, done.stderr
    said = sorted(line for line in done.stderr.splitlines() if "deprecated" in line)
    assert said == [
        "twin launch: --rate is deprecated, use --rate-hz",
        "twin launch: --realtime is deprecated, use --clock realtime",
        "twin: run.mode is deprecated, use run.clock",
    ], done.stderr
