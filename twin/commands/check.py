"""``twin check SERVICE``: is whatever provides a service's keys conformant?

Joins a running twin network for a while, listens to every key the service provides
(:data:`twin.contract.topology.PROVIDES`), to the clock and to the liveliness token
``alive/<service>`` (:mod:`twin.commands.check_watch`), and judges the provider the way the
rest of the twin will see it: decode, ranges, stamps, gaps, rate, silence, lag, sources,
liveliness (:mod:`twin.commands.check_verdicts`, with the limits of each).

It needs a Zenoh router to listen on: a running twin (by default the one whose endpoint file
``twin launch`` wrote, else ``tcp/127.0.0.1:7447``), or, to check a device without the twin,
any router (``zenohd``, or ``python -c`` with ``twin.bus.session.start_router``) with the provider
run free (the templates' ``--free-run``): without a clock only decode, ranges, stamps, gaps,
the wall-clock rate, silence, sources and the token are judged, not lag or lockstep acks.

Exit status: 0 conformant, 1 not conformant, 2 when the check could not run (bad arguments,
network unreachable). ``--json`` prints the same report as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import zenoh
from rich.console import Console
from rich.table import Table

from twin.bus.config import BusConfig
from twin.bus.keys import check_twin_id
from twin.bus.lifecycle import StopFlag, default_connect
from twin.bus.session import Bus
from twin.commands.check_verdicts import DEFAULT_TOLERANCE, FAIL, PASS, WARN, assess
from twin.commands.check_watch import UsageError, observe, require_service
from twin.contract import topology
from twin.contract.defaults import RATE_HZ
from twin.service.options import add_twin_options

DEFAULT_IDENTITY = "supervisor"
"""Certificate a check presents on a secured twin (it only listens; any identity will do)."""


def check(
    service: str,
    connect: list[str],
    twin_id: str = "default",
    duration_s: float = 5.0,
    rate_hz: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    stop: StopFlag | None = None,
    tls_dir: str | None = None,
    identity: str | None = None,
) -> dict[str, Any]:
    """Join the network at ``connect``, observe ``service`` and return the report.

    ``tls_dir``/``identity``: a secured twin's files (``twin secure init``) and whose
    certificate to present. Raises :class:`UsageError` for bad arguments or when the network
    cannot be joined.
    """
    _validate_args(service, twin_id, duration_s, rate_hz, tolerance)
    cfg = BusConfig(
        twin_id=twin_id,
        mode="client",
        connect=list(connect),
        tls_dir=tls_dir,
        identity=(identity or DEFAULT_IDENTITY) if tls_dir else None,
    )
    try:
        bus = Bus(cfg)
    except (zenoh.ZError, ValueError, OSError) as exc:
        where = ", ".join(connect)
        hint = ""
        if "Unable to connect" in str(exc):
            hint = " (is the twin up there? A secured twin needs --secure DIR.)"
        raise UsageError(f"cannot join the Zenoh network at {where}: {_short(exc)}{hint}") from None
    with bus:
        obs = observe(bus, service, duration_s, stop)
    report = assess(obs, rate_hz, tolerance)
    report["connect"] = list(connect)
    return report


def _short(exc: BaseException) -> str:
    """Zenoh's error text without the Rust source location it appends."""
    text = str(exc)
    cut = text.find(" at /")
    return text[:cut] if cut > 0 else text


def _validate_args(
    service: str, twin_id: str, duration_s: float, rate_hz: float | None, tolerance: float
) -> None:
    require_service(service)
    try:
        check_twin_id(twin_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (0.1 <= duration_s <= 86400.0):
        raise UsageError(f"--duration must be in [0.1, 86400] s, got {duration_s!r}")
    if rate_hz is not None and not (0.01 <= rate_hz <= 1000.0):
        raise UsageError(f"--rate-hz must be in [0.01, 1000], got {rate_hz!r}")
    if not (0.0 < tolerance < 1.0):
        raise UsageError(f"--tolerance must be in (0, 1), got {tolerance!r}")


_STYLE = {PASS: "green", WARN: "yellow", FAIL: "bold red"}


def print_report(report: dict[str, Any], console: Console) -> None:
    """The readable report: a table of checks and the verdict."""
    clock = report["clock"]
    clock_text = (
        f"{clock['mode']} clock (dt {clock['dt_s']:g} s)" if clock["messages"] else "no clock"
    )
    console.print(
        f"[bold]twin check {report['service']}[/]: twin {report['twin_id']!r} on "
        f"{', '.join(report.get('connect', []))}, watched {report['duration_s']:.1f} s, "
        f"{clock_text}, expected {report['expected_rate_hz']:g} Hz ± "
        f"{100 * report['tolerance']:g} %"
    )
    table = Table(show_edge=False, pad_edge=False)
    for col in ("key", "check", "result", "detail"):
        table.add_column(col, overflow="fold")
    previous = None
    for c in report["checks"]:
        status = c["status"]
        table.add_row(
            c["key"] if c["key"] != previous else "",
            c["check"],
            f"[{_STYLE[status]}]{status}[/]",
            c["detail"],
        )
        previous = c["key"]
    console.print(table)
    if report["conformant"]:
        console.print(f"[bold green]{report['service']}: conformant")
    else:
        console.print(f"[bold red]{report['service']}: NOT conformant")
        for p in report["problems"]:
            console.print(f"  [red]- {p}", markup=True, highlight=False)


def add_check_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``twin check`` on the ``twin`` command's sub-parsers."""
    p = subparsers.add_parser(
        "check",
        help="check that whatever provides a service's keys is conformant",
        description=(
            "Join a running twin network, listen to the keys SERVICE provides, the clock and "
            "the token alive/SERVICE for --duration seconds, and report whether the provider "
            "is conformant: every payload decodes, values finite and in range, seq "
            "increasing, sim time non-decreasing, few gaps, the expected rate, one "
            "publisher, the liveliness token. Exit 0 conformant, 1 not, 2 when the check "
            "could not run. See docs/interfaces.md."
        ),
    )
    _arguments(p)
    p.set_defaults(func=run_cli)
    return p


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("service", metavar="SERVICE", choices=topology.SERVICES, help="which service")
    add_twin_options(p)
    p.add_argument(
        "--duration", type=float, default=5.0, metavar="S", help="seconds to watch (default 5)"
    )
    p.add_argument(
        "--rate-hz",
        type=float,
        metavar="R",
        help=f"expected rate (default: the clock's, else {RATE_HZ:g} Hz)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        metavar="FRAC",
        help="rate tolerance as a fraction (default 0.1)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--identity",
        metavar="NAME",
        help=f"with --secure: whose certificate to present (default {DEFAULT_IDENTITY})",
    )


def run_cli(args: argparse.Namespace) -> int:
    """``twin check``: 0 conformant, 1 not, 2 could not check."""
    err = Console(stderr=True)
    try:
        _validate_args(args.service, args.twin_id, args.duration, args.rate_hz, args.tolerance)
    except UsageError as exc:
        err.print(f"[red]twin check: {exc}", highlight=False)
        return 2
    connect = args.connect or default_connect(args.twin_id)  # the twin id is valid by now
    stop = StopFlag()  # Ctrl-C ends the watch early; the report covers what was seen
    if not args.json:
        err.print(
            f"watching {', '.join(topology.PROVIDES.get(args.service, ()))} and "
            f"alive/{args.service} for {args.duration:g} s ..."
        )
    try:
        report = check(
            args.service,
            connect,
            twin_id=args.twin_id,
            duration_s=args.duration,
            rate_hz=args.rate_hz,
            tolerance=args.tolerance,
            stop=stop,
            tls_dir=args.secure,
            identity=args.identity,
        )
    except UsageError as exc:
        err.print(f"[red]twin check: {exc}", highlight=False)
        return 2
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False, default=_json_default))
    else:
        print_report(report, Console())
    return 0 if report["conformant"] else 1


def _json_default(value: object) -> object:
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def main(argv: list[str] | None = None) -> int:
    """``python -m twin.commands.check``: the same as ``twin check``."""
    p = argparse.ArgumentParser(
        prog="twin check",
        description="Check that whatever provides a twin service's keys is conformant.",
    )
    _arguments(p)
    return run_cli(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
