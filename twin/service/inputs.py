"""What a service receives: the clock and its inputs, validated, and its providers' tokens.

Zenoh callbacks only push payloads into a queue; :meth:`Inputs.drain`, on the service's
own thread, decodes and validates them (:class:`twin.service.input_gate.InputGate`), keeps
the newest message of each input and (lockstep) the one stamped with each tick, and follows
the providers' liveliness tokens: an input whose provider is gone (token lost for
``LOSS_GRACE_S``) is no longer waited for until that provider is back.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from collections.abc import Callable

from google.protobuf.message import Message

from twin.bus.session import Bus
from twin.contract import msgs, topology
from twin.contract.run_tables import RunParams
from twin.contract.topology import SUPERVISOR
from twin.contract.validate import InvalidMessage
from twin.service.input_gate import InputGate

log = logging.getLogger(__name__)

STALE_S = 0.5
"""Real time: an input older than this (sim seconds) when used is counted stale."""
LOSS_GRACE_S = 0.5
"""Wall time a provider's token must stay gone before its inputs are no longer waited for."""
_LIVELINESS = "@alive/"  # queue items for liveliness changes (never a key: keys have no @)
_IMPOSTOR = "@impostor/"  # queue items for a second holder of a token


class Inputs:
    """The clock and the input ``keys`` of one service, from its subscriptions on ``bus``.

    ``absent``: services not in this run, whose keys are never waited for; ``event``: the
    service's :meth:`~twin.service.runner.Service.event`; ``note_error``: told each
    rejection's text (health's ``last_error``). ``received`` and ``stale`` count for health.
    """

    def __init__(
        self,
        keys: tuple[str, ...],
        bus: Bus,
        run: RunParams,
        absent: list[str],
        event: Callable[..., None],
        note_error: Callable[[str], None],
    ) -> None:
        self.event = event
        self.bus = bus
        self.run_params = run
        self.lockstep = run.clock == "lockstep"
        self.received = 0
        self.stale = 0
        self._queue: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        types = {s: msgs.message_type_for(s) for s in ("clock", *keys)}
        self.gate = InputGate(types, event, note_error)
        self._foreign_seen = 0  # of bus.trust.foreign_total, already counted as rejected
        self._impostors: set[tuple[str, str | None]] = set()
        # Newest valid message per input, and (lockstep) the one stamped with each tick.
        self._latest: dict[str, Message] = {}
        self._by_tick: dict[str, dict[int, Message]] = {s: {} for s in keys}
        # Lockstep waits only for inputs whose provider takes part in this run and is alive:
        # a provider whose liveliness token vanishes is not waited for until it is back.
        self._provider = {k: name for name, keys in topology.PROVIDES.items() for k in keys}
        gone = {key for name in absent for key in topology.PROVIDES.get(name, ())}
        self._waited = {s for s in keys if s not in gone}
        self._expected = set(self._waited)
        self._lost: set[str] = set()
        self._leaving: dict[str, float] = {}  # provider -> when its token vanished
        self._up: set[str] = set()  # providers whose token is held now
        # A provider back after a loss (restarted) is waited for from the first tick it
        # stamps again: its earlier ticks will never come.
        self._rejoining: set[str] = set()
        self._joined_at: dict[str, int] = {}
        self._finishing = False
        self._wrong_dt_said = False
        for suffix in ("clock", *keys):
            bus.subscribe(suffix, self._on_sample)
        bus.watch_liveliness("alive/*", self._on_liveliness)
        bus.watch_impostors(self._on_impostor)

    def _on_sample(self, suffix: str, payload: bytes) -> None:
        self._queue.put((suffix, payload))  # Zenoh thread: no work, no Zenoh calls here

    def _on_liveliness(self, suffix: str, alive: bool) -> None:
        self._queue.put((_LIVELINESS + suffix.split("/")[-1], b"1" if alive else b""))

    def _on_impostor(self, suffix: str, zid: str | None) -> None:
        self._queue.put((_IMPOSTOR + suffix, (zid or "").encode()))

    def _impostor(self, token: str, zid: str) -> None:
        """Report a second holder of a token, once: it is never trusted (twin.bus.session)."""
        if (token, zid) in self._impostors:
            return
        self._impostors.add((token, zid))
        self.event(
            "impostor",
            f"session {zid or '(no zid)'} also holds {token}: an impostor, ignored",
            msgs.SEVERITY_ERROR,
        )

    def count_foreign(self) -> None:
        """Samples the bus dropped as foreign count as rejected, with the reason."""
        total = self.bus.trust.foreign_total
        if total == self._foreign_seen:
            return
        new, self._foreign_seen = total - self._foreign_seen, total
        for _ in range(new):  # one rejection each: events at powers of two, as for others
            self.gate.reject("", InvalidMessage("foreign", self.bus.trust.last_foreign))

    # -- providers -----------------------------------------------------------------------

    def _evict(self, name: str) -> None:
        """Forget a lost provider's sequence trackers: its restart starts afresh, the table
        keeps room (what they counted as dropped stays counted)."""
        keys = {k for k, p in self._provider.items() if p == name}
        if name == SUPERVISOR:
            keys.add("clock")
        self.gate.forget(keys)

    def _provider_changed(self, name: str, alive: bool) -> None:
        """Note a provider's token coming or going; a loss takes effect after a grace period.

        The grace covers a provider that finished the run and left: its token may vanish
        before this service has taken the clock's stop (they arrive on different threads).
        """
        (self._up.add if alive else self._up.discard)(name)
        if not alive:
            self._evict(name)
        if not any(self._provider.get(k) == name for k in self._expected):
            return
        if not alive:
            self._leaving.setdefault(name, time.monotonic())
            return
        self._leaving.pop(name, None)
        if name in self._lost:
            self._lost.discard(name)
            self._rejoining |= {k for k in self._expected if self._provider.get(k) == name}
            self.event("provider-back", f"{name} is back", msgs.SEVERITY_INFO)

    def apply_losses(self) -> None:
        """Stop waiting for providers gone for longer than LOSS_GRACE_S (not at the end)."""
        if not self._leaving:
            return
        now = time.monotonic()
        for name, since in list(self._leaving.items()):
            if self._finishing:
                self._leaving.clear()
                return
            if now - since < LOSS_GRACE_S:
                continue
            del self._leaving[name]
            keys = {k for k in self._expected if self._provider.get(k) == name}
            self._lost.add(name)
            self._waited -= keys
            self.event(
                "provider-lost",
                f"{name} went away: not waiting for {', '.join(sorted(keys))}; "
                "using its last values",
                msgs.SEVERITY_ERROR,
            )

    # -- intake --------------------------------------------------------------------------

    def _accept(self, suffix: str, payload: bytes) -> msgs.Clock | None:
        """Validate one received payload; returns it if it is a clock message."""
        if suffix.startswith(_LIVELINESS):
            self._provider_changed(suffix[len(_LIVELINESS) :], bool(payload))
            return None
        if suffix.startswith(_IMPOSTOR):
            self._impostor(suffix[len(_IMPOSTOR) :], payload.decode())
            return None
        msg = self.gate.accept(suffix, payload, self._check_clock if suffix == "clock" else None)
        if msg is None:
            return None
        self.received += 1
        if suffix == "clock":
            # Once the last tick is granted, services leaving is the end of the run, not a fault.
            self._finishing |= msg.stop
            return msg
        self._latest[suffix] = msg
        if suffix in self._rejoining:
            self._rejoining.discard(suffix)
            self._joined_at[suffix] = msg.header.tick
            self._waited.add(suffix)
        if self.lockstep and suffix in self._by_tick:
            self._by_tick[suffix][msg.header.tick] = msg
        return None

    def _check_clock(self, clock: msgs.Clock) -> None:
        """A clock must step this service's scenario: its dt_s, within a rounding error."""
        dt_s = self.run_params.dt_s
        if math.isclose(clock.dt_s, dt_s, rel_tol=1e-9):
            return
        err = InvalidMessage(
            "wrong-dt",
            f"clock dt_s {clock.dt_s!r} is not this scenario's {dt_s!r} "
            f"({self.run_params.rate_hz} Hz): refused; give this service the twin's "
            "scenario (its steps, checkpoints and tether shape follow the scenario's rate)",
        )
        if not self._wrong_dt_said:  # on the console too: a person started it by hand
            self._wrong_dt_said = True
            log.error("%s", err)
        raise err

    def drain(self, timeout_s: float) -> list[msgs.Clock]:
        """Handle everything queued (waiting up to timeout_s for the first); return clocks."""
        clocks = []
        try:
            item = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return clocks
        while True:
            clock = self._accept(*item)
            if clock is not None:
                clocks.append(clock)
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return clocks

    # -- the inputs of a step ------------------------------------------------------------

    def for_tick(self, tick: int, first_tick: int) -> dict[str, Message] | None:
        """Lockstep inputs for ``tick`` (stamped tick - 1), or None while some are missing;
        none at all at ``first_tick``, the service's initial step."""
        if tick == first_tick:
            return {}
        chosen = {}
        for suffix in self._waited:
            if tick - 1 < self._joined_at.get(suffix, 0):
                continue  # stamped before its provider came back: the newest value stands
            msg = self._by_tick[suffix].get(tick - 1)
            if msg is None:
                return None
            chosen[suffix] = msg
        # Inputs not waited for (absent or lost providers): their newest value, if any.
        return {**self._latest, **chosen}

    def _missing(self, tick: int) -> list[str]:
        return sorted(s for s in self._waited if tick - 1 not in self._by_tick[s])

    def waiting_on_live(self, tick: int, told: bool) -> bool:
        """Lockstep: True while a missing input's provider holds its token (keep waiting).

        A live provider is slow, not gone: on a busy machine stepping without it would make
        the run depend on the load. Its loss (token gone, or the supervisor ending a stopped
        or hung process) is what lets the step go on, on the newest older values.
        """
        slow = [s for s in self._missing(tick) if self._provider.get(s) in self._up]
        if slow and not told:
            self.event(
                "input-slow",
                f"tick {tick}: waiting for {', '.join(slow)} stamped {tick - 1} for more than "
                f"{self.run_params.input_timeout_s} s; its provider is alive, so the clock waits",
            )
        return bool(slow)

    def stale_for(self, tick: int) -> dict[str, Message]:
        """Lockstep, the wait given up: the newest inputs, the missing ones counted stale."""
        missing = self._missing(tick)
        self.stale += len(missing)
        self.event(
            "input-timeout",
            f"tick {tick}: no {', '.join(missing)} stamped {tick - 1} after "
            f"{self.run_params.input_timeout_s} s; using the newest older ones",
        )
        return dict(self._latest)

    def newest(self, t_s: float) -> dict[str, Message]:
        """Real time: the newest inputs for a step at sim time ``t_s``; those older than
        ``STALE_S`` are counted stale."""
        inputs = dict(self._latest)
        self.stale += sum(t_s - m.header.sim_time_s > STALE_S for m in inputs.values())
        return inputs

    def prune(self, tick: int) -> None:
        """Lockstep: forget the inputs no step from ``tick`` on uses."""
        for by_tick in self._by_tick.values():
            for old in [k for k in by_tick if k < tick - 1]:
                del by_tick[old]
