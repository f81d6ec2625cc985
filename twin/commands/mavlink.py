"""``twin mavlink``: the command line of the MAVLink bridge (twin/devices/mavlink/bridge.py)."""

from __future__ import annotations

import argparse
import logging
import math
import sys

import zenoh

from twin.bus.config import BusConfig
from twin.bus.lifecycle import StopFlag, default_connect
from twin.bus.session import Bus, open_when_up
from twin.contract.defaults import RATE_HZ
from twin.devices.mavlink.bridge import SERVICE, MavlinkBridge
from twin.devices.mavlink.frames import FrameMap
from twin.devices.mavlink.links import BridgeError, open_link
from twin.devices.mavlink.telemetry import _finite
from twin.service.options import add_rate_hz, add_twin_options

log = logging.getLogger("mavlink")


def _triple(text: str, what: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not _finite(*values):
        raise BridgeError(f"{what} must be three finite numbers a,b,c, got {text!r}")
    return values  # type: ignore[return-value]


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--mavlink",
        required=True,
        metavar="LINK",
        help="pymavlink connection: udpin:HOST:PORT (listen), udpout:HOST:PORT, tcp:HOST:PORT, "
        "or a serial device (with --baud)",
    )
    add_twin_options(p)
    p.add_argument(
        "--heading-deg",
        type=float,
        default=90.0,
        metavar="H",
        help="compass heading of the world's +x axis (default 90: x east, y north, z up)",
    )
    p.add_argument(
        "--origin-ned",
        default="0,0,0",
        metavar="N,E,D",
        help="the world origin (mean sea surface below the winch) in the autopilot's local "
        "NED frame, m (default 0,0,0)",
    )
    p.add_argument(
        "--origin-lla",
        metavar="LAT,LON,ALT",
        help="the world origin for GLOBAL_POSITION_INT: degrees and the AMSL altitude of the "
        "mean sea surface (default: the first fix, altitude 0)",
    )
    p.add_argument(
        "--position",
        choices=("auto", "local", "global"),
        default="auto",
        help="position source: LOCAL_POSITION_NED, GLOBAL_POSITION_INT, or auto (local while "
        "it comes)",
    )
    add_rate_hz(p, f"uav/state rate (default {RATE_HZ:g})", default=RATE_HZ)
    p.add_argument("--source", default="mavlink", help="header.source of what it publishes")
    p.add_argument(
        "--telemetry-timeout",
        type=float,
        default=0.5,
        metavar="S",
        help="stop publishing uav/state when the position is older than this (default 0.5)",
    )
    p.add_argument("--target-system", type=int, help="autopilot system id (default: first heard)")
    p.add_argument("--system-id", type=int, default=255, help="the bridge's MAVLink system id")
    p.add_argument(
        "--component-id", type=int, default=191, help="the bridge's component id (191: onboard)"
    )
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate")
    p.add_argument("--ignore-yaw", action="store_true", help="do not send the setpoint's yaw")
    p.add_argument(
        "--identity",
        metavar="NAME",
        help="with --secure: whose certificate to present (default uav: the ACL lets it put "
        "uav/state)",
    )
    p.add_argument(
        "--no-wait",
        dest="wait",
        action="store_false",
        help="exit (status 2) when the twin's router is not up, instead of waiting for it",
    )
    p.add_argument(
        "--no-request-rates",
        action="store_true",
        help="do not ask the autopilot for message rates (MAV_CMD_SET_MESSAGE_INTERVAL)",
    )


def add_mavlink_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``twin mavlink`` on the ``twin`` command's sub-parsers."""
    p = subparsers.add_parser(
        "mavlink",
        help="bridge a MAVLink autopilot into the twin as the uav service",
        description=(
            "Publish a MAVLink autopilot's telemetry as uav/state and send the planner's "
            "uav/setpoint to it as SET_POSITION_TARGET_LOCAL_NED. Real time only: run the twin "
            "with --clock realtime --external uav. Frames: docs/interfaces.md and the module doc."
        ),
    )
    _arguments(p)
    p.set_defaults(func=run_cli)
    return p


def run_cli(args: argparse.Namespace) -> int:
    """``twin mavlink``: 0 after SIGINT/SIGTERM, 2 on bad arguments or an unusable link."""
    logging.basicConfig(level=logging.INFO, format="mavlink: %(message)s")
    stop = StopFlag()
    try:
        if not 1.0 <= args.rate_hz <= 1000.0:
            raise BridgeError(f"--rate-hz must be in [1, 1000] Hz, got {args.rate_hz!r}")
        if not 0.01 <= args.telemetry_timeout <= 60.0:
            raise BridgeError(
                f"--telemetry-timeout must be in [0.01, 60] s, got {args.telemetry_timeout!r}"
            )
        if not math.isfinite(args.heading_deg):
            raise BridgeError("--heading-deg must be finite")
        lla = _triple(args.origin_lla, "--origin-lla") if args.origin_lla else None
        if lla is not None and not (-90 <= lla[0] <= 90 and -180 <= lla[1] <= 180):
            raise BridgeError(f"--origin-lla: latitude/longitude out of range: {lla}")
        frame = FrameMap(
            math.radians(args.heading_deg), _triple(args.origin_ned, "--origin-ned"), lla
        )
        link = open_link(args.mavlink, args.system_id, args.component_id, args.baud)
    except BridgeError as exc:
        print(f"twin mavlink: {exc}", file=sys.stderr)
        return 2
    connect = args.connect or default_connect(args.twin_id)
    try:
        cfg = BusConfig(
            twin_id=args.twin_id,
            mode="client",
            connect=connect,
            tls_dir=args.secure,
            identity=(args.identity or SERVICE) if args.secure else None,
        )
        bus = open_when_up(cfg, stop, say=log.info) if args.wait else Bus(cfg)
    except (zenoh.ZError, ValueError, OSError) as exc:
        link.close()
        text = str(exc).split(" at /")[0]
        print(
            f"twin mavlink: cannot join the twin at {', '.join(connect)}: {text}", file=sys.stderr
        )
        return 2
    if bus is None:  # stopped while waiting for the router
        link.close()
        return 0
    try:
        with bus:
            bridge = MavlinkBridge(
                bus,
                link,
                frame,
                rate_hz=args.rate_hz,
                source=args.source,
                telemetry_timeout_s=args.telemetry_timeout,
                position=args.position,
                target_system=args.target_system,
                send_yaw=not args.ignore_yaw,
                request_rates=not args.no_request_rates,
            )
            log.info("listening on %s for the autopilot; twin %s", args.mavlink, args.twin_id)
            bridge.run(stop)
            c = bridge.c
            log.info(
                "stopped: %d uav/state published, %d MAVLink messages, %d bad data, %d "
                "rejected fields, %d setpoints sent",
                c.published,
                c.mavlink_messages,
                c.bad_data,
                c.rejected_fields,
                c.setpoints_sent,
            )
    finally:
        link.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m twin.commands.mavlink``: the same as ``twin mavlink``."""
    p = argparse.ArgumentParser(
        prog="twin mavlink",
        description="Bridge a MAVLink autopilot into a tethertwin as its uav service.",
    )
    _arguments(p)
    return run_cli(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
