"""``twin check``'s watch: a provider's keys, the clock and its liveliness token, heard for a
while and counted (:func:`observe`); :mod:`twin.commands.check_verdicts` judges what it saw.

Arrival times are monotonic wall seconds; sim times come from the messages' headers (s).
"""

from __future__ import annotations

import math
import queue
import time
from collections import Counter
from dataclasses import dataclass, field

from google.protobuf.message import Message

from twin.bus.lifecycle import StopFlag
from twin.bus.session import Bus
from twin.contract import msgs, topology
from twin.contract.validate import InvalidMessage, decode
from twin.service.inputs import STALE_S

JOIN_AFTER_S = 0.3
"""A token appearing this long (wall s) into the watch is a process (re)started meanwhile."""
TOKEN_WAIT_S = 5.0
"""Wall time the watch waits for the provider's token before its window starts."""


class UsageError(ValueError):
    """Bad arguments or an unreachable network: exit status 2."""


@dataclass
class SourceStats:
    """Sequence and time bookkeeping for one (key, source)."""

    messages: int = 0
    last_seq: int | None = None
    last_time_s: float = -math.inf
    dropped: int = 0
    repeats: int = 0
    reorders: int = 0
    rewinds: int = 0
    first_problem: str = ""

    def add(self, header: msgs.Header) -> None:
        self.messages += 1
        seq, t = header.seq, header.sim_time_s
        if self.last_seq is not None:
            if seq == self.last_seq:
                self.repeats += 1
                self.first_problem = self.first_problem or f"seq {seq} repeated"
            elif seq < self.last_seq:
                self.reorders += 1
                self.first_problem = self.first_problem or f"seq {seq} after {self.last_seq}"
            else:
                self.dropped += seq - self.last_seq - 1
            if t < self.last_time_s:
                self.rewinds += 1
                self.first_problem = (
                    self.first_problem or f"sim time {t!r} s after {self.last_time_s!r} s"
                )
        if self.last_seq is None or seq > self.last_seq:
            self.last_seq = seq
        self.last_time_s = max(self.last_time_s, t)


@dataclass
class KeyStats:
    """Everything seen on one key during the observation."""

    key: str
    cls: type[Message]
    messages: int = 0
    valid: int = 0
    invalid: Counter[str] = field(default_factory=Counter)
    first_error: dict[str, str] = field(default_factory=dict)
    first_wall: float | None = None
    last_wall: float | None = None
    max_interval_s: float = 0.0
    first_sim: float | None = None
    last_sim: float | None = None
    sources: dict[str, SourceStats] = field(default_factory=dict)
    #: Per source, the token holders (zids) it came from, and its first seq seen.
    holders: dict[str, set[str | None]] = field(default_factory=dict)
    first_seq: dict[str, int] = field(default_factory=dict)
    lag_checked: int = 0
    lagging: int = 0
    max_lag_s: float = 0.0

    def add(
        self, payload: bytes, wall: float, clock: msgs.Clock | None, holder: str | None = None
    ) -> None:
        """Account one payload that arrived at monotonic time ``wall``."""
        self.messages += 1
        if self.last_wall is not None:
            self.max_interval_s = max(self.max_interval_s, wall - self.last_wall)
        if self.first_wall is None:
            self.first_wall = wall
        self.last_wall = wall
        try:
            msg = decode(self.cls, payload)
        except InvalidMessage as err:
            self.invalid[err.kind] += 1
            self.first_error.setdefault(err.kind, str(err))
            return
        self.valid += 1
        h = msg.header
        self.sources.setdefault(h.source, SourceStats()).add(h)
        self.holders.setdefault(h.source, set()).add(holder)
        self.first_seq.setdefault(h.source, h.seq)
        self.first_sim = h.sim_time_s if self.first_sim is None else self.first_sim
        self.last_sim = h.sim_time_s
        if clock is not None and clock.mode == msgs.CLOCK_MODE_REALTIME:
            lag = clock.sim_time_s - h.sim_time_s
            self.lag_checked += 1
            self.lagging += lag > STALE_S
            self.max_lag_s = max(self.max_lag_s, lag)


@dataclass
class Observation:
    """What :func:`observe` saw: per key figures, the clock, the token."""

    service: str
    twin_id: str
    started: float
    ended: float
    keys: dict[str, KeyStats]
    clock_mode: int = msgs.CLOCK_MODE_UNSPECIFIED
    clock_dt_s: float | None = None
    clock_messages: int = 0
    alive_at_end: bool = False
    alive_seen: bool = False
    alive_lost: int = 0
    #: The token's holder: its zid chunk, or None for a legacy token without one.
    holder_zid: str | None = None
    #: Samples on the service's keys from a session other than the token's holder.
    foreign: int = 0
    #: Holders whose token appeared during the watch (a provider (re)started meanwhile).
    joined: set[str] = field(default_factory=set)

    @property
    def duration_s(self) -> float:
        return self.ended - self.started


def require_service(service: str) -> None:
    """Raise :class:`UsageError` unless ``service`` is one of the twin's services."""
    if service not in topology.PROVIDES:
        raise UsageError(f"unknown service {service!r} (known: {', '.join(topology.SERVICES)})")


def observe(bus: Bus, service: str, duration_s: float, stop: StopFlag | None = None) -> Observation:
    """Listen to ``service``'s keys, the clock and its token for ``duration_s`` of wall time.

    Zenoh callbacks only stamp the arrival time and queue the payload; decoding happens here.
    ``stop`` (Ctrl-C) ends the observation early.
    """
    require_service(service)
    inbox: queue.SimpleQueue[tuple[str, bytes, float, str | None]] = queue.SimpleQueue()
    tokens: queue.SimpleQueue[bool] = queue.SimpleQueue()
    keys = {k: KeyStats(k, msgs.message_type_for(k)) for k in topology.PROVIDES[service]}
    obs = Observation(service, bus.twin_id, math.inf, 0.0, keys)  # started: when it does

    def on_sample(suffix: str, payload: bytes) -> None:
        inbox.put((suffix, payload, time.monotonic(), obs.holder_zid))

    for suffix in ("clock", *keys):
        bus.subscribe(suffix, on_sample)

    def on_token(_suffix: str, alive: bool, zid: str | None) -> None:
        tokens.put(alive)
        if alive and zid is not None and time.monotonic() > obs.started + JOIN_AFTER_S:
            obs.joined.add(zid)
        obs.holder_zid = zid if alive else obs.holder_zid

    bus.watch_liveliness(f"alive/{service}", on_token, with_zid=True)
    clock: msgs.Clock | None = None
    # The bus holds a provider's samples until its token is known and then lets them in at
    # once: the window starts after that, so such a burst's arrival times (which are when it
    # was let in) do not pass for the provider's rate (55 Hz measured for a 50 Hz one).
    bus.wait_alive([f"alive/{service}"], timeout_s=min(TOKEN_WAIT_S, duration_s))
    obs.started = time.monotonic()
    deadline = obs.started + duration_s
    while True:
        now = time.monotonic()
        if now >= deadline or (stop is not None and stop):
            break
        try:
            suffix, payload, wall, holder = inbox.get(timeout=min(0.05, deadline - now))
        except queue.Empty:
            continue
        while True:
            if suffix == "clock":
                try:
                    clock = decode(msgs.Clock, payload)
                except InvalidMessage:
                    pass
                else:
                    obs.clock_messages += 1
                    obs.clock_mode, obs.clock_dt_s = clock.mode, clock.dt_s
            elif wall >= obs.started:
                keys[suffix].add(payload, wall, clock, holder)
            try:
                suffix, payload, wall, holder = inbox.get_nowait()
            except queue.Empty:
                break
    obs.ended = time.monotonic()
    while not tokens.empty():
        alive = tokens.get_nowait()
        obs.alive_seen |= alive
        obs.alive_lost += not alive
    obs.alive_at_end = bool(bus.alive(f"alive/{service}", timeout_s=1.0))
    obs.alive_seen |= obs.alive_at_end
    obs.foreign = sum(n for k, n in bus.foreign().items() if k in keys)
    return obs
