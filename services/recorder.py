"""The recorder: every message of the twin into MCAP (see ``twin/record.py`` for the format).

Subscribes to ``**`` of the twin into a queue inside Zenoh (:meth:`twin.bus.Bus.inbox`: no
Python thread or wake-up per sample), takes it in batches and writes the payload bytes as
received. It is a
normal service for the launcher: the same common options, the liveliness token
``alive/recorder`` declared after its subscription (whoever sees it can rely on the
subscription), ``health/recorder`` about once a second (received, written as ``published``,
sequence gaps as ``dropped``, headerless payloads as ``rejected``). It does not step on the
clock and never acknowledges it.

It ends the file cleanly (summary, index, per-key figures) after the clock's ``stop`` once
the twin has been quiet for ``--quiet-s`` (0.5 s), on SIGINT/SIGTERM, or when its launcher
dies (``--parent-pid``). The open chunk is written out every ``--flush-s`` (0.2 s), so a
SIGKILL loses at most that much (``twin recover`` completes such a file).
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from pathlib import Path

from twin import msgs, record, scenario
from twin.bus import Bus, StopFlag
from twin.service import bus_config, die_with_parent, parser

log = logging.getLogger("recorder")

NAME = "recorder"
POLL_S = 0.002
"""Sleep when nothing is queued: a batch then holds ~20 messages at full lockstep speed."""
LINGER_MAX_S = 5.0
"""After the clock's stop, exit at the latest this long (wall) even if messages keep coming."""


def build_parser() -> argparse.ArgumentParser:
    """The common service options plus the recorder's own."""
    p = parser(NAME)
    p.description = (
        "Record every message of a tethertwin to MCAP (one channel per key, protobuf schemas, "
        "zstd chunks, flushed every --flush-s, Foxglove 3-D channels derived from the data). "
        "Ends the file after the clock's stop, on SIGINT/SIGTERM or when the launcher dies."
    )
    p.add_argument(
        "--record",
        default="recordings",
        metavar="PATH",
        help="a .mcap file, or a directory for <scenario>-<twin>-<UTC time>.mcap "
        "(default: recordings/)",
    )
    p.add_argument(
        "--rotate-s",
        type=float,
        metavar="S",
        help="start a new file every S seconds of sim time (<stem>.001.mcap, ...)",
    )
    p.add_argument(
        "--flush-s",
        type=float,
        default=record.FLUSH_S,
        metavar="S",
        help="write the open chunk out this often (wall s): what a SIGKILL can lose",
    )
    p.add_argument(
        "--scene-hz",
        type=float,
        default=record.SCENE_HZ,
        metavar="HZ",
        help="rate (sim time) of the derived Foxglove scene and tether point cloud "
        f"(default {record.SCENE_HZ:g}; 0: every tether/state)",
    )
    p.add_argument(
        "--no-foxglove", action="store_true", help="do not write the derived Foxglove channels"
    )
    p.add_argument(
        "--quiet-s",
        type=float,
        default=0.5,
        metavar="S",
        help="after the clock's stop, finish once nothing arrived for this long",
    )
    return p


def _health(
    rec: record.Recorder, seq: int, t_s: float, tick: int, loop: tuple[float, float, int]
) -> msgs.Health:
    total_s, max_s, batches = loop
    return msgs.Health(
        header=msgs.Header(seq=seq, tick=tick, sim_time_s=t_s, source=NAME),
        service=NAME,
        received=sum(k.received for k in rec.keys.values()),
        dropped=rec.dropped,
        rejected=sum(k.no_header for k in rec.keys.values()),
        published=rec.written,
        loop_time_mean_ms=1e3 * total_s / max(batches, 1),
        loop_time_max_ms=1e3 * max_s,
        last_error="",
        cpu_time_s=time.process_time(),
    )


def run(args: argparse.Namespace, stop: StopFlag) -> int:
    """Record until the clock stops (and the twin is quiet) or a signal arrives."""
    try:
        sc = scenario.load(args.scenario).with_run(
            seed=args.seed, mode=args.clock, rate_hz=args.rate
        )
    except scenario.ScenarioError as exc:
        print(f"{NAME}: {exc}", file=sys.stderr)
        return 2
    path = record.resolve_output(args.record, sc.name, args.twin_id)
    info = record.run_metadata(
        scenario_name=sc.name,
        scenario_path=sc.path,
        scenario_digest=sc.digest,
        seed=sc.run.seed,
        mode=sc.run.mode,
        rate_hz=sc.run.rate_hz,
        duration_s=sc.run.duration_s,
        twin_id=args.twin_id,
        without=args.without,
        start_epoch_ns=time.time_ns(),
    )
    cfg = bus_config(args, NAME)
    scene_period = 1.0 / args.scene_hz if args.scene_hz > 0 else 0.0
    with Bus(cfg) as bus:
        inbox = bus.inbox("**")
        rec = record.Recorder(
            path,
            info,
            scenario_text=sc.text,
            scenario_name=Path(sc.path).name if sc.path.endswith(".toml") else "scenario.toml",
            rotate_s=args.rotate_s,
            flush_s=args.flush_s,
            foxglove=not args.no_foxglove,
            scene_period_s=scene_period,
        )
        health_pub = bus.publisher(f"health/{NAME}")
        # After the subscription: whoever sees the token can rely on it.
        bus.declare_token(f"alive/{NAME}")
        log.info("recording to %s", path)
        reason = "interrupted"
        health_seq = 0
        next_health = time.monotonic()
        stopped_at: float | None = None
        last_input = time.monotonic()
        tick, t_s = 0, 0.0
        loop_total = loop_max = 0.0
        batches = 0
        try:
            while not stop:
                # At most 5000 at a time: flushing and health go on under a flood.
                batch = inbox.take(5000)
                if not batch:
                    time.sleep(POLL_S)
                started = time.perf_counter()
                for suffix, payload in batch:
                    rec.write(suffix, payload)
                    if suffix != f"health/{NAME}":
                        last_input = time.monotonic()
                    if suffix == "clock":
                        clock = msgs.Clock.FromString(payload)
                        tick, t_s = clock.tick, clock.sim_time_s
                        if clock.stop and stopped_at is None:
                            stopped_at = time.monotonic()
                if batch:
                    elapsed = time.perf_counter() - started
                    loop_total += elapsed
                    loop_max = max(loop_max, elapsed)
                    batches += 1
                now = time.monotonic()
                rec.tick(now)
                if now >= next_health:
                    health_pub.put(
                        _health(rec, health_seq, t_s, tick, (loop_total, loop_max, batches))
                    )
                    health_seq += 1
                    next_health = now + sc.run.health_period_s
                if stopped_at is not None and (
                    now - last_input >= args.quiet_s or now - stopped_at >= LINGER_MAX_S
                ):
                    reason = "clock-stop"
                    break
            else:
                reason = f"signal {stop.signum}" if stop.signum else "stopped"
            # What is already queued belongs to the run.
            while batch := inbox.take():
                for item in batch:
                    rec.write(*item)
            health_pub.put(_health(rec, health_seq, t_s, tick, (loop_total, loop_max, batches)))
        finally:
            files = rec.close(reason)
    total = sum(k.received for k in rec.keys.values())
    log.info(
        "%s: %d messages received, %d written, %d lost by sequence gaps, %d file(s): %s",
        reason,
        total,
        rec.written,
        rec.dropped,
        len(files),
        files[0],
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m services.recorder``."""
    logging.basicConfig(level=logging.INFO, format=f"{NAME}: %(message)s")
    args = build_parser().parse_args(argv)
    stop = StopFlag()
    if args.parent_pid:
        die_with_parent(args.parent_pid)
    return run(args, stop)


if __name__ == "__main__":
    sys.exit(main())
