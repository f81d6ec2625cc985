"""``twin check SERVICE``: is whatever provides a service's keys conformant?

Joins a running twin network for a while, listens to every key the service provides
(:data:`twin.contract.scenario.PROVIDES`), to the clock and to the liveliness token
``alive/<service>``, and judges the provider the way the rest of the twin will see it:

========== ===================================================================================
decode     every payload parses as the key's message and has a header (``twin.contract.validate``)
ranges     every float finite and within ``twin.contract.validate.RANGES``
stamps     per source: ``seq`` strictly increasing, ``sim_time_s`` non-decreasing
gaps       sequence gaps (lost messages): a warning, a failure above 1 % of the messages
rate       within ``--tolerance`` (10 %) of the expected rate (``--rate-hz``; else the
           clock's 1/dt; else 50 Hz). Measured in sim time (header stamps) when a clock runs,
           in wall time when none does
silence    real time or no clock: no pause longer than 0.5 s (what consumers count stale)
lag        real-time clock: a sample's sim time at most 0.5 s behind the clock's when it
           arrives (else the consumers count it stale); a failure above 1 % of the messages
sources    one publisher (``header.source``) per key and process (token holder); a process
           that replaces one (restarted by hand) publishes under a source never used
           before, from seq 0 (docs/interfaces.md, "Coming back")
liveliness the token ``alive/<service>`` is present at the end (lost and back: a warning)
========== ===================================================================================

It needs a Zenoh router to listen on: a running twin (by default the one whose endpoint file
``twin launch`` wrote, else ``tcp/127.0.0.1:7447``), or, to check a device without the twin,
any router (``zenohd``, or ``python -c`` with ``twin.bus.session.start_router``) with the provider
run free (the templates' ``--free-run``): without a clock only decode, ranges, stamps, gaps,
the wall-clock rate, silence, sources and the token are judged, not lag or lockstep acks.

Exit status: 0 conformant, 1 not conformant, 2 when the check could not run (bad arguments,
network unreachable). ``--json`` prints the same report as JSON.
"""

from __future__ import annotations

import argparse
import json
import math
import queue
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

import zenoh
from google.protobuf.message import Message
from rich.console import Console
from rich.table import Table

from twin.bus.config import BusConfig
from twin.bus.endpoints import DEFAULT_ENDPOINT, default_connect
from twin.bus.keys import check_twin_id
from twin.bus.process import StopFlag
from twin.bus.session import Bus
from twin.contract import msgs, scenario
from twin.contract.defaults import RATE_HZ
from twin.contract.topology import OPTIONAL
from twin.contract.validate import InvalidMessage, decode
from twin.service.inputs import STALE_S
from twin.service.options import add_twin_options

DEFAULT_CONNECT = DEFAULT_ENDPOINT
DEFAULT_TOLERANCE = 0.10
DEFAULT_IDENTITY = "supervisor"
"""Certificate a check presents on a secured twin (it only listens; any identity will do)."""
MAX_LOSS = 0.01
"""Largest fraction of messages lost (sequence gaps) still conformant."""
MAX_LAG_FRACTION = 0.01
"""Largest fraction of messages older than STALE_S behind the clock still conformant."""
DECODE_KINDS = ("malformed", "no-header")
"""``InvalidMessage`` kinds that mean the payload is not the key's message."""

PASS, WARN, FAIL = "pass", "warn", "fail"
JOIN_AFTER_S = 0.3
"""A token appearing this long (wall s) into the watch is a process (re)started meanwhile."""
TOKEN_WAIT_S = 5.0
"""Wall time the watch waits for the provider's token before its window starts."""


class UsageError(ValueError):
    """Bad arguments or an unreachable network: exit status 2."""


@dataclass
class Verdict:
    """One line of the report."""

    key: str
    check: str
    status: str
    detail: str

    def as_dict(self) -> dict[str, str]:
        return {"key": self.key, "check": self.check, "status": self.status, "detail": self.detail}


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


def observe(bus: Bus, service: str, duration_s: float, stop: StopFlag | None = None) -> Observation:
    """Listen to ``service``'s keys, the clock and its token for ``duration_s`` of wall time.

    Zenoh callbacks only stamp the arrival time and queue the payload; decoding happens here.
    ``stop`` (Ctrl-C) ends the observation early.
    """
    if service not in scenario.PROVIDES:
        raise UsageError(f"unknown service {service!r} (known: {', '.join(scenario.SERVICES)})")
    inbox: queue.SimpleQueue[tuple[str, bytes, float, str | None]] = queue.SimpleQueue()
    tokens: queue.SimpleQueue[bool] = queue.SimpleQueue()
    keys = {k: KeyStats(k, msgs.message_type_for(k)) for k in scenario.PROVIDES[service]}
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


def expected_rate(obs: Observation, rate_hz: float | None) -> float:
    """The rate to judge against: given, else the clock's 1/dt, else 50 Hz."""
    if rate_hz is not None:
        return rate_hz
    if obs.clock_dt_s:
        return 1.0 / obs.clock_dt_s
    return RATE_HZ


def _key_verdicts(
    ks: KeyStats, obs: Observation, rate: float, tolerance: float
) -> tuple[list[Verdict], dict[str, Any]]:
    out: list[Verdict] = []

    def say(check: str, status: str, detail: str) -> None:
        out.append(Verdict(ks.key, check, status, detail))

    clocked = obs.clock_messages > 0
    lockstep = obs.clock_mode == msgs.CLOCK_MODE_LOCKSTEP
    wall_span = obs.ended - ks.first_wall if ks.first_wall is not None else 0.0
    wall_rate = (ks.messages - 1) / wall_span if ks.messages > 1 and wall_span > 0 else 0.0
    sim_span = (ks.last_sim - ks.first_sim) if ks.first_sim is not None else 0.0
    sim_rate = (ks.valid - 1) / sim_span if ks.valid > 1 and sim_span > 0 else None
    dropped = sum(s.dropped for s in ks.sources.values())
    silence = max(ks.max_interval_s, obs.ended - ks.last_wall if ks.last_wall else 0.0)
    figures: dict[str, Any] = {
        "messages": ks.messages,
        "valid": ks.valid,
        "invalid": dict(ks.invalid),
        "sources": sorted(ks.sources),
        "wall_rate_hz": wall_rate,
        "sim_rate_hz": sim_rate,
        "dropped": dropped,
        "longest_silence_s": silence if ks.messages else None,
        "max_lag_s": ks.max_lag_s if ks.lag_checked else None,
    }
    if ks.messages == 0:
        if ks.key in OPTIONAL:
            say("messages", PASS, f"none in {obs.duration_s:.1f} s: optional, {OPTIONAL[ks.key]}")
        else:
            say("messages", FAIL, f"nothing received in {obs.duration_s:.1f} s")
        return out, figures
    who = ", ".join(repr(s) for s in sorted(ks.sources)) or "no valid message"
    say("messages", PASS, f"{ks.messages} in {obs.duration_s:.1f} s from {who}")

    name = ks.cls.DESCRIPTOR.full_name
    bad_decode = {k: ks.invalid[k] for k in DECODE_KINDS if ks.invalid[k]}
    if bad_decode:
        detail = "; ".join(f"{n} {k} (first: {ks.first_error[k]})" for k, n in bad_decode.items())
        say("decode", FAIL, f"{sum(bad_decode.values())} of {ks.messages}: {detail}")
    else:
        say("decode", PASS, f"all {ks.messages} decode as {name} with a header")
    bad_values = {k: n for k, n in ks.invalid.items() if k not in DECODE_KINDS}
    if bad_values:
        detail = "; ".join(f"{n} {k} (first: {ks.first_error[k]})" for k, n in bad_values.items())
        say("ranges", FAIL, detail)
    else:
        say("ranges", PASS, "every number finite and within its physical range")

    problems = [
        (src, s) for src, s in sorted(ks.sources.items()) if s.repeats or s.reorders or s.rewinds
    ]
    if problems:
        detail = "; ".join(
            f"{src!r}: {s.repeats} repeated seq, {s.reorders} seq going back, "
            f"{s.rewinds} sim-time rewinds (first: {s.first_problem})"
            for src, s in problems
        )
        say("stamps", FAIL, detail)
    elif ks.valid:
        say("stamps", PASS, "seq strictly increasing, sim_time_s non-decreasing")

    lost_frac = dropped / max(dropped + ks.valid, 1)
    if dropped == 0:
        say("gaps", PASS, "no sequence gap")
    else:
        status = FAIL if lost_frac > MAX_LOSS else WARN
        say("gaps", status, f"{dropped} lost ({100 * lost_frac:.1f} %, limit {100 * MAX_LOSS:g} %)")

    lo, hi = rate * (1 - tolerance), rate * (1 + tolerance)
    band = f"{rate:g} Hz ± {100 * tolerance:g} % ({lo:.1f}–{hi:.1f} Hz)"
    if clocked:
        if sim_rate is None:
            say("rate", FAIL, f"sim_time_s does not advance while the clock runs; want {band}")
        else:
            ok = lo <= sim_rate <= hi
            say(
                "rate",
                PASS if ok else FAIL,
                f"{sim_rate:.1f} per sim second ({wall_rate:.1f} Hz wall); want {band}",
            )
    else:
        ok = lo <= wall_rate <= hi
        say("rate", PASS if ok else FAIL, f"{wall_rate:.1f} Hz (wall, no clock); want {band}")

    if not lockstep:
        limit = max(STALE_S, 5.0 / rate)
        say(
            "silence",
            PASS if silence <= limit else FAIL,
            f"longest pause {silence:.3f} s (limit {limit:g} s)",
        )
    if ks.lag_checked:
        frac = ks.lagging / ks.lag_checked
        say(
            "lag",
            FAIL if frac > MAX_LAG_FRACTION else (WARN if ks.lagging else PASS),
            f"sim time at most {ks.max_lag_s:.3f} s behind the clock; {ks.lagging} of "
            f"{ks.lag_checked} more than {STALE_S} s behind (counted stale by consumers)",
        )

    if ks.sources:
        status, detail = _sources_verdict(ks, obs, who)
        if status == PASS and "" in ks.sources:
            status, detail = WARN, "header.source is empty: name the device or service"
        say("sources", status, detail)
    return out, figures


def _sources_verdict(ks: KeyStats, obs: Observation, who: str) -> tuple[str, str]:
    """One source per process; a process that came back under a fresh source from seq 0."""
    reused = sorted(src for src, zids in ks.holders.items() if len(zids) > 1)
    if reused:
        return FAIL, (
            f"source {reused[0]!r} published from two processes: a provider restarted by "
            "hand must use a new source (NAME#<session id>) with seq from 0, else its "
            "consumers reject it as out of order (docs/interfaces.md, 'Coming back')"
        )
    per_holder: dict[str | None, list[str]] = {}
    for src, zids in ks.holders.items():
        per_holder.setdefault(next(iter(zids)), []).append(src)
    crowded = [srcs for srcs in per_holder.values() if len(srcs) > 1]
    if crowded:
        return FAIL, f"{len(crowded[0])} publishers on one key from one process: {who}"
    late = sorted(
        (src, ks.first_seq[src])
        for src, zids in ks.holders.items()
        if zids & obs.joined and ks.first_seq[src] != 0
    )
    if late:
        src, seq = late[0]
        return FAIL, f"{src!r} came up during the check but its seq starts at {seq}, not 0"
    if len(ks.sources) > 1:
        return PASS, f"one publisher per process: {who} (came back under a new source)"
    return PASS, f"one publisher: {who}"


def assess(
    obs: Observation, rate_hz: float | None = None, tolerance: float = DEFAULT_TOLERANCE
) -> dict[str, Any]:
    """The report of an observation, as plain data (what ``--json`` prints)."""
    rate = expected_rate(obs, rate_hz)
    verdicts: list[Verdict] = []
    keys: dict[str, Any] = {}
    for suffix, ks in obs.keys.items():
        vs, figures = _key_verdicts(ks, obs, rate, tolerance)
        verdicts += vs
        keys[suffix] = {**figures, "checks": [v.as_dict() for v in vs]}
    token = f"alive/{obs.service}"
    if not obs.alive_at_end:
        verdicts.append(Verdict(token, "liveliness", FAIL, "no liveliness token"))
    elif obs.alive_lost:
        verdicts.append(Verdict(token, "liveliness", WARN, "token lost during the check, and back"))
    else:
        verdicts.append(Verdict(token, "liveliness", PASS, "token present"))
    verdicts.append(_pinning_verdict(obs, token))
    mode = {
        msgs.CLOCK_MODE_LOCKSTEP: "lockstep",
        msgs.CLOCK_MODE_REALTIME: "realtime",
    }.get(obs.clock_mode, "none")
    problems = [f"{v.key}: {v.check}: {v.detail}" for v in verdicts if v.status == FAIL]
    return {
        "service": obs.service,
        "twin_id": obs.twin_id,
        "duration_s": obs.duration_s,
        "expected_rate_hz": rate,
        "tolerance": tolerance,
        "clock": {"mode": mode, "dt_s": obs.clock_dt_s, "messages": obs.clock_messages},
        "keys": keys,
        "liveliness": {
            "token": token,
            "present": obs.alive_at_end,
            "lost": obs.alive_lost,
            "holder_zid": obs.holder_zid,
            "foreign": obs.foreign,
        },
        "checks": [v.as_dict() for v in verdicts],
        "problems": problems,
        "conformant": not problems,
    }


def _pinning_verdict(obs: Observation, token: str) -> Verdict:
    """Are the keys bound to the token's holder (its zid chunk, its samples' source info)?"""
    if obs.foreign:
        return Verdict(
            token,
            "pinning",
            FAIL,
            f"{obs.foreign} samples from a session other than the token's holder were dropped: "
            "set each sample's source info and declare the token as alive/<name>/<zid> "
            "from the same session (docs/interfaces.md)",
        )
    if obs.alive_seen and obs.holder_zid is None:
        return Verdict(
            token,
            "pinning",
            WARN,
            "legacy token without the zid chunk: its keys cannot be bound to this session "
            "(declare alive/<name>/<zid>, docs/interfaces.md)",
        )
    return Verdict(token, "pinning", PASS, "keys bound to the token holder's session")


def check(
    service: str,
    connect: list[str],
    twin_id: str = "default",
    duration_s: float = 5.0,
    rate_hz: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    stop: StopFlag | None = None,
    tls_dir: str | None = None,
    identity: str | None = None,
) -> dict[str, Any]:
    """Join the network at ``connect``, observe ``service`` and return the report.

    ``tls_dir``/``identity``: a secured twin's files (``twin secure init``) and whose
    certificate to present. Raises :class:`UsageError` for bad arguments or when the network
    cannot be joined.
    """
    _validate_args(service, twin_id, duration_s, rate_hz, tolerance)
    cfg = BusConfig(
        twin_id=twin_id,
        mode="client",
        connect=list(connect),
        tls_dir=tls_dir,
        identity=(identity or DEFAULT_IDENTITY) if tls_dir else None,
    )
    try:
        bus = Bus(cfg)
    except (zenoh.ZError, ValueError, OSError) as exc:
        where = ", ".join(connect)
        hint = ""
        if "Unable to connect" in str(exc):
            hint = " (is the twin up there? A secured twin needs --secure DIR.)"
        raise UsageError(f"cannot join the Zenoh network at {where}: {_short(exc)}{hint}") from None
    with bus:
        obs = observe(bus, service, duration_s, stop)
    report = assess(obs, rate_hz, tolerance)
    report["connect"] = list(connect)
    return report


def _short(exc: BaseException) -> str:
    """Zenoh's error text without the Rust source location it appends."""
    text = str(exc)
    cut = text.find(" at /")
    return text[:cut] if cut > 0 else text


def _validate_args(
    service: str, twin_id: str, duration_s: float, rate_hz: float | None, tolerance: float
) -> None:
    if service not in scenario.PROVIDES:
        raise UsageError(f"unknown service {service!r} (known: {', '.join(scenario.SERVICES)})")
    try:
        check_twin_id(twin_id)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if not (0.1 <= duration_s <= 86400.0):
        raise UsageError(f"--duration must be in [0.1, 86400] s, got {duration_s!r}")
    if rate_hz is not None and not (0.01 <= rate_hz <= 1000.0):
        raise UsageError(f"--rate-hz must be in [0.01, 1000], got {rate_hz!r}")
    if not (0.0 < tolerance < 1.0):
        raise UsageError(f"--tolerance must be in (0, 1), got {tolerance!r}")


_STYLE = {PASS: "green", WARN: "yellow", FAIL: "bold red"}


def print_report(report: dict[str, Any], console: Console) -> None:
    """The readable report: a table of checks and the verdict."""
    clock = report["clock"]
    clock_text = (
        f"{clock['mode']} clock (dt {clock['dt_s']:g} s)" if clock["messages"] else "no clock"
    )
    console.print(
        f"[bold]twin check {report['service']}[/]: twin {report['twin_id']!r} on "
        f"{', '.join(report.get('connect', []))}, watched {report['duration_s']:.1f} s, "
        f"{clock_text}, expected {report['expected_rate_hz']:g} Hz ± "
        f"{100 * report['tolerance']:g} %"
    )
    table = Table(show_edge=False, pad_edge=False)
    for col in ("key", "check", "result", "detail"):
        table.add_column(col, overflow="fold")
    previous = None
    for c in report["checks"]:
        status = c["status"]
        table.add_row(
            c["key"] if c["key"] != previous else "",
            c["check"],
            f"[{_STYLE[status]}]{status}[/]",
            c["detail"],
        )
        previous = c["key"]
    console.print(table)
    if report["conformant"]:
        console.print(f"[bold green]{report['service']}: conformant")
    else:
        console.print(f"[bold red]{report['service']}: NOT conformant")
        for p in report["problems"]:
            console.print(f"  [red]- {p}", markup=True, highlight=False)


def add_check_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``twin check`` on the ``twin`` command's sub-parsers."""
    p = subparsers.add_parser(
        "check",
        help="check that whatever provides a service's keys is conformant",
        description=(
            "Join a running twin network, listen to the keys SERVICE provides, the clock and "
            "the token alive/SERVICE for --duration seconds, and report whether the provider "
            "is conformant: every payload decodes, values finite and in range, seq "
            "increasing, sim time non-decreasing, few gaps, the expected rate, one "
            "publisher, the liveliness token. Exit 0 conformant, 1 not, 2 when the check "
            "could not run. See docs/interfaces.md."
        ),
    )
    _arguments(p)
    p.set_defaults(func=run_cli)
    return p


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("service", metavar="SERVICE", choices=scenario.SERVICES, help="which service")
    add_twin_options(p)
    p.add_argument(
        "--duration", type=float, default=5.0, metavar="S", help="seconds to watch (default 5)"
    )
    p.add_argument(
        "--rate-hz",
        type=float,
        metavar="R",
        help=f"expected rate (default: the clock's, else {RATE_HZ:g} Hz)",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=DEFAULT_TOLERANCE,
        metavar="FRAC",
        help="rate tolerance as a fraction (default 0.1)",
    )
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument(
        "--identity",
        metavar="NAME",
        help=f"with --secure: whose certificate to present (default {DEFAULT_IDENTITY})",
    )


def run_cli(args: argparse.Namespace) -> int:
    """``twin check``: 0 conformant, 1 not, 2 could not check."""
    err = Console(stderr=True)
    try:
        _validate_args(args.service, args.twin_id, args.duration, args.rate_hz, args.tolerance)
    except UsageError as exc:
        err.print(f"[red]twin check: {exc}", highlight=False)
        return 2
    connect = args.connect or default_connect(args.twin_id)  # the twin id is valid by now
    stop = StopFlag()  # Ctrl-C ends the watch early; the report covers what was seen
    if not args.json:
        err.print(
            f"watching {', '.join(scenario.PROVIDES.get(args.service, ()))} and "
            f"alive/{args.service} for {args.duration:g} s ..."
        )
    try:
        report = check(
            args.service,
            connect,
            twin_id=args.twin_id,
            duration_s=args.duration,
            rate_hz=args.rate_hz,
            tolerance=args.tolerance,
            stop=stop,
            tls_dir=args.secure,
            identity=args.identity,
        )
    except UsageError as exc:
        err.print(f"[red]twin check: {exc}", highlight=False)
        return 2
    if args.json:
        print(json.dumps(report, indent=2, allow_nan=False, default=_json_default))
    else:
        print_report(report, Console())
    return 0 if report["conformant"] else 1


def _json_default(value: object) -> object:
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def main(argv: list[str] | None = None) -> int:
    """``python -m twin.commands.check``: the same as ``twin check``."""
    p = argparse.ArgumentParser(
        prog="twin check",
        description="Check that whatever provides a twin service's keys is conformant.",
    )
    _arguments(p)
    return run_cli(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
