"""``twin``: the command line of tethertwin."""

from __future__ import annotations

import argparse
import runpy
import sys

from rich.console import Console

from twin import (
    __version__,
    analysis,
    catenary_cli,
    check,
    info,
    mavlink_bridge,
    replay,
    scenario,
    secure,
)
from twin.bus import BusConfig
from twin.launch import LaunchOptions, launch
from twin.service import lease_ms


def _add_launch(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "launch",
        help="run the whole twin: router, services, clock, summary",
        description=(
            "Start an embedded Zenoh router on a free loopback port (or join --connect), "
            "every service as its own process and the clock; show progress; at the end or "
            "on Ctrl-C stop every child cleanly and print the run summary. Packaged "
            f"scenarios: {', '.join(scenario.packaged())}."
        ),
    )
    p.add_argument("--scenario", default="sea-state-4", help="packaged name or TOML path")
    p.add_argument("--duration", type=float, metavar="S", help="simulated seconds")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--lockstep",
        dest="mode",
        action="store_const",
        const="lockstep",
        help="reproducible, as fast as the services go (default)",
    )
    mode.add_argument(
        "--realtime",
        dest="mode",
        action="store_const",
        const="realtime",
        help="follow the wall clock (times --speed); for real devices in the loop",
    )
    p.add_argument("--speed", type=float, metavar="X", help="real-time factor for --realtime")
    p.add_argument("--rate", type=float, metavar="HZ", help="exchange rate (default 50 Hz)")
    p.add_argument("--seed", type=int, help="random seed of sea, drift and wind")
    p.add_argument("--twin-id", default="default", help="namespace: keys tethertwin/<id>/...")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="join an existing Zenoh network instead of hosting a router",
    )
    p.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint for the embedded router (default tcp/127.0.0.1:<free port>)",
    )
    p.add_argument(
        "--without",
        action="append",
        default=[],
        choices=scenario.SERVICES,
        metavar="SERVICE",
        help="run without this service (its inputs are not waited for)",
    )
    p.add_argument(
        "--external",
        action="append",
        default=[],
        choices=scenario.SERVICES,
        metavar="SERVICE",
        help="do not start this service: wait for a provider (a device or another machine) "
        "to declare alive/SERVICE, then carry on with it (repeatable)",
    )
    p.add_argument(
        "--start-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="wall time to wait for every service and external provider (default 60)",
    )
    p.add_argument(
        "--secure",
        metavar="DIR",
        help="mutual TLS + access control with the files of `twin secure init DIR` "
        "(docs/security.md)",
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
        choices=scenario.LOSS_POLICIES,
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
        "--rotate-s",
        type=float,
        metavar="S",
        help="start a new recording file every S seconds of sim time (e.g. 3600)",
    )
    p.set_defaults(func=_launch)


def _launch(args: argparse.Namespace) -> int:
    console = Console()
    try:
        sc = (
            scenario.load(args.scenario)
            .with_external(args.external)
            .with_run(
                duration_s=args.duration,
                mode=args.mode,
                speed=args.speed,
                rate_hz=args.rate,
                seed=args.seed,
            )
            .with_changes("supervision", on_loss=args.on_loss)
        )
        if args.inject:
            sc = sc.with_changes("faults", schedule=[*sc.faults.schedule, *args.inject])
    except scenario.ScenarioError as exc:
        console.print(f"[red]twin launch: {exc}")
        return 2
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
        rotate_s=args.rotate_s,
    )
    result = launch(sc, opts, console)
    return 0 if result.completed else 1


def _add_service(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "service",
        help="run one service on a network (what twin launch starts for you)",
        description="Run one service in this process; the rest of the options are the "
        "service's own (twin service NAME --help).",
        add_help=False,
    )
    p.add_argument("name", choices=scenario.SERVICES, help="which service")
    p.set_defaults(func=None)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``twin`` console script."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) >= 2 and argv[0] == "service" and argv[1] in scenario.SERVICES:
        # Hand the rest of the line to the service's own parser.
        sys.argv = [f"twin service {argv[1]}", *argv[2:]]
        runpy.run_module(f"services.{argv[1]}", run_name="__main__")
        return 0
    p = argparse.ArgumentParser(
        prog="twin",
        description="tethertwin: a digital twin of a tethered UAV above a heaving boat.",
    )
    p.add_argument("--version", action="version", version=f"tethertwin {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_launch(sub)
    _add_service(sub)
    analysis.add_cli(sub)
    catenary_cli.add_catenary_cli(sub)
    info.add_info_cli(sub)
    replay.add_replay_cli(sub)
    replay.add_play_cli(sub)
    secure.add_secure_cli(sub)
    check.add_check_cli(sub)
    mavlink_bridge.add_mavlink_cli(sub)
    args = p.parse_args(argv)
    if args.func is None:
        p.parse_args([args.command, "--help"])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
