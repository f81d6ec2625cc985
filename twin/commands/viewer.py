"""``twin viewer``: the live Rerun viewer of a running twin (twin/viewers/live.py)."""

from __future__ import annotations

import argparse
import sys

import zenoh

from twin.bus.lifecycle import StopFlag, default_connect
from twin.service.options import add_twin_options, renamed
from twin.viewers import rerun_process
from twin.viewers.live import NAME, QUEUE_MESSAGES, LiveViewer, ViewerOptions


def _viewer(args: argparse.Namespace) -> int:
    from twin.bus.keys import check_twin_id

    if args.parent_pid:
        from twin.bus.process import die_with_parent

        die_with_parent(args.parent_pid)
    try:
        twin_id = check_twin_id(args.twin_id)
    except ValueError as exc:
        print(f"twin viewer: error: {exc}", file=sys.stderr)
        return 2
    opts = ViewerOptions(
        twin_id=twin_id,
        connect=args.connect or default_connect(twin_id),
        tls_dir=args.secure,
        show=args.show,
        save=args.save,
        web_port=args.web_port,
        grpc_port=args.grpc_port,
        queue_messages=args.queue,
        serve_after_stop=not args.exit_at_stop,
    )
    if opts.show is None and opts.save is None:
        opts.show = "spawn" if rerun_process.has_display() else "web"
    stop = StopFlag()
    viewer = LiveViewer(opts)
    try:
        r = viewer.run(stop)
    except (OSError, zenoh.ZError) as exc:  # no display or server; no router or TLS files
        print(f"twin viewer: error: {exc}", file=sys.stderr)
        return 1
    print(
        f"viewer: {r.received} messages shown as {r.rows} rows in {r.batches} batches; "
        f"dropped {r.dropped} (queue full), {r.undecodable} undecodable"
        + (f"; saved {opts.save}" if opts.save else ""),
        flush=True,
    )
    return 0


def add_viewer_cli(sub: argparse._SubParsersAction) -> None:
    """``twin viewer``."""
    p = sub.add_parser(
        "viewer",
        help="watch a running twin live in Rerun (the scene and plots of twin replay)",
        description=(
            "Subscribe to a twin's keys (read-only: nothing published, never in the "
            "lockstep clock set) and show them in Rerun with the layout of twin replay, on "
            "sim time. It never slows the clock: a full queue drops messages and counts them "
            "(printed at the end). It ends after the run's clock stops; a web server keeps "
            "serving until Ctrl-C. Rerun's analytics are switched off in what it starts. "
            f"With --secure it joins as the read-only identity {NAME!r} ({NAME}.pem, {NAME}.key)."
        ),
    )
    add_twin_options(p)
    show = p.add_argument(
        "--show",
        metavar="spawn|web|URL",
        help="spawn: native viewer; web: web viewer on 127.0.0.1 (prints its URL); or the "
        "URL of a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy (default: spawn "
        "with a display, else web; none with only --save)",
    )
    renamed(p, "--mode", show)
    p.add_argument("--save", metavar="FILE.rrd", help="also write what is shown to this file")
    p.add_argument("--web-port", type=int, default=0, help="HTTP port of web (0: a free one)")
    p.add_argument("--grpc-port", type=int, default=0, help="gRPC port of web/spawn (0: free)")
    p.add_argument(
        "--queue",
        type=int,
        default=QUEUE_MESSAGES,
        metavar="N",
        help=f"messages held before dropping ({QUEUE_MESSAGES})",
    )
    p.add_argument(
        "--exit-at-stop",
        action="store_true",
        help="with web: stop serving when the run ends (what twin launch --viewer does)",
    )
    p.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    p.set_defaults(func=_viewer)
