"""A service process's command line (:func:`parser`) and the Zenoh session it opens from it
(:func:`bus_config`)."""

from __future__ import annotations

import argparse

from twin.bus.config import BusConfig
from twin.contract import scenario
from twin.service.argtypes import bounded_int

lease_ms = bounded_int(100)
"""argparse type of ``--lease-ms``: an integer of at least 100 ms."""


def parser(service_name: str) -> argparse.ArgumentParser:
    """Command-line options every service takes."""
    p = argparse.ArgumentParser(
        prog=f"twin service {service_name}",
        description=f"Run the {service_name} service of a tethertwin on a Zenoh network. "
        "It steps on the supervisor's clock (twin launch) and exits when the run ends.",
    )
    p.add_argument("--twin-id", default="default", help="twin namespace: keys tethertwin/<id>/...")
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint to join, e.g. tcp/127.0.0.1:7447 (repeatable; default: the "
        "endpoint file twin launch writes for --twin-id, else tcp/127.0.0.1:7447)",
    )
    p.add_argument(
        "--listen", action="append", default=[], metavar="ENDPOINT", help="endpoint to listen on"
    )
    p.add_argument(
        "--mode", choices=("client", "peer"), default="client", help="Zenoh session mode"
    )
    p.add_argument("--scenario", default="sea-state-4", help="packaged name or TOML path")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--clock", choices=scenario.MODES, help="override the scenario's clock mode")
    p.add_argument("--rate", type=float, help="override the scenario's rate (Hz)")
    p.add_argument(
        "--without",
        action="append",
        default=[],
        metavar="SERVICE",
        help="a service absent from this run: its outputs are not waited for",
    )
    p.add_argument(
        "--secure", metavar="DIR", help="mutual TLS with the certificates in DIR (twin secure init)"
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
        mode=args.mode,
        connect=args.connect,
        listen=args.listen,
        lease_ms=args.lease_ms,
        tls_dir=args.secure,
        identity=identity if args.secure else None,
    )
