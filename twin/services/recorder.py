"""The recorder: every message of the twin into MCAP (see ``twin/recording/`` for the format).

Subscribes to ``**`` of the twin with a Zenoh advanced subscriber into a queue inside Zenoh
(no Python thread or wake-up per sample), takes it in batches and writes the payload bytes
as received. The subscriber asks every advanced publisher with a cache for its history
(also publishers that appear later) and recovers samples it missed: so a recorder started
late, or restarted with ``--continue-recording`` after it was killed, still records what
was published while it was not there, as far as the publishers' caches reach. Because
zenoh-ext drops a publisher's older samples once a newer one was delivered, it also asks the
caches itself (``Bus.query_caches``): when a continued recording starts, when a new one sees
its first clock (every service is up then, and its cache holds what it published before the
recorder subscribed), and before it closes a file that lacks something (docs/recording.md).

It is a normal service for the launcher: the same common options, the liveliness token
``alive/recorder`` declared after its subscription (whoever sees it can rely on the
subscription), ``health/recorder`` about once a second (received, written as ``published``,
sequence gaps as ``dropped``, messages without a usable header or time, or with numbers no
scene can be made of, as ``rejected``; if writing failed, ``last_error`` and the stat
``recording_failed_at_s``). It does not step on the clock and never acknowledges it. No
single message stops it: each is written raw, whatever it holds.

It ends the file cleanly (summary, index, per-key figures) after the clock's ``stop`` once
the twin has been quiet for ``--quiet-s`` (0.5 s), on SIGINT/SIGTERM (writing what is queued
for at most DRAIN_MAX_S), or when its launcher dies (``--parent-pid``). The open chunk is
written out every ``--flush-s`` (0.2 s), so a SIGKILL loses at most that much (``twin
recover`` completes such a file). If the disk fills up, the file is cut back to its last
whole record and closed, the error is logged and reported, and it goes on counting until
the run ends (exit code 1). A file deleted or renamed under it is noticed within
``--flush-s``, said (a ``recording-lost`` event: where the messages are) and written on in
the next segment. What a device with plain publishers sent before the subscription was up is
judged by the source's cadence (:class:`twin.recording.EarlySources`): no loss.

Exit codes: 0 recorded to the end, 1 the recording failed on the way (disk full, I/O
error), 2 it could not start (bad scenario, a target that cannot be written).
"""

from __future__ import annotations

import argparse
import collections
import logging
import sys
import threading
import time
from pathlib import Path

import zenoh
from google.protobuf.message import DecodeError

from twin import recording
from twin.bus.inbox import Inbox
from twin.bus.lifecycle import StopFlag
from twin.bus.process import die_with_parent
from twin.bus.publisher import Publisher
from twin.bus.session import Bus
from twin.bus.trust import PIN_WAIT_S, TOKEN_QUERY_S
from twin.contract import msgs, scenario
from twin.service.options import bus_config, parser

log = logging.getLogger("recorder")

NAME = "recorder"
POLL_S = 0.002
"""Sleep when nothing is queued: a batch then holds ~20 messages at full lockstep speed."""
LINGER_MAX_S = 5.0
"""After the clock's stop, exit at the latest this long (wall) even if messages keep coming."""
DRAIN_MAX_S = 5.0
"""On stopping, write what is queued for at most this long (wall s), then finish the file."""
INBOX_CAPACITY = 65536
BATCH_MAX = 1000
"""Messages written between two looks at the clock and health: 5000 (~0.5 s of CPU under a
flood) kept a starved recorder from reporting for 3 s, and it was taken for hung (seen on CI)."""
HOLD_MAX_S = 5.0
"""Longest a sample from the cache subscription waits for the live queue to drain (s)."""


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
        default=recording.FLUSH_S,
        metavar="S",
        help="write the open chunk out this often (wall s): what a SIGKILL can lose",
    )
    p.add_argument(
        "--scene-hz",
        type=float,
        default=recording.SCENE_HZ,
        metavar="HZ",
        help="rate (sim time) of the derived Foxglove scene and tether point cloud "
        f"(default {recording.SCENE_HZ:g}; 0: every tether/state)",
    )
    p.add_argument(
        "--no-foxglove", action="store_true", help="do not write the derived Foxglove channels"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing --record FILE.mcap (and its later segments)",
    )
    p.add_argument(
        "--continue-recording",
        action="store_true",
        help="a restarted recorder: write the next segment file of the --record FILE.mcap "
        "recording (FILE.001.mcap, ...), on the same time base, and recover from the "
        "publishers' caches what was published while no recorder ran",
    )
    p.add_argument(
        "--attach",
        metavar="FILE",
        help="the scenario file as written, attached to the recording (default: the "
        "--scenario file; twin launch hands --scenario the resolved one, whose every key is "
        "in the tethertwin.run metadata as scenario_resolved)",
    )
    p.add_argument(
        "--duration-s",
        type=float,
        metavar="S",
        help="the run's duration (sim s) for the tethertwin.run metadata (default: the scenario's)",
    )
    p.add_argument(
        "--quiet-s",
        type=float,
        default=0.5,
        metavar="S",
        help="after the clock's stop, finish once nothing arrived for this long",
    )
    return p


def _source(rec: recording.Recorder) -> str:
    """The header source of what this process publishes: ``recorder``, and for a restarted
    one ``recorder#<segment>``, so its health is not taken for a repeat of the first's."""
    return NAME if rec.first_segment == 0 else f"{NAME}#{rec.first_segment}"


def _health(
    rec: recording.Recorder, seq: int, t_s: float, tick: int, loop: tuple[float, float, int]
) -> msgs.Health:
    total_s, max_s, batches = loop
    health = msgs.Health(
        header=msgs.Header(seq=seq, tick=tick, sim_time_s=t_s, source=_source(rec)),
        service=NAME,
        received=sum(k.received for k in rec.keys.values()),
        dropped=rec.dropped,
        rejected=rec.rejected,
        published=rec.written,
        loop_time_mean_ms=1e3 * total_s / max(batches, 1),
        loop_time_max_ms=1e3 * max_s,
        last_error=rec.failure,
        cpu_time_s=time.process_time(),
    )
    health.stats["segment"] = float(rec.segment_index)
    health.stats["recovered"] = float(rec.recovered)
    if rec.failed_at_s is not None:
        health.stats["recording_failed_at_s"] = rec.failed_at_s
    return health


def _put_health(pub: Publisher, rec: recording.Recorder, health: msgs.Health) -> None:
    """Publish the recorder's health and record it: its inboxes never get its own puts."""
    payload = health.SerializeToString()
    pub.put(payload)
    rec.write(f"health/{NAME}", payload)


def subscribe_history(bus: Bus) -> Inbox:
    """Everything of the twin through the bus's history inbox: what the advanced publishers'
    caches hold, also from a publisher that appears later (e.g. a restarted service).

    It is the second subscription, for what the live one missed, not the only one: zenoh-ext
    1.10 drops a sample without source info whose timestamp is not newer than the last from
    the same clock, and a router stamps all it forwards with its one clock, so samples of
    plain publishers arriving interleaved would be lost (measured: a few in 2,000).
    """
    return bus.inbox("**", INBOX_CAPACITY, history=True)


class Held:
    """The samples of the cache subscription, held until their live copy had its chance.

    The cache subscription also delivers every live sample, about when the live one does;
    written only once the live queue has been emptied after it arrived, such a copy is
    always a duplicate and is dropped, so live samples keep their publishing order. What
    stays new is what only a cache held (history, a recovered miss): it is written when it
    comes, after newer live samples of its key if they overtook it (its log time says where
    it belongs).
    """

    def __init__(self, inbox: Inbox) -> None:
        self._inbox = inbox
        self._held: collections.deque[tuple[float, str, bytes]] = collections.deque()

    def take(self, live_drained: bool, now: float) -> list[tuple[str, bytes]]:
        """Queue what arrived; return what was held before the live queue was drained (or
        for HOLD_MAX_S under a flood that never drains it)."""
        self._held.extend((now, k, p) for k, p in self._inbox.take(BATCH_MAX))
        out = []
        while self._held and (live_drained or now - self._held[0][0] > HOLD_MAX_S):
            if self._held[0][0] >= now:  # arrived with this batch: its live copy may follow
                break
            _t, key, payload = self._held.popleft()
            out.append((key, payload))
        return out

    def rest(self) -> list[tuple[str, bytes]]:
        """Everything still held (at the end: the live queue has been drained)."""
        out = [(k, p) for _t, k, p in self._held]
        self._held.clear()
        return out


def _record_queued(
    rec: recording.Recorder, inbox: Inbox, history: Held
) -> tuple[list[tuple[str, bytes, float | None]], int]:
    """Write what is queued: live samples first, then those only the publishers' caches
    gave (see :class:`Held`). Returns the live samples (suffix, payload, when the router
    took it in) and how many came from the caches.

    At most BATCH_MAX live ones at a time: flushing and health go on under a flood.
    """
    batch = inbox.take(BATCH_MAX)
    for suffix, payload, routed_s in batch:
        rec.write(suffix, payload, sent_s=routed_s)
    cached = history.take(len(batch) < BATCH_MAX, time.monotonic())
    for suffix, payload in cached:
        rec.write(suffix, payload, recovered=True)
    return batch, len(cached)


def _ask_caches(bus: Bus, cached: Inbox) -> None:
    """Ask every publisher's cache for all it holds (see :meth:`Bus.query_caches`)."""
    try:
        n = bus.query_caches(cached)
    except zenoh.ZError as exc:  # the session is closing: nothing more will come
        log.warning("asking the publishers' caches failed: %s", exc)
        return
    log.info("the publishers' caches answered with %d samples", n)


def _ask_caches_in_thread(bus: Bus, cached: Inbox) -> None:
    """:func:`_ask_caches` without holding up the recording (the answers are queued)."""
    threading.Thread(target=_ask_caches, args=(bus, cached), daemon=True).start()


def _drain(rec: recording.Recorder, inbox: Inbox, history: Held, deadline: float) -> None:
    """Write what is queued (see :func:`_record_queued`) until the queues are empty or the
    ``deadline`` (monotonic s). A twin still publishing (a signal mid-run), with the recorder
    its slowest reader holding the link back, never lets them empty before the run ends."""
    while any(_record_queued(rec, inbox, history)) and time.monotonic() < deadline:
        pass


def _record_held(rec: recording.Recorder, inbox: Inbox, history: Held, cached: Inbox) -> None:
    """Write what is queued, and what the filter holds until its senders' tokens are
    judged (bounded: a sample is judged at the latest after PIN_WAIT_S and one token query)."""
    deadline = time.monotonic() + PIN_WAIT_S + TOKEN_QUERY_S
    while True:
        _drain(rec, inbox, history, deadline)
        if not (cached.gate.holding or inbox.gate.holding) or time.monotonic() > deadline:
            return
        time.sleep(POLL_S)


def _clock(payload: bytes) -> msgs.Clock | None:
    """The clock in a payload, or None if it does not parse (it is recorded all the same)."""
    try:
        return msgs.Clock.FromString(payload)
    except DecodeError:
        return None


def _target(args: argparse.Namespace, name: str) -> tuple[Path, int]:
    """Where to write and the first segment index (RecordingTargetError if it cannot be)."""
    if args.continue_recording:
        first = Path(args.record)
        if first.suffix != ".mcap":
            raise recording.RecordingTargetError(
                f"--continue-recording needs the recording's first file, not {first}"
            )
        return first, recording.next_segment(first)
    recording.check_target(args.record, overwrite=args.overwrite)
    path = recording.resolve_output(args.record, name, args.twin_id)
    if args.overwrite:
        recording.remove_segments(path)
    return path, 0


def run(args: argparse.Namespace, stop: StopFlag) -> int:
    """Record until the clock stops (and the twin is quiet) or a signal arrives."""
    try:
        sc = scenario.load(args.scenario).with_run(
            seed=args.seed, clock=args.clock, rate_hz=args.rate_hz
        )
        written = scenario.load(args.attach) if args.attach else sc
    except scenario.ScenarioError as exc:
        print(f"{NAME}: {exc}", file=sys.stderr)
        return 2
    try:
        path, first_segment = _target(args, sc.name)
    except recording.RecordingTargetError as exc:
        print(f"{NAME}: {exc}", file=sys.stderr)
        return 2
    # A continued recording keeps the first segment's time base: log times line up.
    epoch_ns = recording.recording_epoch_ns(path) if first_segment else None
    info = recording.run_metadata(
        scenario_name=sc.name,
        scenario_path=written.path,
        scenario_digest=written.digest,
        seed=sc.run.seed,
        mode=sc.run.clock,
        rate_hz=sc.run.rate_hz,
        duration_s=args.duration_s if args.duration_s is not None else sc.run.duration_s,
        twin_id=args.twin_id,
        without=args.without,
        start_epoch_ns=epoch_ns or time.time_ns(),
    )
    info["scenario_resolved"] = sc.resolved_text()  # what every process of the run loaded
    cfg = bus_config(args, NAME)
    scene_period = 1.0 / args.scene_hz if args.scene_hz > 0 else 0.0
    with Bus(cfg) as bus:
        inbox = bus.inbox("**", INBOX_CAPACITY, stamped=True)
        # What a plain publisher sent before is in no file. Unix s, as the router's stamps
        # the early sources are judged by: never the time a held or late sample was taken.
        subscribed = time.time()
        cached = subscribe_history(bus)
        history = Held(cached)
        rec = recording.Recorder(
            path,
            info,
            scenario_text=written.text,
            scenario_name=Path(written.path).name
            if written.path.endswith(".toml")
            else "scenario.toml",
            rotate_s=args.rotate_s,
            flush_s=args.flush_s,
            foxglove=not args.no_foxglove,
            scene_period_s=scene_period,
            first_segment=first_segment,
            started=None if first_segment else subscribed,
        )
        news = News(bus, rec)
        health_pub = bus.publisher(f"health/{NAME}")
        # After the subscription: whoever sees the token can rely on it.
        bus.declare_token(f"alive/{NAME}")
        log.info("recording to %s", rec.files[0])
        if first_segment:  # what was missed while down, before the caches move on
            _ask_caches_in_thread(bus, cached)
        asked = bool(first_segment)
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
                started = time.perf_counter()
                batch, recovered = _record_queued(rec, inbox, history)
                if not batch and not recovered:
                    time.sleep(POLL_S)
                if batch:  # never its own health (see _put_health)
                    last_input = time.monotonic()
                for suffix, payload, _routed in batch:
                    if suffix == "clock" and (clock := _clock(payload)) is not None:
                        tick, t_s = clock.tick, clock.sim_time_s
                        if not asked:  # every service is up: its caches hold its start
                            asked = True
                            _ask_caches_in_thread(bus, cached)
                        if clock.stop and stopped_at is None:
                            stopped_at = time.monotonic()
                if batch:
                    elapsed = time.perf_counter() - started
                    loop_total += elapsed
                    loop_max = max(loop_max, elapsed)
                    batches += 1
                now = time.monotonic()
                rec.tick(now)
                news.tell(tick, t_s)
                if now >= next_health:
                    _put_health(
                        health_pub,
                        rec,
                        _health(rec, health_seq, t_s, tick, (loop_total, loop_max, batches)),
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
            # What is already queued belongs to the run; what keeps coming is cut off.
            _drain(rec, inbox, history, time.monotonic() + DRAIN_MAX_S)
            if first_segment or rec.lacking:  # the caches may hold what is not here yet
                _ask_caches(bus, cached)
                _record_held(rec, inbox, history, cached)
            for suffix, payload in history.rest():
                rec.write(suffix, payload, recovered=True)
            loop = (loop_total, loop_max, batches)
            _put_health(health_pub, rec, _health(rec, health_seq, t_s, tick, loop))
        finally:
            files = rec.close(reason)
            news.tell(tick, t_s)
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
    if rec.failure:
        log.error("%s", rec.failure)
        return 1
    return 0


class News:
    """What went wrong with the recording, told once each: logged (the console), sent as an
    ``events`` error (``recording-failed``: writing stopped; ``recording-lost``: a file was
    deleted or renamed mid-run, and where the recording goes on) and, while the file is
    open, recorded in it."""

    def __init__(self, bus: Bus, rec: recording.Recorder) -> None:
        self._bus, self._rec = bus, rec
        self._seq = 0
        self._failed = False
        self._lost = 0
        self.tell(0, 0.0)

    def tell(self, tick: int, t_s: float) -> None:
        """Tell what is new since the last call."""
        rec = self._rec
        for lost in rec.lost[self._lost :]:
            self._lost += 1
            on = f"; recording on in {rec.files[-1]}" if not rec.failure else ""
            self._put("recording-lost", recording.describe_lost(lost) + on, tick, t_s)
        if rec.failure and not self._failed:
            self._failed = True
            self._put("recording-failed", rec.failure, tick, rec.failed_at_s or 0.0)

    def _put(self, kind: str, text: str, tick: int, t_s: float) -> None:
        log.error("%s", text)
        rec = self._rec
        payload = msgs.Event(
            header=msgs.Header(seq=self._seq, tick=tick, sim_time_s=t_s, source=_source(rec)),
            severity=msgs.SEVERITY_ERROR,
            kind=kind,
            service=NAME,
            text=text,
        ).SerializeToString()
        self._seq += 1
        self._bus.put("events", payload)
        if not rec.finished:
            rec.write("events", payload)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m twin.services.recorder``."""
    logging.basicConfig(level=logging.INFO, format=f"{NAME}: %(message)s")
    args = build_parser().parse_args(argv)
    stop = StopFlag()
    if args.parent_pid:
        die_with_parent(args.parent_pid)
    return run(args, stop)


if __name__ == "__main__":
    sys.exit(main())
