"""``twin check``'s verdicts: an :class:`~twin.commands.check_watch.Observation` judged the way
the rest of the twin will see the provider, as plain data (:func:`assess`, what ``--json``
prints):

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
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from twin.commands.check_watch import KeyStats, Observation
from twin.contract import msgs
from twin.contract.defaults import RATE_HZ
from twin.contract.topology import OPTIONAL
from twin.service.inputs import STALE_S

DEFAULT_TOLERANCE = 0.10
MAX_LOSS = 0.01
"""Largest fraction of messages lost (sequence gaps) still conformant."""
MAX_LAG_FRACTION = 0.01
"""Largest fraction of messages older than STALE_S behind the clock still conformant."""
DECODE_KINDS = ("malformed", "no-header")
"""``InvalidMessage`` kinds that mean the payload is not the key's message."""

PASS, WARN, FAIL = "pass", "warn", "fail"


@dataclass
class Verdict:
    """One line of the report."""

    key: str
    check: str
    status: str
    detail: str

    def as_dict(self) -> dict[str, str]:
        return {"key": self.key, "check": self.check, "status": self.status, "detail": self.detail}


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
