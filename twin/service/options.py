"""The command-line options shared by the twin's processes and commands, written once, and a
service process's command line (:func:`parser`) with the Zenoh session it opens from it
(:func:`bus_config`).

One word per meaning (issue 24): ``--zenoh-mode`` (the Zenoh session), ``--clock
lockstep|realtime`` (the run's clock), ``--rate-hz`` (a tick rate), ``--speed`` (a playback
factor). The spellings before it (``--mode``, ``--lockstep``/``--realtime``, ``--rate``) are
still accepted for one release through :func:`renamed`: hidden from ``--help``, one
deprecation line on stderr.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from twin.bus.config import BusConfig
from twin.bus.lifecycle import DEFAULT_ENDPOINT
from twin.contract.deprecated import deprecated
from twin.contract.run_tables import CLOCKS
from twin.service.argtypes import bounded_int

lease_ms = bounded_int(100)
"""argparse type of ``--lease-ms``: an integer of at least 100 ms."""

JOIN = "join"
"""A process that joins a running twin (a service, a tool): ``--connect`` defaults to the
endpoint file ``twin launch`` writes."""
HOST = "host"
"""A command that hosts its own router unless ``--connect`` is given (launch, play)."""

CONNECT_HELP = {
    JOIN: "Zenoh endpoint of the twin's router, e.g. tcp/127.0.0.1:7447 (repeatable; "
    f"default: the endpoint file twin launch writes for --twin-id, else {DEFAULT_ENDPOINT})",
    HOST: "join the Zenoh network at this endpoint, e.g. tcp/127.0.0.1:7447 (repeatable), "
    "instead of hosting a router",
}
"""``--connect``'s help, by kind of command (:data:`JOIN`, :data:`HOST`)."""
LISTEN_HELP = "endpoint of the router it hosts (default tcp/127.0.0.1:<free port>)"
TWIN_ID_HELP = "twin namespace: keys tethertwin/<id>/... (default %s)"
SECURE_HELP = (
    "a secured twin: mutual TLS and access control with the files of `twin secure init DIR` "
    "(docs/security.md)"
)
CLOCK_HELP = (
    "lockstep: reproducible, as fast as the services go; realtime: follow the wall clock "
    "(times --speed), for real devices in the loop (default: the scenario's run.clock)"
)


def add_twin_options(
    p: argparse.ArgumentParser,
    kind: str = JOIN,
    *,
    twin_id: str | None = "default",
    secure: bool = True,
    endpoint_type: Callable[[str], str] | None = None,
) -> None:
    """``--connect``, ``--twin-id`` and ``--secure`` (and ``--listen`` for :data:`HOST`),
    with the same help and defaults in every parser. ``twin_id=None``: no default (``twin
    play`` takes the recorded one); ``endpoint_type`` checks the endpoints given."""
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        type=endpoint_type,
        metavar="ENDPOINT",
        help=CONNECT_HELP[kind],
    )
    if kind == HOST:
        p.add_argument(
            "--listen",
            action="append",
            default=[],
            type=endpoint_type,
            metavar="ENDPOINT",
            help=LISTEN_HELP,
        )
    p.add_argument(
        "--twin-id",
        default=twin_id,
        help=TWIN_ID_HELP % (repr(twin_id) if twin_id is not None else "the recorded one"),
    )
    if secure:
        p.add_argument("--secure", metavar="DIR", help=SECURE_HELP)


class _Renamed(argparse.Action):
    """An option's spelling before issue 24: stores what the new one would, and says so."""

    def __init__(self, option_strings: list[str], dest: str, *, new: str, **kwargs: Any):
        kwargs["default"] = argparse.SUPPRESS  # the new spelling's default stands
        super().__init__(option_strings, dest, **kwargs)
        self.new = new

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        deprecated(option_string or self.option_strings[0], self.new, parser.prog)
        setattr(namespace, self.dest, self.const if self.nargs == 0 else values)


def renamed(
    container: argparse.ArgumentParser | argparse._ActionsContainer,
    old: str,
    new: argparse.Action,
    const: str | None = None,
) -> None:
    """Accept ``old``, the spelling of option ``new`` before issue 24, for one release: hidden
    from --help, it parses as ``new`` does (or, as a flag, stores ``const``: ``--lockstep`` is
    ``--clock lockstep``) and prints one deprecation line."""
    spelling = new.option_strings[0] + (f" {const}" if const is not None else "")
    container.add_argument(
        old,
        dest=new.dest,
        action=_Renamed,
        new=spelling,
        nargs=0 if const is not None else None,
        const=const,
        type=None if const is not None else new.type,
        choices=None if const is not None else new.choices,
        metavar=new.metavar,
        help=argparse.SUPPRESS,
    )


def add_rate_hz(p: argparse.ArgumentParser, help: str, default: float | None = None) -> None:
    """``--rate-hz HZ``, a tick rate (``--rate`` before)."""
    new = p.add_argument("--rate-hz", type=float, default=default, metavar="HZ", help=help)
    renamed(p, "--rate", new)


def add_clock(p: argparse.ArgumentParser, *, flags: bool = False) -> None:
    """``--clock lockstep|realtime``; ``flags``: also the ``--lockstep``/``--realtime`` of
    ``twin launch`` before issue 24."""
    group = p.add_mutually_exclusive_group()
    new = group.add_argument("--clock", choices=CLOCKS, help=CLOCK_HELP)
    if flags:
        for clock in CLOCKS:
            renamed(group, f"--{clock}", new, const=clock)


def parser(service_name: str) -> argparse.ArgumentParser:
    """Command-line options every service takes."""
    p = argparse.ArgumentParser(
        prog=f"twin service {service_name}",
        description=f"Run the {service_name} service of a tethertwin on a Zenoh network. "
        "It steps on the supervisor's clock (twin launch) and exits when the run ends.",
    )
    add_twin_options(p)
    p.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT", help="endpoint to listen on"
    )
    zenoh_mode = p.add_argument(
        "--zenoh-mode", choices=("client", "peer"), default="client", help="Zenoh session mode"
    )
    renamed(p, "--mode", zenoh_mode)
    p.add_argument("--scenario", default="sea-state-4", help="packaged name or TOML path")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    add_clock(p)
    add_rate_hz(p, "override the scenario's rate (Hz)")
    p.add_argument(
        "--without",
        action="append",
        default=[],
        metavar="SERVICE",
        help="a service absent from this run: its outputs are not waited for",
    )
    p.add_argument(
        "--lease-ms",
        type=lease_ms,
        default=BusConfig.lease_ms,
        metavar="MS",
        help="Zenoh link lease: a link silent this long is closed (default %(default)s; "
        "across machines use more than the longest network outage to ride out, e.g. 10000)",
    )
    p.add_argument(
        "--resume",
        metavar="FILE",
        help="take over from a previous process of this service (written by twin launch "
        "when it restarts a lost service: start tick and checkpoint)",
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        help="exit when this process (the launcher) dies (Linux PR_SET_PDEATHSIG)",
    )
    return p


def bus_config(args: argparse.Namespace, identity: str) -> BusConfig:
    """The bus of a process started with :func:`parser`'s options (TLS as ``identity``)."""
    return BusConfig(
        twin_id=args.twin_id,
        mode=args.zenoh_mode,
        connect=args.connect,
        listen=args.listen,
        lease_ms=args.lease_ms,
        tls_dir=args.secure,
        identity=identity if args.secure else None,
    )
