"""``twin foxglove``: the command line of the live Foxglove WebSocket bridge
(twin/viewers/foxglove_live.py); also ``python -m twin.commands.foxglove``, what ``twin launch
--foxglove`` runs."""

from __future__ import annotations

import argparse
import logging
import sys

from twin import recording
from twin.bus.lifecycle import StopFlag
from twin.bus.process import die_with_parent
from twin.service.options import add_twin_options
from twin.viewers.foxglove_live import (
    DEFAULT_HOST,
    DEFAULT_PORT,
    NAME,
    QUEUE_CAPACITY,
    ClientNoise,
    port_number,
    serve,
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``twin foxglove`` (and of ``python -m twin.viewers.foxglove_live``)."""
    add_twin_options(p)
    p.add_argument(
        "--port",
        type=port_number,
        default=DEFAULT_PORT,
        help="WebSocket port (default %(default)s; 0: a free one, printed)",
    )
    p.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to bind (default %(default)s: this machine only; 0.0.0.0 exposes the "
        "twin's data, unauthenticated, to the network)",
    )
    p.add_argument(
        "--scene-hz",
        type=float,
        default=recording.SCENE_HZ,
        metavar="HZ",
        help=f"rate (sim time) of the derived scene (default {recording.SCENE_HZ:g}; 0: every "
        "tether/state)",
    )
    p.add_argument(
        "--queue",
        type=int,
        default=QUEUE_CAPACITY,
        metavar="N",
        help="samples the bridge may fall behind by before it drops new ones (counted); "
        "default %(default)s",
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        help="exit when this process (twin launch) dies (Linux PR_SET_PDEATHSIG)",
    )


DESCRIPTION = (
    "Serve the twin live to Foxglove over WebSocket (foxglove-sdk): every key of the twin "
    "with its protobuf schema, plus the derived 3-D scene channels of recordings, log time = "
    "sim time. Read-only; never slows the twin (drops and counts when behind). In Foxglove: "
    "Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765. Stops on Ctrl-C/SIGTERM. "
    f"With --secure it joins as the read-only identity {NAME!r} ({NAME}.pem, {NAME}.key)."
)


def add_foxglove_cli(sub: argparse._SubParsersAction) -> None:
    """Register ``twin foxglove``."""
    p = sub.add_parser(
        "foxglove", help="serve the live twin to Foxglove (WebSocket)", description=DESCRIPTION
    )
    add_arguments(p)
    p.set_defaults(func=run_cli)


def run_cli(args: argparse.Namespace) -> int:
    """``twin foxglove``: 0 stopped cleanly, 2 could not start."""
    noise = ClientNoise()
    console = logging.StreamHandler()
    console.addFilter(noise)
    logging.basicConfig(level=logging.INFO, format=f"{NAME}: %(message)s", handlers=[console])
    stop = StopFlag()
    if args.parent_pid:
        die_with_parent(args.parent_pid)
    return serve(args, stop, noise)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m twin.viewers.foxglove_live`` (what ``twin launch --foxglove``
    runs)."""
    p = argparse.ArgumentParser(prog="twin foxglove", description=DESCRIPTION)
    add_arguments(p)
    return run_cli(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
