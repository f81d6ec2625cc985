"""The ``twin`` command line on hostile input: one clear line and exit code 2, no traceback."""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
from pathlib import Path

import pytest

from tests.support.cli import twin_cmd
from twin.commands import main as cli
from twin.contract import scenario


def twin(*args: str, cwd: Path, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """``twin ARGS`` in ``cwd``, output captured."""
    return subprocess.run(
        twin_cmd(*args),
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout_s,
        stdin=subprocess.DEVNULL,
    )


def assert_refused(proc: subprocess.CompletedProcess, fragment: str) -> None:
    """Exit code 2, no traceback, and the error's line on stderr names what is wrong."""
    assert "Traceback" not in proc.stderr + proc.stdout, proc.stderr[-2000:]
    assert proc.returncode == cli.USAGE_ERROR, (proc.returncode, proc.stderr[-2000:])
    lines = [ln for ln in proc.stderr.splitlines() if "error:" in ln]
    assert len(lines) == 1 and fragment in lines[0], proc.stderr[-2000:]


LAUNCH = ("launch", "--no-progress", "--duration", "1")


def assert_refused_in_process(argv: tuple[str, ...], fragment: str, capsys) -> None:
    """As :func:`assert_refused`, calling ``twin.commands.main.main`` here (an escaping exception
    fails the test): the same code without a new interpreter's seconds of imports."""
    try:
        code = cli.main(list(argv))
    except SystemExit as exc:  # argparse's own refusals
        code = exc.code
    err = capsys.readouterr().err
    assert code == cli.USAGE_ERROR, (code, err)
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1 and fragment in lines[0], err


def test_the_issue_cases_exit_2_without_a_traceback(tmp_path: Path) -> None:
    binary = tmp_path / "binary.toml"
    binary.write_bytes(bytes(range(256)) * 8)
    huge = tmp_path / "huge.toml"  # parsing this took minutes: it is refused unread
    huge.write_text('name = "' + "x" * 50_000_000 + '"\n')
    cases = [
        (("--scenario", str(binary)), "not UTF-8 text"),
        (("--scenario", str(huge)), f"more than a scenario's {scenario.MAX_SCENARIO_BYTES}"),
        (("--twin-id", "a/b"), "twin id must be one non-empty key chunk"),
        (("--secure", "/nonexistent"), "TLS directory '/nonexistent' does not exist"),
        (("--listen", "tcp/0.0.0.0:notaport"), "with a port number 1-65535"),
    ]
    for args, fragment in cases:
        assert_refused(twin(*LAUNCH, "--no-record", *args, cwd=tmp_path), fragment)


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (("--connect", "foo"), "an endpoint is tcp/HOST:PORT"),
        (("--duration", "nan"), "run.duration_s: must be finite"),
        (("--duration", "-5"), "duration_s=-5.0 must be in"),
        (("--clock", "realtime", "--speed", "0"), "speed=0.0 must be in"),
        (("--rate-hz", "1e9"), "rate_hz=1000000000.0 must be in"),
        (("--seed", "-1"), "seed=-1 must be in"),
        (("--rotate-s", "nan"), "argument --rotate-s: must be a finite number"),
        (("--start-timeout", "-1"), "argument --start-timeout: must be a finite number"),
        (("--scenario", "/nonexistent.toml"), "does not exist"),
        (("--scenario", "/"), "is not a regular file"),
        (("--inject", "20 stop"), "expected 'AT_S KIND TARGET [ARG]'"),
        (("--external", "boat"), "invalid choice: 'boat'"),
    ],
)
def test_launch_refuses_bad_arguments(args: tuple[str, ...], fragment: str, capsys) -> None:
    assert_refused_in_process((*LAUNCH, "--no-record", *args), fragment, capsys)


def test_launch_refuses_an_empty_secure_directory(tmp_path: Path, capsys) -> None:
    assert_refused_in_process(
        (*LAUNCH, "--no-record", "--secure", str(tmp_path)), "TLS files missing", capsys
    )


def test_a_secure_directory_from_secure_init_passes_the_check(tmp_path: Path) -> None:
    tls_dir = str(tmp_path / "tls")
    assert cli.main(["secure", "init", tls_dir]) == 0
    for connect in ([], ["tcp/127.0.0.1:7447"]):  # hosting the router, or joining one
        args = argparse.Namespace(secure=tls_dir, connect=connect, listen=[], twin_id="x")
        cli._check_network(args)  # raises on a refusal


def test_launch_refuses_a_port_in_use(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        proc = twin(*LAUNCH, "--no-record", "--listen", f"tcp/127.0.0.1:{port}", cwd=tmp_path)
    assert_refused(proc, "Address already in use")


@pytest.mark.parametrize("target", ["/etc/passwd", "/dev/null"])
def test_launch_refuses_a_record_target_that_is_no_directory(target: str, tmp_path: Path) -> None:
    assert_refused(twin(*LAUNCH, "--record", target, cwd=tmp_path), target)


def test_an_existing_recording_is_kept_unless_overwrite(tmp_path: Path) -> None:
    existing = tmp_path / "run.mcap"
    existing.write_bytes(b"an earlier run")
    assert_refused(twin(*LAUNCH, "--record", str(existing), cwd=tmp_path), "exists")
    assert existing.read_bytes() == b"an earlier run"
    summary = tmp_path / "summary.json"
    proc = twin(
        *LAUNCH, "--record", str(existing), "--overwrite", "--summary-json", str(summary),
        cwd=tmp_path,
    )  # fmt: skip
    result = json.loads(summary.read_text())
    assert proc.returncode == 0 and result["completed"], proc.stdout[-3000:]
    assert result["recording"]["complete"] and result["recording"]["missing"] == 0
    assert existing.read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_other_commands_say_what_the_system_refused(tmp_path: Path, capsys) -> None:
    assert_refused_in_process(
        ("replay", str(tmp_path), "--save", str(tmp_path / "out.rrd")), "Is a directory", capsys
    )
    proc = twin("service", "winch", "--connect", "foo", cwd=tmp_path)
    assert_refused(proc, "Endpoints must be of the form")


def test_launch_help_lists_the_exit_codes(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["launch", "--help"])
    text = capsys.readouterr().out
    for code in ("0", "1", "2", "3", "4"):
        assert f"\n  {code}  " in text


@pytest.mark.parametrize(
    "text",
    [
        "tcp/127.0.0.1:7447",
        "tcp/localhost:1",
        "tls/[::1]:65535",
        "udp/10.0.0.2:7447?iface=eth0",
        "unixsock-stream//tmp/twin.sock",
    ],
)
def test_endpoints_accepted(text: str) -> None:
    assert cli.endpoint(text) == text


@pytest.mark.parametrize(
    "text",
    [
        "foo",
        "tcp/127.0.0.1",
        "tcp/127.0.0.1:notaport",
        "tcp/127.0.0.1:0",
        "tcp/127.0.0.1:65536",
        "tcp/:7447",
        "tcp/::1:7447",
        "serial/ttyUSB0",
        "unixsock-stream/",
    ],
)
def test_endpoints_refused(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match=r"endpoint is|port number"):
        cli.endpoint(text)
