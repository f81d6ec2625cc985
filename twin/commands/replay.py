"""``twin replay``: a recording into Rerun (a file, the native viewer, or the web viewer)."""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

from twin.viewers import rerun_process
from twin.viewers import scene as rerun_scene
from twin.viewers.rrd import convert


def _interrupt(_signum: int, _frame: Any) -> None:
    raise KeyboardInterrupt


def serve_web(rrd: Path, web_port: int, grpc_port: int) -> int:
    """Serve ``rrd`` with Rerun's web viewer on loopback until Ctrl-C or SIGTERM.

    ``--serve-web`` only serves (``--web-viewer`` would also open a browser on this host).
    Either signal stops the Rerun server's whole process group, so no port stays bound.
    Returns the server's exit code, or 0 when stopped by a signal.
    """
    previous = signal.signal(signal.SIGTERM, _interrupt)
    proc = rerun_process.start_web_server(web_port, grpc_port, rrd)
    try:
        print(
            f"serving the web viewer (loopback only): {rerun_process.web_url(web_port, grpc_port)}"
        )
        print("Ctrl-C to stop", flush=True)
        return proc.wait()
    except KeyboardInterrupt:
        rerun_process.stop_server(proc)
        return 0
    finally:
        signal.signal(signal.SIGTERM, previous)


def _replay(args: argparse.Namespace) -> int:
    src = Path(args.file)
    if not src.exists():
        print(f"twin replay: error: {src}: no such file", file=sys.stderr)
        return 2
    out: Path | None = Path(args.save) if args.save else src.with_suffix(".rrd")
    if args.connect and not args.save:
        out = None
    rerun_process.analytics_off()
    try:
        cols, sent, wall = convert(src, save=out, connect=args.connect)
    except (OSError, ValueError) as exc:  # not MCAP, not the twin's, cannot write the .rrd
        print(f"twin replay: error: {exc}", file=sys.stderr)
        return 2
    if not cols.messages:  # an empty .rrd would look like a replay of nothing that happened
        if out is not None:
            out.unlink(missing_ok=True)
        print(
            f"twin replay: error: {src}: no message to show: it holds none of the keys replay "
            f"shows, or none could be read (twin info {src} says which)",
            file=sys.stderr,
        )
        return 1
    rows = sum(sent.values())
    print(
        f"{src}: {cols.messages} messages -> {rows} rows on {len(sent)} entities "
        f"in {wall:.2f} s" + (f", saved {out}" if out else "")
    )
    if args.connect:
        print(f"sent to {args.connect}")
        return 0
    at_s = rerun_scene.first_event_s(cols)
    if at_s is not None:  # the viewer opens at the start: say where to look
        print(f"first warning or error at {at_s:.2f} s of sim time (see the events log)")
    binary = rerun_process.rerun_binary()
    if args.web:
        return serve_web(out, args.web_port, args.grpc_port)
    if args.spawn or (not args.save and rerun_process.has_display()):
        env = rerun_process.analytics_off_env()
        subprocess.Popen([binary, str(out)], start_new_session=True, env=env)
        print(f"opened {out} in the Rerun viewer")
    else:
        print(f"open it with: rerun {out}   (or: twin replay {src} --web)")
    return 0


def add_replay_cli(sub: argparse._SubParsersAction) -> None:
    """``twin replay``."""
    p = sub.add_parser(
        "replay",
        help="show a recording in Rerun (3-D scene, time series, events on sim time)",
        description=(
            "Convert an MCAP recording (all files of a rotated one) to Rerun with a blueprint "
            "made for this twin (the same as twin viewer's, live): the 3-D scene and a 10 m "
            "close-up of the winch point (sea surface, boat, winch point, the tether as flown "
            "coloured by regime and the planner's reference tether, the UAV and its station, "
            "the wind), three tabs of time series (tension and length; clearance and heave vs "
            "tolerance at fixed length; wind and power) and the events per service, on the "
            "sim_time and tick timelines. It opens at the start and prints when the first "
            "warning or error came. "
            "Without an option it saves FILE.rrd next to the recording and, when "
            "a display exists (DISPLAY or WAYLAND_DISPLAY), opens it in the native viewer; "
            "on a headless machine it prints how to open it."
        ),
    )
    p.add_argument("file", metavar="FILE.mcap", help="the recording (its first file if rotated)")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--save", metavar="OUT.rrd", help="write the Rerun recording here")
    out.add_argument(
        "--web",
        action="store_true",
        help="serve Rerun's web viewer with the recording, bound to 127.0.0.1 only",
    )
    p.add_argument(
        "--connect",
        metavar="URL",
        help="send to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy",
    )
    p.add_argument(
        "--spawn", action="store_true", help="open the native viewer afterwards (needs a display)"
    )
    p.add_argument("--web-port", type=int, default=9090, help="HTTP port of --web (9090)")
    p.add_argument("--grpc-port", type=int, default=9876, help="gRPC port of --web (9876)")
    p.set_defaults(func=_replay)
