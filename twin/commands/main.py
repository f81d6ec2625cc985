"""``twin``: the command line of tethertwin."""

from __future__ import annotations

import argparse
import importlib
import math
import re
import runpy
import sys
from collections.abc import Callable

import zenoh
from rich.console import Console

from twin import __version__, recording
from twin.bus.config import BusConfig, make_config
from twin.contract import scenario, topology
from twin.contract.defaults import RATE_HZ
from twin.contract.run_tables import LOSS_POLICIES
from twin.coordinator.launch import LaunchOptions, launch
from twin.service.options import HOST, add_clock, add_rate_hz, add_twin_options, lease_ms
from twin.viewers import foxglove_live

USAGE_ERROR = 2
"""Exit code of a command refused before it started: bad arguments, scenario or target."""
LAUNCH_EXIT_CODES = """\
exit codes:
  0  the run completed with every service, and its recording (if any) is complete
  1  the run failed or ended early (Ctrl-C, --on-loss stop, services not up)
  2  refused before the start: bad arguments, scenario, endpoint, --secure or --record
  3  degraded: it ran to the end, but a service was lost and not brought back
  4  it ran to the end, but the recording is incomplete (the summary says what is missing)
"""
_IP_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws")
_PATH_PROTOCOLS = ("unixsock-stream",)
_HOST_PORT = re.compile(r"(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s\[\]:/]+):(?P<port>[^?#]*)")


def endpoint(text: str) -> str:
    """argparse type of ``--listen``/``--connect``: ``PROTOCOL/HOST:PORT`` (numeric port),
    or ``unixsock-stream/PATH``; Zenoh's ``?metadata`` and ``#config`` tails pass."""
    proto, sep, address = text.partition("/")
    if proto in _PATH_PROTOCOLS and address:
        return text
    if proto not in _IP_PROTOCOLS or not sep:
        known = "/HOST:PORT, ".join(_IP_PROTOCOLS) + "/HOST:PORT or unixsock-stream/PATH"
        raise argparse.ArgumentTypeError(f"{text!r}: an endpoint is {known}")
    m = _HOST_PORT.match(address)
    port = m["port"] if m else ""
    if not (port.isdigit() and 1 <= int(port) <= 65535):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected {proto}/HOST:PORT with a port number 1-65535, "
            "e.g. tcp/127.0.0.1:7447"
        )
    return text


def seconds(text: str) -> float:
    """argparse type of a wall or sim duration option: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return value


def _add_launch(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "launch",
        help="run the whole twin: router, services, clock, summary",
        epilog=LAUNCH_EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=(
            "Start an embedded Zenoh router on a free loopback port (or join --connect), "
            "every service as its own process and the clock; show progress; at the end or "
            "on Ctrl-C stop every child cleanly and print the run summary. Packaged "
            f"scenarios: {', '.join(scenario.packaged())}."
        ),
    )
    p.add_argument("--scenario", default="sea-state-4", help="packaged name or TOML path")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds")
    add_clock(p, flags=True)
    p.add_argument("--speed", type=float, metavar="X", help="real-time factor of --clock realtime")
    add_rate_hz(p, f"exchange rate (default {RATE_HZ:g} Hz)")
    p.add_argument("--seed", type=int, help="random seed of sea, drift and wind")
    add_twin_options(p, HOST, endpoint_type=endpoint)
    p.add_argument(
        "--without",
        action="append",
        default=[],
        choices=topology.SERVICES,
        metavar="SERVICE",
        help="run without this service (its inputs are not waited for)",
    )
    p.add_argument(
        "--external",
        action="append",
        default=[],
        choices=topology.SERVICES,
        metavar="SERVICE",
        help="do not start this service: wait for a provider (a device or another machine) "
        "to declare alive/SERVICE, then carry on with it (repeatable)",
    )
    p.add_argument(
        "--start-timeout",
        type=seconds,
        default=60.0,
        metavar="S",
        help="wall time to wait for every service and external provider (default 60)",
    )
    p.add_argument(
        "--lease-ms",
        type=lease_ms,
        default=BusConfig.lease_ms,
        metavar="MS",
        help="Zenoh link lease of the router and the services it starts: a link silent this "
        "long is closed (default %(default)s; across machines use more than the longest "
        "outage to ride out, e.g. 10000, and the same on every remote service; "
        "docs/deployment.md)",
    )
    p.add_argument(
        "--on-loss",
        choices=LOSS_POLICIES,
        help="when a service dies or hangs: restart it from its checkpoint (with back-off), "
        "continue without it, or stop the run (default: the scenario's supervision.on_loss, "
        "restart)",
    )
    p.add_argument(
        "--inject",
        action="append",
        default=[],
        metavar='"AT_S KIND TARGET [ARG]"',
        help="a fault drill, added to the scenario's [faults] schedule (repeatable): "
        '"60 kill winch", "120 stop uav 3" (SIGSTOP for 3 s), "180 hang planner" (its model '
        'stops returning), "240 flood winch/command 5000" (malformed messages)',
    )
    _add_set(p)
    p.add_argument("--summary-json", metavar="PATH", help="also write the summary as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument(
        "--record",
        default="recordings",
        metavar="PATH",
        help="record the run to MCAP: a .mcap file, or a directory for "
        "<scenario>-<twin>-<UTC time>.mcap (default: recordings/)",
    )
    rec.add_argument("--no-record", action="store_true", help="do not record the run")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="let an explicit --record FILE.mcap replace an existing file (refused otherwise)",
    )
    p.add_argument(
        "--rotate-s",
        type=seconds,
        metavar="S",
        help="start a new recording file every S seconds of sim time (e.g. 3600)",
    )
    _add_launch_foxglove(p)
    _add_launch_viewer(p)
    p.set_defaults(func=_launch)


def _add_launch_foxglove(p: argparse.ArgumentParser) -> None:
    """``twin launch --foxglove [PORT]``: the live Foxglove bridge beside the run."""
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=foxglove_live.DEFAULT_PORT,
        type=foxglove_live.port_number,
        metavar="PORT",
        help="also serve the run live to Foxglove on ws://127.0.0.1:PORT "
        f"(default {foxglove_live.DEFAULT_PORT}; `twin foxglove`): never part of the clock, "
        "never fails the run",
    )


def _add_set(p: argparse.ArgumentParser) -> None:
    """``--set TABLE.KEY=VALUE`` (repeatable): any scenario key, validated like the file."""
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help="set a scenario key (repeatable), validated like the file: --set sea.hs_m=1.5 "
        "--set planner.method=slack (a TOML value, or a bare word as a string)",
    )


def _add_launch_viewer(p: argparse.ArgumentParser) -> None:
    """``twin launch --viewer``: the live Rerun viewer as a child (twin/viewers/live.py)."""
    p.add_argument(
        "--viewer",
        nargs="?",
        const="auto",
        metavar="spawn|web|URL|FILE.rrd",
        help="also show the run live in Rerun (twin viewer --show): spawn a native viewer, "
        "serve the web viewer on 127.0.0.1 (its URL is printed), send to a running viewer's "
        "URL, or save to FILE.rrd; without a value spawn with a display, else web. It never "
        "slows the clock and never fails the run",
    )


def _launch(args: argparse.Namespace) -> int:
    try:
        sc = _launch_scenario(args)
        _check_network(args)
        _check_record(args)
    except ValueError as exc:  # ScenarioError, RecordingTargetError, a bad twin id
        return _refuse("launch", exc)
    opts = LaunchOptions(
        twin_id=args.twin_id,
        connect=args.connect,
        listen=args.listen,
        without=args.without,
        summary_json=args.summary_json,
        start_timeout_s=args.start_timeout,
        secure=args.secure,
        lease_ms=args.lease_ms,
        progress=not args.no_progress,
        record=None if args.no_record else args.record,
        overwrite=args.overwrite,
        rotate_s=args.rotate_s,
        foxglove_port=args.foxglove,
        viewer=args.viewer,
    )
    result = launch(sc, opts, Console())
    return result.exit_code


def _refuse(command: str, exc: BaseException) -> int:
    """One line on stderr, argparse style, for a command refused before it started."""
    print(f"twin {command}: error: {exc}", file=sys.stderr)
    return USAGE_ERROR


def _launch_scenario(args: argparse.Namespace) -> scenario.Scenario:
    """The scenario with the command line's overrides, validated (ScenarioError)."""
    sc = (
        scenario.load(args.scenario)
        .with_overrides(args.sets)
        .with_external(args.external)
        .with_run(
            duration_s=args.duration,
            clock=args.clock,
            speed=args.speed,
            rate_hz=args.rate_hz,
            seed=args.seed,
        )
        .with_changes("supervision", on_loss=args.on_loss)
    )
    if args.inject:
        sc = sc.with_changes("faults", schedule=[*sc.faults.schedule, *args.inject])
    return sc


def _check_network(args: argparse.Namespace) -> None:
    """Build the supervisor's Zenoh config up front: a bad twin id or --secure directory
    (missing, or without its certificates and ACL) raises before anything starts."""
    secure = args.secure
    if args.connect:
        cfg = BusConfig(twin_id=args.twin_id, connect=args.connect, tls_dir=secure)
        cfg.identity = "supervisor" if secure else None
    else:
        listen = args.listen or ["tcp/127.0.0.1:7447"]  # the port is not bound here
        cfg = BusConfig(twin_id=args.twin_id, mode="router", listen=listen, tls_dir=secure)
    make_config(cfg)


def _check_record(args: argparse.Namespace) -> None:
    """Refuse a --record target that cannot be written, or an existing file without
    --overwrite: ``twin.recording.check_target`` raises RecordingTargetError (a ValueError)."""
    if not args.no_record:
        recording.check_target(args.record, overwrite=args.overwrite)


def _add_service(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "service",
        help="run one service on a network (what twin launch starts for you)",
        description="Run one service in this process; the rest of the options are the "
        "service's own (twin service NAME --help).",
    )
    p.add_argument("name", choices=topology.SERVICES, help="which service")
    p.set_defaults(func=None)


#: The sub-commands of other modules: (names, module, function adding them). Only the chosen
#: command's module is imported (matplotlib, Rerun, Dask and foxglove-sdk cost seconds of CPU
#: at every `twin` start otherwise); with none, or an unknown one, all are (for --help).
_TOOLS = (
    (("analyze",), "twin.commands.analysis", "add_cli"),
    (("campaign",), "twin.commands.campaign", "add_cli"),
    (("catenary",), "twin.commands.catenary", "add_catenary_cli"),
    (("info", "recover"), "twin.commands.info", "add_info_cli"),
    (("replay",), "twin.commands.replay", "add_replay_cli"),
    (("play",), "twin.commands.play", "add_play_cli"),
    (("secure",), "twin.commands.secure", "add_secure_cli"),
    (("check",), "twin.commands.check", "add_check_cli"),
    (("mavlink",), "twin.commands.mavlink", "add_mavlink_cli"),
    (("foxglove",), "twin.commands.foxglove", "add_foxglove_cli"),
    (("viewer",), "twin.commands.viewer", "add_viewer_cli"),
)
_COMMANDS = {name for names, _, _ in _TOOLS for name in names}


def parser(chosen: str | None = None) -> argparse.ArgumentParser:
    """The ``twin`` parser: launch, service and the ``chosen`` tool (None: every tool)."""
    p = argparse.ArgumentParser(
        prog="twin",
        description="tethertwin: a digital twin of a tethered UAV above a heaving boat.",
    )
    p.add_argument("--version", action="version", version=f"tethertwin {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_launch(sub)
    _add_service(sub)
    for names, module, adder in _TOOLS:
        if chosen is None or chosen in names:
            getattr(importlib.import_module(module), adder)(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``twin`` console script."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) >= 2 and argv[0] == "service" and argv[1] in topology.SERVICES:
        return _guarded("service", lambda: _run_service(argv[1], argv[2:]))
    p = parser(argv[0] if argv and argv[0] in _COMMANDS else None)
    args = p.parse_args(argv)
    if args.func is None:
        p.parse_args([args.command, "--help"])
    return _guarded(args.command, lambda: args.func(args))


def _run_service(name: str, rest: list[str]) -> int:
    """Hand the rest of the line to the service's own parser; it exits with its code."""
    sys.argv = [f"twin service {name}", *rest]
    runpy.run_module(f"twin.services.{name}", run_name="__main__")
    return 0


def _guarded(command: str, run: Callable[[], int]) -> int:
    """Run a sub-command; what the environment refuses is one line on stderr, not a
    traceback: a path or device it cannot use, a port taken, an endpoint that cannot be
    parsed or reached (OSError, zenoh.ZError)."""
    try:
        return run()
    except (OSError, zenoh.ZError) as exc:
        return _refuse(command, exc)


if __name__ == "__main__":
    sys.exit(main())
