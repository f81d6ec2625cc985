"""One bounded-integer argparse type serves every command's counts, ports and leases."""

from __future__ import annotations

import argparse

import pytest

from twin.commands import main as cli
from twin.service import options


@pytest.mark.parametrize(
    ("argv", "said"),
    [
        (["foxglove", "--port", "70000"], "--port: must be 0 to 65535, got 70000"),
        (["foxglove", "--port", "x"], "--port: not a port number: 'x'"),
        (["campaign", "heave-design", "--workers", "0"], "--workers: must be at least 1, got 0"),
        (["launch", "--lease-ms", "99"], "--lease-ms: must be at least 100, got 99"),
    ],
)
def test_a_bad_integer_is_refused_in_one_line(argv, said, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2 and said in capsys.readouterr().err


def test_bounds_are_inclusive() -> None:
    p = options.parser("winch")
    assert p.parse_args(["--lease-ms", "100"]).lease_ms == 100
    with pytest.raises(argparse.ArgumentTypeError, match="at least 100, got 5"):
        options.lease_ms("5")
