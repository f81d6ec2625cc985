"""The runtime of a device provider: find the twin, follow its clock, come back after a crash.

A provider replaces one of the twin's services (``disturbance``, ``winch``, ``uav``,
``planner``). It gives :class:`Provider` a model with two methods::

    step(tick, t_s, dt_s, inputs) -> {key suffix: message}   # outputs, headers left empty
    stats() -> {name: float}                                 # running figures for Health

and :meth:`Provider.run` does the rest, with zenoh and protobuf only (docs/interfaces.md):

* **finds the twin**: ``--connect EP``, else the endpoint file the launcher writes
  (:mod:`tethertwin_msgs.lifecycle`, the twin's own rule), else ``tcp/127.0.0.1:7447`` once a
  twin of its id is on that router; until then it waits and retries every 0.5 s, reading the
  file again each time (start it before or after the twin);
* **declares** its subscriptions (``clock`` and the service's inputs), then the liveliness
  token ``alive/<service>/<zid>``; every sample carries its source info;
* **stamps** ``header.source`` = ``<name>#<first 8 hex of its session's zid>``: a name of
  its own for every process, so a provider restarted by hand is a new source whose ``seq``
  starts at 0 on every key, and no consumer takes it for a repeat;
* **lockstep**: a clock grants every tick up to its ``tick``. The first clock decides the
  first tick F: the run's first clock (``header.seq == 0``) means F = 0; any later one
  (joining a run in progress, after a restart by hand) means F = its ``tick``. F is the
  initial step (no inputs needed); each later tick k waits for every input stamped k - 1
  whose provider holds its token, except inputs stamped at or before F when it joined late
  (they went out before it subscribed) and a provider's ticks before it came back; then
  it publishes outputs stamped k and ``ack/<service>`` with ``tick`` k. A stop clock ends
  the run once its tick is stepped; a stop clock as the very first one ends it at once,
  nothing stepped (never step 0..N in one go);
* **real time**: one step per clock tick, stamped with the clock's tick and sim time,
  newest inputs. Nothing is published before the first clock (the twin's recorder is up
  by then), unless ``--free-run``: with no clock for 1 s (``twin check`` on a bare router,
  no twin) it runs on its own wall clock at ``--rate-hz``, stamped with the last clock (0);
* **checks** its inputs (parse, header, finite floats, ``seq`` increasing per source) and
  drops the rest, counted; publishes ``health/<service>`` once a second and at exit
  (``published`` counts its data messages only, not acks or health);
* stops on SIGINT/SIGTERM (exit 0) or the clock's stop; SIGUSR2 prints every thread's stack
  to stderr (:class:`tethertwin_msgs.lifecycle.StopFlag`, as in the twin's processes).
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import time
from typing import Any, Protocol

import zenoh
from google.protobuf.message import Message

from tethertwin_msgs import KEYS, PROVIDES, READS, Ack, Clock, Health, tethertwin_pb2
from tethertwin_msgs.lifecycle import DEFAULT_ENDPOINT, StopFlag, read_endpoint, signals_blocked

RETRY_S = 0.5
FREE_RUN_AFTER_S = 1.0
"""Real time: no clock for this long (wall s), and the provider steps on its own clock."""
CATCH_UP_S = 0.05
"""Free-running, a step late by up to this much (wall s: sleep and poll jitter) keeps the
schedule; the ticks of a longer stall are skipped, not sent in a burst (0.25 s of catch-up,
12 steps at once after a busy machine's stall, read as 55 Hz in a 3 s conformance check)."""
HEALTH_S = 1.0
WAIT_TOLD_S = 2.0
"""Lockstep: an input waited for this long is said once (the clock waits; nothing is lost)."""
MAX_SOURCES = 64
LOCKSTEP, REALTIME = tethertwin_pb2.CLOCK_MODE_LOCKSTEP, tethertwin_pb2.CLOCK_MODE_REALTIME


class Model(Protocol):
    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: dict[str, Message]
    ) -> dict[str, Message]: ...

    def stats(self) -> dict[str, float]: ...


def say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def zenoh_config(connect: list[str]) -> zenoh.Config:
    """A client session to the twin's router: explicit endpoints, no multicast scouting.
    (Across machines, raise the lease: ``transport/link/tx/lease``, in ms, 5000 in the twin.)"""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("transport/link/tx/lease", "5000")
    return conf


def _twin_on(session, twin_id: str) -> bool:
    """Whether any liveliness token of twin ``twin_id`` (its supervisor's, a service's) is on
    the router of ``session``."""
    replies = session.liveliness().get(f"tethertwin/{twin_id}/alive/**", timeout=1.0)
    return any(reply.ok is not None for reply in replies)


def open_session(twin_id: str, connect: list[str], stop: StopFlag, who: str):
    """A session to the twin, waiting and retrying until its router is up (None: stopped)."""
    told = False
    while not stop.is_set():
        found = read_endpoint(twin_id)
        where = connect or [found or DEFAULT_ENDPOINT]
        try:
            with signals_blocked():
                session = zenoh.open(zenoh_config(where))
        except zenoh.ZError as exc:
            if "Unable to connect" not in str(exc):  # a bad endpoint: no point in waiting
                why = str(exc).split(" at /")[0]
                raise SystemExit(f"{who}: cannot join the twin: {why}") from None
        else:
            # With neither --connect nor an endpoint file the default endpoint is a guess: a
            # router there with no twin of this id on it (another twin's, while this one's
            # launcher has not written its file yet) is not joined; the file is read again.
            if connect or found or _twin_on(session, twin_id):
                if told:  # the router has just come up: let its own session settle first
                    stop.wait(RETRY_S)
                return session
            session.close()
        if not told:
            say(f"{who}: waiting for the twin at {', '.join(where)} (retrying every {RETRY_S} s)")
            told = True
        stop.wait(RETRY_S)
    return None


class StampedPublisher:
    """A publisher whose samples carry their source info (publisher id, sequence number):
    the twin takes a key only from the session holding its provider's token."""

    def __init__(self, session: zenoh.Session, key: str, cls) -> None:
        self._pub = session.declare_publisher(
            key,
            encoding=zenoh.Encoding.APPLICATION_PROTOBUF.with_schema(cls.DESCRIPTOR.full_name),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
        )
        self._sn = 0

    def put(self, payload: bytes) -> None:
        self._sn += 1
        self._pub.put(payload, source_info=zenoh.SourceInfo(self._pub.id, self._sn))


def _floats(msg: Message) -> list[float]:
    """Every float of a message, nested messages included."""
    out: list[float] = []
    for fd, value in msg.ListFields():
        many = fd.is_repeated
        if fd.type == fd.TYPE_MESSAGE:
            for item in value if many else [value]:
                out += _floats(item)
        elif fd.type in (fd.TYPE_DOUBLE, fd.TYPE_FLOAT):
            out += list(value) if many else [value]
    return out


class Inputs:
    """Checks on what is received, the twin's own: a bad message is dropped and counted."""

    def __init__(self, who: str) -> None:
        self.who = who
        self.last_seq: dict[tuple[str, str], int] = {}
        self.received = self.rejected = self.dropped = 0

    def accept(self, suffix: str, payload: bytes) -> Message | None:
        msg = KEYS[suffix]()
        try:
            msg.ParseFromString(payload)
        except Exception:  # DecodeError, or a RuntimeWarning on bad UTF-8
            return self._reject(suffix, "does not parse")
        if not msg.HasField("header"):
            return self._reject(suffix, "no header")
        if not all(math.isfinite(x) for x in _floats(msg)):
            return self._reject(suffix, "a number is not finite")
        at = (suffix, msg.header.source)
        last = self.last_seq.get(at)
        if last is None and len(self.last_seq) >= MAX_SOURCES:
            return self._reject(suffix, "too many sources")
        if last is not None and msg.header.seq <= last:
            return self._reject(suffix, f"seq {msg.header.seq} after {last}")
        self.dropped += 0 if last is None else msg.header.seq - last - 1
        self.last_seq[at] = msg.header.seq
        self.received += 1
        return msg

    def _reject(self, suffix: str, why: str) -> None:
        self.rejected += 1
        if self.rejected & (self.rejected - 1) == 0:  # the 1st, 2nd, 4th, ... of them
            say(f"{self.who}: dropped {suffix}: {why} (#{self.rejected})")
        return None


class Provider:
    """One provider process of ``service`` (see the module's docstring)."""

    def __init__(
        self,
        service: str,
        model: Model,
        *,
        twin_id: str = "default",
        name: str | None = None,
        connect: list[str] | None = None,
        rate_hz: float = 50.0,
        realtime_only: bool = False,
        free_run: bool = False,
    ) -> None:
        if service not in PROVIDES:
            raise ValueError(f"unknown service {service!r} (known: {', '.join(PROVIDES)})")
        self.service, self.model = service, model
        self.twin_id, self.name = twin_id, name or f"{service}-device"
        self.connect = list(connect or [])
        self.dt_free_s = 1.0 / rate_hz
        self.realtime_only = realtime_only
        self.free_run = free_run
        self.who = f"provider {service}"
        self.inputs = Inputs(self.who)
        self.inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self.prefix = f"tethertwin/{twin_id}/"
        self.source = ""
        self.seq: dict[str, int] = {}
        self.published = self.stale = 0
        self.up: dict[str, set[str]] = {}  # provider name -> zids holding its token
        self.provider_of = {k: n for n, keys in PROVIDES.items() for k in keys}
        # Lockstep: newest and per-tick inputs; from which tick each input is waited for.
        self.latest: dict[str, Message] = {}
        self.by_tick: dict[str, dict[int, Message]] = {k: {} for k in READS[service]}
        self.joined_at: dict[str, int] = {}
        self.rejoining: set[str] = set()
        self.first_tick: int | None = None
        self.next_tick = 0
        self.granted = -1
        self.stop_tick: int | None = None
        self.clock: Clock | None = None
        self.clock_wall = -math.inf
        self.exit_code = 0

    # -- the session -------------------------------------------------------------------

    def run(self) -> int:
        """Serve until a signal or the clock's stop; returns the exit status."""
        stop = StopFlag()
        session = open_session(self.twin_id, self.connect, stop, self.who)
        if session is None:
            return 0
        try:
            self.source = f"{self.name}#{str(session.zid())[:8]}"
            with signals_blocked():
                keep = [
                    session.declare_subscriber(self.prefix + k, self._on_sample)
                    for k in ("clock", *READS[self.service])
                ]
                keep.append(
                    session.liveliness().declare_subscriber(
                        self.prefix + "alive/**", self._on_token, history=True
                    )
                )
            keys = (*PROVIDES[self.service], f"ack/{self.service}", f"health/{self.service}")
            cls = {k: KEYS[k] if k in KEYS else KEYS[k.split("/")[0] + "/*"] for k in keys}
            self.pubs = {k: StampedPublisher(session, self.prefix + k, cls[k]) for k in keys}
            # After the subscriptions: whoever sees the token can rely on them; the zid chunk
            # binds the service's keys to this session (what the source info says).
            token = session.liveliness().declare_token(
                self.prefix + f"alive/{self.service}/{session.zid()}"
            )
            say(f"{self.who}: joined twin {self.twin_id!r} as source {self.source!r}")
            # A clock due from a twin (a run in progress re-sends one at once) comes first:
            # free-running before it would stamp tick 0 into a run at tick N.
            self.clock_wall = time.monotonic()
            self._loop(stop)
            self._health()
            token.undeclare()
            del keep
        finally:
            session.close()
        say(
            f"{self.who}: stopped after {self.published} messages "
            f"({self.inputs.received} inputs, {self.inputs.rejected} dropped as invalid, "
            f"{self.stale} stale); stats {json.dumps(self.model.stats())}"
        )
        return self.exit_code

    def _on_sample(self, sample: zenoh.Sample) -> None:
        # Zenoh's thread: no work and no Zenoh call here, just hand the bytes over.
        self.inbox.put((str(sample.key_expr)[len(self.prefix) :], sample.payload.to_bytes()))

    def _on_token(self, sample: zenoh.Sample) -> None:
        chunks = str(sample.key_expr)[len(self.prefix) :].split("/")
        alive = b"1" if sample.kind == zenoh.SampleKind.PUT else b""
        if len(chunks) == 3:
            self.inbox.put((f"token/{chunks[1]}/{chunks[2]}", alive))

    # -- the loop ----------------------------------------------------------------------

    def _loop(self, stop: StopFlag) -> None:
        next_health = next_free = time.monotonic()
        while not stop.is_set() and self.exit_code == 0:
            self._drain(timeout_s=0.005)
            now = time.monotonic()
            if (
                self.clock is not None
                and self.clock.mode == REALTIME
                and self.stop_tick is not None
            ):
                return
            if self.clock is not None and self.clock.mode == LOCKSTEP:
                if self._step_granted(now):
                    return
            elif self.free_run and now - self.clock_wall > FREE_RUN_AFTER_S and now >= next_free:
                clock = self.clock
                tick, t_s = (clock.tick, clock.sim_time_s) if clock else (0, 0.0)
                self._step(tick, t_s, self.dt_free_s, dict(self.latest), ack=False)
                next_free = max(next_free + self.dt_free_s, now - CATCH_UP_S)
            if now >= next_health and self.clock is not None:  # the recorder is up by then
                self._health()
                next_health = now + HEALTH_S

    def _drain(self, timeout_s: float) -> None:
        try:
            item = self.inbox.get(timeout=timeout_s)
        except queue.Empty:
            return
        while True:
            self._take(*item)
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return

    def _take(self, suffix: str, payload: bytes) -> None:
        if suffix.startswith("token/"):
            self._token(*suffix.split("/")[1:], alive=bool(payload))
            return
        msg = self.inputs.accept(suffix, payload)
        if msg is None:
            return
        if suffix == "clock":
            self._on_clock(msg)
            return
        self.latest[suffix] = msg
        if suffix in self.rejoining:  # its provider is back: waited for from this tick on
            self.rejoining.discard(suffix)
            self.joined_at[suffix] = msg.header.tick
        self.by_tick[suffix][msg.header.tick] = msg

    def _token(self, name: str, zid: str, alive: bool) -> None:
        holders = self.up.setdefault(name, set())
        if alive and not holders and self.first_tick is not None:
            self.rejoining |= {k for k in READS[self.service] if self.provider_of[k] == name}
        (holders.add if alive else holders.discard)(zid)

    def _on_clock(self, clock: Clock) -> None:
        self.clock_wall = time.monotonic()
        if clock.mode == LOCKSTEP and self.realtime_only:
            say(
                f"{self.who}: the twin runs in lockstep, but this device runs in real time "
                "only: start the twin with `twin launch --clock realtime`"
            )
            self.exit_code = 3
            return
        first = self.first_tick is None
        if first:
            self._first_clock(clock)
        if clock.mode == REALTIME:
            if clock.stop:
                self.stop_tick = clock.tick
            if self.clock is None or clock.tick > self.clock.tick:
                self.clock = clock
                self._step(clock.tick, clock.sim_time_s, clock.dt_s, dict(self.latest), False)
            return
        self.clock = clock
        self.granted = max(self.granted, clock.tick)
        if clock.stop:
            self.stop_tick = clock.tick

    def _first_clock(self, clock: Clock) -> None:
        """The first tick (see the module's docstring) and, joining late, from which tick the
        inputs are waited for."""
        late = clock.header.seq > 0
        self.first_tick = self.next_tick = clock.tick if late else 0
        for k in READS[self.service]:
            self.joined_at[k] = self.first_tick + 1 if late else 0
        if late:
            say(f"{self.who}: joining a run in progress at tick {clock.tick}")

    def _step_granted(self, now: float) -> bool:
        """Lockstep: step every granted tick whose inputs are in; True when the run is over."""
        if self.stop_tick is not None and self.next_tick > self.stop_tick:
            return True  # a stop as the first clock, or the stop tick is done
        dt_s = self.clock.dt_s
        while self.next_tick <= self.granted:
            k = self.next_tick
            inputs = self._inputs_for(k, now)
            if inputs is None:
                return False
            self._step(k, k * dt_s, dt_s, inputs, ack=True)
            self.next_tick += 1
            self._waiting_since = None
            for by_tick in self.by_tick.values():  # older than k - 1: never needed again
                for old in [t for t in by_tick if t < k - 1]:
                    del by_tick[old]
            if self.stop_tick is not None and k >= self.stop_tick:
                return True
        return False

    _waiting_since: float | None = None

    def _inputs_for(self, k: int, now: float) -> dict[str, Message] | None:
        """Inputs for tick k (stamped k - 1), or None while one whose provider is up is due."""
        chosen = dict(self.latest)
        if k == self.first_tick:
            return chosen
        missing = []
        for key in READS[self.service]:
            waited = self.up.get(self.provider_of[key]) and key not in self.rejoining
            if not waited or k - 1 < self.joined_at.get(key, 0):
                continue
            msg = self.by_tick[key].get(k - 1)
            if msg is None:
                missing.append(key)
            else:
                chosen[key] = msg
        if not missing:
            return chosen
        if self._waiting_since is None:
            self._waiting_since = now
        elif now - self._waiting_since > WAIT_TOLD_S and self._waiting_since > 0:
            say(f"{self.who}: tick {k}: waiting for {', '.join(missing)} stamped {k - 1}")
            self._waiting_since = -1.0  # said once per wait
        return None

    # -- output ------------------------------------------------------------------------

    def _stamp(self, suffix: str, msg: Message, tick: int, t_s: float) -> bytes:
        seq = self.seq.get(suffix, 0)
        self.seq[suffix] = seq + 1
        h = msg.header
        h.seq, h.tick, h.sim_time_s, h.source = seq, tick, t_s, self.source
        return msg.SerializeToString()

    def _step(self, tick: int, t_s: float, dt_s: float, inputs: dict[str, Message], ack: bool):
        for suffix, msg in self.model.step(tick, t_s, dt_s, inputs).items():
            self.pubs[suffix].put(self._stamp(suffix, msg, tick, t_s))
            self.published += 1
        if ack:
            key = f"ack/{self.service}"
            self.pubs[key].put(self._stamp(key, Ack(tick=tick, service=self.service), tick, t_s))

    def _health(self) -> None:
        c = self.clock
        tick, t_s = (c.tick, c.sim_time_s) if c is not None else (0, 0.0)
        if c is not None and c.mode == LOCKSTEP:
            tick = max(self.next_tick - 1, 0)
            t_s = tick * c.dt_s
        health = Health(
            service=self.service,
            received=self.inputs.received,
            dropped=self.inputs.dropped,
            rejected=self.inputs.rejected,
            stale=self.stale,
            published=self.published,
            cpu_time_s=time.process_time(),
            stats=self.model.stats(),
        )
        key = f"health/{self.service}"
        self.pubs[key].put(self._stamp(key, health, tick, t_s))


class _OldRate(argparse.Action):
    """``--rate``, ``--rate-hz`` before the twin's issue 24: still read for one release, with
    one deprecation line (the kit does not import the twin, so it says so itself)."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        print(f"{parser.prog}: --rate is deprecated, use --rate-hz", file=sys.stderr, flush=True)
        namespace.rate_hz = values


def arguments(parser: argparse.ArgumentParser, service: str) -> None:
    """The options every template shares, spelt as the twin's own processes spell them."""
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="Zenoh endpoint of the twin's router, e.g. tcp/127.0.0.1:7447 (repeatable; "
        f"default: the endpoint file twin launch writes for --twin-id, else {DEFAULT_ENDPOINT})",
    )
    parser.add_argument(
        "--twin-id",
        default="default",
        help="twin namespace: keys tethertwin/<id>/... (default 'default')",
    )
    parser.add_argument(
        "--name",
        default=f"{service}-device",
        help="device name; header.source is NAME#<session id>, new for every process",
    )
    parser.add_argument(
        "--rate-hz", type=float, default=50.0, metavar="HZ", help="--free-run rate (default 50)"
    )
    parser.add_argument("--rate", type=float, action=_OldRate, help=argparse.SUPPRESS)
    parser.add_argument(
        "--free-run",
        action="store_true",
        help="with no twin clock for 1 s, run on the wall clock at --rate-hz (to check the "
        "device with `twin check` on a bare router); by default it steps on the clock only",
    )


def serve(service: str, model: Model, args: argparse.Namespace, **extra: Any) -> int:
    """Run ``model`` as ``service`` with the shared options; the process's exit status."""
    if not 0.1 <= args.rate_hz <= 1000.0:
        raise SystemExit(f"provider {service}: --rate-hz must be in [0.1, 1000] Hz")
    return Provider(
        service,
        model,
        twin_id=args.twin_id,
        name=args.name,
        connect=args.connect,
        rate_hz=args.rate_hz,
        free_run=args.free_run,
        **extra,
    ).run()
